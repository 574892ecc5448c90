"""experiment runs on the user's ROS_DOMAIN_ID when it is set (so the user can watch it), on a
free reserved one otherwise, says which in its first line, and refuses a bad id up front."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from node_helpers import RosSession
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from robust_pid_control import interface
from robust_pid_control.nodes.conversions import stamp_ns
from robust_pid_control.ros_env import DOMAIN_IDS, experiment_domain_id

BIN = Path(sys.executable).parent
LAW = "pd_gravity"


def test_the_users_domain_id_is_taken_as_is():
    assert experiment_domain_id({"ROS_DOMAIN_ID": "173"})[:2] == (173, None)
    assert experiment_domain_id({"ROS_DOMAIN_ID": " 0 "})[:2] == (0, None)


def test_without_a_domain_id_a_free_one_is_reserved():
    first, first_lock, how = experiment_domain_id({})
    second, second_lock, _ = experiment_domain_id({"ROS_DOMAIN_ID": ""})
    try:
        assert first in DOMAIN_IDS and second in DOMAIN_IDS and first != second  # the first is held
        assert "free" in how
    finally:
        first_lock.close()
        second_lock.close()


@pytest.mark.parametrize("value", ["abc", "-1", "233", "1.5"])
def test_an_invalid_domain_id_is_refused_naming_the_variable(value):
    with pytest.raises(ValueError, match=rf"ROS_DOMAIN_ID='{value}': must be an integer in 0..232"):
        experiment_domain_id({"ROS_DOMAIN_ID": value})


def test_experiment_refuses_an_invalid_domain_id_before_any_node_starts(tmp_path):
    output = tmp_path / "runs"
    result = subprocess.run([str(BIN / "experiment"), "--law", LAW, "--output", str(output), "--no-plots"],
                            capture_output=True, text=True, timeout=120, env={**os.environ, "ROS_DOMAIN_ID": "abc"})
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == ["experiment: error: ROS_DOMAIN_ID='abc': must be an integer in "
                                                  "0..232 (or unset for a free one)"]
    assert not (output / "logs").exists()


def test_experiment_runs_on_the_users_domain_where_the_user_sees_its_topics(ros_domain, tmp_path):
    # ros_domain set ROS_DOMAIN_ID (a test-reserved id) in os.environ, as a user's shell would.
    # The run waits for this session's reader by name, as a user's viewer that must see the whole
    # run would: under load, discovery can take longer than the 1 s run (seen: no state at all).
    config = tmp_path / "viewer.yaml"
    config.write_text("/**/arm_sim:\n  ros__parameters:\n    subscriber_nodes: [test_session]\n")
    with RosSession() as session:
        stamps = session.collect(JointState, interface.JOINT_STATES_TOPIC,
                                 QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE),
                                 lambda msg: stamp_ns(msg.header.stamp))
        result = subprocess.run([str(BIN / "experiment"), "--law", LAW, "--duration", "1", "--output",
                                 str(tmp_path / "runs"), "--no-plots", "--config", str(config)],
                                capture_output=True, text=True, timeout=240)
        assert result.returncode == 0, result.stdout + result.stderr
        session.wait_until(lambda: 2_000 * 500_000 in stamps, 30, "the run's last state (t = 1 s) in this session")
        with session.lock:
            assert 0 in stamps          # it was waited for: the run's first state reached it too
    first = result.stdout.splitlines()[0]
    assert first.startswith(f"experiment: ROS_DOMAIN_ID={ros_domain} (yours, from the environment)"), first
