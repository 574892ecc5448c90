"""arm_sim's ~/reset service and the trajectory node's republish on a parameter change."""

from itertools import pairwise

import numpy as np
import pytest
from node_helpers import RosSession, call_service, start_node, start_relayed_controller
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from robust_pid_control import interface
from robust_pid_control.nodes.conversions import LATCHED_SUBSCRIPTION_QOS, stamp_ns

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
INITIAL = [0.6, 0.3]


def call(session, client, timeout=10.0):
    return call_service(client, Trigger.Request(), timeout)      # a reset is not sent twice


def test_reset_puts_the_arm_back_to_its_initial_state_with_sim_time_running(ros_domain):
    with RosSession() as session:
        states = []
        commands = session.node.create_publisher(JointState, interface.JOINT_COMMAND_TOPIC, QOS)
        command = JointState(name=["joint1", "joint2"], effort=[20.0, 5.0])

        def answer(msg):  # the test plays a constant-torque controller
            with session.lock:
                states.append((stamp_ns(msg.header.stamp), list(msg.position), list(msg.velocity)))
            command.header.stamp = msg.header.stamp
            commands.publish(command)

        session.node.create_subscription(JointState, interface.JOINT_STATES_TOPIC, answer, QOS)
        reset = session.node.create_client(Trigger, "/arm_sim/reset")  # before the traffic starts
        with start_node("robust_pid_control.nodes.arm_sim", {"disturbance.type": "none"}):
            session.wait_until(lambda: len(states) > 200, 30, "the arm moving")
            with session.lock:
                moved = states[-1]
            assert not np.allclose(moved[1], INITIAL), "constant torque should move the arm"
            with session.lock:
                count = len(states)
            assert call(session, reset).success
            session.wait_until(lambda: len(states) > count + 50, 30, "steps after the reset")
            with session.lock:
                after = states[count:]
                all_stamps = [s[0] for s in states]
            restarted = [s for s in after if np.array_equal(s[1], INITIAL) and s[2] == [0.0, 0.0]]
            assert restarted, "no state after the reset is the initial state"
            # (a state may be republished while arm_sim waits: equal stamps, never earlier ones)
            assert all(b >= a for a, b in pairwise(all_stamps)), "sim time must keep running"
            assert max(all_stamps) > moved[0]


def test_trajectory_node_republishes_a_changed_reference_and_rejects_a_bad_one(ros_domain):
    with RosSession() as session:
        received = session.collect(JointTrajectory, interface.TRAJECTORY_TOPIC, LATCHED_SUBSCRIPTION_QOS,
                                   lambda msg: (len(msg.points), list(msg.points[-1].positions)))
        with start_node("robust_pid_control.nodes.trajectory", {"duration": 1.0}):
            session.wait_until(lambda: len(received) >= 1, 30, "the first reference")
            assert received[0][0] == 1001
            results = session.set_parameters("/trajectory", {"cosine.amplitude": [0.5, 0.25]})
            assert results[0].successful, results[0].reason
            session.wait_until(lambda: len(received) >= 2, 30, "the changed reference")
            np.testing.assert_allclose(received[1][1], [0.5 * np.cos(np.pi), 0.25 * np.cos(np.pi)])
            rejected = session.set_parameters("/trajectory", {"sample_period": -1.0})
            assert not rejected[0].successful and "sample_period" in rejected[0].reason
            # One writer delivers in order: the next reference received is the next accepted one.
            accepted = session.set_parameters("/trajectory", {"cosine.amplitude": [0.4, 0.2]})
            assert accepted[0].successful, accepted[0].reason
            session.wait_until(lambda: len(received) >= 3, 30, "the reference after the rejected change")
            with session.lock:
                assert len(received) == 3, "a rejected change must not publish"
                np.testing.assert_allclose(received[2][1], [0.4 * np.cos(np.pi), 0.2 * np.cos(np.pi)])




def test_reset_moves_only_the_arm_the_controller_and_the_reference_carry_on(ros_domain):
    """The documented meaning of ~/reset (not an experiment restart): after it the controller's
    ∫e and P̂ continue from their values before it and the error is q(0) − q_d(t) at the CURRENT
    time t (q_d = cos πt, the default reference), not q(0) − q_d(0)."""
    period_ns = 500_000
    with RosSession() as session:
        internals = session.collect(JointState, interface.INTERNALS_TOPIC, QOS, lambda msg: (
            stamp_ns(msg.header.stamp), dict(zip(msg.name, msg.position, strict=True))))
        states = session.collect(JointState, interface.JOINT_STATES_TOPIC, QOS,
                                 lambda msg: (stamp_ns(msg.header.stamp), list(msg.position)))
        # The loop runs at the pace of this process (it relays the commands): it sees every message.
        session.relay_commands(QOS)
        reset = session.node.create_client(Trigger, "/arm_sim/reset")
        with start_node("robust_pid_control.nodes.trajectory", {"duration": 60.0}), \
                start_relayed_controller({"min_command_subscribers": 1}), \
                start_node("robust_pid_control.nodes.arm_sim", {"min_subscribers": 2}):
            session.wait_until(lambda: len(internals) > 400, 60, "the loop running (internals)")
            answer = call(session, reset)
            assert answer.success and "not an experiment restart" in answer.message
            session.wait_until(lambda: any(s[1] == INITIAL and s[0] > 0 for s in states), 30, "the reset state")
            with session.lock:
                reset_ns = next(s[0] for s in states if s[1] == INITIAL and s[0] > 0)
            session.wait_until(lambda: any(t >= reset_ns + 10 * period_ns for t, _ in internals), 30,
                               "internals after the reset")
            with session.lock:
                by_stamp = dict(internals)
    before, after = by_stamp[reset_ns - period_ns], by_stamp[reset_ns]
    t = reset_ns * 1e-9
    for j, joint in enumerate(("joint1", "joint2")):
        # the reference went on: e = q(0) − cos(π t), not q(0) − cos(0)
        assert after[f"e/{joint}"] == pytest.approx(INITIAL[j] - np.cos(np.pi * t), abs=1e-9)
        # ∫e went on by one Euler step e·T from its value before the reset, not restarted at 0
        assert abs(before[f"ie/{joint}"]) > 1e-3
        assert after[f"ie/{joint}"] == pytest.approx(before[f"ie/{joint}"] + before[f"e/{joint}"] * period_ns * 1e-9,
                                                     rel=0, abs=1e-12)
    p_hat = [f"p_hat/p{i}" for i in (1, 2, 3)]
    assert max(abs(before[k]) for k in p_hat) > 1e-3
    assert max(abs(after[k] - before[k]) for k in p_hat) < 0.1 * max(abs(before[k]) for k in p_hat)
