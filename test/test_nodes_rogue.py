"""The running loop under attack: a rogue publisher sends NaN, wrong-size and unknown-joint commands
for every state (stamped like the genuine answer) and keeps publishing malformed trajectories. The
loop keeps running, no NaN comes out of arm_sim or the controller, and the result is still the
offline run, bit for bit."""

import math
import warnings

import numpy as np
from node_helpers import RELAYED_COMMAND_TOPIC as GENUINE_TOPIC
from node_helpers import RosSession, start_node, start_relayed_controller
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


def test_rogue_commands_and_trajectories_change_nothing(ros_domain):
    duration = 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_offline(experiment_parameters(law=LAW, duration_s=duration))
    # The test relays the controller's answers to arm_sim (the controller publishes on
    # GENUINE_TOPIC), so the loop cannot run ahead of the test: it sees every genuine answer on
    # any machine, and arm_sim gets the rogue commands, stamped like the genuine answer, just
    # before it (even steps) or just after it (odd steps).
    with RosSession() as session:
        seen = {topic: [] for topic in (interface.JOINT_STATES_TOPIC, GENUINE_TOPIC, interface.INTERNALS_TOPIC)}
        commands = session.node.create_publisher(JointState, interface.JOINT_COMMAND_TOPIC, QOS)
        rogue_trajectory = session.node.create_publisher(JointTrajectory, interface.TRAJECTORY_TOPIC, LATCHED_QOS)
        bad_trajectories = malformed_trajectories()
        bad_commands = [(["joint1", "joint2"], [NAN, 1.0]), (["joint1", "joint2"], [1.0]),
                        (["joint1", "wrist"], [1.0, 2.0]), (["joint1", "joint2"], [math.inf, 0.0])]

        def record(topic, msg):
            with session.lock:
                seen[topic].append((stamp_ns(msg.header.stamp), list(msg.position), list(msg.velocity),
                                    list(msg.effort)))

        def publish_rogue_commands(stamp):
            for names, effort in bad_commands:
                rogue = JointState(name=names, effort=effort)
                rogue.header.stamp = stamp
                commands.publish(rogue)

        def on_state(msg):
            record(interface.JOINT_STATES_TOPIC, msg)
            t_ns = stamp_ns(msg.header.stamp)
            if (t_ns // PERIOD_NS) % 100 == 0:
                rogue_trajectory.publish(bad_trajectories[(t_ns // PERIOD_NS // 100) % len(bad_trajectories)])

        def relay(msg):
            record(GENUINE_TOPIC, msg)
            rogue_first = (stamp_ns(msg.header.stamp) // PERIOD_NS) % 2 == 0
            if rogue_first:
                publish_rogue_commands(msg.header.stamp)
            commands.publish(msg)
            if not rogue_first:
                publish_rogue_commands(msg.header.stamp)

        session.node.create_subscription(JointState, interface.JOINT_STATES_TOPIC, on_state, QOS)
        session.node.create_subscription(JointState, GENUINE_TOPIC, relay, QOS)
        session.node.create_subscription(JointState, interface.INTERNALS_TOPIC,
                                         lambda msg: record(interface.INTERNALS_TOPIC, msg), QOS)
        with start_node("robust_pid_control.nodes.trajectory", {"duration": duration}) as trajectory, \
                start_relayed_controller({"law": LAW}) as controller, \
                start_node("robust_pid_control.nodes.arm_sim", {"duration": duration, "min_subscribers": 2}) as arm:
            try:
                status = arm.wait(timeout=300)
            except AssertionError as error:
                raise AssertionError(f"{error}\n{controller.output()}\n{trajectory.output()}") from None
            assert status == 0, arm.output()
            session.wait_until(lambda: any(s[0] == 2000 * PERIOD_NS for s in seen[interface.JOINT_STATES_TOPIC]),
                               30, "the last state")
            assert "ignored command" in arm.stderr and "rejected trajectory" in arm.stderr
            assert controller.running(), controller.output()
            assert trajectory.stop() == 0 and controller.stop() == 0
    with session.lock:
        records = {topic: list(values) for topic, values in seen.items()}
    for topic in (interface.JOINT_STATES_TOPIC, interface.INTERNALS_TOPIC, GENUINE_TOPIC):
        assert all(math.isfinite(v) for record in records[topic] for values in record[1:] for v in values), topic
    # The controller's own answer to every state is there and finite.
    genuine = {record[0] for record in records[GENUINE_TOPIC] if len(record[3]) == 2}
    missing = sorted({k * PERIOD_NS for k in range(2000)} - genuine)
    assert not missing, f"{len(missing)} states without a genuine answer, from {missing[0]} ns"
    first = {}
    for record in records[interface.JOINT_STATES_TOPIC]:
        first.setdefault(record[0], record)
    assert sorted(first) == [k * PERIOD_NS for k in range(2001)]
    q = np.array([first[t][1] for t in sorted(first)])
    assert np.array_equal(q, np.vstack([log.q, log.final_q])), "the rogue publisher changed the run"
