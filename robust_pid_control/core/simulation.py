"""The shared stepping code — used unchanged by the offline simulator and by the nodes — and
the offline closed loop.

Time is kept in integer nanoseconds (the time base of ROS stamps): sample k is at k·T.
``ArmPlant.step`` integrates eq. (1) over one control period with τ held (zero-order hold) by
RK4 sub-steps; ``ControllerStep.command`` samples the reference and the law. A lockstep ROS
run calls exactly these with exactly these numbers, so it reproduces the offline run to the bit.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from robust_pid_control.core.reference import NS_PER_S


class DivergenceError(RuntimeError):
    """The simulated state left any sensible range (non-finite or beyond ``state_limit``)."""


def clamp_effort(tau, effort_limit):
    """τ clipped to ±effort_limit (N·m, per joint)."""
    return np.minimum(np.maximum(tau, -effort_limit), effort_limit)


class ArmPlant:
    """Eq. (1) with disturbance u, integrated by RK4 with ``substeps`` sub-steps per period.

    ``trajectory`` (a ``SampledTrajectory``) is needed only for error-dependent disturbances:
    u(t, e, ė) is evaluated at every RK4 stage with the reference sampled at the stage time."""

    def __init__(self, model, disturbance, trajectory=None, substeps=1, effort_limit=None,
                 state_limit=1e6):
        if int(substeps) < 1:
            raise ValueError(f"rk4_substeps = {substeps!r}: must be an integer >= 1")
        self.model, self.disturbance, self.trajectory = model, disturbance, trajectory
        self.substeps = int(substeps)
        self.effort_limit = None if effort_limit is None else np.asarray(effort_limit, dtype=float)
        self.state_limit = state_limit

    def applied_torque(self, tau):
        """The torque the actuators deliver for command τ (saturated at the effort limit)."""
        return tau if self.effort_limit is None else clamp_effort(tau, self.effort_limit)

    def _acceleration(self, t_ns, q, qd, tau):
        """q̈ of eq. (1) at (t, q, q̇) with τ held."""
        if self.trajectory is not None:
            q_d, qd_d, _ = self.trajectory.sample_ns(t_ns)
            u = self.disturbance(t_ns * 1e-9, q - q_d, qd - qd_d)
        else:
            u = self.disturbance(t_ns * 1e-9, None, None)
        return self.model.forward_dynamics(q, qd, tau - u)

    def step(self, t_ns, period_ns, q, qd, tau):
        """State at t + period from state (q, q̇) at ``t_ns`` with applied torque τ held."""
        h_ns = period_ns // self.substeps
        for i in range(self.substeps):
            t0 = t_ns + i * h_ns
            h = (h_ns if i < self.substeps - 1 else period_ns - (self.substeps - 1) * h_ns) * 1e-9
            half_ns = t0 + round(h * NS_PER_S / 2)
            half = 0.5 * h
            # dq/dt = q̇, so the position stages are the velocity stages of the previous slope.
            k1v = self._acceleration(t0, q, qd, tau)
            v2 = qd + half * k1v
            k2v = self._acceleration(half_ns, q + half * qd, v2, tau)
            v3 = qd + half * k2v
            k3v = self._acceleration(half_ns, q + half * v2, v3, tau)
            v4 = qd + h * k3v
            k4v = self._acceleration(t0 + round(h * NS_PER_S), q + h * v3, v4, tau)
            q = q + (h / 6.0) * (qd + 2.0 * (v2 + v3) + v4)
            qd = qd + (h / 6.0) * (k1v + 2.0 * (k2v + k3v) + k4v)
        self.check_state(t_ns + period_ns, q, qd)
        return q, qd

    def check_state(self, t_ns, q, qd):
        # One reduction: NaN fails the comparison, so non-finite states are caught too.
        if not max(np.abs(q).max(), np.abs(qd).max()) < self.state_limit:
            raise DivergenceError(
                f"the arm's state diverged at t = {t_ns * 1e-9:.4f} s (q = {q.tolist()}, "
                f"q̇ = {qd.tolist()}): the loop is unstable — raise the control rate or lower the gains")


class ControllerStep:
    """One control period: sample the reference at the state's time, run the law, saturate.

    The law integrates its internal state over dt = the time since the previous state
    (the control period for the first state), so lockstep and offline runs agree exactly."""

    def __init__(self, law, trajectory, effort_limit=None, default_period_ns=500_000):
        self.law, self.trajectory = law, trajectory
        self.effort_limit = None if effort_limit is None else np.asarray(effort_limit, dtype=float)
        self.default_period_ns = int(default_period_ns)
        self.last_t_ns = None
        self.last_reference = None

    def reset(self):
        self.law.reset()
        self.last_t_ns = None

    def command(self, t_ns, q, qd):
        """τ for the state (q, q̇) at ``t_ns`` (ns since the trajectory's start)."""
        dt_ns = self.default_period_ns if self.last_t_ns is None else t_ns - self.last_t_ns
        self.last_t_ns = t_ns
        reference = self.last_reference = self.trajectory.sample_ns(t_ns)
        tau = self.law.update(q, qd, reference, dt_ns * 1e-9)
        if not np.all(np.isfinite(tau)):
            raise DivergenceError(f"law {self.law.name} produced a non-finite torque at t = {t_ns * 1e-9:.4f} s")
        return tau if self.effort_limit is None else clamp_effort(tau, self.effort_limit)


@dataclass
class SimulationLog:
    """Per-step record of a closed-loop run (k = 0..N−1 for the N control periods).

    t_ns (N,), q, qd, q_d, qd_d, qdd_d (N, n) at the sample, tau (N, n) applied N·m,
    internals (N, len(labels)) the law's snapshot; final_q, final_qd the state at N·T."""

    law: str
    joint_names: list
    t_ns: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    qdd_d: np.ndarray
    tau: np.ndarray
    internals: np.ndarray
    labels: list
    parameter_true: np.ndarray
    final_q: np.ndarray = field(default=None)
    final_qd: np.ndarray = field(default=None)

    @property
    def t(self):
        return self.t_ns * 1e-9


def simulate_loop(plant, controller, q0, qd0, period_ns, duration_ns, joint_names, on_step=None):
    """Run the closed loop for ``duration_ns`` (whole periods) from (q0, q̇0); a ``SimulationLog``.

    Per step k: τ_k = controller(t_k, q_k, q̇_k); applied = plant.applied_torque(τ_k);
    (q, q̇)_{k+1} = plant.step(...). ``on_step(k, t_ns, q, qd, applied, snapshot)`` observes."""
    steps = int(duration_ns // period_ns)
    n = plant.model.n_joints
    law = controller.law
    log_arrays = {name: np.empty((steps, n)) for name in ("q", "qd", "q_d", "qd_d", "qdd_d", "tau")}
    internals = np.empty((steps, len(law.labels)))
    t_ns = np.arange(steps, dtype=np.int64) * period_ns
    q, qd = np.asarray(q0, dtype=float), np.asarray(qd0, dtype=float)
    for k in range(steps):
        t = k * period_ns
        tau = plant.applied_torque(controller.command(t, q, qd))
        reference = controller.last_reference
        log_arrays["q"][k], log_arrays["qd"][k], log_arrays["tau"][k] = q, qd, tau
        log_arrays["q_d"][k], log_arrays["qd_d"][k], log_arrays["qdd_d"][k] = reference
        internals[k] = law._snapshot
        if on_step is not None:
            on_step(k, t, q, qd, tau, law._snapshot)
        q, qd = plant.step(t, period_ns, q, qd, tau)
    return SimulationLog(law=law.name, joint_names=list(joint_names), t_ns=t_ns, internals=internals,
                         labels=list(law.labels), parameter_true=plant.model.parameters(),
                         final_q=q, final_qd=qd, **log_arrays)


def period_ns_from_seconds(period_s):
    """Control period in integer ns; rejects periods that are not a whole number of ns."""
    period_ns = round(period_s * NS_PER_S)
    if not (math.isfinite(period_s) and period_ns > 0) or abs(period_ns - period_s * NS_PER_S) > 1e-3:
        raise ValueError(f"control_period = {period_s!r}: must be > 0 s and a whole number of ns")
    return period_ns
