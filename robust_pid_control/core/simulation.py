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

from robust_pid_control.core.base_parameters import estimate_coordinates
from robust_pid_control.core.batch import DisturbanceBatch, model_batch, rk4_step
from robust_pid_control.core.delay import CommandPipeline
from robust_pid_control.core.reference import NS_PER_S


class DivergenceError(RuntimeError):
    """The simulated state left any sensible range (non-finite or beyond ``state_limit``);
    ``t_s`` is the sim time (s) at which it was found."""

    def __init__(self, message, t_s=None):
        super().__init__(message)
        self.t_s = t_s


def _floats(a):
    return a.tolist() if isinstance(a, np.ndarray) else [float(v) for v in a]


def clamp_effort(tau, effort_limit):
    """τ clipped to ±effort_limit (N·m, per joint); τ itself when no entry exceeds its limit."""
    if all(map(_within, tau.tolist(), effort_limit.tolist())):
        return tau
    return np.minimum(np.maximum(tau, -effort_limit), effort_limit)


def _within(value, limit):
    return -limit <= value <= limit


class _EffortLimit:
    """``clamp_effort`` against a limit array that may be replaced at run time (the controller
    node sets ``effort_limit``): its float list is kept until the array changes."""

    __slots__ = ("array", "pair", "values")

    def __init__(self):
        self.array = self.values = self.pair = None

    def clamp(self, tau, effort_limit, tau_values=None):
        """``clamp_effort(tau, effort_limit)``; ``tau_values``: ``tau.tolist()`` if the caller has it."""
        if self.array is not effort_limit:
            self.array, self.values = effort_limit, effort_limit.tolist()
            values = self.values
            # (−l1, l1, −l2, l2) for two joints: the bounds _within compares against.
            self.pair = (-values[0], values[0], -values[1], values[1]) if len(values) == 2 else None
        values = tau.tolist() if tau_values is None else tau_values
        bounds = self.pair
        if bounds is not None and len(values) == 2:
            low1, high1, low2, high2 = bounds
            value1, value2 = values
            if low1 <= value1 <= high1 and low2 <= value2 <= high2:     # NaN fails, as below
                return tau
            return np.minimum(np.maximum(tau, -effort_limit), effort_limit)
        for value, limit in zip(values, self.values, strict=False):    # as map(_within, ...)
            if not -limit <= value <= limit:        # NaN included, as in clamp_effort
                return np.minimum(np.maximum(tau, -effort_limit), effort_limit)
        return tau


class ArmPlant:
    """Eq. (1) with disturbance u, integrated by RK4 with ``substeps`` sub-steps per period.

    ``command_delay_periods`` D: the plant applies the answer to state k at tick k + D (the
    commands in flight of its interface, ``delay.CommandPipeline``; the loop's business).
    ``trajectory`` (a ``SampledTrajectory``) is needed only for error-dependent disturbances:
    u(t, e, ė) is evaluated at every RK4 stage with the reference sampled at the stage time.

    ``engine``: another physics engine for the step (``mujoco_plant.MujocoEngine``: ``engine.step(t_ns,
    period_ns, q, q̇, τ, disturbance_at, substeps)``); None = eq. (1) of ``model`` by this RK4. ``model``
    stays what the loop reports (joints, true parameters)."""

    def __init__(self, model, disturbance, trajectory=None, substeps=1, effort_limit=None,
                 state_limit=1e6, sensor_noise=None, command_delay_periods=0, engine=None):
        if int(substeps) < 1:
            raise ValueError(f"rk4_substeps = {substeps!r}: must be an integer >= 1")
        self.model, self.disturbance, self.trajectory = model, disturbance, trajectory
        self.substeps = int(substeps)
        self.effort_limit = None if effort_limit is None else np.asarray(effort_limit, dtype=float)
        self.state_limit = state_limit
        self.command_delay_periods = int(command_delay_periods)
        # ``SensorNoise`` on what is measured (None or inactive: the true state).
        self.sensor_noise = sensor_noise if sensor_noise is not None and sensor_noise.active else None
        # The 2-DOF closed form (TwoLinkPlanarArm.acceleration) runs RK4 on Python floats.
        self._two_link = model.n_joints == 2 and callable(getattr(model, "acceleration", None))
        self._rk4 = (None,) * 6       # (model, disturbance, trajectory, substeps, period, RK4)
        self._limit = _EffortLimit()
        self._batch = None        # (model, disturbance, their batch forms) for step_generic
        self.engine = engine

    def measure(self, k, q, qd):
        """The measured (q, q̇) of state k (at t = k·T): the state itself without sensor noise."""
        noise = self.sensor_noise
        return (q, qd) if noise is None else noise.measure(k, q, qd)

    def applied_torque(self, tau):
        """The torque the actuators deliver for command τ (saturated at the effort limit)."""
        return tau if self.effort_limit is None else self._limit.clamp(tau, self.effort_limit)

    def _stage_plan(self, period_ns):
        """[(t0, h, h/2, h/6, t0 + h/2, t0 + h)] of the RK4 sub-steps of one period: stage time
        offsets in ns from the period's start, step sizes in s (as ``step_generic`` computes them)."""
        h_ns = period_ns // self.substeps
        plan = []
        for i in range(self.substeps):
            h = (h_ns if i < self.substeps - 1 else period_ns - (self.substeps - 1) * h_ns) * 1e-9
            plan.append((i * h_ns, h, 0.5 * h, h / 6.0, i * h_ns + round(h * NS_PER_S / 2),
                         i * h_ns + round(h * NS_PER_S)))
        return plan

    def _disturbance_evaluator(self):
        """``evaluate(t, e, ė)`` of the disturbance on floats (array call wrapped if it has none)."""
        disturbance = self.disturbance
        evaluate = getattr(disturbance, "evaluate", None)
        if evaluate is None:
            def evaluate(t, e, de):
                arrays = (None, None) if e is None else (np.array(e), np.array(de))
                return np.asarray(disturbance(t, *arrays)).tolist()
        return evaluate

    def _two_link_rk4(self, period_ns):
        """``rk4(t_ns, q1, q2, v1, v2, tau1, tau2)`` → (q1, q2, v1, v2) one period later: ``step``
        for a 2-DOF model with a float closed form, the RK4 of ``step_generic`` on scalars.

        Built once per (model, disturbance, trajectory, substeps, period) and cached: the nodes
        may set ``trajectory`` or ``disturbance`` after construction."""
        model, disturbance, trajectory, cached = self.model, self.disturbance, self.trajectory, self._rk4
        if (cached[0] is model and cached[1] is disturbance and cached[2] is trajectory
                and cached[3] == self.substeps and cached[4] == period_ns):
            return cached[5]
        # q̈ of eq. (1) on floats, as a closure over the model's constants when it offers one.
        make_acceleration = getattr(model, "acceleration_function", None)
        acceleration = model.acceleration if make_acceleration is None else make_acceleration()
        plan, evaluate = self._stage_plan(period_ns), self._disturbance_evaluator()
        # ``pair(t s, e1, e2, ė1, ė2)`` → (u1, u2) of eq. (1); ``sample(t ns)`` → the reference's
        # ([q_d1, q_d2], [q̇_d1, q̇_d2], _) at a stage time, or None when u depends on t alone.
        if trajectory is not None and getattr(disturbance, "uses_errors", True):
            sample = getattr(trajectory, "sample_floats_ns", None)
            if sample is None:
                def sample(t_ns):
                    return [a.tolist() for a in trajectory.sample_ns(t_ns)]
            make_pair = getattr(disturbance, "pair_function", None)
            pair = getattr(disturbance, "evaluate_pair", None) if make_pair is None else make_pair()
            if pair is None:
                def pair(t, e1, e2, de1, de2):
                    u1, u2 = evaluate(t, (e1, e2), (de1, de2))
                    return u1, u2
        else:
            sample = None

            def pair(t, e1, e2, de1, de2):           # u(t) alone: the errors (against 0) are unused
                u1, u2 = evaluate(t, None, None)
                return u1, u2

        def rk4(t_ns, q1, q2, v1, v2, tau1, tau2):
            for t0, h, half, sixth, t_half, t_end in plan:
                t0, t_half, t_end = t_ns + t0, t_ns + t_half, t_ns + t_end
                if sample is None:
                    r1 = r2 = w1 = w2 = m1 = m2 = n1 = n2 = k1 = k2 = l1 = l2 = 0.0
                else:
                    (r1, r2), (w1, w2), _ = sample(t0)
                    (m1, m2), (n1, n2), _ = sample(t_half)
                    (k1, k2), (l1, l2), _ = sample(t_end)
                s_half = t_half * 1e-9
                # q̈ of eq. (1) at each stage with τ held and u(t, e, ė), the reference (r, w),
                # (m, n), (k, l) at the stage times; dq/dt = q̇, so the position stages are the
                # velocity stages of the previous slope.
                u1, u2 = pair(t0 * 1e-9, q1 - r1, q2 - r2, v1 - w1, v2 - w2)
                a1, b1 = acceleration(q1, q2, v1, v2, tau1 - u1, tau2 - u2)
                v21, v22 = v1 + half * a1, v2 + half * b1
                p1, p2 = q1 + half * v1, q2 + half * v2
                u1, u2 = pair(s_half, p1 - m1, p2 - m2, v21 - n1, v22 - n2)
                a2, b2 = acceleration(p1, p2, v21, v22, tau1 - u1, tau2 - u2)
                v31, v32 = v1 + half * a2, v2 + half * b2
                p1, p2 = q1 + half * v21, q2 + half * v22
                u1, u2 = pair(s_half, p1 - m1, p2 - m2, v31 - n1, v32 - n2)
                a3, b3 = acceleration(p1, p2, v31, v32, tau1 - u1, tau2 - u2)
                v41, v42 = v1 + h * a3, v2 + h * b3
                p1, p2 = q1 + h * v31, q2 + h * v32
                u1, u2 = pair(t_end * 1e-9, p1 - k1, p2 - k2, v41 - l1, v42 - l2)
                a4, b4 = acceleration(p1, p2, v41, v42, tau1 - u1, tau2 - u2)
                q1, q2 = q1 + sixth * (v1 + 2.0 * (v21 + v31) + v41), q2 + sixth * (v2 + 2.0 * (v22 + v32) + v42)
                v1, v2 = v1 + sixth * (a1 + 2.0 * (a2 + a3) + a4), v2 + sixth * (b1 + 2.0 * (b2 + b3) + b4)
            return q1, q2, v1, v2

        self._rk4 = (model, disturbance, trajectory, self.substeps, period_ns, rk4)
        return rk4

    def disturbance_at(self, t_ns, q, qd):
        """u(t, e, ė) at state (q, q̇) and time ``t_ns``, the reference sampled there (a float list)."""
        disturbance, trajectory = self.disturbance, self.trajectory
        if trajectory is None or not getattr(disturbance, "uses_errors", True):
            return self._disturbance_evaluator()(t_ns * 1e-9, None, None)
        q_d, qd_d, _ = trajectory.sample_floats_ns(t_ns)
        return self._disturbance_evaluator()(t_ns * 1e-9, [a - b for a, b in zip(_floats(q), q_d, strict=True)],
                                             [a - b for a, b in zip(_floats(qd), qd_d, strict=True)])

    def step(self, t_ns, period_ns, q, qd, tau):
        """State at t + period from state (q, q̇) at ``t_ns`` with applied torque τ held."""
        if self.engine is not None:
            q, qd = self.engine.step(t_ns, period_ns, q, qd, tau, self.disturbance_at, self.substeps)
            self.check_state(t_ns + period_ns, q, qd)
            return q, qd
        if self._two_link:
            try:
                q1, q2 = q.tolist() if isinstance(q, np.ndarray) else _floats(q)
                v1, v2 = qd.tolist() if isinstance(qd, np.ndarray) else _floats(qd)
                tau1, tau2 = tau.tolist() if isinstance(tau, np.ndarray) else _floats(tau)
                cached = self._rk4          # as _two_link_rk4's cache check, without the call
                if (cached[0] is self.model and cached[1] is self.disturbance and cached[2] is self.trajectory
                        and cached[3] == self.substeps and cached[4] == period_ns):
                    rk4 = cached[5]
                else:
                    rk4 = self._two_link_rk4(period_ns)
                q1, q2, v1, v2 = rk4(t_ns, q1, q2, v1, v2, tau1, tau2)
            except (ValueError, OverflowError):     # math.cos(inf): report it like any divergence
                self.check_state(t_ns + period_ns, np.full(2, np.nan), np.full(2, np.nan))
            else:
                q, qd = np.array((q1, q2)), np.array((v1, v2))
                limit = self.state_limit
                # Written so that NaN fails the comparison too.
                if not (abs(q1) < limit and abs(q2) < limit and abs(v1) < limit and abs(v2) < limit):
                    self.check_state(t_ns + period_ns, q, qd)
                return q, qd
        return self.step_generic(t_ns, period_ns, q, qd, tau)

    def step_generic(self, t_ns, period_ns, q, qd, tau):
        """``step`` in n-DOF array form: the plant as a batch of one (``core.batch.rk4_step``, the
        code a sweep's batches run), for any ``ManipulatorModel``."""
        q, qd, tau = (np.asarray(a, dtype=float)[None] for a in (q, qd, tau))
        batch = self._batch
        if batch is None or batch[0] is not self.model or batch[1] is not self.disturbance:
            batch = self._batch = (self.model, self.disturbance, model_batch([self.model]),
                                   DisturbanceBatch([self.disturbance], q.shape[1]))
        q, qd = rk4_step(batch[2], batch[3], self.trajectory, self.substeps, t_ns, period_ns, q, qd, tau)
        q, qd = q[0], qd[0]
        self.check_state(t_ns + period_ns, q, qd)
        return q, qd

    def check_state(self, t_ns, q, qd):
        # One reduction: NaN fails the comparison, so non-finite states are caught too.
        if not max(np.abs(q).max(), np.abs(qd).max()) < self.state_limit:
            raise DivergenceError(
                f"the arm's state diverged at t = {t_ns * 1e-9:.4f} s (q = {q.tolist()}, "
                f"q̇ = {qd.tolist()}): the loop is unstable — raise the control rate or lower the gains",
                t_ns * 1e-9)


class ControllerStep:
    """One control period: sample the reference at the state's time, run the law, saturate.

    The law integrates its internal state over dt = the time since the previous state
    (the control period for the first state), so lockstep and offline runs agree exactly."""

    def __init__(self, law, trajectory, effort_limit=None, default_period_ns=500_000):
        self.law, self.trajectory = law, trajectory
        self.effort_limit = None if effort_limit is None else np.asarray(effort_limit, dtype=float)
        self.default_period_ns = int(default_period_ns)
        self.last_t_ns = None
        self._reference = None      # what the last command sampled: float lists (or sample_ns arrays)
        self._limit = _EffortLimit()

    @property
    def last_reference(self):
        """(q_d, q̇_d, q̈_d) arrays the last ``command`` used (None before the first)."""
        reference = self._reference
        return None if reference is None else tuple(np.array(v, dtype=float) for v in reference)

    def reset(self):
        self.law.reset()
        self.last_t_ns = None

    def command(self, t_ns, q, qd):
        """τ for the state (q, q̇) at ``t_ns`` (ns since the trajectory's start)."""
        last_t_ns, law = self.last_t_ns, self.law
        dt_ns = self.default_period_ns if last_t_ns is None else t_ns - last_t_ns
        self.last_t_ns = t_ns
        # The float form when the trajectory has one and the law works on floats (n = 2); arrays
        # for the n-joint array form (cached per time, shared with the plant's RK4 stages).
        sample = getattr(self.trajectory, "sample_floats_ns", None) if law.n == 2 else None
        reference = self._reference = self.trajectory.sample_ns(t_ns) if sample is None else sample(t_ns)
        try:
            tau = law.update(q, qd, reference, dt_ns * 1e-9)
        except (ValueError, OverflowError):     # math.cos(inf) in a float fast path
            tau = np.full(len(q), np.nan)
        values = tau.tolist()
        if not all(map(math.isfinite, values)):
            raise DivergenceError(f"law {law.name} produced a non-finite torque at t = {t_ns * 1e-9:.4f} s",
                                  t_ns * 1e-9)
        effort_limit = self.effort_limit
        return tau if effort_limit is None else self._limit.clamp(tau, effort_limit, values)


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

    Per step k: τ_k = controller(t_k, measured q_k, q̇_k); applied = plant.applied_torque(τ_k);
    (q, q̇)_{k+1} = plant.step(...). ``on_step(k, t_ns, q, qd, applied, snapshot)`` observes.

    With the plant's ``command_delay_periods`` D > 0 the torque applied at step k is the answer to
    state k − D (zero for k < D), fixed before state k is measured — as arm_sim publishes it in
    state k's effort —, and a controller that predicts (``delay.DelayCompensator``) is told it
    (``observe_applied``) before it answers state k. The log's τ is the applied torque."""
    steps = int(duration_ns // period_ns)
    n = plant.model.n_joints
    law = controller.law
    command, applied_torque, step = controller.command, plant.applied_torque, plant.step
    # One record per step, (q, q̇, τ, snapshot, reference), kept by reference: each is a fresh
    # array or list per step, or the trajectory's shared float lists (never mutated).
    records = []
    record = records.append
    t_ns = np.arange(steps, dtype=np.int64) * period_ns
    q, qd = np.asarray(q0, dtype=float), np.asarray(qd0, dtype=float)
    measure = None if plant.sensor_noise is None else plant.measure
    pipeline = CommandPipeline(plant.command_delay_periods, n) if plant.command_delay_periods else None
    observe = getattr(controller, "observe_applied", None)
    for k in range(steps):
        t = k * period_ns
        if pipeline is None:
            tau = applied_torque(command(t, q, qd) if measure is None else command(t, *measure(k, q, qd)))
        else:
            tau = applied_torque(pipeline.due())
            if observe is not None:
                observe(tau)
            pipeline.push(command(t, q, qd) if measure is None else command(t, *measure(k, q, qd)))
        snapshot = law._snapshot
        record((q, qd, tau, snapshot, controller._reference))
        if on_step is not None:
            on_step(k, t, q, qd, tau, np.array(snapshot, dtype=float))
        q, qd = step(t, period_ns, q, qd, tau)
    q_rows, qd_rows, tau_rows, internals_rows, references = zip(*records, strict=True) if records else ((),) * 5
    q_d_rows, qd_d_rows, qdd_d_rows = zip(*references, strict=True) if references else ((),) * 3
    rows = {"q": q_rows, "qd": qd_rows, "q_d": q_d_rows, "qd_d": qd_d_rows, "qdd_d": qdd_d_rows,
            "tau": tau_rows, "internals": internals_rows}
    arrays = {name: np.array(values, dtype=float).reshape(steps, -1) if values else
              np.empty((0, len(law.labels) if name == "internals" else n)) for name, values in rows.items()}
    return SimulationLog(law=law.name, joint_names=list(joint_names), t_ns=t_ns, labels=list(law.labels),
                         parameter_true=estimate_coordinates(law.model, plant.model), final_q=q, final_qd=qd,
                         **arrays)


def period_ns_from_seconds(period_s):
    """Control period in integer ns; rejects periods that are not a whole number of ns."""
    period_ns = round(period_s * NS_PER_S) if math.isfinite(period_s) else 0     # round(inf) raises
    if not period_ns > 0 or abs(period_ns - period_s * NS_PER_S) > 1e-3:
        raise ValueError(f"control_period = {period_s!r}: must be > 0 s and a whole number of ns")
    return period_ns
