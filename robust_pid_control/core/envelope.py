"""The safety envelope of a run: the limits beyond which the arm is not being controlled any
more, whatever the law says — a tracking error beyond ``max_tracking_error``, a joint faster than
``max_velocity``, or the applied torque pinned at the effort limit for longer than
``max_saturated_time``. Each limit is off when 0.

The paper's four laws at 2 kHz stay far inside the defaults (``core.config``): |e| ≤ 0.7 rad
(the initial error), |q̇| ≤ 3.6 rad/s and no saturated period at all over the 10 s experiment,
while a loop that answers one period late diverges within half a second (NOTES.md, "Sampling
matters") to errors of several rad with the torque at ±effort_limit.
"""

import math
from dataclasses import dataclass

import numpy as np

from robust_pid_control.core.kernels.envelope_scan import first_breach


@dataclass
class SafetyEnvelope:
    """Checked on every state (q, q̇ at t_k, with the torque applied over [t_{k−1}, t_k])."""

    max_tracking_error: float     # rad, any joint; 0 = off
    max_velocity: float           # rad/s, any joint; 0 = off
    max_saturated_ns: int         # ns of consecutive periods with a joint at its limit; 0 = off
    effort_limit: tuple           # N·m per joint
    joint_names: tuple
    saturated_ns: int = 0         # how long a joint has been at its limit, up to now

    def check(self, t_ns, period_ns, q, qd, applied, q_d=None):
        """None while inside the envelope, else one line saying which limit broke, where and when.
        ``q_d``: the reference position at t_ns (None: no reference, the error is not checked)."""
        names = self.joint_names
        if self.max_tracking_error and q_d is not None:
            for name, position, wanted in zip(names, q, q_d, strict=True):
                error = abs(position - wanted)
                if not error <= self.max_tracking_error:        # NaN breaks it too
                    return self._broken(t_ns, f"tracking error |q − q_d| of {name} = {error:.4g} rad",
                                        f"max_tracking_error = {self.max_tracking_error:g} rad")
        if self.max_velocity:
            for name, velocity in zip(names, qd, strict=True):
                if not abs(velocity) <= self.max_velocity:
                    return self._broken(t_ns, f"|q̇| of {name} = {abs(velocity):.4g} rad/s",
                                        f"max_velocity = {self.max_velocity:g} rad/s")
        if self.max_saturated_ns:
            pinned = [name for name, tau, limit in zip(names, applied, self.effort_limit, strict=True)
                      if abs(tau) >= limit]
            self.saturated_ns = self.saturated_ns + period_ns if pinned else 0
            if self.saturated_ns > self.max_saturated_ns:
                return self._broken(t_ns, f"the torque of {', '.join(pinned)} has been at effort_limit for "
                                    f"{self.saturated_ns * 1e-9:.4g} s",
                                    f"max_saturated_time = {self.max_saturated_ns * 1e-9:g} s")
        return None

    def first_breach(self, period_ns, q, qd, q_d, tau):
        """k of the first state k >= 1 of a whole run that ``check`` would stop, or None: state k =
        (q, q̇)[k] against q_d[k] with tau[k − 1] applied before it, arrays (N, n), from a fresh
        envelope (nothing pinned before state 1; ``kernels.envelope_scan``, one pass)."""
        effort_limit = np.asarray(self.effort_limit, dtype=float)
        if self.max_saturated_ns and effort_limit.shape != (q.shape[1],):
            raise ValueError(f"effort_limit = {effort_limit.tolist()}: the saturation check needs one per joint "
                             f"({q.shape[1]})")
        k = first_breach(q, qd, q_d, tau, float(self.max_tracking_error), float(self.max_velocity), effort_limit,
                         int(self.max_saturated_ns), int(period_ns))
        return None if k < 0 else k

    @staticmethod
    def _broken(t_ns, what, limit):
        return (f"safety envelope broken at sim time {t_ns * 1e-9:.4f} s: {what} > {limit}; "
                "the arm is not under control — stopping the run")


def envelope_from(max_tracking_error, max_velocity, max_saturated_time, effort_limit, joint_names):
    """A ``SafetyEnvelope`` from parameter values (ValueError naming a negative or non-finite one)."""
    values = {"max_tracking_error": max_tracking_error, "max_velocity": max_velocity,
              "max_saturated_time": max_saturated_time}
    for name, value in values.items():
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} = {value!r}: must be >= 0 (0 = off)")
    return SafetyEnvelope(float(max_tracking_error), float(max_velocity), round(max_saturated_time * 1e9),
                          tuple(effort_limit), tuple(joint_names))
