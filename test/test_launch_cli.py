"""launch/experiment.launch.py under the real ``ros2 launch`` (skipped without the CLI wheels,
failed when they exist but are not installed: see ros2_cli.py).

What a ROS user does: re-run the README's command in the same directory (a new bag each time,
never a hang), re-use a bag name (refused fast unless ``overwrite:=true``), mistype an argument
or a parameter (one line naming it, non-zero exit, no traceback from any node).
"""

import os
import re
import signal
from pathlib import Path

import pytest
from node_helpers import NodeProcess
from ros2_cli import ROS2, require_ros2_cli, ros2_env, ros2_launch, stop_daemon

from robust_pid_control import interface
from robust_pid_control.core.config import load_parameter_file

BAG_NAME = re.compile(r"^rosbag2_\d{4}_\d{2}_\d{2}-\d{2}_\d{2}_\d{2}$")
DURATION_S = 0.5
# arm_sim's states of a DURATION_S run: t_k = k · control_period for k = 0 .. duration / period.
ROOT = Path(__file__).resolve().parents[1]
SIM_YAML = ROOT / "config" / "sim.yaml"
PERIOD_S = load_parameter_file(SIM_YAML)["arm_sim"]["control_period"]
EXPECTED_STAMPS_NS = {k * round(PERIOD_S * 1e9) for k in range(round(DURATION_S / PERIOD_S) + 1)}


@pytest.fixture
def workdir(tmp_path, ros_domain):
    require_ros2_cli()
    (tmp_path / "log").mkdir()
    yield tmp_path
    stop_daemon(tmp_path / "log")


def launch(workdir, *args):
    return ros2_launch(list(args), workdir, workdir / "log")


def joint_state_stamps(bag, with_log_times=False):
    """header.stamp (ns) of every /joint_states message (with its log time), read with rosbags
    (not our reader)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic == interface.JOINT_STATES_TOPIC]
        stamped = [(store.deserialize_cdr(raw, c.msgtype).header.stamp, log_time)
                   for c, log_time, raw in reader.messages(connections=connections)]
    stamps = [stamp.sec * 10**9 + stamp.nanosec for stamp, _ in stamped]
    return list(zip(stamps, (log_time for _, log_time in stamped), strict=True)) if with_log_times else stamps


def recorded_topics(bag):
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return {connection.topic for connection in reader.connections}


def assert_no_traceback(output):
    assert "Traceback" not in output and "KeyboardInterrupt" not in output, output


def test_running_the_launch_twice_in_one_directory_records_two_complete_bags(workdir):
    for _ in range(2):
        run = launch(workdir, f"duration:={DURATION_S}")
        assert run.returncode == 0, run.stdout
        assert_no_traceback(run.stdout)
    bags = sorted((workdir / "runs").iterdir())
    assert len(bags) == 2 and all(BAG_NAME.match(bag.name) for bag in bags), bags
    for bag in bags:
        assert set(joint_state_stamps(bag)) == EXPECTED_STAMPS_NS, bag
        # Recorded as experiment records a lockstep run: no /clock, log time = the state's stamp.
        assert interface.CLOCK_TOPIC not in recorded_topics(bag)
        assert all(stamp == log_time for stamp, log_time in joint_state_stamps(bag, with_log_times=True))


def test_an_existing_bag_name_fails_the_launch_unless_overwrite(workdir):
    first = launch(workdir, f"duration:={DURATION_S}", "bag_name:=same")
    assert first.returncode == 0, first.stdout
    again = launch(workdir, f"duration:={DURATION_S}", "bag_name:=same")
    assert again.returncode == 1, again.stdout
    assert re.search(r"recorder: error: .*already exists", again.stdout), again.stdout
    assert re.search(r"recorder-\d+ exited with status 2", again.stdout), again.stdout
    assert_no_traceback(again.stdout)
    replaced = launch(workdir, f"duration:={DURATION_S}", "bag_name:=same", "overwrite:=true")
    assert replaced.returncode == 0, replaced.stdout
    assert set(joint_state_stamps(workdir / "runs" / "same")) == EXPECTED_STAMPS_NS


def test_a_failing_node_stops_every_node_and_the_launch_exits_non_zero(workdir):
    (workdir / "runs" / "taken").mkdir(parents=True)       # the recorder refuses to replace it
    run = launch(workdir, f"duration:={DURATION_S}", "bag_name:=taken")
    assert run.returncode == 1, run.stdout
    assert re.search(r"recorder: error: .*already exists", run.stdout), run.stdout
    assert re.search(r"recorder-\d+ exited with status 2", run.stdout), run.stdout
    # every node's process ended (the others stopped by launch whenever the signal reached
    # them: while importing or running), quietly
    ended = re.findall(r"\[(arm_sim|trajectory|controller|recorder)-\d+\]: process has (?:finished|died)", run.stdout)
    assert sorted(ended) == ["arm_sim", "controller", "recorder", "trajectory"], run.stdout
    assert_no_traceback(run.stdout)


@pytest.mark.parametrize(("argument", "named"), [
    ("duration:=abc", r"duration:=abc: must be a number of seconds >= 0"),
    ("mode:=real", r"mode:=real: must be one of lockstep, realtime"),
    ("law:=pid", r"law:=pid: must be one of robust_adaptive_pid_known, "),
    ("record:=maybe", r"record:=maybe: must be true or false"),
    ("start_timeout:=-1", r"start_timeout:=-1: must be a number of seconds >= 0 \(0 = wait forever\)"),
    ("params_file:=missing.yaml", r"params_file:=missing.yaml: cannot read parameter file missing.yaml: No such file"),
    ("robot:=ur6", r"robot:=ur6: must be one of two_link_paper, three_link_planar, ur5, panda or a URDF file path"),
    ("robot:=/nowhere/arm.urdf", r"robot:=/nowhere/arm.urdf: no such file"),
])
def test_a_bad_argument_is_one_line_naming_it_and_no_node_starts(workdir, argument, named):
    run = launch(workdir, argument)
    assert run.returncode == 1, run.stdout
    errors = [line for line in run.stdout.splitlines() if "ERROR" in line or "error:" in line]
    assert len(errors) == 1 and re.search(named, errors[0]), run.stdout
    assert "process started" not in run.stdout
    assert_no_traceback(run.stdout)


def test_a_params_file_that_is_not_yaml_is_refused_before_any_node_starts(workdir):
    params = workdir / "broken.yaml"
    params.write_text("arm_sim:\n  ros__parameters:\n    duration: [1\n")
    run = launch(workdir, f"params_file:={params}")
    assert run.returncode == 1, run.stdout
    assert f"params_file:={params}: parameter file {params} is not valid YAML" in run.stdout
    assert "process started" not in run.stdout
    assert_no_traceback(run.stdout)


def test_stopping_the_launch_while_its_nodes_import_ends_it_quietly_with_status_0(workdir):
    # -X importtime (PYTHONPROFILEIMPORTTIME) makes each node report every import as it completes:
    # once every node has imported rclpy its entry point's handlers are in place and the rest of
    # its imports (numpy, messages, core) is under way — or, on a fast machine, its node is
    # starting. SIGINT to launch then: launch signals each node; any of those moments must do.
    # (A signal in the interpreter's own start-up, before any code of the package runs, cannot be
    # handled by it: see entry_points.py.)
    command = [str(ROS2), "launch", "robust_pid_control", "experiment.launch.py", "duration:=0", "record:=false"]
    env = dict(ros2_env(workdir / "log"), PYTHONPROFILEIMPORTTIME="1")
    with NodeProcess(command, env=env, name="ros2 launch") as run:
        for node in ("arm_sim", "trajectory", "controller"):
            run.wait_for_line(rf"^\[{node}-\d+\] import time:.*\|\s+rclpy$", timeout=120)
        # Ctrl-C in a terminal: SIGINT to the whole process group (launch and its nodes). Sent to
        # launch alone, under load launch twice did not act on it (no "user interrupted" line).
        os.killpg(run.process.pid, signal.SIGINT)
        assert run.wait(timeout=120) == 0, run.output()
    output = run.output()
    assert_no_traceback(output)
    # what an unbounded run does with the reference, said at the start
    assert "duration:=0: runs until stopped; the reference ends at 10 s" in output, output
    # No node died, except where asyncio lost a node's status and said so (launch then prints
    # "exit code 255" for it; the launch file's STATUS_LOST_BY_ASYNCIO, seen under load).
    for name, pid, status in re.findall(r"\[(\w+)-\d+\]: process has died \[pid (\d+), exit code (-?\d+)", output):
        lost = f"Unknown child process pid {pid}, will report returncode 255" in output
        assert status == "255" and lost, f"{name} died with status {status}:\n{output}"


@pytest.mark.parametrize("status, shutting_down, fails", [
    (0, False, False), (0, True, False),
    (-signal.SIGINT, True, False), (-signal.SIGTERM, True, False),
    (255, True, False),     # asyncio lost the status of a node launch was stopping (see the launch file)
    (-signal.SIGINT, False, True), (255, False, True), (1, True, True), (2, False, True)])
def test_exit_rule_of_the_launch_file(status, shutting_down, fails):
    """Which node exits fail the launch: errors always; stop signals and a status asyncio lost
    ("Unknown child process pid N, will report returncode 255", seen on Ctrl-C under load) only
    while launch is stopping the nodes."""
    require_ros2_cli()
    import importlib.util
    from types import SimpleNamespace

    from launch.events import Shutdown

    spec = importlib.util.spec_from_file_location("experiment_launch", ROOT / "launch" / "experiment.launch.py")
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    event = SimpleNamespace(returncode=status, process_name="controller-3")
    context = SimpleNamespace(is_shutdown=shutting_down)
    if fails:
        with pytest.raises(launch_file.NodeFailed, match=rf"controller-3 exited with status {status}"):
            launch_file._on_node_exit(event, context)
        return
    actions = launch_file._on_node_exit(event, context)
    if shutting_down:
        assert actions is None
    else:
        assert [type(action.event) for action in actions] == [Shutdown]


@pytest.mark.parametrize(("text", "named"), [
    # a later file of another type: rcl kept config/'s gamma 5.0 and the launch exited 0
    ("/**/controller:\n  ros__parameters:\n    gamma: five\n", r"controller: gamma = 'five': must be of type double"),
    ("controller:\n  ros__parameters:\n    kp: [1000.0, '400']\n",
     r"controller: kp = \[1000.0, '400'\]: must be of type"),
    ("controller:\n  ros__parameters:\n    kp: not-a-list\n", r"controller: kp = 'not-a-list': must be of type"),
    ("controler:\n  ros__parameters:\n    gamma: 4.0\n", r"section 'controler' .*did you mean 'controller'\?"),
])
def test_a_bad_value_in_params_file_is_one_line_naming_it_and_no_node_starts(workdir, text, named):
    params = workdir / "bad.yaml"
    params.write_text(text)
    run = launch(workdir, f"duration:={DURATION_S}", f"params_file:={params}")
    assert run.returncode == 1, run.stdout
    errors = [line for line in run.stdout.splitlines() if "ERROR" in line or "error:" in line]
    assert len(errors) == 1 and re.search(named, errors[0]), run.stdout
    assert "process started" not in run.stdout
    assert_no_traceback(run.stdout)


def test_a_urdf_path_runs_as_robot_with_an_empty_p_hat0_from_params_file(workdir):
    urdf = workdir / "my2link.urdf"
    urdf.write_text((ROOT / "urdf" / "two_link_paper.urdf").read_text().replace('"joint1"', '"shoulder"')
                    .replace('"joint2"', '"elbow"'))
    params = workdir / "gains.yaml"
    params.write_text("/**/controller:\n  ros__parameters:\n    law: adaptive_pd_known\n    p_hat0: []\n")
    run = launch(workdir, f"duration:={DURATION_S}", f"robot:={urdf}", f"params_file:={params}", "bag_name:=mine")
    assert run.returncode == 0, run.stdout
    assert "law adaptive_pd_known" in run.stdout
    assert_no_traceback(run.stdout)
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(workdir / "runs" / "mine") as reader:
        connection = next(c for c in reader.connections if c.topic == interface.JOINT_STATES_TOPIC)
        _, _, raw = next(reader.messages(connections=[connection]))
    assert store.deserialize_cdr(raw, connection.msgtype).name == ["shoulder", "elbow"]
