"""The safety envelope: a run whose arm is not under control stops loudly (one line, exit 1, bag
closed, no report) instead of ending in a normal-looking report."""

import math
import subprocess
import sys
from pathlib import Path

import pytest
from node_helpers import RosSession, start_node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from robust_pid_control import interface
from robust_pid_control.bag.reader import read_bag
from robust_pid_control.core.envelope import envelope_from
from robust_pid_control.nodes.conversions import stamp_ns

BIN = Path(sys.executable).parent
JOINTS = ("joint1", "joint2")
MS = 1_000_000
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def envelope(error=0.0, velocity=0.0, saturated=0.0):
    return envelope_from(error, velocity, saturated, (10.0, 20.0), JOINTS)


def test_each_limit_breaks_just_beyond_its_value_and_zero_turns_it_off():
    inside = dict(q=[0.5, 0.0], qd=[4.0, -4.0], applied=[9.0, -19.0], q_d=[0.0, 0.0])
    assert envelope(0.5, 4.0, 0.001).check(0, MS, **inside) is None       # at the limits: inside
    broken = envelope(error=0.5).check(3 * MS, MS, [0.5, -0.6], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    assert broken.startswith("safety envelope broken at sim time 0.0030 s: tracking error |q − q_d| of joint2 = 0.6")
    assert "max_tracking_error = 0.5 rad" in broken
    assert "max_velocity = 3.9" in envelope(velocity=3.9).check(0, MS, [0.0, 0.0], [0.0, -4.0], [0.0, 0.0])
    assert envelope(velocity=3.9).check(0, MS, [0.0, 0.0], [math.nan, 0.0], [0.0, 0.0]) is not None
    # No reference yet: the tracking error is not checked; all limits 0: nothing is.
    assert envelope(error=0.1).check(0, MS, [5.0, 5.0], [0.0, 0.0], [0.0, 0.0], None) is None
    assert envelope().check(0, MS, [1e5, 1e5], [1e5, 1e5], [10.0, 20.0], [0.0, 0.0]) is None


def test_saturated_time_counts_consecutive_periods_at_the_limit_only():
    limits = envelope(saturated=0.003)        # 3 periods of 1 ms at the limit are allowed, not 4
    at_limit, below = [0.0, -20.0], [9.99, 19.99]
    results = [limits.check(k * MS, MS, [0.0, 0.0], [0.0, 0.0], applied, None)
               for k, applied in enumerate([at_limit] * 3 + [below] + [at_limit] * 3)]
    assert results == [None] * 7, "an unsaturated period restarts the count"
    broken = limits.check(7 * MS, MS, [0.0, 0.0], [0.0, 0.0], [10.0, 20.0], None)
    assert "the torque of joint1, joint2 has been at effort_limit for 0.004 s > max_saturated_time = 0.003 s" in broken


@pytest.mark.parametrize("name", ["max_tracking_error", "max_velocity", "max_saturated_time"])
def test_negative_or_non_finite_limits_are_rejected(name):
    for value in (-1.0, math.inf, math.nan):
        values = {"max_tracking_error": 0.0, "max_velocity": 0.0, "max_saturated_time": 0.0, name: value}
        with pytest.raises(ValueError, match=f"{name} = .*must be >= 0"):
            envelope_from(*values.values(), (1.0, 1.0), JOINTS)


def test_arm_sim_pinned_at_the_effort_limit_stops_with_one_line_and_exit_1(ros_domain):
    """The test plays a controller that always commands +effort_limit (lockstep, so 0.25 s of
    sim time at the limit is reached whatever the machine's speed)."""
    with RosSession() as session:
        commands = session.node.create_publisher(JointState, interface.JOINT_COMMAND_TOPIC, QOS)

        def answer(state):
            commands.publish(JointState(header=state.header, name=list(JOINTS), effort=[2000.0, 2000.0]))

        session.node.create_subscription(JointState, interface.JOINT_STATES_TOPIC, answer, QOS)
        seen = session.collect(JointState, interface.JOINT_STATES_TOPIC, QOS, lambda m: stamp_ns(m.header.stamp))
        with start_node("robust_pid_control.nodes.arm_sim", {"disturbance.type": "none", "max_velocity": 0.0,
                                                             "max_tracking_error": 0.0}) as arm:
            assert arm.wait(timeout=120) == 1, arm.output()
    errors = [line for line in arm.stderr.splitlines() if "[ERROR]" in line or "error:" in line]
    assert errors == ["arm_sim: error: safety envelope broken at sim time 0.2505 s: the torque of joint1, joint2 "
                      "has been at effort_limit for 0.2505 s > max_saturated_time = 0.25 s; the arm is not under "
                      "control — stopping the run"], arm.stderr
    assert "Traceback" not in arm.stderr
    with session.lock:
        assert max(seen) == 501 * 500_000, "the state that broke the envelope is the last one published"


def test_a_diverging_experiment_exits_1_naming_the_envelope_and_writes_no_report(tmp_path):
    """The paper's gains at 1 kHz diverge (NOTES.md, "Sampling matters"); lockstep makes it
    deterministic. With the default envelope the run stops at the torque limit, long before the
    state leaves the plant's numeric range."""
    output = tmp_path / "runs"
    result = subprocess.run([str(BIN / "experiment"), "--law", "adaptive_pd_known", "--duration", "3",
                             "--control-rate", "1000", "--output", str(output), "--no-plots"],
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 1, result.stdout + result.stderr
    [headline] = [line for line in result.stderr.splitlines() if line.startswith("experiment: error:")]
    assert headline.startswith("experiment: error: node arm_sim exited with status 1 during the adaptive_pd_known "
                               "run: safety envelope broken at sim time")
    assert "max_saturated_time" in headline
    assert "Traceback" not in result.stderr
    assert not (output / "report.md").exists() and not (output / "report.json").exists()
    run = read_bag(output / "adaptive_pd_known")          # the bag was closed: it reads back
    stamps = run.joint_states("/joint_states").stamp_ns
    assert 0 < stamps.max() < 3_000_000_000
