"""Metrics against closed forms on synthetic signals (rectangle rule on 10 kHz samples)."""

import math

import numpy as np
import pytest

from robust_pid_control.core.metrics import METRIC_NAMES, run_summary, tracking_metrics

pytestmark = pytest.mark.core

A, OMEGA = 0.2, 2 * math.pi          # e = A sin ωt over whole periods
T = np.arange(0, 100_000) * 1e-4     # 10 s at 10 kHz


def signals():
    e = np.column_stack([A * np.sin(OMEGA * T), np.full(T.size, -0.05)])
    de = np.column_stack([A * OMEGA * np.cos(OMEGA * T), np.zeros(T.size)])
    tau = np.column_stack([3.0 * np.sin(OMEGA * T), np.where(T < 5.0, 1.0, -1.0)])
    return e, de, tau


def test_every_metric_equals_its_closed_form():
    """Over whole periods the rectangle rule is exact for sin² (error < 1e-12); the total
    variation of 3 sin ωt over 10 periods is 4·3·10 (discretization 1e-6 relative)."""
    e, de, tau = signals()
    m = tracking_metrics(T, e, de, tau, transient_s=1.0)
    assert set(m) == set(METRIC_NAMES)
    assert m["rms_error"] == pytest.approx([A / math.sqrt(2), 0.05], rel=1e-12)
    assert m["rms_error_after_transient"] == pytest.approx([A / math.sqrt(2), 0.05], rel=1e-9)
    assert m["max_error_after_transient"] == pytest.approx([A, 0.05], rel=1e-6)
    assert m["iae"] == pytest.approx([2 * A / math.pi * 10, 0.5], rel=1e-6)        # ∫₀¹⁰ |A sin 2πt| dt = 10 · 2A/π
    assert m["rms_velocity_error"] == pytest.approx([A * OMEGA / math.sqrt(2), 0.0], rel=1e-12, abs=1e-15)
    assert m["rms_torque"] == pytest.approx([3 / math.sqrt(2), 1.0], rel=1e-12)
    assert m["max_torque"] == pytest.approx([3.0, 1.0], rel=1e-6)
    span = T[-1] - T[0]
    # 3 sin ωt sampled at its peaks: 10 periods of variation 12, less the unfinished last sample.
    variation = 4 * 3.0 * 10 - 3.0 * math.sin(OMEGA * 1e-4)
    assert m["torque_variation_per_s"] == pytest.approx([variation / span, 2.0 / span], rel=1e-9)


def test_after_transient_excludes_the_start():
    e = np.column_stack([np.where(T < 1.0, 10.0, 0.1)] * 2)
    m = tracking_metrics(T, e, e, e, transient_s=1.0)
    assert m["max_error_after_transient"] == pytest.approx([0.1, 0.1])
    assert m["rms_error"][0] == pytest.approx(math.sqrt((100 * 1 + 0.01 * 9) / 10), rel=1e-9)
    assert all(math.isnan(v) for v in tracking_metrics(T, e, e, e, transient_s=20.0)["rms_error_after_transient"])


def test_summary_shape_and_duration():
    e, de, tau = signals()
    s = run_summary("law", ["a", "b"], T, e, de, tau, [1.0, 2.0], [1.0, 2.5], 1.0)
    assert s["duration_s"] == pytest.approx(10.0) and s["joints"] == ["a", "b"]
    assert s["metrics"]["parameter_estimate_final"] == [1.0, 2.0] and s["metrics"]["parameter_true"] == [1.0, 2.5]
    with pytest.raises(ValueError, match="no samples"):
        tracking_metrics([], np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)))
