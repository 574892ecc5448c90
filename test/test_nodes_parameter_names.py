"""Misspelt parameters and misplaced arguments stop a node at start-up (exit 2, one line) instead
of leaving it running on defaults: the message is the CLIs' (``simulate --config``), rclpy's
own parameters pass, and ``/**:`` or node-name sections both configure the node."""

import subprocess
from pathlib import Path

import pytest
import yaml
from node_helpers import NodeProcess, node_command, start_node

from robust_pid_control.core import config

NODES = {name: f"robust_pid_control.nodes.{name}" for name in ("arm_sim", "controller", "trajectory", "recorder")}
STARTED = {"arm_sim": "lockstep mode", "controller": "law ", "trajectory": "published .* trajectory",
           "recorder": "recording"}


def params_file(path, section, parameters):
    path.write_text(yaml.safe_dump({section: {"ros__parameters": parameters}}))
    return path


def run_node(module, parameters=None, params=None, args=(), cwd=None):
    return subprocess.run(node_command(module, parameters, params, args), capture_output=True, text=True,
                          timeout=60, cwd=cwd)


def one_error_line(result, node):
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{node}: error: "), result.stderr
    return lines[0].removeprefix(f"{node}: error: ")


@pytest.mark.parametrize("node, typo, value", [("controller", "kpp", [1.0, 2.0]), ("controller", "lamda1", 3.0),
                                               ("arm_sim", "rk4_substep", 2), ("trajectory", "duraton", 2.0)])
def test_a_misspelt_parameter_in_a_params_file_is_refused_with_the_cli_message(ros_domain, tmp_path, node, typo,
                                                                                value):
    path = params_file(tmp_path / "typo.yaml", node, {typo: value})
    message = one_error_line(run_node(NODES[node], params=path), node)
    with pytest.raises(ValueError) as cli:  # what simulate --config says about the same file
        config.node_parameters(node, [path])
    assert str(cli.value) == f"parameter file {path}: {message}"
    assert message.startswith(f"{node} has no parameter {typo!r}; valid: ")


def test_misspelt_parameters_are_refused_from_p_and_from_a_wildcard_section(ros_domain, tmp_path):
    valid = ", ".join(sorted(config.defaults(config.CONTROLLER)))
    expected = f"controller has no parameter 'kpp'; valid: {valid}"
    assert one_error_line(run_node(NODES["controller"], {"kpp": 5.0}), "controller") == expected
    path = params_file(tmp_path / "all.yaml", "/**", {"kpp": 5.0})
    assert one_error_line(run_node(NODES["controller"], params=path), "controller") == expected


def test_the_recorder_refuses_a_misspelt_parameter_before_creating_a_bag(ros_domain, tmp_path):
    message = one_error_line(run_node(NODES["recorder"], {"output_dir": str(tmp_path)}, cwd=tmp_path), "recorder")
    assert message.startswith("recorder has no parameter 'output_dir'; valid: bag_name, chunk_size")
    assert list(tmp_path.iterdir()) == []


def test_standard_ros_parameters_and_another_nodes_shared_parameters_are_accepted(ros_domain, tmp_path):
    # A /** file shared by every node (the launch's params_file) carries the controller's gains to
    # arm_sim too: not a typo. rclpy's own parameters are accepted by every node.
    shared = params_file(tmp_path / "shared.yaml", "/**", {
        "kp": [900.0, 300.0], "law": "pd_gravity", "use_sim_time": False, "start_type_description_service": False,
        "qos_overrides": {"/joint_states": {"publisher": {"depth": 5}}}})
    for node in ("arm_sim", "controller"):
        with start_node(NODES[node], params_file=shared) as process:
            process.wait_for_line(STARTED[node], 60)
            assert process.stop() == 0, process.output()
            assert "error" not in process.stderr.lower(), process.output()
    # The /** section did configure the controller.
    assert "law pd_gravity" in process.stdout + process.stderr


@pytest.mark.parametrize("section", ["controller", "/controller", "/**", "/**/controller"])
def test_node_name_and_wildcard_sections_configure_the_node(ros_domain, tmp_path, section):
    path = params_file(tmp_path / "law.yaml", section, {"law": "computed_torque"})
    with start_node(NODES["controller"], params_file=path) as process:
        process.wait_for_line("law computed_torque", 60)
        assert process.stop() == 0, process.output()
    assert config.node_parameters("controller", [path])["law"] == "computed_torque"  # the CLIs read it too


def test_the_shipped_config_files_apply_to_a_namespaced_node(ros_domain):
    # A "controller:" section would not reach /arm1/controller; config/ uses "/**/controller:".
    path = Path(__file__).resolve().parents[1] / "config" / "computed_torque.yaml"
    command = [*node_command(NODES["controller"], params_file=path), "-r", "__ns:=/arm1"]
    with NodeProcess(command, name="controller") as process:
        process.wait_for_line("law computed_torque", 60)
        assert process.stop() == 0, process.output()


@pytest.mark.parametrize("args, hint", [
    (["--params-file", "gains.yaml"], "unknown argument '--params-file': did you mean --ros-args --params-file "
                                      "gains.yaml?"),
    (["-p", "kp:=[1.0, 2.0]"], "unknown argument '-p': did you mean --ros-args -p kp:=[1.0, 2.0]?"),
    (["fast"], "unknown argument 'fast': this node takes only ROS arguments"),
])
def test_arguments_outside_ros_args_are_refused_with_a_hint(args, hint):
    message = one_error_line(run_node(NODES["controller"], args=args), "controller")
    assert message.startswith(hint), message

