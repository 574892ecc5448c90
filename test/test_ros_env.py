"""ros_env.apply_ros_defaults: loopback-only discovery unless the user chose, and the ament index."""

import os
import socket
import subprocess
import sys

import pytest

from robust_pid_control import ros_env
from robust_pid_control.ros_env import DISCOVERY_VARIABLES, apply_ros_defaults


@pytest.fixture
def prefix_with_index(tmp_path, monkeypatch):
    """Pretend this interpreter's prefix holds an ament index (the standalone virtualenv)."""
    prefix = tmp_path / "venv"
    (prefix / "share" / "ament_index").mkdir(parents=True)
    monkeypatch.setattr(ros_env.sys, "prefix", str(prefix))
    return str(prefix)


@pytest.fixture
def prefix_without_index(tmp_path, monkeypatch):
    """Pretend this interpreter's prefix is a plain Python install with no ament index."""
    prefix = tmp_path / "python"
    (prefix / "share").mkdir(parents=True)
    monkeypatch.setattr(ros_env.sys, "prefix", str(prefix))
    return str(prefix)


def test_discovery_defaults_to_localhost_when_the_user_set_nothing(prefix_without_index):
    assert apply_ros_defaults({}) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def test_an_empty_discovery_variable_counts_as_unset(prefix_without_index):
    environ = apply_ros_defaults({"ROS_AUTOMATIC_DISCOVERY_RANGE": "", "ROS_STATIC_PEERS": ""})
    assert environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


@pytest.mark.parametrize("user_range", ["SUBNET", "OFF", "SYSTEM_DEFAULT", "LOCALHOST"])
def test_a_user_set_discovery_range_is_left_alone(prefix_without_index, user_range):
    environ = {"ROS_AUTOMATIC_DISCOVERY_RANGE": user_range}
    assert apply_ros_defaults(environ) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": user_range}


def test_user_set_static_peers_are_left_alone_and_no_range_is_forced(prefix_without_index):
    environ = {"ROS_STATIC_PEERS": "192.168.0.7;robot.local"}
    assert apply_ros_defaults(environ) == {"ROS_STATIC_PEERS": "192.168.0.7;robot.local"}


def test_legacy_localhost_only_counts_as_a_user_choice(prefix_without_index):
    assert apply_ros_defaults({"ROS_LOCALHOST_ONLY": "0"}) == {"ROS_LOCALHOST_ONLY": "0"}


def test_every_discovery_variable_is_a_ros_2_jazzy_one():
    expected = {"ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"}
    assert set(DISCOVERY_VARIABLES) == expected


def test_prefix_with_an_ament_index_is_added_to_ament_prefix_path(prefix_with_index):
    environ = apply_ros_defaults({})
    assert environ["AMENT_PREFIX_PATH"] == prefix_with_index


def test_prefix_is_appended_after_the_users_ament_prefix_path(prefix_with_index):
    user_path = os.pathsep.join(["/ws/install/robust_pid_control", "/opt/ros/jazzy"])
    environ = apply_ros_defaults({"AMENT_PREFIX_PATH": user_path})
    assert environ["AMENT_PREFIX_PATH"] == os.pathsep.join([user_path, prefix_with_index])


def test_prefix_already_on_ament_prefix_path_is_not_added_twice(prefix_with_index):
    user_path = os.pathsep.join([prefix_with_index, "/opt/ros/jazzy"])
    environ = apply_ros_defaults({"AMENT_PREFIX_PATH": user_path})
    assert environ["AMENT_PREFIX_PATH"] == user_path
    assert apply_ros_defaults(environ)["AMENT_PREFIX_PATH"] == user_path


def test_empty_ament_prefix_path_entries_are_dropped(prefix_with_index):
    environ = apply_ros_defaults({"AMENT_PREFIX_PATH": os.pathsep + "/opt/ros/jazzy" + os.pathsep})
    assert environ["AMENT_PREFIX_PATH"] == os.pathsep.join(["/opt/ros/jazzy", prefix_with_index])


def test_prefix_without_an_ament_index_is_not_added(prefix_without_index):
    assert "AMENT_PREFIX_PATH" not in apply_ros_defaults({})
    environ = apply_ros_defaults({"AMENT_PREFIX_PATH": "/opt/ros/jazzy"})
    assert environ["AMENT_PREFIX_PATH"] == "/opt/ros/jazzy"


def test_defaults_apply_to_the_process_environment_when_none_is_given(prefix_with_index,
                                                                     monkeypatch):
    for name in (*DISCOVERY_VARIABLES, "AMENT_PREFIX_PATH"):
        monkeypatch.delenv(name, raising=False)
    assert apply_ros_defaults() is os.environ
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["AMENT_PREFIX_PATH"] == prefix_with_index


def test_importing_ros_env_does_not_import_rclpy():
    probe = ("import sys, robust_pid_control.ros_env\n"
             "sys.exit(int(any(m.split('.')[0] == 'rclpy' for m in sys.modules)))\n")
    assert subprocess.run([sys.executable, "-c", probe], timeout=60).returncode == 0


def test_a_domain_whose_dds_ports_are_bound_is_not_reserved():
    # A DDS participant of domain d binds ports 7400 + 250 d + ...: nodes that outlived their
    # run keep them bound, and the next run must not land on their domain.
    first, lock = ros_env.reserve_domain_id()
    lock.close()                              # the id this process would be given now
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as occupant:
        occupant.bind(("127.0.0.1", 7400 + 250 * first + 10))   # participant 0's unicast discovery port
        second, second_lock = ros_env.reserve_domain_id()
        second_lock.close()
    assert second != first
    assert 7400 + 250 * first + 10 in ros_env.domain_ports(first)
    assert not set(ros_env.domain_ports(first)) & set(ros_env.domain_ports(first + 1))
