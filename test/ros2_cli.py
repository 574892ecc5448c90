"""The real ROS 2 command line (``ros2 run/launch/param/topic``) for tests, from the wheels in
``<repo>/../shared/ros2-cli-wheels`` that ``make venv`` installs into the venv when they exist.

* Folder absent (a user's clone): the tests that need the CLI skip, saying why.
* Folder present but the CLI not installed (``make venv`` skipped or failed that step): they
  FAIL — CI runs next to ``../shared`` and must run them, not skip them silently.

Every command runs with the current environment: conftest's loopback-only discovery and the
``ros_domain`` fixture's ROS_DOMAIN_ID. The commands used never start the ros2 daemon
(``--no-daemon``); ``stop_daemon`` stops one anyway if something started it on that domain.
"""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
WHEELS = REPO.parent / "shared" / "ros2-cli-wheels"
ROS2 = Path(sys.executable).with_name("ros2")
PACKAGE = "robust_pid_control"
# Generous: the machine is shared and loaded; a run that ends sooner returns sooner.
COMMAND_TIMEOUT_S = 300.0


def require_ros2_cli():
    """Skip when the wheels are absent; fail when they are present but not installed."""
    if not WHEELS.is_dir():
        pytest.skip(f"the real ROS 2 CLI tests need {WHEELS} (ros2cli, launch, launch_ros wheels); "
                    "a clone without ../shared has none")
    probe = subprocess.run([sys.executable, "-c", "import ros2cli, ros2launch, ros2run, ros2param, ros2topic"],
                           capture_output=True, text=True, timeout=120)
    if not ROS2.is_file() or probe.returncode != 0:
        pytest.fail(f"{WHEELS} exists but the ROS 2 CLI is not installed in {sys.prefix} "
                    f"(run `make venv`): {probe.stderr.strip().splitlines()[-1:] or ROS2}")


def ros2_env(log_dir):
    """The current environment (domain id, loopback discovery, AMENT_PREFIX_PATH) with the
    ROS logs in ``log_dir`` and unbuffered node output."""
    env = dict(os.environ, ROS_LOG_DIR=str(log_dir), PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0")
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env.get("ROS_DOMAIN_ID")
    return env


def ros2(args, cwd, log_dir, timeout=COMMAND_TIMEOUT_S):
    """Run ``ros2 <args>`` to its end; the CompletedProcess (stdout and stderr merged)."""
    return subprocess.run([str(ROS2), *args], cwd=cwd, env=ros2_env(log_dir), stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, timeout=timeout)


def ros2_launch(args, cwd, log_dir, timeout=COMMAND_TIMEOUT_S):
    return ros2(["launch", PACKAGE, "experiment.launch.py", *args], cwd, log_dir, timeout)


def stop_daemon(log_dir):
    subprocess.run([str(ROS2), "daemon", "stop"], env=ros2_env(log_dir), capture_output=True, timeout=120)


class Ros2Run:
    """``ros2 run robust_pid_control <executable> <args>`` kept running (a ``NodeProcess``).

    ``ros2 run`` relies on the terminal delivering Ctrl-C to the whole foreground process group;
    ``interrupt()`` does the same by hand: SIGINT to ``ros2 run`` and to the node it started.
    Leaving the context kills both if they are still running."""

    def __init__(self, executable, args, log_dir):
        from node_helpers import NodeProcess

        self.process = NodeProcess([str(ROS2), "run", PACKAGE, executable, *args], env=ros2_env(log_dir),
                                   name=f"ros2 run {executable}")

    def _group(self):
        """Pids of ``ros2 run`` and of the processes it started (Linux /proc)."""
        pids, pending = [], [self.process.process.pid]
        while pending:
            pid = pending.pop()
            pids.append(pid)
            pending += [child for child in _pids() if _parent(child) == pid]
        return pids

    def interrupt(self, timeout=60.0):
        """SIGINT to the group as a terminal sends it; the exit status of ``ros2 run``."""
        assert self.process.running(), self.process.output()
        for pid in self._group():
            _signal(pid, signal.SIGINT)
        return self.process.wait(timeout)

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        if self.process.running():  # not yet reaped: its pid and its children's are still ours
            for pid in reversed(self._group()):
                _signal(pid, signal.SIGKILL)
        self.process.kill()


def _pids():
    return [int(name) for name in os.listdir("/proc") if name.isdigit()]


def _parent(pid):
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rpartition(")")[2].split()[1])  # fields after "(comm)": state, ppid, ...


def _signal(pid, signum):
    try:
        os.kill(pid, signum)
    except ProcessLookupError:
        pass
