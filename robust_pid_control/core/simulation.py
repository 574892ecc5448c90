"""The shared stepping code — used unchanged by the offline simulator and by the nodes — and
the offline closed loop.

Time is kept in integer nanoseconds (the time base of ROS stamps): sample k is at k·T.
``ArmPlant.step`` integrates eq. (1) over one control period with τ held (zero-order hold) by
RK4 sub-steps; ``ControllerStep.command`` samples the reference and the law. A lockstep ROS
run calls exactly these with exactly these numbers, so it reproduces the offline run to the bit.
"""

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from robust_pid_control.core.base_parameters import estimate_coordinates
from robust_pid_control.core.batch import LawBatch, as_row, model_batch
from robust_pid_control.core.kernels import warm_up
from robust_pid_control.core.kernels.loop import BAD_STATE, BAD_TORQUE
from robust_pid_control.core.model_loop import model_loop_runs, run_model_loop
from robust_pid_control.core.plant_batch import DisturbanceBatch, PlantKernel
from robust_pid_control.core.reference import NS_PER_S
from robust_pid_control.core.whole_run import loop_kernel_runs, run_loop


class DivergenceError(RuntimeError):
    """The simulated state left any sensible range (non-finite or beyond ``state_limit``);
    ``t_s`` is the sim time (s) at which it was found."""

    def __init__(self, message, t_s=None):
        super().__init__(message)
        self.t_s = t_s


def clamp_effort(tau, effort_limit, tau_values=None):
    """τ clipped to ±effort_limit (N·m, per joint); τ itself when no entry exceeds its limit (a NaN
    does). ``tau_values``: ``tau.tolist()`` if the caller has it."""
    if all(map(_within, tau.tolist() if tau_values is None else tau_values, effort_limit.tolist())):
        return tau
    return np.minimum(np.maximum(tau, -effort_limit), effort_limit)


def _within(value, limit):
    return -limit <= value <= limit


class CommandPipeline:
    """The plant's side of a delay of D periods: ``due()`` is the command for the current tick,
    ``push(τ)`` queues the answer to the current state (it acts D ticks later) and moves on.
    D = 0: ``push`` then ``due`` returns the command just pushed (applied at once)."""

    def __init__(self, delay_periods, n_joints):
        self.delay_periods = int(delay_periods)
        self._queue = deque(np.zeros(n_joints) for _ in range(self.delay_periods))
        self._latest = np.zeros(n_joints)

    def due(self):
        """The command applied over the current period (zero before the first answer arrives)."""
        return self._queue[0] if self._queue else self._latest

    def push(self, tau):
        if self._queue:
            self._queue.popleft()
            self._queue.append(tau)
        else:
            self._latest = tau


class ArmPlant:
    """Eq. (1) with disturbance u, integrated by RK4 with ``substeps`` sub-steps per period.

    ``command_delay_periods`` D: the plant applies the answer to state k at tick k + D (the
    commands in flight of its interface, ``CommandPipeline``; the loop's business).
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
        self.engine = engine          # None: eq. (1) by RK4; else e.g. core.mujoco_plant's MujocoEngine
        self._kernel = (None,) * 5    # (model, disturbance, substeps, period, their PlantKernel)
        warm_up()                     # compiled now, not in the first step

    def measure(self, k, q, qd):
        """The measured (q, q̇) of state k (at t = k·T): the state itself without sensor noise."""
        noise = self.sensor_noise
        return (q, qd) if noise is None else noise.measure(k, q, qd)

    def applied_torque(self, tau):
        """The torque the actuators deliver for command τ (saturated at the effort limit)."""
        return tau if self.effort_limit is None else clamp_effort(tau, self.effort_limit)

    def kernel(self, period_ns):
        """The plant as a batch of one (a ``PlantKernel``), built again when the model,
        disturbance, sub-steps or period change."""
        cached = self._kernel
        if (cached[0] is not self.model or cached[1] is not self.disturbance or cached[2] != self.substeps
                or cached[3] != period_ns):
            kernel = PlantKernel(model_batch([self.model]), DisturbanceBatch([self.disturbance], self.model.n_joints),
                                 self.substeps, period_ns)
            cached = self._kernel = (self.model, self.disturbance, self.substeps, period_ns, kernel)
        return cached[4]

    def disturbance_at(self, t_ns, q, qd):
        """u(t, e, ė) at state (q, q̇) and time ``t_ns``, the reference sampled there (a float list)."""
        disturbance, trajectory = self.disturbance, self.trajectory
        evaluate = getattr(disturbance, "evaluate", None)
        if evaluate is None:            # array form only
            def evaluate(t, e, de):
                arrays = (None, None) if e is None else (np.array(e), np.array(de))
                return np.asarray(disturbance(t, *arrays)).tolist()
        if trajectory is None or not getattr(disturbance, "uses_errors", True):
            return evaluate(t_ns * 1e-9, None, None)
        q_d, qd_d, _ = trajectory.sample_floats_ns(t_ns)
        return evaluate(t_ns * 1e-9, [a - b for a, b in zip(np.asarray(q, dtype=float).tolist(), q_d, strict=True)],
                        [a - b for a, b in zip(np.asarray(qd, dtype=float).tolist(), qd_d, strict=True)])

    def step(self, t_ns, period_ns, q, qd, tau):
        """State at t + period from state (q, q̇) at ``t_ns`` with applied torque τ held: the
        plant as a batch of one (``core.plant_batch.PlantKernel.step``, the code a sweep's batches
        run), or the MuJoCo engine's step."""
        if self.engine is not None:
            q, qd = self.engine.step(t_ns, period_ns, q, qd, tau, self.disturbance_at, self.substeps)
            self.check_state(t_ns + period_ns, q, qd)
            return q, qd
        cached = self._kernel
        kernel = cached[4] if (cached[0] is self.model and cached[1] is self.disturbance and cached[2] == self.substeps
                               and cached[3] == period_ns) else self.kernel(period_ns)
        try:
            q, qd = kernel.step(t_ns, self.trajectory, as_row(q), as_row(qd), as_row(tau))
        except (ValueError, OverflowError):     # math.cos(inf) without JIT: report it like any divergence
            q = qd = np.full((1, self.model.n_joints), np.nan)
        q, qd = q[0], qd[0]
        limit = self.state_limit
        for value in q.tolist() + qd.tolist():
            if not abs(value) < limit:      # NaN fails the comparison too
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
        self._reference = None      # what the last command sampled: sample_ns arrays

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
        # Arrays cached per time by the trajectory (shared with the plant's RK4 stages).
        reference = self._reference = self.trajectory.sample_ns(t_ns)
        try:
            tau = law.update(q, qd, reference, dt_ns * 1e-9)
        except (ValueError, OverflowError):     # math.cos(inf) without JIT
            tau = np.full(len(q), np.nan)
        values = tau.tolist()
        if not all(map(math.isfinite, values)):
            raise DivergenceError(f"law {law.name} produced a non-finite torque at t = {t_ns * 1e-9:.4f} s",
                                  t_ns * 1e-9)
        effort_limit = self.effort_limit
        return tau if effort_limit is None else clamp_effort(tau, effort_limit, values)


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
    if (type(controller) is ControllerStep and not plant.command_delay_periods and controller.last_t_ns is None
            and plant.engine is None):      # a MuJoCo plant steps in Python, the per-step path
        log = _whole_run(plant, controller, q0, qd0, period_ns, steps, joint_names, on_step)
        if log is not None:
            return log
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


def _whole_run(plant, controller, q0, qd0, period_ns, steps, joint_names, on_step):
    """``simulate_loop`` over the whole run at once, B = 1: in one kernel (``core.whole_run.run_loop``:
    the paper arm, a URDF arm with the Pinocchio shim), else in ``core.model_loop`` — the steps
    the per-step path runs, the same kernels in the same order —, or None when neither can run it. The
    observer ``on_step`` sees every step afterwards, in order, before a divergence is reported
    (unless its ``quiet(q, q̇, τ, q_d)`` says, from the whole run's arrays, that no call would act)."""
    law, trajectory = controller.law, controller.trajectory
    law_batch = law.batch()
    plant_kernel = plant.kernel(period_ns)
    if trajectory is not plant.trajectory:
        return None
    if loop_kernel_runs(law_batch, plant_kernel, trajectory):
        runner = run_loop
    elif model_loop_runs(law_batch, plant_kernel, trajectory):
        runner = run_model_loop
    else:
        return None
    limits = [None if limit is None else limit[None] for limit in (controller.effort_limit, plant.effort_limit)]
    try:
        run = runner(law_batch, plant_kernel, trajectory, [q0], [qd0], period_ns, steps, [plant.sensor_noise],
                     *limits, state_limit=float(plant.state_limit), dt_first=controller.default_period_ns * 1e-9,
                     stop=True, internals=True)
    except (ValueError, OverflowError):     # math.cos(inf) without JIT
        raise DivergenceError(f"the arm's state diverged (a non-finite value) within {steps * period_ns * 1e-9:.4f} "
                              "s: the loop is unstable — raise the control rate or lower the gains") from None
    diverged, kind = int(run.diverged_step[0]), int(run.diverged_kind[0])
    observed = run.steps_run if diverged < 0 or kind == BAD_STATE else diverged
    t_ns = np.arange(steps, dtype=np.int64) * period_ns
    q, qd, tau, internals = run.q[:, 0], run.qd[:, 0], run.tau[:, 0], run.internals[:, 0]
    quiet = getattr(on_step, "quiet", None)       # a vectorized "no call would do anything"
    if on_step is not None and not (quiet is not None and observed == steps and quiet(q, qd, tau, run.q_d)):
        for k in range(observed):
            on_step(k, int(t_ns[k]), q[k], qd[k], tau[k], internals[k].copy())
    if diverged >= 0 and kind == BAD_TORQUE:
        t_s = diverged * period_ns * 1e-9
        raise DivergenceError(f"law {law.name} produced a non-finite torque at t = {t_s:.4f} s", t_s)
    if diverged >= 0:
        plant.check_state((diverged + 1) * period_ns, run.final_q[0], run.final_qd[0])
    if steps:
        controller.last_t_ns = int(t_ns[-1])
        controller._reference = trajectory.sample_ns(int(t_ns[-1]))
        law._snapshot, law._q = internals[-1].copy(), q[-1]
    return SimulationLog(law=law.name, joint_names=list(joint_names), t_ns=t_ns, labels=list(law.labels),
                         parameter_true=estimate_coordinates(law.model, plant.model), final_q=run.final_q[0],
                         final_qd=run.final_qd[0], q=q, qd=qd, q_d=run.q_d, qd_d=run.qd_d, qdd_d=run.qdd_d, tau=tau,
                         internals=internals)


def period_ns_from_seconds(period_s):
    """Control period in integer ns; rejects periods that are not a whole number of ns."""
    period_ns = round(period_s * NS_PER_S) if math.isfinite(period_s) else 0     # round(inf) raises
    if not period_ns > 0 or abs(period_ns - period_s * NS_PER_S) > 1e-3:
        raise ValueError(f"control_period = {period_s!r}: must be > 0 s and a whole number of ns")
    return period_ns


class BatchRun:
    """What ``simulate_batch`` returns: per-sample arrays (N, B, n) — q, q̇ (the true state) and
    the applied τ —, the reference q_d, q̇_d (N, n) all scenarios share, the law's state at the
    last sample (before its last update, as the snapshot holds it: P̂ (B, m), b̂, ε (B,)), and
    ``diverged_at_s`` (B,), the sim time of the first non-finite torque or out-of-range state
    (NaN while fine)."""

    def __init__(self, **arrays):
        self.__dict__.update(arrays)


def batch_bytes(steps, n_joints):
    """Bytes ``simulate_batch`` records per scenario (for sizing batches)."""
    return steps * n_joints * 3 * 8


def simulate_batch(laws, plants, trajectory, q0, qd0, period_ns, steps):
    """B closed loops of ``simulate_loop``: ``laws`` (one class) and ``plants`` (``ArmPlant``s
    sharing sub-steps and state limit) per scenario, one sampled ``trajectory``, q(0), q̇(0) (B, n).

    Per step k, as ``ControllerStep.command`` and ``ArmPlant.step``: the reference at t_k, τ_k from
    the measured state, saturation at each plant's effort limit, RK4 over the period. Paper arms,
    and URDF arms with the Pinocchio shim, run together in one kernel (``core.whole_run.run_loop``),
    the rest (``whole_run.loop_kernel``) and mixed disturbance kinds in ``core.model_loop``
    (Pinocchio's Python calls scenario by scenario between the kernels over the batch): a scenario
    that diverges is marked and carried on (its values are then meaningless). The loops step
    copies of the laws' state (the law objects are left as given)."""
    size = len(laws)
    law = LawBatch(laws)
    model = model_batch(plant.model for plant in plants)
    disturbance = DisturbanceBatch([plant.disturbance for plant in plants], law.n)
    kernel = PlantKernel(model, disturbance, plants[0].substeps, period_ns)
    limits = [plant.effort_limit for plant in plants]
    limit = None if any(v is None for v in limits) else np.array(limits, dtype=float)
    noise = [plant.sensor_noise for plant in plants]
    state_limits = {float(plant.state_limit) for plant in plants}
    if len(state_limits) != 1 or not all(v is None or v.n == law.n for v in noise):
        raise ValueError(f"simulate_batch: the plants must share one state_limit (got {sorted(state_limits)}) and "
                         f"have sensor noise of {law.n} joints")
    if not model_loop_runs(law, kernel, trajectory):
        raise ValueError("simulate_batch: needs a trajectory with sample_many_ns (a SampledTrajectory) and laws of as "
                         "many joints as the plants")
    t_ns = np.arange(steps, dtype=np.int64) * period_ns
    runner = run_loop if loop_kernel_runs(law, kernel, trajectory) else run_model_loop
    run = runner(law, kernel, trajectory, q0, qd0, period_ns, steps, noise, plant_limit=limit,
                 state_limit=state_limits.pop())
    step_s = np.arange(steps + 1) * period_ns * 1e-9
    diverged = run.diverged_step >= 0
    diverged_at = np.full(size, np.nan)
    diverged_at[diverged] = step_s[run.diverged_step[diverged] + (run.diverged_kind[diverged] == BAD_STATE)]
    return BatchRun(t_ns=t_ns, diverged_at_s=diverged_at, last=run.last, final_q=run.final_q, final_qd=run.final_qd,
                    q=run.q, qd=run.qd, tau=run.tau, q_d=run.q_d, qd_d=run.qd_d)
