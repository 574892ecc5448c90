"""Test isolation: every test process gets its own ROS_DOMAIN_ID and loopback-only discovery.

Domain ids are reserved machine-wide with ``flock`` on a file per id, so concurrent pytest runs
(and experiments started by this project) never see each other's traffic. ``ros_domain`` hands a test
a fresh id for the node processes it starts.
"""

import os

import pytest

from robust_pid_control.ros_env import apply_ros_defaults, reserve_domain_id

_process_lock = []


def pytest_configure(config):
    config.addinivalue_line("markers", "core: pure-core test (no ROS process, no bag, no CLI); "
                            "`make test-core` runs them")
    os.environ.pop("ROS_STATIC_PEERS", None)
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    domain_id, lock = reserve_domain_id()
    _process_lock.append(lock)
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    os.environ.setdefault("MPLBACKEND", "Agg")
    apply_ros_defaults()
    if not hasattr(config, "workerinput"):
        # Compile the core's kernels once, before xdist's workers and the node processes start:
        # they then load them from the cache instead of each compiling (seconds) on its own.
        from robust_pid_control.core.kernels import warm_up
        warm_up()


@pytest.fixture
def ros_domain(monkeypatch):
    """A fresh ROS_DOMAIN_ID (set in os.environ) for the node processes one test starts."""
    domain_id, lock = reserve_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    yield domain_id
    lock.close()
