"""The first state of a whole run outside arm_sim's safety envelope (``core.envelope``), in one pass.

A sweep judges each finished run as arm_sim would have judged it step by step: state k (k >= 1)
against the reference at t_k, with the torque applied over the period before it. Comparisons are
written as ``not value <= limit``, so a NaN breaks the envelope, as in ``SafetyEnvelope.check``.
"""

from robust_pid_control.core.kernels import njit


@njit
def first_breach(q, qd, q_d, tau, max_tracking_error, max_velocity, effort_limit, max_saturated_ns, period_ns):
    """k of the first state outside the envelope, or −1. q, q̇, q_d, τ (N, n); a limit of 0 is off;
    ``effort_limit`` (n,); the torque counts as pinned where |τ_{k−1}| >= its limit on any joint, and
    breaks the envelope after more than ``max_saturated_ns`` of consecutive pinned periods."""
    samples, n = q.shape
    pinned_since = 0            # the first state of the current run of pinned states
    for k in range(1, samples):
        if max_tracking_error:
            for i in range(n):
                if not abs(q[k, i] - q_d[k, i]) <= max_tracking_error:
                    return k
        if max_velocity:
            for i in range(n):
                if not abs(qd[k, i]) <= max_velocity:
                    return k
        if max_saturated_ns:
            pinned = False
            for i in range(n):
                if abs(tau[k - 1, i]) >= effort_limit[i]:
                    pinned = True
            if not pinned:
                pinned_since = k
            elif (k - pinned_since) * period_ns > max_saturated_ns:
                return k
    return -1
