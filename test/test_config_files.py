"""config/: every file is a --params-file the node it targets loads, with the nodes' declared
defaults (the paper's experiment); one file per registered law; docs/parameters.md in sync."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from robust_pid_control.core import config
from robust_pid_control.core.laws import LAWS

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
TARGETS = {"sim.yaml": "arm_sim", "trajectory.yaml": "trajectory", **{f"{law}.yaml": "controller" for law in LAWS}}

# Constructs each node in this interpreter with rcl's own --params-file parser and prints what
# it declared: the real loading path of `ros2 run ... --ros-args --params-file`.
LOADER = """
import json, sys
import rclpy
from robust_pid_control.nodes.arm_sim import ArmSimNode
from robust_pid_control.nodes.controller import ControllerNode
from robust_pid_control.nodes.trajectory import TrajectoryNode
classes = {"arm_sim": ArmSimNode, "controller": ControllerNode, "trajectory": TrajectoryNode}
result = {}
for path, node_name in json.loads(sys.argv[1]).items():
    rclpy.init(args=["loader", "--ros-args", "--params-file", path])
    node = classes[node_name]()
    result[path] = dict(node.values)
    node.destroy_node()
    rclpy.shutdown()
print(json.dumps(result))
"""


def test_every_law_and_node_has_a_config_file():
    assert sorted(p.name for p in CONFIG.glob("*.yaml")) == sorted(TARGETS)


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_config_file_values_are_the_declared_defaults(name):
    node = TARGETS[name]
    sections = config.load_parameter_file(CONFIG / name)
    assert list(sections) == [node], f"{name} must configure exactly the {node} node"
    defaults = config.defaults(config.NODE_PARAMETERS[node])
    for parameter, value in sections[node].items():
        assert parameter in defaults, f"{name}: {parameter} is not a parameter of {node}"
        if parameter == "law":
            assert value == name.removesuffix(".yaml")
        else:
            assert value == defaults[parameter], f"{name}: {parameter} = {value!r}, declared {defaults[parameter]!r}"


def test_config_files_load_into_the_nodes_they_target():
    files = {str(CONFIG / name): node for name, node in TARGETS.items()}
    result = subprocess.run([sys.executable, "-c", LOADER, json.dumps(files)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    loaded = json.loads(result.stdout.splitlines()[-1])
    for path, node in files.items():
        expected = config.node_parameters(node, [path])
        assert loaded[path] == _jsonable(expected), path


def _jsonable(values):
    return json.loads(json.dumps(values))


def test_parameter_reference_in_docs_is_generated_from_the_specs():
    assert (ROOT / "docs" / "parameters.md").read_text() == config.markdown_reference(), (
        "docs/parameters.md is stale: python -m robust_pid_control.core.config > docs/parameters.md")
