"""launch/experiment.launch.py without the launch package: it compiles, declares exactly the
arguments ``core.config.LAUNCH_ARGUMENTS`` checks, names only parameter files that exist, and
mirrors experiment's wiring. (Under the real ``ros2 launch``: test_launch_cli.py.)"""

import ast
import os
import py_compile
from pathlib import Path

import pytest

from robust_pid_control.core import config
from robust_pid_control.core.laws import LAWS
from robust_pid_control.core.robots import ROBOTS

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch" / "experiment.launch.py"


def module():
    return ast.parse(LAUNCH.read_text(), filename=str(LAUNCH))


def literal(name):
    for node in module().body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{LAUNCH.name} defines no {name}")


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / "launch.pyc"), doraise=True)


def test_launch_file_declares_and_checks_the_arguments_of_config():
    source = LAUNCH.read_text()
    assert "DeclareLaunchArgument(spec.name" in source and "for spec in LAUNCH_ARGUMENTS" in source
    assert "launch_arguments(" in source
    assert {spec.name for spec in config.LAUNCH_ARGUMENTS} == {
        "law", "params_file", "robot", "mode", "duration", "start_timeout", "record", "output_directory",
        "bag_name", "overwrite", "command_delay", "plant"}


def test_every_parameter_file_the_launch_file_names_exists():
    law = next(spec for spec in config.LAUNCH_ARGUMENTS if spec.name == "law")
    assert set(law.choices) == set(LAWS)
    for name in [*(f"{law}.yaml" for law in law.choices), *literal("NODE_FILES")]:
        assert (ROOT / "config" / name).is_file(), name
    for robot in ROBOTS:
        for name in [*(f"{law}.yaml" for law in law.choices), literal("ROBOT_SIM_FILE")]:
            assert (ROOT / "config" / "robots" / robot / name).is_file(), (robot, name)


def test_launch_file_starts_the_four_nodes_with_experiments_start_up_rule():
    source = LAUNCH.read_text()
    assert 'for node in ("arm_sim", "trajectory", "controller")' in source and 'executable="recorder"' in source
    pytest.importorskip("launch_ros")
    import importlib.util

    spec = importlib.util.spec_from_file_location("experiment_launch", LAUNCH)
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    # the recorder must be listening before t = 0: experiment's own wiring (startup_wiring)
    for record, listeners in ((True, ["recorder"]), (False, [])):
        parameters = launch_file._parameters(config.launch_arguments({"record": str(record)}), str(ROOT))
        assert parameters["arm_sim"]["subscriber_nodes"] == ["controller", *listeners]
        assert parameters["arm_sim"]["min_subscribers"] == 1 + len(listeners)
        assert parameters["controller"]["command_subscriber_nodes"] == ["arm_sim", *listeners]
    # as experiment: arm_sim publishes asynchronously in real time (its stepping thread never waits on DDS)
    assert launch_file._added_environment("arm_sim", "realtime") == (
        {} if "RMW_FASTRTPS_PUBLICATION_MODE" in os.environ else {"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"})
    assert launch_file._added_environment("arm_sim", "lockstep") == {}
    assert launch_file._added_environment("controller", "realtime") == {}


def test_the_start_up_wiring_names_the_loops_nodes_and_keeps_the_users():
    from robust_pid_control.cli.experiment import startup_wiring

    arm = {"subscriber_nodes": ["viewer"], "min_subscribers": 1}
    wiring = startup_wiring(arm, {}, recorded=False)
    assert wiring["arm_sim"] == {"min_subscribers": 1, "subscriber_nodes": ["controller", "viewer"]}
    assert wiring["controller"] == {"min_command_subscribers": 1, "command_subscriber_nodes": ["arm_sim"]}
    recorded = startup_wiring(arm, {"command_subscriber_nodes": ["recorder"]}, recorded=True)
    assert recorded["arm_sim"] == {"min_subscribers": 2, "subscriber_nodes": ["controller", "recorder", "viewer"]}
    assert recorded["controller"] == {"min_command_subscribers": 2, "command_subscriber_nodes": ["arm_sim", "recorder"]}


def test_launch_argument_defaults_are_valid_and_give_a_fresh_bag_name():
    values = config.launch_arguments({})
    assert values["bag_name"] == "" and values["overwrite"] is False  # the recorder's timestamped name
    assert values["start_timeout"] == next(p.default for p in config.ARM_SIM if p.name == "start_timeout") > 0


@pytest.mark.parametrize(("texts", "message"), [
    ({"duration": "abc"}, "duration:=abc: must be a number of seconds >= 0 (0 = run until stopped)"),
    ({"duration": "inf"}, "duration:=inf: must be a number of seconds >= 0 (0 = run until stopped)"),
    ({"start_timeout": "-2"}, "start_timeout:=-2: must be a number of seconds >= 0 (0 = wait forever)"),
    ({"mode": "real"}, "mode:=real: must be one of lockstep, realtime"),
    ({"overwrite": "maybe"}, "overwrite:=maybe: must be true or false"),
    ({"params_file": "/nonexistent/x.yaml"},
     "params_file:=/nonexistent/x.yaml: cannot read parameter file /nonexistent/x.yaml: No such file or directory"),
])
def test_a_bad_launch_argument_is_refused_naming_it_and_the_rule(texts, message):
    with pytest.raises(ValueError) as refused:
        config.launch_arguments(texts)
    assert str(refused.value) == message


@pytest.mark.parametrize(("text", "value"), [("true", True), ("False", False), ("1", True), ("no", False)])
def test_launch_booleans_read_as_ros_users_write_them(text, value):
    assert config.launch_arguments({"record": text})["record"] is value
