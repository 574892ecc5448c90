"""The nodes under the real ``ros2 run``, ``ros2 param`` and ``ros2 topic`` (skipped without the
CLI wheels, failed when they exist but are not installed: see ros2_cli.py)."""

import re
from pathlib import Path

import pytest
import yaml
from ros2_cli import Ros2Run, require_ros2_cli, ros2, stop_daemon
from test_packaging import EXECUTABLES

from robust_pid_control import interface
from robust_pid_control.core.config import load_parameter_file

REPO = Path(__file__).resolve().parents[1]
SIM = load_parameter_file(REPO / "config" / "sim.yaml")["arm_sim"]
READY_TIMEOUT_S = 120.0



@pytest.fixture
def log_dir(tmp_path, ros_domain):
    require_ros2_cli()
    yield tmp_path
    stop_daemon(tmp_path)


@pytest.mark.parametrize("name", sorted(EXECUTABLES))
def test_ros2_run_finds_every_executable(log_dir, name):
    result = ros2(["run", "robust_pid_control", name, "--help"], log_dir, log_dir)
    assert result.returncode == 0, result.stdout
    assert "usage" in result.stdout.lower() and "Traceback" not in result.stdout, result.stdout


def echo_once(log_dir, topic, message_type, attempts=3):
    """The first message on ``topic`` as a dict (``ros2 topic echo --once``; a missed first
    discovery round is retried, as the wheels' README advises)."""
    for _ in range(attempts):
        result = ros2(["topic", "echo", "--once", "--no-daemon", "--timeout", "60", topic, message_type],
                      log_dir, log_dir)
        document = result.stdout.split("\n---")[0]
        if result.returncode == 0 and document.strip():
            return yaml.safe_load(document)
    raise AssertionError(f"no message on {topic} after {attempts} attempts:\n{result.stdout}")


def param(log_dir, verb, node, *args):
    return ros2(["param", verb, "--no-daemon", "--timeout", "60", node, *args], log_dir, log_dir)


def test_ros2_param_and_topic_echo_against_nodes_started_with_ros2_run(log_dir):
    with Ros2Run("trajectory", ["--ros-args", "-p", "duration:=1.0"], log_dir) as trajectory, \
         Ros2Run("arm_sim", ["--ros-args", "-p", "disturbance.type:=none", "-p", "min_subscribers:=0"],
                 log_dir) as arm_sim:
        trajectory.process.wait_for_line(r"published cosine trajectory", READY_TIMEOUT_S)
        arm_sim.process.wait_for_line(r"starting at sim time 0", READY_TIMEOUT_S)

        # state 0, republished while no controller answers: q(0) of config/sim.yaml, t = 0
        state = echo_once(log_dir, interface.JOINT_STATES_TOPIC, "sensor_msgs/msg/JointState")
        assert state["position"] == pytest.approx(SIM["initial_position"])
        assert state["header"]["stamp"] == {"sec": 0, "nanosec": 0}

        mark = trajectory.process.mark()
        changed = param(log_dir, "set", "/trajectory", "reference.type", "multisine")
        assert "Set parameter successful" in changed.stdout, changed.stdout
        trajectory.process.wait_for_line(r"published multisine trajectory", READY_TIMEOUT_S, after=mark)
        assert "String value is: multisine" in param(log_dir, "get", "/trajectory", "reference.type").stdout

        refused = param(log_dir, "set", "/trajectory", "sample_period", "-1.0")
        assert re.search(r"Setting parameter failed: sample_period = -1.0: must be > 0", refused.stdout), refused.stdout
        frozen = param(log_dir, "set", "/arm_sim", "duration", "5.0")
        assert "Setting parameter failed" in frozen.stdout and "read-only" in frozen.stdout, frozen.stdout

        for node in (trajectory, arm_sim):
            assert node.interrupt() == 0, node.process.output()
            assert "Traceback" not in node.process.output(), node.process.output()


def test_ros2_param_set_checks_sizes_whatever_the_law_in_force(log_dir):
    # Under a PD law ki is unused: a 2-entry ki for the UR5's 6 joints was accepted, and only the
    # later switch to a PID law was refused.
    ur5 = REPO / "config" / "robots" / "ur5"
    args = ["--ros-args", "--params-file", str(ur5 / "sim.yaml"), "--params-file", str(ur5 / "adaptive_pd_known.yaml")]
    with Ros2Run("controller", args, log_dir) as controller:
        controller.process.wait_for_line(r"law adaptive_pd_known", READY_TIMEOUT_S)
        refused = param(log_dir, "set", "/controller", "ki", "[90.0, 140.0]")
        assert re.search(r"Setting parameter failed: ki = \[90.0, 140.0\]: must have 6 entries \(one per joint "
                         r"\(shoulder_pan_joint, ", refused.stdout), refused.stdout
        assert "Set parameter successful" in param(log_dir, "set", "/controller", "ki", "[]").stdout
        assert controller.interrupt() == 0, controller.process.output()
