"""Run-time tuning of the controller as a ROS user does it: ``kd`` alone retunes a PID law (K_I
follows, condition (28)), a different explicit ``ki`` is still refused, ``describe law`` lists
the laws, the config JSON names the node fully, and "waiting for" the reference is said once."""

import json
import time

from node_helpers import RosSession, call_service, start_node
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters
from std_msgs.msg import String

from robust_pid_control import interface
from robust_pid_control.core.laws import LAWS
from robust_pid_control.nodes.conversions import LATCHED_SUBSCRIPTION_QOS

CONTROLLER = "robust_pid_control.nodes.controller"


def call(session, service_type, name, request, timeout=30.0):
    """Parameter services are idempotent: an unanswered request is sent again after 5 s."""
    return call_service(session.node.create_client(service_type, name), request, timeout, resend_after=5.0)


def latest_config(documents, node):
    matching = [d for d in documents if d["node"] == node]
    return matching[-1]["parameters"] if matching else None


def test_kd_alone_retunes_a_pid_law_and_an_explicit_different_ki_is_refused(ros_domain):
    with RosSession() as session:
        documents = session.collect(String, interface.CONFIG_TOPIC, LATCHED_SUBSCRIPTION_QOS,
                                    lambda msg: json.loads(msg.data))
        with start_node(CONTROLLER, {"law": "robust_adaptive_pid_known"}) as controller:
            session.wait_until(lambda: latest_config(documents, "/controller") is not None, 30, "the config")
            assert latest_config(documents, "/controller")["ki"] == []

            kd = [100.0, 120.0]
            result = session.set_parameters("/controller", {"kd": kd})[0]
            assert result.successful, result.reason
            controller.wait_for_line(r"now running law robust_adaptive_pid_known \(changed: kd\)", 30)
            session.wait_until(lambda: latest_config(documents, "/controller")["kd"] == kd, 30, "kd in the config")

            refused = session.set_parameters("/controller", {"ki": [90.0, 110.0]})[0]
            assert not refused.successful
            assert "condition (28)" in refused.reason and "allow_kd_ne_ki" in refused.reason
            assert session.set_parameters("/controller", {"ki": kd})[0].successful  # equal to kd: fine

            got = call(session, GetParameters, "/controller/get_parameters", GetParameters.Request(names=["ki"]))
            assert got.values[0].type == ParameterType.PARAMETER_DOUBLE_ARRAY
            assert list(got.values[0].double_array_value) == kd


def test_describe_law_lists_the_laws_and_waiting_for_the_reference_is_logged_once(ros_domain):
    with RosSession() as session:
        with start_node(CONTROLLER) as controller:
            described = call(session, DescribeParameters, "/controller/describe_parameters",
                             DescribeParameters.Request(names=["law", "ki"]))
            law, ki = described.descriptors
            assert law.additional_constraints == "one of: " + ", ".join(LAWS)
            assert "equal to kd" in ki.description and ki.additional_constraints == ""
            # Feed states without a reference for a while: the controller must not repeat itself.
            from sensor_msgs.msg import JointState

            states = session.node.create_publisher(JointState, interface.JOINT_STATES_TOPIC, 10)
            session.wait_until(lambda: states.get_subscription_count() > 0, 30, "the controller's subscription")
            for k in range(60):
                state = JointState(name=["joint1", "joint2"], position=[0.6, 0.3], velocity=[0.0, 0.0])
                state.header.stamp.nanosec = k * 500_000
                states.publish(state)
                time.sleep(0.05)
            assert controller.stop() == 0
    waiting = [line for line in (controller.stdout + "\n" + controller.stderr).splitlines()
               if f"waiting for {interface.TRAJECTORY_TOPIC}" in line]
    assert len(waiting) == 1, waiting
