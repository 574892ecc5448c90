"""The plant over a leading scenario axis: u of eq. (1) for B disturbance models
(``DisturbanceBatch``) and RK4 of eq. (1) over one control period with τ held (``PlantKernel``:
``kernels.rk4``'s stages, the paper arms' period in one kernel, any other model's stages around its
own q̈). ``ArmPlant.step`` is a batch of one; a sweep's batches and the whole-run loops
(``core.whole_run``, ``core.model_loop``) run the same code over B scenarios.
"""

from typing import NamedTuple

import numpy as np

from robust_pid_control.core.batch import TwoLinkBatch
from robust_pid_control.core.disturbance import AffineDisturbance, NoDisturbance, SinusoidalDisturbance
from robust_pid_control.core.kernels import rk4, two_link
from robust_pid_control.core.reference import NS_PER_S


class DisturbanceBatch:
    """u(t, e, ė) of B disturbance models, (B, n): affine, none and sinusoidal ones vectorized,
    others one by one. ``uses_errors``: whether any needs e, ė."""

    def __init__(self, disturbances, n_joints):
        self.items = list(disturbances)
        kinds = {type(d) for d in self.items}
        self.uses_errors = any(getattr(d, "uses_errors", True) for d in self.items)
        self.kind = kinds.pop() if len(kinds) == 1 else None
        if self.kind is not None and issubclass(self.kind, AffineDisturbance):
            # Float C arrays whatever the disturbances were built from: the types kernels.warm_up compiled.
            self.constant = np.array([d.constant for d in self.items], dtype=float)
            self.error_gain = np.array([[d.error_gain] for d in self.items], dtype=float)
            self.velocity_error_gain = np.array([[d.velocity_error_gain] for d in self.items], dtype=float)
        elif self.kind is SinusoidalDisturbance:
            self.amplitude = np.array([d.amplitude for d in self.items], dtype=float)
            self.omega = np.array([d.omega for d in self.items])[:, None]
            self.shift = self.items[0]._shift
        self.zero = np.zeros((len(self.items), n_joints))
        # u = c + k_e e + k_ė ė for every scenario: the RK4 kernels evaluate it at the stage points.
        self.affine = self.kind is not None and issubclass(self.kind, AffineDisturbance)
        # u(t, e, ė) of the kind, chosen once (the plant evaluates it at every RK4 stage).
        if self.kind is NoDisturbance:
            self._evaluate = self._none
        elif self.kind is not None and issubclass(self.kind, AffineDisturbance):
            self._evaluate = self._affine
        elif self.kind is SinusoidalDisturbance:
            self._evaluate = self._sinusoidal
        else:
            self._evaluate = self._each

    def __call__(self, t, e, de):
        return self._evaluate(t, e, de)

    def _none(self, t, e, de):
        return self.zero

    def _affine(self, t, e, de):
        return self.constant + self.error_gain * e + self.velocity_error_gain * de

    def _sinusoidal(self, t, e, de):
        return self.amplitude * np.sin(self.omega * t + self.shift)

    def _each(self, t, e, de):
        return np.stack([np.asarray(d(t, None if e is None else e[i], None if de is None else de[i]), dtype=float)
                         for i, d in enumerate(self.items)])


class StageArguments(NamedTuple):
    """What ``PlantKernel.step`` passes the RK4 stages for B states of n joints: how u is evaluated
    (``kernels.rk4``: ``u_kind``, its affine rows; ``mixed``: each disturbance's own u of the errors,
    at each stage point), the scratch arrays, and per stage the model's q̈ of the point into its
    slope row (a call without arguments)."""

    u_kind: int
    mixed: bool
    constant: np.ndarray
    error_gain: np.ndarray
    velocity_error_gain: np.ndarray
    velocities: np.ndarray
    slopes: np.ndarray
    slope_rows: list
    point: np.ndarray
    velocity: np.ndarray
    net_torque: np.ndarray
    stage_accelerations: list


def stage_plan(substeps, period_ns):
    """[(t0, h, h/2, h/6, t0 + h/2, t0 + h)] of the RK4 sub-steps of one period: stage time
    offsets in ns from the period's start, step sizes in s."""
    h_ns = period_ns // substeps
    plan = []
    for i in range(substeps):
        h = (h_ns if i < substeps - 1 else period_ns - (substeps - 1) * h_ns) * 1e-9
        plan.append((i * h_ns, h, 0.5 * h, h / 6.0, i * h_ns + round(h * NS_PER_S / 2), i * h_ns + round(h * NS_PER_S)))
    return plan


class PlantKernel:
    """RK4 of eq. (1) over one control period for B arms with τ held, ``kernels.rk4``'s stages:
    the paper arms' whole period in one kernel (``two_link.rk4``), any other model's stages
    between the calls of its own q̈ (Pinocchio for a URDF arm).

    u at each stage: affine in the errors against the reference at the stage time inside the
    kernels, or given there — tabulated here for a u of time alone (or without a trajectory), or
    each disturbance's own u of the errors at the stage point (a batch of several kinds: not in
    a kernel, ``compiled`` is then not used)."""

    def __init__(self, model, disturbance, substeps, period_ns):
        self.model, self.disturbance = model, disturbance
        self.compiled = isinstance(model, TwoLinkBatch)       # q̈ inside the kernel
        self.plan = stage_plan(substeps, period_ns)
        self.steps = np.array([plan[1:4] for plan in self.plan])
        self.stage_times = np.array([(plan[0], plan[4], plan[5]) for plan in self.plan], dtype=np.int64)  # (S, 3)
        self._times = self.stage_times.tolist()
        self._offsets = self.stage_times.ravel().tolist()
        size, n, count = len(model.models), model.n_joints, len(self.plan)
        self.no_reference, self.no_table = np.zeros((1, count, 3, 2, n)), np.zeros((1, count, 3, size, n))
        self._stage_arguments = {}

    def mixed(self, trajectory):
        """Whether u is each disturbance's own u of the errors at the stage points (a batch of
        several kinds with ``trajectory``): not evaluated inside a kernel."""
        return self.stage_arguments(len(self.model.models), self.model.n_joints, self.with_errors(trajectory)).mixed

    def with_errors(self, trajectory):
        return trajectory is not None and self.disturbance.uses_errors

    def stage_arguments(self, size, n, with_errors):
        """The stages' u arguments for this disturbance and their scratch arrays for B = ``size``
        states of n joints, kept between steps (a plant's own: nodes and runs in other threads
        have theirs)."""
        key = (size, n, with_errors)
        arguments = self._stage_arguments.get(key)
        if arguments is None:
            disturbance, unused_rows, unused_column = self.disturbance, np.zeros((size, n)), np.zeros((size, 1))
            affine = with_errors and disturbance.affine
            velocities, slopes = np.empty((4, size, n)), np.empty((4, size, n))
            point, velocity, net_torque = np.empty((size, n)), np.empty((size, n)), np.empty((size, n))
            arguments = self._stage_arguments[key] = StageArguments(
                rk4.AFFINE_U if affine else rk4.GIVEN_U, with_errors and not affine,
                *((disturbance.constant, disturbance.error_gain, disturbance.velocity_error_gain) if affine
                  else (unused_rows, unused_column, unused_column)),
                velocities, slopes, list(slopes), point, velocity, net_torque,
                [self.model.forward_dynamics_of(point, velocity, net_torque, slope) for slope in slopes])
        return arguments

    def inputs(self, trajectory, t_ns):
        """The stages' inputs for the K periods starting at ``t_ns`` (K,) ns: (q_d, q̇_d)
        (K, S, 3, 2, n) at the stage times when u uses the errors (``sample_many_ns``), u
        (K, S, 3, B, n) there when it is of time alone (``no_reference``, ``no_table`` if unused)."""
        times = np.asarray(t_ns, dtype=np.int64)[:, None, None] + self.stage_times      # (K, S, 3)
        if self.with_errors(trajectory):
            positions, velocities, _ = trajectory.sample_many_ns(times.ravel())
            return np.stack((positions, velocities), axis=1).reshape(*times.shape, 2, -1), self.no_table
        return self.no_reference, self._table(times.tolist())

    def _table(self, times):
        """u (K, S, 3, B, n) of a u of time alone at ``times`` (K, S, 3) ns (``no_table`` for none)."""
        disturbance = self.disturbance
        if disturbance.kind is NoDisturbance:
            return self.no_table
        return np.array([[[disturbance(t * 1e-9, None, None) for t in stage] for stage in step] for step in times],
                        dtype=float)

    def period_inputs(self, trajectory, t_ns):
        """``inputs`` of the one period at ``t_ns`` (an int), as (S, 3, ·) rows, sampled by
        ``sample_ns`` (cached: the controller sampled the period's start; the same bits)."""
        if self.with_errors(trajectory):
            sample, shape = trajectory.sample_ns, self.no_reference.shape[1:]
            parts = [part for offset in self._offsets for part in sample(t_ns + offset)[:2]]
            return np.concatenate(parts).reshape(shape), self.no_table[0]
        return self.no_reference[0], self._table([[[t_ns + offset for offset in times] for times in self._times]])[0]

    def step(self, t_ns, trajectory, q, qd, tau, inputs=None):
        """(q, q̇) (B, n) one period after ``t_ns`` from float C arrays with τ held (fresh arrays:
        callers keep the states); ``inputs``: this period's (S, 3, ·) rows of ``inputs`` (else
        ``period_inputs``)."""
        size, n = q.shape
        (u_kind, mixed, constant, error_gain, velocity_error_gain, velocities, slopes, slope_rows, point, velocity,
         net_torque, stage_accelerations) = self.stage_arguments(size, n, self.with_errors(trajectory))
        reference, table = self.period_inputs(trajectory, t_ns) if inputs is None else inputs
        q_out, qd_out = np.empty((size, n)), np.empty((size, n))
        if self.compiled and not mixed:
            two_link.rk4(self.model.constants, q, qd, tau, self.steps, u_kind, constant, error_gain,
                         velocity_error_gain, reference, table, velocities, slopes, point, velocity, net_torque, q_out,
                         qd_out)
            return q_out, qd_out
        stage_point, forward_dynamics, disturbance = rk4.stage_point, self.model.forward_dynamics, self.disturbance
        for substep, (h, half, sixth) in enumerate(self.steps.tolist()):
            start_q, start_qd = (q, qd) if substep == 0 else (q_out, qd_out)
            for stage in range(4):
                stage_point(stage, substep, h, half, start_q, start_qd, velocities, slopes, tau, u_kind, constant,
                            error_gain, velocity_error_gain, reference, table, point, velocity, net_torque)
                if mixed:           # each disturbance's u of the errors, in numpy
                    time = (stage + 1) // 2         # rk4.stage_time
                    u = disturbance((t_ns + int(self.stage_times[substep, time])) * 1e-9,
                                    point - reference[substep, time, 0], velocity - reference[substep, time, 1])
                    forward_dynamics(point, velocity, tau - u, slope_rows[stage])
                else:
                    stage_accelerations[stage]()    # forward_dynamics(point, velocity, net_torque, slope_rows[stage])
            rk4.combine(sixth, start_q, start_qd, velocities, slopes, q_out, qd_out)
        return q_out, qd_out
