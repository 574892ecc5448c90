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


def _floats(a):
    return a.tolist() if isinstance(a, np.ndarray) else [float(v) for v in a]


def clamp_effort(tau, effort_limit):
    """τ clipped to ±effort_limit (N·m, per joint); τ itself when no entry exceeds its limit."""
    if all(map(_within, tau.tolist(), effort_limit.tolist())):
        return tau
    return np.minimum(np.maximum(tau, -effort_limit), effort_limit)


def _within(value, limit):
    return -limit <= value <= limit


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
        # The 2-DOF closed form (TwoLinkPlanarArm.acceleration) runs RK4 on Python floats.
        self._two_link = model.n_joints == 2 and callable(getattr(model, "acceleration", None))
        self._disturbance_cache, self._stage_plan = (None, None), (None, None)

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

    def _stage_times(self, t_ns, period_ns):
        """[(t0 ns, h s, t0 + h/2 ns, t0 + h ns)] of the RK4 sub-steps of one period."""
        plan = self._stage_plan
        if plan[0] != (period_ns, self.substeps):     # offsets depend on these only: computed once
            h_ns = period_ns // self.substeps
            offsets = []
            for i in range(self.substeps):
                h = (h_ns if i < self.substeps - 1 else period_ns - (self.substeps - 1) * h_ns) * 1e-9
                offsets.append((i * h_ns, h, i * h_ns + round(h * NS_PER_S / 2), i * h_ns + round(h * NS_PER_S)))
            plan = self._stage_plan = ((period_ns, self.substeps), offsets)
        return [(t_ns + t0, h, t_ns + t_half, t_ns + t_end) for t0, h, t_half, t_end in plan[1]]

    def _disturbance_evaluator(self):
        """``evaluate(t, e, ė)`` of the disturbance on floats (array call wrapped if it has none)."""
        disturbance = self.disturbance
        cached = self._disturbance_cache
        if cached[0] is disturbance:
            return cached[1]
        evaluate = getattr(disturbance, "evaluate", None)
        if evaluate is None:
            def evaluate(t, e, de):
                arrays = (None, None) if e is None else (np.array(e), np.array(de))
                return np.asarray(disturbance(t, *arrays)).tolist()
        self._disturbance_cache = (disturbance, evaluate)
        return evaluate

    def _step_two_link(self, t_ns, period_ns, q, qd, tau):
        """``step`` for a 2-DOF model with a float closed form: the same RK4 on scalars."""
        acceleration, evaluate, trajectory = self.model.acceleration, self._disturbance_evaluator(), self.trajectory
        if trajectory is not None and not getattr(self.disturbance, "uses_errors", True):
            trajectory = None       # u(t) alone: no need to sample the reference
        tau1, tau2 = _floats(tau)
        (q1, q2), (v1, v2) = _floats(q), _floats(qd)

        sample = getattr(trajectory, "sample_floats_ns", None)

        def reference(t):
            """(q_d1, q_d2, q̇_d1, q̇_d2) at stage time t ns, or None without a trajectory."""
            if trajectory is None:
                return None
            q_d, qd_d, _ = sample(t) if sample is not None else (a.tolist() for a in trajectory.sample_ns(t))
            return (*q_d, *qd_d)

        def slope(t, r, q1, q2, v1, v2):
            """q̈ of eq. (1) at stage time t ns with τ held and u(t, e, ė), r the reference at t."""
            if r is None:
                u1, u2 = evaluate(t * 1e-9, None, None)
            else:
                u1, u2 = evaluate(t * 1e-9, (q1 - r[0], q2 - r[1]), (v1 - r[2], v2 - r[3]))
            return acceleration(q1, q2, v1, v2, tau1 - u1, tau2 - u2)

        for t0, h, t_half, t_end in self._stage_times(t_ns, period_ns):
            half = 0.5 * h
            r0, r_half, r_end = reference(t0), reference(t_half), reference(t_end)
            # dq/dt = q̇, so the position stages are the velocity stages of the previous slope.
            a1, b1 = slope(t0, r0, q1, q2, v1, v2)
            v21, v22 = v1 + half * a1, v2 + half * b1
            a2, b2 = slope(t_half, r_half, q1 + half * v1, q2 + half * v2, v21, v22)
            v31, v32 = v1 + half * a2, v2 + half * b2
            a3, b3 = slope(t_half, r_half, q1 + half * v21, q2 + half * v22, v31, v32)
            v41, v42 = v1 + h * a3, v2 + h * b3
            a4, b4 = slope(t_end, r_end, q1 + h * v31, q2 + h * v32, v41, v42)
            sixth = h / 6.0
            q1, q2 = q1 + sixth * (v1 + 2.0 * (v21 + v31) + v41), q2 + sixth * (v2 + 2.0 * (v22 + v32) + v42)
            v1, v2 = v1 + sixth * (a1 + 2.0 * (a2 + a3) + a4), v2 + sixth * (b1 + 2.0 * (b2 + b3) + b4)
        q, qd = np.array((q1, q2)), np.array((v1, v2))
        limit = self.state_limit
        # Written so that NaN fails the comparison too.
        if not (abs(q1) < limit and abs(q2) < limit and abs(v1) < limit and abs(v2) < limit):
            self.check_state(t_ns + period_ns, q, qd)
        return q, qd

    def step(self, t_ns, period_ns, q, qd, tau):
        """State at t + period from state (q, q̇) at ``t_ns`` with applied torque τ held."""
        if self._two_link:
            try:
                return self._step_two_link(t_ns, period_ns, q, qd, tau)
            except (ValueError, OverflowError):     # math.cos(inf): report it like any divergence
                self.check_state(t_ns + period_ns, np.full(2, np.nan), np.full(2, np.nan))
        return self.step_generic(t_ns, period_ns, q, qd, tau)

    def step_generic(self, t_ns, period_ns, q, qd, tau):
        """``step`` in n-DOF array form (the 2-DOF float path is checked against it)."""
        q, qd, tau = (np.asarray(a, dtype=float) for a in (q, qd, tau))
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
        try:
            tau = self.law.update(q, qd, reference, dt_ns * 1e-9)
        except (ValueError, OverflowError):     # math.cos(inf) in a float fast path
            tau = np.full(len(q), np.nan)
        if not all(map(math.isfinite, tau.tolist())):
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
    rows = {name: [] for name in ("q", "qd", "q_d", "qd_d", "qdd_d", "tau", "internals")}
    q_rows, qd_rows, tau_rows, internals_rows = rows["q"], rows["qd"], rows["tau"], rows["internals"]
    q_d_rows, qd_d_rows, qdd_d_rows = rows["q_d"], rows["qd_d"], rows["qdd_d"]
    t_ns = np.arange(steps, dtype=np.int64) * period_ns
    q, qd = np.asarray(q0, dtype=float), np.asarray(qd0, dtype=float)
    for k in range(steps):
        t = k * period_ns
        tau = plant.applied_torque(controller.command(t, q, qd))
        q_d, qd_d, qdd_d = controller.last_reference
        snapshot = law._snapshot
        q_rows.append(q), qd_rows.append(qd), tau_rows.append(tau), internals_rows.append(snapshot)
        q_d_rows.append(q_d), qd_d_rows.append(qd_d), qdd_d_rows.append(qdd_d)
        if on_step is not None:
            on_step(k, t, q, qd, tau, snapshot)
        q, qd = plant.step(t, period_ns, q, qd, tau)
    # Rows were kept by reference: every array above is a fresh one per step (never mutated).
    arrays = {name: np.array(values, dtype=float).reshape(steps, -1) if values else
              np.empty((0, len(law.labels) if name == "internals" else n)) for name, values in rows.items()}
    return SimulationLog(law=law.name, joint_names=list(joint_names), t_ns=t_ns, labels=list(law.labels),
                         parameter_true=plant.model.parameters(), final_q=q, final_qd=qd, **arrays)


def period_ns_from_seconds(period_s):
    """Control period in integer ns; rejects periods that are not a whole number of ns."""
    period_ns = round(period_s * NS_PER_S)
    if not (math.isfinite(period_s) and period_ns > 0) or abs(period_ns - period_s * NS_PER_S) > 1e-3:
        raise ValueError(f"control_period = {period_s!r}: must be > 0 s and a whole number of ns")
    return period_ns
