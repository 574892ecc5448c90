"""The running loop under attack: a rogue publisher answers every state with NaN, wrong-size and
unknown-joint commands and keeps publishing malformed trajectories. The loop keeps running, no
NaN comes out of arm_sim or the controller, and the result is still the offline run, bit for bit."""

import math
import warnings

import numpy as np
from node_helpers import RosSession, start_node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from robust_pid_control import interface
from robust_pid_control.core.offline import experiment_parameters, run_offline
from robust_pid_control.nodes.conversions import LATCHED_QOS, stamp_ns

QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
PERIOD_NS = 500_000
LAW = "robust_adaptive_pid_known"
NAN = float("nan")


def malformed_trajectories():
    """Trajectories joint_trajectory_controller would reject, each for another reason."""
    def point(q, t_ns):
        p = JointTrajectoryPoint(positions=q, velocities=[0.0] * len(q), accelerations=[0.0] * len(q))
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(t_ns, 10**9)
        return p

    cases = [(["joint1", "elbow"], [point([0.0, 0.0], 0)]),
             (["joint1", "joint2"], [point([NAN, 0.0], 0), point([0.0, 0.0], 10**6)]),
             (["joint1", "joint2"], [point([0.0, 0.0], 10**6), point([0.0, 0.0], 10**6)]),
             (["joint1", "joint2"], [point([0.0], 0)]),
             (["joint1", "joint2"], [])]
    return [JointTrajectory(joint_names=names, points=points) for names, points in cases]


def genuine_stamps(commands):
    """Stamps of the finite 2-joint commands that are not the rogue's [1.0, 2.0]."""
    return {record[0] for record in commands
            if len(record[3]) == 2 and all(map(math.isfinite, record[3])) and record[3] != [1.0, 2.0]}


def test_rogue_commands_and_trajectories_change_nothing(ros_domain):
    duration = 1.0
    every_step = {k * PERIOD_NS for k in range(2000)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_offline(experiment_parameters(law=LAW, duration_s=duration))
    with RosSession() as session:
        seen = {topic: [] for topic in (interface.JOINT_STATES_TOPIC, interface.JOINT_COMMAND_TOPIC,
                                        interface.INTERNALS_TOPIC)}
        rogue_commands = session.node.create_publisher(JointState, interface.JOINT_COMMAND_TOPIC, QOS)
        rogue_trajectory = session.node.create_publisher(JointTrajectory, interface.TRAJECTORY_TOPIC, LATCHED_QOS)
        bad_trajectories = malformed_trajectories()
        bad_commands = [(["joint1", "joint2"], [NAN, 1.0]), (["joint1", "joint2"], [1.0]),
                        (["joint1", "wrist"], [1.0, 2.0]), (["joint1", "joint2"], [math.inf, 0.0])]

        def on_state(msg):
            t_ns = stamp_ns(msg.header.stamp)
            with session.lock:
                seen[interface.JOINT_STATES_TOPIC].append((t_ns, list(msg.position), list(msg.velocity),
                                                           list(msg.effort)))
            for names, effort in bad_commands:        # stamped like the genuine answer
                rogue = JointState(name=names, effort=effort)
                rogue.header.stamp = msg.header.stamp
                rogue_commands.publish(rogue)
            if (t_ns // PERIOD_NS) % 100 == 0:
                rogue_trajectory.publish(bad_trajectories[(t_ns // PERIOD_NS // 100) % len(bad_trajectories)])

        session.node.create_subscription(JointState, interface.JOINT_STATES_TOPIC, on_state, QOS)
        for topic in (interface.JOINT_COMMAND_TOPIC, interface.INTERNALS_TOPIC):
            session.node.create_subscription(
                JointState, topic, lambda msg, topic=topic: seen[topic].append(
                    (stamp_ns(msg.header.stamp), list(msg.position), list(msg.velocity), list(msg.effort))), QOS)
        with start_node("robust_pid_control.nodes.trajectory", {"duration": duration}) as trajectory, \
                start_node("robust_pid_control.nodes.controller",  # arm_sim + this test listen to commands
                           {"law": LAW, "min_command_subscribers": 2}) as controller, \
                start_node("robust_pid_control.nodes.arm_sim", {"duration": duration, "min_subscribers": 2}) as arm:
            assert arm.wait(timeout=120) == 0, arm.output()
            session.wait_until(lambda: any(s[0] == 2000 * PERIOD_NS for s in seen[interface.JOINT_STATES_TOPIC]),
                               10, "the last state")
            # This process also receives the rogue's 4 commands per step and may lag behind the loop:
            # let DDS deliver (and repair) the controller's answers before the controller stops.
            session.wait_until(lambda: genuine_stamps(seen[interface.JOINT_COMMAND_TOPIC]) >= every_step, 60,
                               "the controller's answer to every state")
            assert "ignored command" in arm.stderr and "rejected trajectory" in arm.stderr
            assert controller.running(), controller.output()
            assert trajectory.stop() == 0 and controller.stop() == 0
    with session.lock:
        records = {topic: list(values) for topic, values in seen.items()}
    for topic in (interface.JOINT_STATES_TOPIC, interface.INTERNALS_TOPIC):
        assert all(math.isfinite(v) for record in records[topic] for values in record[1:] for v in values), topic
    # The controller's own answer to every state is there and finite (the rogue's sit beside it).
    assert genuine_stamps(records[interface.JOINT_COMMAND_TOPIC]) >= every_step
    first = {}
    for record in records[interface.JOINT_STATES_TOPIC]:
        first.setdefault(record[0], record)
    assert sorted(first) == [k * PERIOD_NS for k in range(2001)]
    q = np.array([first[t][1] for t in sorted(first)])
    assert np.array_equal(q, np.vstack([log.q, log.final_q])), "the rogue publisher changed the run"
