"""``analyze``'s text above and below the metrics: the settings line shows only the law settings
the run's law reads, and a long P̂ (a URDF robot's 10 per link) is summarised in one line.
Driven as the user does: ``simulate --output`` then ``analyze``, both as subprocesses."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from robust_pid_control.analysis.laws import LAW_SETTINGS, settings_of
from robust_pid_control.analysis.tables import LISTED_ESTIMATES, format_estimate


def _run(module, *argv):
    result = subprocess.run([sys.executable, "-m", f"robust_pid_control.cli.{module}", *map(str, argv)],
                            capture_output=True, text=True, check=False, timeout=300)
    assert result.returncode == 0, result.stderr
    return result.stdout


def _bag(tmp_path, law, *robot):
    _run("simulate", *robot, "--law", law, "--duration", "0.05", "--output", tmp_path)
    return tmp_path / law


def _settings(out):
    line = next(line for line in out.splitlines() if line.startswith("settings: "))
    return {item.split("=", 1)[0] for item in re.split(r", (?=[a-z_]+\.)", line.removeprefix("settings: "))}


@pytest.mark.parametrize(("law", "shown", "hidden"), [
    ("pd_gravity", set(), set(LAW_SETTINGS)),
    ("computed_torque", set(), set(LAW_SETTINGS)),
    ("adaptive_pd_known", {"gamma", "phi", "bound"}, {"ki", "lambda1", "lambda2"}),
    ("robust_adaptive_pid_unknown", {"gamma", "phi", "ki", "lambda1", "lambda2"}, {"bound", "boundary_layer"}),
])
def test_the_settings_line_shows_only_the_settings_the_law_reads(tmp_path, law, shown, hidden):
    settings = _settings(_run("analyze", _bag(tmp_path, law)))
    assert {"controller.law", "controller.kp", "controller.kd"} <= settings
    assert {f"controller.{name}" for name in shown} <= settings
    assert not {f"controller.{name}" for name in hidden} & settings
    assert settings_of(law) >= shown


def test_a_urdf_robots_long_estimate_is_summarised_in_one_line_and_json_keeps_every_entry(tmp_path):
    bag = _bag(tmp_path, "adaptive_pd_known", "--robot", "panda")
    lines = [line for line in _run("analyze", bag).splitlines() if line.startswith("final P̂")]
    summary = json.loads(_run("analyze", bag, "--json"))
    estimate = np.array(summary["metrics"]["parameter_estimate_final"])
    true = np.array(summary["metrics"]["parameter_true"])
    assert estimate.size == 70 and len(lines) == 1
    line, = lines
    assert line.startswith("final P̂ (70 entries): ‖P̂ − P‖ = ")
    relative = float(re.search(r"\(relative ([0-9.e+-]+)\)", line).group(1))
    assert relative == pytest.approx(np.linalg.norm(estimate - true) / np.linalg.norm(true), rel=1e-3)
    worst = int(np.argmax(np.abs(estimate - true)))
    assert f"furthest from P: p{worst + 1} " in line
    assert len(re.findall(r"\(true ", line)) == 3


@pytest.mark.parametrize("size", [3, LISTED_ESTIMATES])
def test_a_short_estimate_lists_every_entry_with_its_true_value(size):
    line = format_estimate(list(range(size)), [0.5] * size)
    assert line == "final P̂: " + ", ".join(f"p{i + 1} {i} (true 0.5)" for i in range(size))


def test_the_experiment_reports_settings_show_only_the_laws_own_settings(tmp_path):
    from robust_pid_control.analysis.report import write_report

    bags = {law: _bag(tmp_path / law, law) for law in ("pd_gravity", "robust_adaptive_pid_known")}
    lines = write_report(bags, tmp_path / "report", plots=False).markdown_path.read_text().splitlines()
    pd_line = next(line for line in lines if line.startswith("- `pd_gravity`"))
    pid_line = next(line for line in lines if line.startswith("- `robust_adaptive_pid_known`"))
    assert "controller.kp=" in pd_line and not any(f"controller.{name}=" in pd_line for name in LAW_SETTINGS)
    assert all(f"controller.{name}=" in pid_line for name in ("gamma", "phi", "bound"))
