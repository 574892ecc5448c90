"""``robot_description_topic``: arm_sim and the controller take the URDF from a topic as
robot_state_publisher publishes it (std_msgs/String, reliable + transient local), wait for it
with a log line, stop cleanly while waiting, and arm_sim gives up after start_timeout."""

import signal

from node_helpers import RosSession, start_node

from robust_pid_control.core.robots import robot_urdf_path
from robust_pid_control.nodes.robot_description import ROBOT_DESCRIPTION_QOS

CONTROLLER = "robust_pid_control.nodes.controller"
ARM_SIM = "robust_pid_control.nodes.arm_sim"
# Gains for the 3-joint arm (config/robots/three_link_planar/).
THREE_LINK_GAINS = {"kp": [800.0, 400.0, 100.0], "kd": [80.0, 40.0, 10.0], "phi": [5.0] * 30, "p_hat0": [0.0] * 30}


def test_controller_takes_the_urdf_from_a_latched_robot_description(ros_domain):
    from std_msgs.msg import String

    with RosSession() as session:
        publisher = session.node.create_publisher(String, "/robot_description", ROBOT_DESCRIPTION_QOS)
        publisher.publish(String(data=robot_urdf_path("three_link_planar").read_text()))   # latched: before the node
        with start_node(CONTROLLER, {"robot_description_topic": "/robot_description", **THREE_LINK_GAINS}) as node:
            node.wait_for_line(r"URDF received on /robot_description")
            node.wait_for_line(r"law robust_adaptive_pid_known; waiting for /joint_trajectory")
            assert node.stop() == 0, node.output()
    assert "Traceback" not in node.output()


def test_a_node_waiting_for_the_urdf_says_so_and_stops_cleanly(ros_domain):
    with start_node(CONTROLLER, {"robot_description_topic": "/robot_description"}) as node:
        node.wait_for_line(r"waiting for the URDF on /robot_description \(robot_description_topic\)")
        assert node.stop((signal.SIGINT, signal.SIGINT)) == 0, node.output()
    assert "Traceback" not in node.output()


def test_arm_sim_gives_up_when_no_urdf_arrives_within_start_timeout(ros_domain):
    with start_node(ARM_SIM, {"robot_description_topic": "/robot_description", "start_timeout": 1.0}) as node:
        assert node.wait(120) == 2, node.output()
    errors = [line for line in node.stderr.splitlines() if "error" in line]
    assert errors == ["arm_sim: error: no URDF arrived on /robot_description (robot_description_topic) within "
                      "1 s: is robot_state_publisher running?"], node.output()
