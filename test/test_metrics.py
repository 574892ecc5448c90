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


def test_the_one_pass_kernel_equals_numpys_reductions_and_a_batch_equals_each_run():
    """kernels.run_metrics against the same measures written as numpy reductions along the time
    axis (the code it replaced): the same bits for n >= 2 joints, also with NaN and a transient
    beyond the run; a batch (N, B, n) gives each run's own values."""
    from robust_pid_control.core.metrics import metric_arrays

    rng = np.random.default_rng(4)
    for n, transient in ((2, 0.2), (6, 0.0), (3, 9.0)):
        t = np.cumsum(rng.uniform(1e-4, 1e-3, 700))
        e, de, tau = (rng.normal(0, 3.0, (700, 4, n)) for _ in range(3))
        e[5, 1, 0] = np.nan                            # scenario 1, joint 0: NaN propagates as in numpy
        batch = metric_arrays(t, e, de, tau, transient)
        w = np.append(np.diff(t), t[-1] - t[-2])[:, None]
        late = t >= t[0] + transient
        for b in range(4):
            x, v, u = e[:, b], de[:, b], tau[:, b]
            expected = {
                "rms_error": np.sqrt((x**2 * w).sum(axis=0) / w.sum()),
                "rms_error_after_transient": (np.sqrt((x[late]**2 * w[late]).sum(axis=0) / w[late].sum())
                                              if late.any() else np.full(n, np.nan)),
                "max_error_after_transient": np.abs(x[late]).max(axis=0) if late.any() else np.full(n, np.nan),
                "iae": (np.abs(x) * w).sum(axis=0),
                "rms_velocity_error": np.sqrt((v**2 * w).sum(axis=0) / w.sum()),
                "rms_torque": np.sqrt((u**2 * w).sum(axis=0) / w.sum()),
                "max_torque": np.abs(u).max(axis=0),
                "torque_variation_per_s": np.abs(np.diff(u, axis=0)).sum(axis=0) / (t[-1] - t[0]),
            }
            alone = metric_arrays(t, x, v, u, transient)
            for name in METRIC_NAMES:
                assert np.array_equal(batch[name][b], expected[name], equal_nan=True), (n, b, name)
                assert np.array_equal(alone[name], expected[name], equal_nan=True), (n, b, name)
