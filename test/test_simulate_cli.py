"""The ``simulate`` command: the paper's four laws, the documented --json shape, errors as one
line without a traceback, and the 1 kHz sampling warning."""

import json
import subprocess
import sys

import pytest

from robust_pid_control.core.laws import PAPER_LAWS
from robust_pid_control.core.offline import experiment_parameters

METRICS = {"rms_error", "rms_error_after_transient", "max_error_after_transient", "iae", "rms_velocity_error",
           "rms_torque", "max_torque", "torque_variation_per_s", "parameter_estimate_final", "parameter_true"}


def simulate(*args):
    return subprocess.run([sys.executable, "-m", "robust_pid_control.cli.simulate", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("law", PAPER_LAWS)
def test_json_has_exactly_the_documented_shape(law):
    result = simulate("--law", law, "--duration", "2", "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    optional = {"final_estimates"} if "unknown" in law else set()
    assert set(summary) == {"law", "joints", "duration_s", "transient_s", "metrics"} | optional
    assert summary["law"] == law and summary["joints"] == ["joint1", "joint2"]
    assert summary["duration_s"] == pytest.approx(2.0) and summary["transient_s"] == 1.0
    assert set(summary["metrics"]) == METRICS
    assert all(len(summary["metrics"][name]) == 2 for name in METRICS - {"parameter_estimate_final",
                                                                          "parameter_true"})
    assert len(summary["metrics"]["parameter_estimate_final"]) == 3
    assert summary["metrics"]["parameter_true"] == pytest.approx([1.0, 0.32, 0.4])
    assert max(summary["metrics"]["max_error_after_transient"]) < 0.1
    if optional:
        assert set(summary["final_estimates"]) == {"b_hat", "epsilon"}
    assert "warning" not in result.stderr


@pytest.mark.parametrize("args, message", [
    (["--duration", "-1"], "--duration -1.0: must be > 0 s"),
    (["--config", "/nonexistent/params.yaml"], "cannot read parameter file"),
    (["--control-rate", "0"], "control rate = 0.0: must be > 0 Hz"),
])
def test_bad_input_exits_nonzero_with_one_line_and_no_traceback(args, message):
    result = simulate(*args)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("simulate: error: ") and message in lines[0]
    assert "Traceback" not in result.stderr


def test_unknown_law_is_a_usage_error():
    result = simulate("--law", "pid")
    assert result.returncode == 2 and "invalid choice: 'pid'" in result.stderr and "Traceback" not in result.stderr


def test_1kHz_prints_the_sampling_warning_and_the_saturated_loop_fails_as_arm_sim_would():
    """With the default 2000 N·m limit the 1 kHz loop does not blow up: it saturates into a limit
    cycle, which arm_sim's safety envelope (max_saturated_time) stops — offline too, exit 1."""
    result = simulate("--duration", "2", "--control-rate", "1000")
    assert "simulate: warning: control rate 1000 Hz is too low" in result.stderr
    assert result.returncode == 1, result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("simulate: error: safety envelope broken at sim time ") and "max_saturated_time" in last


def test_1kHz_with_the_envelope_off_rides_the_effort_limit(tmp_path):
    """Measured over 2 s: RMS torque ≈ 1850 N·m, late errors 0.3–0.7 rad."""
    config = tmp_path / "envelope_off.yaml"
    config.write_text("arm_sim:\n  ros__parameters:\n    max_saturated_time: 0.0\n    max_tracking_error: 0.0\n")
    result = simulate("--duration", "2", "--control-rate", "1000", "--json", "--config", str(config))
    assert "predicted to diverge" in result.stderr
    assert result.returncode == 0, result.stderr
    metrics = json.loads(result.stdout)["metrics"]
    assert metrics["max_torque"] == [2000.0, 2000.0]
    assert min(metrics["rms_torque"]) > 1000.0 and min(metrics["rms_error_after_transient"]) > 0.1


def test_1kHz_with_a_huge_effort_limit_diverges_and_fails_cleanly(tmp_path):
    config = tmp_path / "huge_limit.yaml"
    config.write_text("/**:\n  ros__parameters:\n    effort_limit: [1.0e+12, 1.0e+12]\n"
                      "    max_velocity: 0.0\n    max_tracking_error: 0.0\n")
    result = simulate("--duration", "1", "--control-rate", "1000", "--config", str(config))
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("simulate: error: the arm's state diverged at t = 0.")


def test_a_control_rate_that_is_not_a_whole_number_of_ns_runs_at_the_nearest_period():
    parameters = experiment_parameters(control_rate_hz=1500.0)
    assert parameters["arm_sim"]["control_period"] == parameters["controller"]["control_period"] == 666_667e-9


@pytest.mark.parametrize("command", ["simulate", "analyze", "experiment"])
def test_help_is_plain_text_without_rest_backticks(command):
    result = subprocess.run([sys.executable, "-m", f"robust_pid_control.cli.{command}", "--help"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and f"usage: {command}" in result.stdout
    assert "`" not in result.stdout, result.stdout
