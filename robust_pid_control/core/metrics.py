"""Per-joint performance measures of a run, from sampled signals (rectangle rule on the samples).

With samples k = 0..N−1 at t_k and spacing Δt_k = t_{k+1} − t_k (the last spacing repeated):
RMS(s) = sqrt(Σ s_k² Δt_k / Σ Δt_k), IAE = Σ |e_k| Δt_k, torque variation per second =
Σ_k |τ_{k+1} − τ_k| / (t_{N−1} − t_0) (total variation, the chattering measure).
"""

import numpy as np

from robust_pid_control.core.kernels.run_metrics import run_metrics

METRIC_NAMES = ("rms_error", "rms_error_after_transient", "max_error_after_transient", "iae",
                "rms_velocity_error", "rms_torque", "max_torque", "torque_variation_per_s")
DEFAULT_TRANSIENT_S = 1.0


def _weights(t):
    dt = np.diff(t)
    return np.append(dt, dt[-1] if dt.size else 1.0)


def metric_arrays(t, error, velocity_error, torque, transient_s=DEFAULT_TRANSIENT_S):
    """{metric: array (..., n)} for time t (N,) s and e, ė, τ (N, ..., n): a scenario axis after
    time gives each scenario's measures as it alone would (``kernels.run_metrics``, one pass; a
    sweep's batch calls it scenario by scenario: contiguous samples stream faster than a strided
    scenario axis).

    "after transient" uses the samples with t >= t_0 + transient_s (all NaN if there are none)."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        raise ValueError("no samples to compute metrics from")
    shape = np.shape(error)
    error, velocity_error, torque = (np.ascontiguousarray(a, dtype=float).reshape(len(t), -1, shape[-1])
                                     for a in (error, velocity_error, torque))
    weights = _weights(t)
    late = t >= t[0] + transient_s
    out = np.empty((len(METRIC_NAMES), *error.shape[1:]))
    run_metrics(weights, late, error, velocity_error, torque, weights.sum(), weights[late].sum() if late.any()
                else np.nan, t[-1] - t[0], out)
    return {name: out[row].reshape(shape[1:]) for row, name in enumerate(METRIC_NAMES)}


def tracking_metrics(t, error, velocity_error, torque, transient_s=DEFAULT_TRANSIENT_S):
    """{metric: per-joint list} for time t (N,) s, e (N, n) rad, ė (N, n) rad/s, τ (N, n) N·m."""
    metrics = metric_arrays(t, error, velocity_error, torque, transient_s)
    return {name: [float(v) for v in metrics[name]] for name in METRIC_NAMES}


def run_summary(law, joint_names, t, error, velocity_error, torque, parameter_estimate_final,
                parameter_true, transient_s=DEFAULT_TRANSIENT_S, extra=None):
    """The JSON object shared by ``simulate --json`` and ``analyze --json``."""
    metrics = tracking_metrics(t, error, velocity_error, torque, transient_s)
    metrics["parameter_estimate_final"] = (None if parameter_estimate_final is None
                                           else [float(v) for v in parameter_estimate_final])
    metrics["parameter_true"] = [float(v) for v in parameter_true]
    # N samples cover N periods: the duration runs to one spacing past the last sample.
    duration = float(t[-1] - t[0] + _weights(t)[-1]) if len(t) > 1 else 0.0
    summary = {"law": law, "joints": list(joint_names), "duration_s": duration,
               "transient_s": float(transient_s), "metrics": metrics}
    if extra:
        summary.update(extra)
    return summary
