"""matplotlib is needed for figures only: without it ``experiment --no-plots`` and ``analyze``
(without --plots) work fully, and asking for figures is refused up front — before any node
starts or any bag is read — with one line naming the package. Pinocchio is needed for URDF
robots only: without it the paper's closed-form arm runs on the nodes and offline, and a URDF
robot is refused with one line saying how to install it. A package is made unimportable in the
child processes by a shadowing package on PYTHONPATH that raises ModuleNotFoundError exactly as
a missing install does."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_analyze import write_synthetic_bag

BIN = Path(sys.executable).parent
LAW = "pd_gravity"
MISSING = "No module named 'matplotlib'"
PINOCCHIO_MISSING = "No module named 'pinocchio'"
PINOCCHIO_INSTALL = "pip install pin, or apt install ros-jazzy-pinocchio"


def hiding(directory, module):
    """An environment (the test's, with its ROS_DOMAIN_ID) in which ``import module`` fails like
    an absent package."""
    shim = directory / f"no_{module}" / module
    shim.mkdir(parents=True)
    (shim / "__init__.py").write_text(f"raise ModuleNotFoundError(\"No module named '{module}'\", name={module!r})\n")
    path = os.pathsep.join(filter(None, [str(shim.parent), os.environ.get("PYTHONPATH")]))
    return {**os.environ, "PYTHONPATH": path}


@pytest.fixture
def without_matplotlib(tmp_path):
    return hiding(tmp_path, "matplotlib")


@pytest.fixture
def without_pinocchio(tmp_path, ros_domain):
    return hiding(tmp_path, "pinocchio")


def run(command, env):
    return subprocess.run(command, capture_output=True, text=True, timeout=240, env=env)


def test_the_shim_really_hides_matplotlib(without_matplotlib):
    result = run([sys.executable, "-c", "import matplotlib"], without_matplotlib)
    assert result.returncode == 1 and MISSING in result.stderr


def test_experiment_with_plots_refuses_before_any_node_starts(tmp_path, without_matplotlib):
    output = tmp_path / "runs"
    result = run([str(BIN / "experiment"), "--law", LAW, "--duration", "0.5", "--output", str(output)],
                 without_matplotlib)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("experiment: error: figures need the Python package "
                                                   "matplotlib"), result.stderr
    assert "--no-plots" in lines[0] and MISSING in lines[0]
    assert "ROS_DOMAIN_ID" not in result.stdout  # printed only once nodes are about to start
    assert not (output / "logs").exists() and not (output / LAW).exists()


def test_experiment_without_plots_runs_and_reports_without_matplotlib(tmp_path, without_matplotlib):
    output = tmp_path / "runs"
    result = run([str(BIN / "experiment"), "--law", LAW, "--duration", "0.5", "--output", str(output),
                  "--no-plots"], without_matplotlib)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Traceback" not in result.stderr and "matplotlib" not in result.stderr
    assert (output / LAW / "metadata.yaml").exists()
    report = json.loads((output / "report.json").read_text())
    assert list(report["runs"]) == [LAW]
    assert not (output / "figures").exists()
    assert "report:" in result.stdout


def test_analyze_plots_refuses_without_matplotlib_and_analyzes_without_plots(tmp_path, without_matplotlib):
    bag = write_synthetic_bag(tmp_path)
    figures = tmp_path / "figures"
    refused = run([str(BIN / "analyze"), str(bag), "--plots", str(figures)], without_matplotlib)
    assert refused.returncode == 2
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("analyze: error: figures need the Python package matplotlib")
    assert "--plots" in lines[0] and refused.stdout == "" and not figures.exists()

    analyzed = run([str(BIN / "analyze"), str(bag), "--json"], without_matplotlib)
    assert analyzed.returncode == 0, analyzed.stderr
    assert json.loads(analyzed.stdout)["joints"] == ["joint1", "joint2"]


def test_the_shim_really_hides_pinocchio(without_pinocchio):
    result = run([sys.executable, "-c", "import pinocchio"], without_pinocchio)
    assert result.returncode == 1 and PINOCCHIO_MISSING in result.stderr


def test_the_paper_arm_runs_on_the_nodes_and_offline_without_pinocchio(tmp_path, without_pinocchio):
    output = tmp_path / "runs"
    result = run([str(BIN / "experiment"), "--law", LAW, "--duration", "0.5", "--output", str(output),
                  "--no-plots"], without_pinocchio)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Traceback" not in result.stderr and "pinocchio" not in result.stderr.lower()
    assert list(json.loads((output / "report.json").read_text())["runs"]) == [LAW]
    offline = run([str(BIN / "simulate"), "--law", LAW, "--duration", "0.5", "--json"], without_pinocchio)
    assert offline.returncode == 0 and json.loads(offline.stdout)["joints"] == ["joint1", "joint2"], offline.stderr


@pytest.mark.parametrize("command", [
    ["simulate", "--robot", "ur5", "--duration", "0.1"],
    ["arm_sim", "--ros-args", "-p", "robot:=ur5"],
    ["controller", "--ros-args", "-p", "robot:=two_link_paper"],
])
def test_a_urdf_robot_without_pinocchio_is_one_line_saying_how_to_install_it(without_pinocchio, command):
    result = run([str(BIN / command[0]), *command[1:]], without_pinocchio)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = [line for line in result.stderr.strip().splitlines() if "[INFO]" not in line]
    assert len(lines) == 1 and lines[0].startswith(f"{command[0]}: error: "), result.stderr
    assert f"a URDF robot needs Pinocchio, which cannot be imported ({PINOCCHIO_MISSING})" in lines[0]
    assert PINOCCHIO_INSTALL in lines[0] and "Traceback" not in result.stderr
