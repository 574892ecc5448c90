"""Test isolation: every test process gets its own ROS_DOMAIN_ID and loopback-only discovery.

Domain ids are reserved machine-wide with ``flock`` on a file per id, so concurrent pytest runs
(or a developer's own ROS session) never see each other's traffic. ``ros_domain`` hands a test
a fresh id for the node processes it starts.
"""

import fcntl
import os
import tempfile
from pathlib import Path

import pytest

from robust_pid_control.ros_env import apply_ros_defaults

# Domain ids safe for Fast DDS's port mapping on Linux.
_DOMAIN_IDS = range(1, 101)
_LOCK_DIR = Path(tempfile.gettempdir()) / "robust_pid_control_domain_locks"
_process_lock = []


def reserve_domain_id():
    """Reserve an unused ROS_DOMAIN_ID; returns ``(domain_id, lock)``, free it by closing lock."""
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % len(_DOMAIN_IDS)
    for offset in range(len(_DOMAIN_IDS)):
        domain_id = _DOMAIN_IDS[(start + offset) % len(_DOMAIN_IDS)]
        handle = open(_LOCK_DIR / f"{domain_id}.lock", "w")  # held open: the lock lives as long as the handle
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain_id, handle
    raise RuntimeError(f"all ROS domain ids {_DOMAIN_IDS.start}..{_DOMAIN_IDS.stop - 1} are in use")


def pytest_configure(config):
    os.environ.pop("ROS_STATIC_PEERS", None)
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    domain_id, lock = reserve_domain_id()
    _process_lock.append(lock)
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    os.environ.setdefault("MPLBACKEND", "Agg")
    apply_ros_defaults()


@pytest.fixture
def ros_domain(monkeypatch):
    """A fresh ROS_DOMAIN_ID (set in os.environ) for the node processes one test starts."""
    domain_id, lock = reserve_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    yield domain_id
    lock.close()
