"""Per-joint performance measures of a run, from sampled signals (rectangle rule on the samples).

With samples k = 0..N−1 at t_k and spacing Δt_k = t_{k+1} − t_k (the last spacing repeated):
RMS(s) = sqrt(Σ s_k² Δt_k / Σ Δt_k), IAE = Σ |e_k| Δt_k, torque variation per second =
Σ_k |τ_{k+1} − τ_k| / (t_{N−1} − t_0) (total variation, the chattering measure).
"""

import numpy as np

METRIC_NAMES = ("rms_error", "rms_error_after_transient", "max_error_after_transient", "iae",
                "rms_velocity_error", "rms_torque", "max_torque", "torque_variation_per_s")
DEFAULT_TRANSIENT_S = 1.0


def _weights(t):
    dt = np.diff(t)
    return np.append(dt, dt[-1] if dt.size else 1.0)


def _rms(signal, weights):
    return np.sqrt((signal**2 * weights[:, None]).sum(axis=0) / weights.sum())


def tracking_metrics(t, error, velocity_error, torque, transient_s=DEFAULT_TRANSIENT_S):
    """{metric: per-joint list} for time t (N,) s, e (N, n) rad, ė (N, n) rad/s, τ (N, n) N·m.

    "after transient" uses the samples with t >= t_0 + transient_s (all NaN if there are none)."""
    t = np.asarray(t, dtype=float)
    error, velocity_error, torque = (np.asarray(a, dtype=float) for a in (error, velocity_error, torque))
    if t.size == 0:
        raise ValueError("no samples to compute metrics from")
    weights = _weights(t)
    late = t >= t[0] + transient_s
    n = error.shape[1]
    if late.any():
        rms_late = _rms(error[late], weights[late])
        max_late = np.abs(error[late]).max(axis=0)
    else:
        rms_late = max_late = np.full(n, np.nan)
    span = t[-1] - t[0]
    variation = np.abs(np.diff(torque, axis=0)).sum(axis=0) / span if span > 0 else np.full(n, np.nan)
    metrics = {
        "rms_error": _rms(error, weights),
        "rms_error_after_transient": rms_late,
        "max_error_after_transient": max_late,
        "iae": (np.abs(error) * weights[:, None]).sum(axis=0),
        "rms_velocity_error": _rms(velocity_error, weights),
        "rms_torque": _rms(torque, weights),
        "max_torque": np.abs(torque).max(axis=0),
        "torque_variation_per_s": variation,
    }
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
