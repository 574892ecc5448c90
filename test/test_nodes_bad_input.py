"""Bad input to arm_sim and the controller: ignored by rule, logged, never a NaN out.

The test process plays the missing side of the loop (controller for arm_sim, arm for the
controller), so every rule is exercised with a known stamp.
"""

import math

import pytest
from builtin_interfaces.msg import Duration
from node_helpers import RosSession, start_node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from robust_pid_control import interface
from robust_pid_control.nodes.conversions import LATCHED_QOS, set_stamp, stamp_ns

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
PERIOD_NS = 500_000
NAN = float("nan")
JOINTS = ["joint1", "joint2"]


# frame_id "" with the model's names in order and the loop's value counts is the layout the nodes
# decode on their fast path (one struct call); any other frame_id takes the general parser.
LAYOUTS = pytest.mark.parametrize("frame_id", ["", "test"], ids=["fast path layout", "general parser"])


def joint_state(t_ns, names, position=(), velocity=(), effort=(), frame_id="test"):
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity), effort=list(effort))
    msg.header.frame_id = frame_id
    set_stamp(msg.header.stamp, t_ns)
    return msg


def as_tuple(msg):
    return stamp_ns(msg.header.stamp), list(msg.position), list(msg.velocity), list(msg.effort)


def stamps(records):
    return {record[0] for record in records}


def all_finite(records):
    return all(math.isfinite(v) for record in records for values in record[1:] for v in values)


@LAYOUTS
def test_arm_sim_ignores_invalid_and_stale_commands(ros_domain, frame_id):
    with RosSession() as session:
        states = session.collect(JointState, interface.JOINT_STATES_TOPIC, QOS, as_tuple)
        commands = session.node.create_publisher(JointState, interface.JOINT_COMMAND_TOPIC, QOS)
        with start_node("robust_pid_control.nodes.arm_sim", {"disturbance.type": "none"}) as arm:
            session.wait_until(lambda: 0 in stamps(states), 30, "state 0")
            session.wait_until(lambda: commands.get_subscription_count() > 0, 10, "arm_sim's command subscription")
            invalid = [
                joint_state(0, ["joint1", "joint2"], effort=[NAN, 0.0], frame_id=frame_id),
                joint_state(0, ["joint1", "joint2"], effort=[1.0], frame_id=frame_id),
                joint_state(0, ["joint1", "elbow"], effort=[1.0, 2.0], frame_id=frame_id),
                joint_state(0, ["joint1"], effort=[1.0, 2.0], frame_id=frame_id),
                joint_state(0, [], effort=[1.0, 2.0, 3.0], frame_id=frame_id),
                joint_state(0, ["joint1", "joint2"], effort=[float("inf"), 0.0], frame_id=frame_id),
            ]
            for msg in invalid:
                commands.publish(msg)
            arm.wait_for_line("ignored command on /joint_command: .*NaN or Inf", 30)
            session.wait_until(lambda: [record[0] for record in states].count(0) >= 3, 30,
                               "state 0 republished while arm_sim waits")
            # One writer delivers in order: once the valid command's step shows, arm_sim has handled
            # every invalid command before it, and none of them made it step.
            commands.publish(joint_state(0, ["joint2", "joint1"], effort=[3.0, 5.0]))  # by name, any order
            session.wait_until(lambda: PERIOD_NS in stamps(states), 30, "state 1")
            commands.publish(joint_state(PERIOD_NS, [], effort=[1.0, 2.0]))          # empty names: model order
            session.wait_until(lambda: 2 * PERIOD_NS in stamps(states), 30, "state 2")
            commands.publish(joint_state(PERIOD_NS, JOINTS, effort=[7.0, 9.0], frame_id=frame_id))  # stale: no step
            commands.publish(joint_state(2 * PERIOD_NS, JOINTS, effort=[4.0, 6.0], frame_id=frame_id))
            session.wait_until(lambda: 3 * PERIOD_NS in stamps(states), 30, "state 3")
            with session.lock:
                order = [record[0] for record in states]
                efforts = {}
                for record in states:
                    efforts.setdefault(record[0], record[3])
                assert all_finite(states)
            assert list(dict.fromkeys(order)) == [0, PERIOD_NS, 2 * PERIOD_NS, 3 * PERIOD_NS], \
                "an invalid or stale command made arm_sim step"
            assert efforts[0] == [0.0, 0.0]
            assert efforts[PERIOD_NS] == [5.0, 3.0], "an invalid command was applied"
            assert efforts[2 * PERIOD_NS] == [1.0, 2.0]
            assert efforts[3 * PERIOD_NS] == [4.0, 6.0], "the stale command was applied"
            assert arm.running()


def trajectory(names, times_ns, positions, velocities=None, accelerations=None):
    msg = JointTrajectory(joint_names=list(names))
    for k, t_ns in enumerate(times_ns):
        q = positions[k]
        qd = velocities[k] if velocities is not None else [0.0] * len(q)
        qdd = accelerations[k] if accelerations is not None else [0.0] * len(q)
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        msg.points.append(JointTrajectoryPoint(positions=q, velocities=qd, accelerations=qdd,
                                               time_from_start=Duration(sec=sec, nanosec=nanosec)))
    return msg


MALFORMED_TRAJECTORIES = {
    "no joint names": (trajectory([], [0], [[0.0, 0.0]]), "no joint names"),
    "unknown name": (trajectory(["joint1", "elbow"], [0], [[0.0, 0.0]]), "unknown"),
    "missing name": (trajectory(["joint1"], [0], [[0.0]]), "missing"),
    "no points": (trajectory(["joint1", "joint2"], [], []), "no points"),
    "size mismatch": (trajectory(["joint1", "joint2"], [0, 10**6], [[0.0, 0.0], [0.0]]), "positions"),
    "non-increasing time": (trajectory(["joint1", "joint2"], [0, 10**6, 10**6], [[0.0, 0.0]] * 3),
                            "strictly increasing"),
    "NaN": (trajectory(["joint1", "joint2"], [0, 10**6], [[0.0, 0.0], [NAN, 0.0]]), "NaN or Inf"),
}


@LAYOUTS
def test_controller_rules_for_invalid_states_and_trajectories(ros_domain, frame_id):
    with RosSession() as session:
        commands = session.collect(JointState, interface.JOINT_COMMAND_TOPIC, QOS, as_tuple)
        internals = session.collect(JointState, interface.INTERNALS_TOPIC, QOS, as_tuple)
        states = session.node.create_publisher(JointState, interface.JOINT_STATES_TOPIC, QOS)
        with start_node("robust_pid_control.nodes.trajectory", {"duration": 2.0}), \
                start_node("robust_pid_control.nodes.controller") as controller:
            controller.wait_for_line(r"reference: 2001 points", 30)
            session.wait_until(lambda: states.get_subscription_count() > 0, 10, "the controller's subscription")
            names = ["joint1", "joint2"]

            def answer(t_ns):
                session.wait_until(lambda: t_ns in stamps(commands), 10, f"the command for {t_ns} ns")
                with session.lock:
                    return [record for record in commands if record[0] == t_ns]

            def state(t_ns, position, velocity):  # as arm_sim sends it: with the applied effort
                return joint_state(t_ns, names, position, velocity, [0.0, 0.0], frame_id=frame_id)

            states.publish(state(0, [0.6, 0.3], [0.0, 0.0]))
            first = answer(0)[0][3]
            assert all(math.isfinite(v) for v in first) and first != [0.0, 0.0]
            states.publish(state(0, [0.6, 0.3], [0.0, 0.0]))                         # republished: cached
            session.wait_until(lambda: [record[0] for record in commands].count(0) == 2, 10, "the cached command")
            assert answer(0)[1][3] == first
            states.publish(state(PERIOD_NS, [NAN, 0.3], [0.0, 0.0]))
            assert answer(PERIOD_NS)[0][3] == first, "NaN state: the last valid command"
            states.publish(joint_state(2 * PERIOD_NS, ["a", "b"], [0.6, 0.3], [0.0, 0.0]))
            assert answer(2 * PERIOD_NS)[0][3] == first, "unknown names: the last valid command"
            states.publish(joint_state(3 * PERIOD_NS, ["joint2", "joint1"], [0.3, 0.6], [0.0, 0.0]))
            assert answer(3 * PERIOD_NS)[0][3] != first, "a valid state advances the law"
            # Internals follow their command: wait for those of 3T. One writer delivers in order,
            # so internals of the rejected states (T, 2T) would have arrived before them.
            session.wait_until(lambda: 3 * PERIOD_NS in stamps(internals), 30, "the internals of 3T")
            with session.lock:
                assert [record[0] for record in internals] == [0, 3 * PERIOD_NS], "internals of valid steps only"

            rogue = session.node.create_publisher(JointTrajectory, interface.TRAJECTORY_TOPIC, LATCHED_QOS)
            for msg, reason in MALFORMED_TRAJECTORIES.values():
                mark = controller.mark()
                rogue.publish(msg)
                controller.wait_for_line(f"rejected trajectory .*{reason}.*keeping the previous reference", 10, mark)
            states.publish(state(4 * PERIOD_NS, [0.6, 0.3], [math.inf, 0.0]))
            assert answer(4 * PERIOD_NS)[0][3] == answer(3 * PERIOD_NS)[0][3], "Inf velocity: the last valid command"
            states.publish(state(5 * PERIOD_NS, [0.6, 0.3], [0.0, 0.0]))
            assert all(math.isfinite(v) for v in answer(5 * PERIOD_NS)[0][3])
            assert controller.running()
    assert all_finite(commands) and all_finite(internals)
