"""launch/experiment.launch.py (no launch package here): it compiles, declares the documented
arguments, names only parameter files that exist, and mirrors experiment's wiring."""

import ast
import py_compile
from pathlib import Path

from robust_pid_control.core.laws import LAWS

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


def test_launch_file_declares_the_documented_arguments():
    declared = {node.args[0].value for node in ast.walk(module())
                if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "DeclareLaunchArgument"}
    assert declared == {"law", "params_file", "mode", "duration", "record", "output_directory"}


def test_every_parameter_file_the_launch_file_names_exists():
    assert set(literal("LAW_FILES")) == set(LAWS)
    for name in [*(f"{law}.yaml" for law in literal("LAW_FILES")), *literal("NODE_FILES")]:
        assert (ROOT / "config" / name).is_file(), name


def test_launch_file_starts_the_four_nodes_with_experiments_start_up_rule():
    source = LAUNCH.read_text()
    for executable in ("arm_sim", "trajectory", "controller", "recorder"):
        assert f'executable="{executable}"' in source
    # the recorder must be listening before t = 0, as experiment arranges it
    assert '"min_subscribers": listeners' in source and '"min_command_subscribers": listeners' in source
