"""nodes.runtime.run_node: help without ROS, clean stop on signals, one-line parameter errors.

The process tests run a tiny node script (written to tmp_path) with this interpreter, each on a
ROS domain of its own and loopback-only discovery (see conftest.py).
"""

import os
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from robust_pid_control.nodes import runtime
from robust_pid_control.nodes.runtime import (
    EXIT_OK,
    EXIT_PARAMETER_ERROR,
    run_node,
    unknown_arguments_error,
    wants_help,
)

REPO = Path(__file__).resolve().parents[1]
START_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 15.0

PROBE_NODE = textwrap.dedent('''
    """A node that reports when it spins and when it is closed, or fails on startup."""
    import os
    import sys
    import time

    from rclpy.node import Node

    from robust_pid_control.nodes.runtime import ParameterError, run_node


    class Probe(Node):
        def __init__(self):
            super().__init__("runtime_probe")
            self._announced = False
            self.create_timer(0.01, self._tick)

        def _tick(self):
            if not self._announced:
                self._announced = True
                print("spinning", flush=True)

        def close(self):
            print("closing", flush=True)
            time.sleep(0.3)  # a window for a second signal, like a recorder finalizing its bag
            print("closed", flush=True)


    def make_node():
        if os.environ.get("PROBE_FAIL_PARAMETER"):  # not an argument: the nodes refuse non-ROS ones
            raise ParameterError("gain_kp must be positive, got -1.0")
        return Probe()


    if __name__ == "__main__":
        sys.exit(run_node("runtime_probe", make_node))
''')


# --- wants_help --------------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["node", "--help"],
    ["node", "-h"],
    ["node", "--verbose", "--help"],
    ["node", "--help", "--ros-args", "-p", "rate:=10.0"],
])
def test_help_is_wanted_when_asked_before_ros_args(argv):
    assert wants_help(argv)


@pytest.mark.parametrize("argv", [
    [],
    ["node"],
    ["node", "--helpful"],
    ["node", "help"],
    ["node", "--ros-args", "--help"],
    ["node", "--ros-args", "-r", "__node:=arm_sim", "-h"],
    ["node", "--ros-args", "--params-file", "/tmp/p.yaml"],
])
def test_help_is_not_wanted_otherwise(argv):
    assert not wants_help(argv)


def test_help_wins_before_any_ros_initialisation(capsys, monkeypatch):
    def factory():
        raise AssertionError("the node must not be created for --help")

    monkeypatch.setattr(runtime, "apply_ros_defaults",
                        lambda: pytest.fail("--help must not touch the ROS environment"))
    status = run_node("probe", factory, args=["probe", "--help"], help_text="usage: probe [opts]")
    assert status == EXIT_OK
    assert capsys.readouterr().out == "usage: probe [opts]\n"


def test_help_has_a_default_usage_line(capsys):
    assert run_node("probe", lambda: None, args=["probe", "-h"]) == EXIT_OK
    assert capsys.readouterr().out.startswith("usage: probe ")


def test_help_in_a_fresh_process_does_not_import_rclpy():
    probe = ("import sys\n"
             "from robust_pid_control.nodes.runtime import run_node\n"
             "status = run_node('probe', lambda: None, args=['probe', '--help'])\n"
             "sys.exit(status or int(any(m.split('.')[0] == 'rclpy' for m in sys.modules)))\n")
    result = subprocess.run([sys.executable, "-c", probe], env=probe_env(), capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr


# --- a real node process -----------------------------------------------------------------------

def probe_env():
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def probe_script(tmp_path):
    path = tmp_path / "probe_node.py"
    path.write_text(PROBE_NODE)
    return path


def start_probe(script, *args):
    return subprocess.Popen([sys.executable, str(script), *args], env=probe_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_line(process, expected):
    """Block until the probe prints ``expected``; returns everything it printed so far."""
    deadline = time.monotonic() + START_TIMEOUT_S
    seen = []
    while (remaining := deadline - time.monotonic()) > 0:
        readable, _, _ = select.select([process.stdout], [], [], remaining)
        line = process.stdout.readline() if readable else ""
        if not line:
            break
        seen.append(line)
        if line.strip() == expected:
            return "".join(seen)
    process.kill()
    _, stderr = process.communicate()
    pytest.fail(f"probe never printed {expected!r} (exit {process.returncode}):\n"
                f"{''.join(seen)}\n{stderr}")


@pytest.mark.parametrize(("first", "second", "second_while_closing"), [
    pytest.param(signal.SIGINT, signal.SIGINT, False, id="SIGINT-twice-back-to-back"),
    pytest.param(signal.SIGINT, signal.SIGINT, True, id="SIGINT-again-while-closing"),
    pytest.param(signal.SIGTERM, None, False, id="SIGTERM"),
    pytest.param(signal.SIGTERM, signal.SIGTERM, True, id="SIGTERM-again-while-closing"),
    pytest.param(signal.SIGINT, signal.SIGTERM, True, id="SIGINT-then-SIGTERM-while-closing"),
])
def test_node_stops_cleanly_on_signals(ros_domain, probe_script, first, second,
                                       second_while_closing):
    process = start_probe(probe_script)
    try:
        printed = wait_for_line(process, "spinning")
        process.send_signal(first)
        if second_while_closing:
            printed += wait_for_line(process, "closing")
        if second is not None:  # a terminal's Ctrl-C plus the one ros2 launch forwards
            process.send_signal(second)
        stdout, stderr = process.communicate(timeout=STOP_TIMEOUT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == EXIT_OK, stderr
    assert "Traceback" not in stderr
    assert (printed + stdout).count("closed") == 1


def test_parameter_error_exits_2_with_one_line_on_stderr(ros_domain, probe_script):
    result = subprocess.run([sys.executable, str(probe_script)], env={**probe_env(), "PROBE_FAIL_PARAMETER": "1"},
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == EXIT_PARAMETER_ERROR, result.stderr
    assert result.stderr.splitlines() == [
        "runtime_probe: error: gain_kp must be positive, got -1.0"]
    assert "closed" not in result.stdout


@pytest.mark.parametrize("argv, expected", [
    (["node"], None),
    (["node", "--ros-args", "-p", "kp:=[1.0, 2.0]", "--params-file", "f.yaml"], None),
    (["node", "--ros-args", "-r", "__ns:=/arm1", "--", "--ros-args", "--log-level", "debug"], None),
    (["node", "--params-file", "f.yaml"], "unknown argument '--params-file': did you mean --ros-args --params-file "
                                          "f.yaml?"),
    (["node", "-p", "kp:=1.0", "--ros-args", "-r", "__ns:=/a"], "unknown argument '-p': did you mean --ros-args -p "
                                                                 "kp:=1.0?"),
    (["node", "--verbose"], "unknown argument '--verbose': this node takes only ROS arguments (--ros-args -p "
                            "NAME:=VALUE --params-file FILE); --help lists its parameters"),
])
def test_arguments_that_are_not_ros_arguments_are_named_with_a_hint(argv, expected):
    assert unknown_arguments_error(argv) == expected
