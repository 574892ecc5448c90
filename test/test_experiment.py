"""experiment: one command runs the loop on real node processes, records, analyzes and reports;
its numbers are the offline simulator's; Ctrl-C leaves no process behind and a readable bag."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from robust_pid_control.bag.reader import read_bag

BIN = Path(sys.executable).parent
LAW = "robust_adaptive_pid_known"


def run(command, timeout=600, **kwargs):
    """Run to completion; ``timeout`` only guards against a hang (a slow machine is no failure)."""
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout, **kwargs)


def children_of(pid):
    """PIDs whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.fixture(scope="module")
def experiment_run(tmp_path_factory):
    """One 2 s experiment of LAW (shared by the tests below) and the offline run of the same config."""
    output = tmp_path_factory.mktemp("experiment") / "runs"
    result = run([str(BIN / "experiment"), "--law", LAW, "--duration", "2", "--output", str(output)])
    return output, result


def test_experiment_records_reports_and_agrees_with_simulate(experiment_run):
    output, result = experiment_run
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    bag = output / LAW
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in metadata["topics_with_message_count"]}
    # 2 s at 2 kHz: states 0..4000 (the last one final), one command per answered state.
    assert counts["/joint_states"] >= 4001 and counts["/joint_command"] >= 4000
    report = json.loads((output / "report.json").read_text())
    assert (output / "report.md").read_text().count("![") == len(list((output / "figures").glob(f"{LAW}_*.png")))
    assert {p.name for p in (output / "figures").glob("*.png")} >= {
        f"{LAW}_{name}.png" for name in ("tracking", "errors", "torques", "estimates", "lyapunov")}
    offline = run([str(BIN / "simulate"), "--law", LAW, "--duration", "2", "--json"])
    assert offline.returncode == 0, offline.stderr
    expected = json.loads(offline.stdout)
    measured = report["runs"][LAW]
    assert "lost" not in measured, measured["lost"]     # every step's state and command is in the bag
    # The lockstep ROS run is the offline run, to the bit.
    assert measured["metrics"] == expected["metrics"]
    assert measured.get("final_estimates") == expected.get("final_estimates")
    assert "RMS e after transient" in result.stdout and "report:" in result.stdout


def test_a_bag_that_lost_steps_fails_the_experiment_naming_the_law(capsys):
    from robust_pid_control.cli.experiment import _check_complete

    complete = {"metrics": {}}
    assert _check_complete({"pd_gravity": complete}) == 0
    lost = {"expected": 4000, "states": 3, "tail": 70, "commands": 1}
    assert _check_complete({"pd_gravity": complete, "adaptive_pd_known": {"lost": lost}}) == 1
    assert capsys.readouterr().err.splitlines() == [
        "experiment: error: adaptive_pd_known: the bag lacks 73 of 4000 states and 1 commands of the run "
        "(messages lost; see the report's warnings)"]


def test_sigint_stops_every_node_finalizes_the_bag_and_exits_130(tmp_path):
    output = tmp_path / "runs"
    process = subprocess.Popen([str(BIN / "experiment"), "--law", LAW, "--duration", "60", "--output",
                                str(output), "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        deadline = time.monotonic() + 90
        nodes = []
        while time.monotonic() < deadline and len(nodes) < 4:
            nodes = children_of(process.pid)
            time.sleep(0.2)
        assert len(nodes) == 4, f"expected recorder, trajectory, controller, arm_sim; got {nodes}"
        line = ""
        while time.monotonic() < deadline and "sim time" not in line:
            line = process.stdout.readline()
        assert "sim time" in line, "no progress line before the deadline"
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr
    assert not [pid for pid in nodes if alive(pid)]
    contents = read_bag(output / LAW)
    assert contents.closed
    assert contents.count("/joint_states") > 0


def test_live_loop_bag_reads_back_with_rosbags_and_mcap_losslessly(experiment_run):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from robust_pid_control.core.offline import experiment_parameters, run_offline

    output, result = experiment_run
    assert result.returncode == 0, result.stderr
    bag = output / LAW
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    declared = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
                for t in metadata["topics_with_message_count"]}

    # rosbags: an independent rosbag2 implementation decodes every message.
    stamps, positions = {}, {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counted = {c.topic: [c.msgtype, 0] for c in reader.connections}
        for connection, _t, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            counted[connection.topic][1] += 1
            if connection.msgtype == "sensor_msgs/msg/JointState":
                t = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
                stamps.setdefault(connection.topic, set()).add(t)
                if connection.topic == "/joint_states":
                    positions[t] = np.array(message.position)
    assert {topic: tuple(v) for topic, v in counted.items()} == declared

    # mcap + mcap-ros2-support decode every message too.
    state_times = []
    with open(next(bag.glob("*.mcap")), "rb") as stream:
        decoded = 0
        for _schema, channel, message, _decoded in make_reader(
                stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            decoded += 1
            if channel.topic == "/joint_states":
                state_times.append((message.log_time, message.publish_time))
    assert decoded == sum(count for _type, count in declared.values())
    # Log times are sim time: experiment records with log_time:=stamp, so every state's log time
    # is its own step, whatever order DDS delivered the topics in; the bag has no /clock.
    assert state_times and all(log == stamp for log, stamp in state_times)
    assert "/clock" not in declared

    # Nothing lost: every step's state, command and internals (2 s at 2 kHz = 4000 steps).
    period_ns, steps = 500_000, 4000
    assert stamps["/joint_states"] == {k * period_ns for k in range(steps + 1)}
    assert stamps["/joint_command"] >= {k * period_ns for k in range(steps)}
    assert stamps["/controller/internals"] >= {k * period_ns for k in range(steps)}

    # The decoded states are what arm_sim published: the offline run of the same configuration.
    log = run_offline(experiment_parameters(LAW, duration_s=2))
    recorded = np.array([positions[t] for t in log.t_ns.tolist()])
    assert np.array_equal(recorded, log.q)


def test_sixty_seconds_of_the_2khz_loop_are_recorded_without_loss(tmp_path):
    output = tmp_path / "runs"
    result = run([str(BIN / "experiment"), "--law", LAW, "--duration", "60", "--output", str(output), "--no-plots"],
                 timeout=1800)
    assert result.returncode == 0, result.stdout + result.stderr
    contents = read_bag(output / LAW)
    steps = 120_000  # 60 s at 2 kHz: states 0..N, each answered (the last one too)
    expected = np.arange(steps + 1, dtype=np.int64) * 500_000
    for topic in ("/joint_states", "/joint_command", "/controller/internals"):
        stamps = np.unique(contents.joint_states(topic).stamp_ns)
        assert np.array_equal(stamps, expected), f"{topic}: {stamps.size} of {expected.size} steps recorded"
    metadata = yaml.safe_load((output / LAW / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in metadata["topics_with_message_count"]}
    assert all(counts[topic] == contents.count(topic) for topic in counts)


def test_a_failing_node_stops_the_others_and_is_named(tmp_path):
    unstable = tmp_path / "unstable.yaml"  # the paper's gains at 1 kHz without saturation diverge
    sections = {node: {"ros__parameters": {"effort_limit": [1e12, 1e12]}} for node in ("arm_sim", "controller")}
    # With the safety envelope off, until the state leaves the plant's range (test_safety_envelope.py: on).
    sections["arm_sim"]["ros__parameters"].update(max_tracking_error=0.0, max_velocity=0.0, max_saturated_time=0.0)
    unstable.write_text(yaml.safe_dump(sections))
    process = subprocess.Popen([str(BIN / "experiment"), "--law", LAW, "--duration", "2", "--control-rate", "1000",
                                "--config", str(unstable), "--output", str(tmp_path / "runs"), "--no-plots"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    nodes, deadline = [], time.monotonic() + 60
    while process.poll() is None and time.monotonic() < deadline:
        nodes = sorted(set(nodes) | set(children_of(process.pid)))
        time.sleep(0.05)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 1, stdout + stderr
    assert "node arm_sim exited with status 1" in stderr and "diverged" in stderr
    assert "Traceback" not in stderr
    assert nodes and not [pid for pid in nodes if alive(pid)]


def test_without_law_experiment_runs_the_law_its_config_selects_as_simulate_does(tmp_path):
    chosen = tmp_path / "law.yaml"
    chosen.write_text(yaml.safe_dump({"controller": {"ros__parameters": {"law": "pd_gravity"}}}))
    result = run([str(BIN / "experiment"), "--config", str(chosen), "--duration", "0.2", "--no-plots",
                  "--output", str(tmp_path / "runs")])
    assert result.returncode == 0, result.stdout + result.stderr
    assert [path.name for path in (tmp_path / "runs").iterdir() if (path / "metadata.yaml").exists()] == ["pd_gravity"]


def test_invalid_parameters_are_rejected_before_any_node_starts(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"controller": {"ros__parameters": {"kp": [-1.0, 400.0]}}}))
    result = run([str(BIN / "experiment"), "--law", LAW, "--config", str(bad), "--output", str(tmp_path / "runs")])
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == ["experiment: error: controller: kp = [-1.0, 400.0]: every entry must "
                                                  "be a finite number > 0 (joint1: -1.0)"]
    assert not (tmp_path / "runs" / "logs").exists()


def test_a_ros2_control_command_type_is_refused_before_any_node_starts(tmp_path):
    # arm_sim takes JointState commands: with Float64MultiArray ones the loop would never close.
    config = tmp_path / "ros2_control.yaml"
    config.write_text(yaml.safe_dump({"/**/controller": {"ros__parameters": {"command_type": "float64_multi_array"}}}))
    result = run([str(BIN / "experiment"), "--law", LAW, "--config", str(config), "--output", str(tmp_path / "runs")])
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("experiment: error: controller.command_type = "
                                                   "'float64_multi_array': experiment runs arm_sim's loop"), lines
    assert not (tmp_path / "runs" / "logs").exists()


def test_the_run_waits_for_the_nodes_the_users_config_names_as_well_as_its_own(tmp_path):
    """write_params_file wires arm_sim to wait for the controller and the recorder, the controller
    for arm_sim and the recorder; nodes the user's config names (a viewer) are kept, in addition."""
    from robust_pid_control.cli.experiment import write_params_file
    from robust_pid_control.core.offline import experiment_parameters

    parameters = experiment_parameters(LAW)
    parameters["arm_sim"].update(subscriber_nodes=["viewer", "recorder"], min_subscribers=3)
    path = write_params_file(tmp_path / "params.yaml", parameters, LAW, tmp_path / "out")
    written = yaml.safe_load(path.read_text())
    arm = written["arm_sim"]["ros__parameters"]
    controller = written["controller"]["ros__parameters"]
    assert arm["subscriber_nodes"] == ["controller", "recorder", "viewer"] and arm["min_subscribers"] == 3
    assert controller["command_subscriber_nodes"] == ["arm_sim", "recorder"]
    assert controller["min_command_subscribers"] == 2
