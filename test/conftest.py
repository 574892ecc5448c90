"""Test isolation: every test process gets its own ROS_DOMAIN_ID and loopback-only discovery.

Domain ids are reserved machine-wide with ``flock`` on a file per id, so concurrent pytest runs
(and experiments started by this project) never see each other's traffic. ``ros_domain`` hands a test
a fresh id for the node processes it starts.
"""

import os

import pytest

from robust_pid_control.ros_env import apply_ros_defaults, reserve_domain_id

_process_lock = []

# Modules that test robust_pid_control.core alone (no node, no CLI process): `make test-core`.
CORE_TEST_MODULES = frozenset({"test_config", "test_disturbance", "test_laws", "test_metrics", "test_model",
                               "test_reference", "test_simulation"})


def pytest_configure(config):
    config.addinivalue_line("markers", "core: pure-core tests (no ROS processes); `make test-core` runs them")
    os.environ.pop("ROS_STATIC_PEERS", None)
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    domain_id, lock = reserve_domain_id()
    _process_lock.append(lock)
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    os.environ.setdefault("MPLBACKEND", "Agg")
    apply_ros_defaults()


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.module.__name__.rsplit(".", 1)[-1] in CORE_TEST_MODULES:
            item.add_marker(pytest.mark.core)


@pytest.fixture
def ros_domain(monkeypatch):
    """A fresh ROS_DOMAIN_ID (set in os.environ) for the node processes one test starts."""
    domain_id, lock = reserve_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    yield domain_id
    lock.close()
