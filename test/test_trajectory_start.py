"""The trajectory node's ``start``: ``zero`` (default) anchors the reference at sim time 0, as
arm_sim's loop needs; ``now`` stamps it with the node's clock at publication + ``start_delay``,
as a controller on hardware (states stamped with wall time) needs — and a republished reference
(a parameter change) starts again. A bad value is refused at start-up in one line."""

import subprocess
import time

from node_helpers import RosSession, node_command, start_node
from trajectory_msgs.msg import JointTrajectory

from robust_pid_control import interface
from robust_pid_control.nodes.conversions import LATCHED_SUBSCRIPTION_QOS, stamp_ns

TRAJECTORY = "robust_pid_control.nodes.trajectory"


def test_start_zero_is_sim_time_0_and_now_is_the_clock_plus_the_delay_at_each_publication(ros_domain):
    with RosSession() as session:
        stamps = session.collect(JointTrajectory, interface.TRAJECTORY_TOPIC, LATCHED_SUBSCRIPTION_QOS,
                                 lambda msg: stamp_ns(msg.header.stamp))
        with start_node(TRAJECTORY, {"duration": 1.0}) as zero:
            session.wait_until(lambda: len(stamps) == 1, 60, "the start: zero reference")
            assert zero.stop() == 0
        assert stamps == [0]
        before = time.time_ns()
        with start_node(TRAJECTORY, {"duration": 1.0, "start": "now", "start_delay": 2.5}) as now:
            session.wait_until(lambda: len(stamps) == 2, 60, "the start: now reference")
            after = time.time_ns()
            assert before + 2_500_000_000 <= stamps[1] <= after + 2_500_000_000, (before, stamps[1], after)
            changed = time.time_ns()
            assert session.set_parameters("/trajectory", {"cosine.offset": [0.1, 0.0]})[0].successful
            session.wait_until(lambda: len(stamps) == 3, 60, "the republished reference")
            assert stamps[2] >= changed + 2_500_000_000    # it starts again, from its first point
            assert now.stop() == 0


def test_a_bad_start_is_refused_in_one_line(ros_domain):
    result = subprocess.run(node_command(TRAJECTORY, {"start": "later"}), capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        "trajectory: error: start = 'later': must be one of zero, now"]
