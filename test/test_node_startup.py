"""Node start-up, as ``ros2 launch`` and ``ros2 run`` start the nodes (console scripts):
a stop signal while a node is still importing ends it quietly, arm_sim waits for the
subscribers it names (a viewer does not make up the count) and, waiting for the loop, gives up
after ``start_timeout`` with an error instead of waiting forever."""

import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from node_helpers import NodeProcess, RosSession, start_node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from robust_pid_control.nodes.conversions import stamp_ns

ARM_SIM = Path(sys.executable).with_name("arm_sim")  # the console script, as lib/<pkg>/arm_sim links it
WAIT_S = 120.0


def import_finished(module):
    """A ``-X importtime`` line saying ``module`` finished importing (nested or not)."""
    return rf"^import time:.*\|\s+{re.escape(module)}$"


def significant(stderr):
    return [line for line in stderr.splitlines() if line and not line.startswith("import time:")]


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_entry_point_imports_the_node_ends_it_silently_with_status_0(tmp_path, stop):
    # A node module whose import blocks until the signal comes: the signal lands mid-import.
    (tmp_path / "blocking_node.py").write_text(textwrap.dedent("""\
        import sys, time
        print("importing", flush=True)
        time.sleep(600)
        def main():
            raise AssertionError("not reached")
        """))
    probe = (f"import sys; sys.path.insert(0, {str(tmp_path)!r})\n"
             "from robust_pid_control.entry_points import run\n"
             "sys.exit(run('blocking_node'))\n")
    with NodeProcess([sys.executable, "-c", probe], name="blocking_node") as node:
        node.wait_for_line(r"^importing$", WAIT_S)
        node.process.send_signal(stop)
        assert node.wait(WAIT_S) == 0, node.output()
        assert node.stderr == "", node.output()


@pytest.mark.skipif(not ARM_SIM.is_file(), reason=f"no console script {ARM_SIM} (not a venv install)")
def test_arm_sim_interrupted_while_importing_rclpy_prints_no_traceback(ros_domain):
    # -X importtime reports each import as it completes: rclpy done means arm_sim's own module
    # (numpy, the messages, core) is still importing — or, on a fast machine, already starting.
    command = [sys.executable, "-X", "importtime", str(ARM_SIM)]
    with NodeProcess(command, name="arm_sim") as node:
        node.wait_for_line(import_finished("rclpy"), WAIT_S)
        node.process.send_signal(signal.SIGINT)
        status = node.wait(WAIT_S)
        assert status == 0, node.output()
        assert not [line for line in significant(node.stderr) if "Traceback" in line or "Interrupt" in line], \
            node.output()


def test_arm_sim_waits_for_the_nodes_it_names_not_for_whoever_makes_up_the_count(ros_domain):
    # A viewer subscribed first (ros2 topic echo, Foxglove): with only min_subscribers = 1 the
    # run would start without the "recorder", whose bag would then lack the first states.
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    with RosSession("viewer") as viewer:
        viewed = viewer.collect(JointState, "/joint_states", qos, lambda msg: stamp_ns(msg.header.stamp))
        with start_node("robust_pid_control.nodes.arm_sim", {"disturbance.type": "none", "min_subscribers": 1,
                                                             "subscriber_nodes": ["recorder"]}) as arm:
            arm.wait_for_line(r"waiting for recorder to subscribe to /joint_states", WAIT_S)
            with viewer.lock:
                assert viewed == [], "arm_sim published before the node it waits for subscribed"
            with RosSession("recorder") as recorder:
                recorded = recorder.collect(JointState, "/joint_states", qos, lambda msg: stamp_ns(msg.header.stamp))
                # Lockstep without a controller: state 0, republished until answered.
                recorder.wait_until(lambda: 0 in recorded, WAIT_S, "state 0 at the named subscriber")
            arm.wait_for_line(r"starting at sim time 0", WAIT_S)


def test_arm_sim_gives_up_after_start_timeout_naming_what_it_waited_for(ros_domain):
    # Nobody subscribes to /joint_states on this test's own domain: the start condition never holds.
    command = [sys.executable, "-m", "robust_pid_control.nodes.arm_sim", "--ros-args",
               "-p", "disturbance.type:=none", "-p", "min_subscribers:=1", "-p", "start_timeout:=1.0"]
    with NodeProcess(command, name="arm_sim") as node:
        assert node.wait(WAIT_S) == 1, node.output()
    errors = [line for line in node.stderr.splitlines() if "[ERROR]" in line or "error:" in line]
    assert len(errors) == 1, node.output()
    assert re.search(r"arm_sim: error: not started after start_timeout = 1 s: still waiting for 1 "
                     r"subscribers on \S*joint_states \(have 0\)", errors[0]), node.output()
    assert "Traceback" not in node.output()


@pytest.mark.parametrize("value", ["-1.0", "nan"])
def test_a_bad_start_timeout_is_refused_at_start_up(ros_domain, value):
    command = [sys.executable, "-m", "robust_pid_control.nodes.arm_sim", "--ros-args", "-p", f"start_timeout:={value}"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=WAIT_S)
    assert result.returncode == 2, result.stderr
    assert re.search(r"start_timeout = .*: must be >= 0 s \(0 = wait forever\)", result.stderr), result.stderr
