"""matplotlib is needed for figures only: without it ``experiment --no-plots`` and ``analyze``
(without --plots) work fully, and asking for figures is refused up front — before any node
starts or any bag is read — with one line naming the package. matplotlib is made unimportable
in the child processes by a shadowing package on PYTHONPATH that raises ModuleNotFoundError
exactly as a missing install does."""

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


@pytest.fixture
def without_matplotlib(tmp_path):
    """An environment in which ``import matplotlib`` fails like an absent package."""
    shim = tmp_path / "no_matplotlib" / "matplotlib"
    shim.mkdir(parents=True)
    (shim / "__init__.py").write_text(f"raise ModuleNotFoundError({MISSING!r}, name='matplotlib')\n")
    path = os.pathsep.join(filter(None, [str(shim.parent), os.environ.get("PYTHONPATH")]))
    return {**os.environ, "PYTHONPATH": path}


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
