"""The per-joint measures of ``core.metrics`` in one pass over the samples, for B runs at once.

Each sum runs over the samples k = 0..N−1 in order, so a run's measures have the same bits alone
(B = 1: ``simulate``, ``analyze``) and in a sweep's batch. It is the order of numpy's reduction
along the time axis of an (N, n ≥ 2) array, which the code before this kernel ran: the same bits
for every arm with two joints or more (one joint: numpy summed pairwise, ~1e-15 relative apart).
The sums of the weights (pairwise in numpy) come from the caller.
"""

import numpy as np

from robust_pid_control.core.kernels import njit

# Rows of ``out``, in core.metrics.METRIC_NAMES's order.
RMS_E, RMS_E_LATE, MAX_E_LATE, IAE, RMS_DE, RMS_TAU, MAX_TAU, TAU_VARIATION = range(8)


@njit
def _nan_max(current, value):
    """max that keeps a NaN, as numpy's ``max`` does (law_terms' ``_larger`` is Python's max)."""
    return value if value > current or value != value else current


@njit
def run_metrics(weights, late, error, velocity_error, torque, weight_sum, late_weight_sum, span, out):
    """``out`` (8, B, n) from e, ė, τ (N, B, n), the rectangle weights Δt_k (N,), the samples after
    the transient ``late`` (N,) bool, Σ Δt_k, Σ_late Δt_k (NaN: no sample is late) and t_{N−1} − t_0
    (≤ 0: no variation)."""
    samples, size, n = error.shape
    any_late = late_weight_sum == late_weight_sum
    for b in range(size):
        for i in range(n):
            squares = late_squares = absolute = velocity_squares = torque_squares = variation = 0.0
            late_max = torque_max = -np.inf
            for k in range(samples):
                w, e, tau = weights[k], error[k, b, i], torque[k, b, i]
                squares += e * e * w
                absolute += abs(e) * w
                velocity_squares += velocity_error[k, b, i] * velocity_error[k, b, i] * w
                torque_squares += tau * tau * w
                torque_max = _nan_max(torque_max, abs(tau))
                if late[k]:
                    late_squares += e * e * w
                    late_max = _nan_max(late_max, abs(e))
                if k:
                    variation += abs(tau - torque[k - 1, b, i])
            out[RMS_E, b, i] = np.sqrt(squares / weight_sum)
            out[RMS_E_LATE, b, i] = np.sqrt(late_squares / late_weight_sum) if any_late else np.nan
            out[MAX_E_LATE, b, i] = late_max if any_late else np.nan
            out[IAE, b, i] = absolute
            out[RMS_DE, b, i] = np.sqrt(velocity_squares / weight_sum)
            out[RMS_TAU, b, i] = np.sqrt(torque_squares / weight_sum)
            out[MAX_TAU, b, i] = torque_max
            out[TAU_VARIATION, b, i] = variation / span if span > 0 else np.nan

