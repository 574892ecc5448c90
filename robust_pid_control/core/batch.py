"""The laws and the plant over a leading scenario axis: B closed loops of one law class stepped
together (a sweep's batch), and a single run (B = 1): both call the same kernels
(``core.kernels``), so a batch of one is a single run by construction.

Arrays are (B, n) per joint, (B, m) per parameter, (B,) per scenario. ``model_batch(models)``
gives the paper arms' closed form (``kernels.two_link``); any other ``ManipulatorModel`` (n
joints, e.g. a URDF model: Pinocchio cannot run inside a kernel) is evaluated scenario by scenario
through its own methods, and the kernels do the rest.
"""

import functools
from typing import NamedTuple

import numpy as np

from robust_pid_control.core import pinocchio_shim
from robust_pid_control.core.base_parameters import estimate_coordinates
from robust_pid_control.core.consistency import consistent_step
from robust_pid_control.core.disturbance import AffineDisturbance, NoDisturbance, SinusoidalDisturbance
from robust_pid_control.core.kernels import law_terms, loop, rk4, two_link
from robust_pid_control.core.model import TwoLinkPlanarArm
from robust_pid_control.core.noise import BLOCK
from robust_pid_control.core.reference import NS_PER_S
from robust_pid_control.core.urdf_model import UrdfArm


def as_row(values):
    """A float sequence as a (1, n) writeable C array (a view of such an array): the argument
    types ``kernels.warm_up`` compiled for (another layout would compile anew, mid-run)."""
    if type(values) is np.ndarray and values.ndim == 1 and values.dtype == np.float64:
        flags = values.flags
        if flags.c_contiguous and flags.writeable:
            return values[None]
    return np.array(values, dtype=float).reshape(1, -1)


def _one(value):
    """A single model's result as a batch of one (models may return any float sequence)."""
    return np.asarray(value, dtype=float)[None]


class ModelBatch:
    """B ``ManipulatorModel``s with n joints, evaluated one by one (the generic form)."""

    def __init__(self, models):
        self.models = list(models)
        self.n_joints, self.n_parameters = self.models[0].n_joints, self.models[0].n_parameters
        # Each model's q̈ written straight into a row (a URDF arm's; else its forward_dynamics copied in).
        self._forward_dynamics_into = [getattr(model, "forward_dynamics_into", None) for model in self.models]

    def _each(self, method, *arrays):
        return np.stack([np.asarray(getattr(model, method)(*(a[i] for a in arrays)), dtype=float)
                         for i, model in enumerate(self.models)])

    def regressor(self, q, qd, qd_k, qdd_k):
        """Ψ (B, n, m) of eq. (5)."""
        return self._each("regressor", q, qd, qd_k, qdd_k)

    def gravity_vector(self, q):
        return self._each("gravity_vector", q)

    def mass_matrix(self, q):
        return self._each("mass_matrix", q)

    def coriolis_matrix(self, q, qd):
        return self._each("coriolis_matrix", q, qd)

    def forward_dynamics(self, q, qd, net_torque, out=None):
        """q̈ (B, n) of eq. (1) for net torques τ − u (B, n), into ``out`` when given."""
        if out is None:
            return self._each("forward_dynamics", q, qd, net_torque)
        for i, (model, into) in enumerate(zip(self.models, self._forward_dynamics_into, strict=True)):
            if into is None:
                out[i] = model.forward_dynamics(q[i], qd[i], net_torque[i])
            else:
                into(q[i], qd[i], net_torque[i], out[i])
        return out

    def forward_dynamics_of(self, q, qd, net_torque, out):
        """A call without arguments that writes ``forward_dynamics`` of these arrays, read when it
        is called, into ``out`` (the RK4 stages' fixed scratch)."""
        return functools.partial(self.forward_dynamics, q, qd, net_torque, out)


class SingleModelBatch(ModelBatch):
    """One ``ManipulatorModel`` as a batch of one (a single n-joint run): its methods on row 0,
    called directly — the generic per-scenario dispatch cost as much as a Pinocchio call."""

    def __init__(self, models):
        super().__init__(models)
        self.model = self.models[0]

    def regressor(self, q, qd, qd_k, qdd_k):
        return _one(self.model.regressor(q[0], qd[0], qd_k[0], qdd_k[0]))

    def gravity_vector(self, q):
        return _one(self.model.gravity_vector(q[0]))

    def mass_matrix(self, q):
        return _one(self.model.mass_matrix(q[0]))

    def coriolis_matrix(self, q, qd):
        return _one(self.model.coriolis_matrix(q[0], qd[0]))

    def forward_dynamics_of(self, q, qd, net_torque, out):
        into = self._forward_dynamics_into[0]       # a URDF arm's: the row views made once
        return (super().forward_dynamics_of(q, qd, net_torque, out) if into is None
                else functools.partial(into, q[0], qd[0], net_torque[0], out[0]))

    def forward_dynamics(self, q, qd, net_torque, out=None):
        if out is None:
            return _one(self.model.forward_dynamics(q[0], qd[0], net_torque[0]))
        return super().forward_dynamics(q, qd, net_torque, out)


class TwoLinkBatch(ModelBatch):
    """B ``TwoLinkPlanarArm``s: the kernels of ``kernels.two_link`` on their constant rows."""

    def __init__(self, models):
        super().__init__(models)
        self.constants = np.array([two_link.constants_of(model) for model in self.models])

    def regressor(self, q, qd, qd_k, qdd_k):
        """Ψ of eq. (44)."""
        psi = np.empty((len(q), 2, 3))
        two_link.regressor_batch(self.constants, *map(np.ascontiguousarray, (q, qd, qd_k, qdd_k)), psi)
        return psi

    def _terms(self, q, qd):
        size = len(q)
        mass, coriolis, gravity = np.empty((size, 2, 2)), np.empty((size, 2, 2)), np.empty((size, 2))
        two_link.terms_batch(self.constants, np.ascontiguousarray(q), np.ascontiguousarray(qd), mass, coriolis,
                             gravity)
        return mass, coriolis, gravity

    def mass_matrix(self, q):
        return self._terms(q, np.zeros_like(q))[0]

    def coriolis_matrix(self, q, qd):
        return self._terms(q, qd)[1]

    def gravity_vector(self, q):
        return self._terms(q, np.zeros_like(q))[2]

    def forward_dynamics(self, q, qd, net_torque, out=None):
        """q̈ = M⁻¹(f − C q̇ − G) of eq. (1) by Cramer's rule."""
        out = np.empty((len(q), 2)) if out is None else out
        two_link.acceleration_batch(self.constants, *map(np.ascontiguousarray, (q, qd, net_torque)), out)
        return out


def model_batch(models):
    """The fastest batch form for ``models``: closed form for the paper's arm, else one by one."""
    models = list(models)
    if all(type(model) is TwoLinkPlanarArm for model in models):
        return TwoLinkBatch(models)
    return SingleModelBatch(models) if len(models) == 1 else ModelBatch(models)


def true_row(law):
    """(P in P̂'s coordinates, b1 + b2 + b3 + b4) of ``law.truth``: the kernels' truth row for V."""
    true_model, bound_sum = law.truth
    return np.append(estimate_coordinates(law.model, true_model), float(bound_sum))


class LawBatch:
    """B laws of one class (each with its own gains and nominal model), stepped together.

    ``step`` gives the internals (B, width) of τ_k — laid out as each law's ``labels``, τ at
    columns 4n:5n — and advances ∫e, P̂, b̂, ε one control period; ``load``/``store`` exchange
    the state with the law objects. ``share_state``: one law, whose own state row this batch
    steps in place (what ``ControlLaw.update`` runs)."""

    def __init__(self, laws, share_state=False):
        laws = list(laws)
        first = laws[0]
        if any(type(law) is not type(first) for law in laws):
            raise ValueError("a LawBatch holds laws of one class")
        if share_state and len(laws) != 1:
            raise ValueError("share_state: a LawBatch of one law")
        self.size, self.n, self.m = len(laws), first.n, first.m
        self.kind, self.integral = first.kind, first.integral
        self.adaptive, self.bound_adaptive = first.adaptive, first.bound_adaptive
        self.with_truth = first.has_lyapunov and all(law.truth is not None for law in laws)
        self.width = 5 * self.n + (self.m if self.adaptive else 0) + 2 * self.bound_adaptive + self.with_truth
        self.gains = first.gains if len(laws) == 1 else np.concatenate([law.gains for law in laws])
        self.state = first.state if share_state else np.concatenate([law.state for law in laws])
        self._shared = share_state
        models = [law.model for law in laws]
        true_models = [law.truth[0] for law in laws] if self.with_truth else models
        self.model = model_batch(models)
        self.true_model = model_batch(true_models) if self.with_truth else self.model
        self.two_link = isinstance(self.model, TwoLinkBatch) and isinstance(self.true_model, TwoLinkBatch)
        self.truth = (np.array([true_row(law) for law in laws]) if self.with_truth
                      else np.zeros((self.size, self.m + 1)))
        # Scenarios whose P̂ is kept a real body (issue 24): one more kernel call replaces their
        # gradient step (kernels.consistency) and their V's ½ P̃ᵀΦ⁻¹P̃ by the Bregman term. Its
        # arrays: the rows, which are Bregman (else projected), γ per link or the floor ε.
        consistent = [(i, law) for i, law in enumerate(laws) if getattr(law, "adaptation", "gradient") != "gradient"]
        self.consistent = bool(consistent)
        self._consistent_rows = np.array([i for i, _ in consistent], dtype=np.int64)
        self._bregman = np.array([law.adaptation == "bregman" for _, law in consistent])
        self._consistency_settings = np.array([law.bregman_gain if law.adaptation == "bregman"
                                               else np.full(len(law.bregman_gain), law.projection_floor)
                                               for _, law in consistent]) if consistent else None
        self._bregman_lyapunov = self.with_truth and bool(self._bregman.any())
        self._errors = np.empty((self.size, 5, self.n))      # step's scratch: e, ė, x, q̇k, q̈k

    def load(self, laws):
        """The laws' state rows into the batch."""
        if not self._shared:
            self.state[:] = np.concatenate([law.state for law in laws])

    def store(self, laws):
        """The batch's state rows back into the laws."""
        if not self._shared:
            for i, law in enumerate(laws):
                law.state[:] = self.state[i]

    def state_columns(self):
        """{parameter_estimate (B, m), bound_estimate, epsilon (B,)}: copies of the state (None
        where the law has no such state)."""
        n, m, state = self.n, self.m, self.state
        return {"parameter_estimate": state[:, n:n + m].copy() if self.adaptive else None,
                "bound_estimate": state[:, n + m].copy() if self.bound_adaptive else None,
                "epsilon": state[:, n + m + 1].copy() if self.bound_adaptive else None}

    def step(self, q, qd, q_d, qd_d, qdd_d, dt):
        """The internals of τ_k at states q, q̇ (B, n) for the references q_d, q̇_d, q̈_d ((1, n),
        shared, or (B, n)); then the state one period ``dt`` s on."""
        internals = np.empty((len(q), self.width))
        if self.two_link:
            if self.adaptive:
                law_terms.two_link_adaptive_step(q, qd, q_d, qd_d, qdd_d, self.model.constants,
                                                 self.true_model.constants, self.gains, self.state, self.truth,
                                                 self.kind, self.integral, self.with_truth, dt, internals)
            else:
                law_terms.two_link_classic_step(q, qd, q_d, qd_d, qdd_d, self.model.constants, self.gains, self.state,
                                                self.kind, internals)
            return internals
        errors = self._errors
        if errors.shape[0] != len(q):
            errors = self._errors = np.empty((len(q), 5, self.n))
        law_terms.tracking_errors(q, qd, q_d, qd_d, qdd_d, self.gains, self.state, self.integral, errors)
        model = self.model
        if self.adaptive:
            psi = np.ascontiguousarray(model.regressor(q, qd, errors[:, 3], errors[:, 4]))     # Ψ of (5)
            true_mass = self.true_model.mass_matrix(q) if self.with_truth else _NO_MASS
            before = self.state[:, self.n:self.n + self.m].copy() if self.consistent else None
            law_terms.adaptive_update(errors, psi, self.gains, self.state, self.truth, true_mass, self.kind,
                                      self.integral, self.with_truth, dt, internals)
            if self.consistent:
                self._keep_consistent(before, errors[:, 2], psi, dt, internals)
        else:
            computed = self.kind == law_terms.COMPUTED_TORQUE
            mass = model.mass_matrix(q) if computed else _NO_MASS
            coriolis = model.coriolis_matrix(q, qd) if computed else _NO_MASS
            law_terms.classic_torque(errors, qdd_d, self.gains, self.kind, mass, coriolis,
                                     np.ascontiguousarray(model.gravity_vector(q)), qd, internals)
        return internals

    def _keep_consistent(self, before, x, psi, dt, internals):
        """The consistent scenarios' P̂_{k+1} from P̂_k (``before``) and the kernel's gradient step, and
        their V with Σγᵢd(Jᵢ‖Ĵᵢ) for ½P̃ᵀΦ⁻¹P̃: one call for all (``consistency.consistent_step``)."""
        consistent_step(self._consistent_rows, self._bregman, self._consistency_settings, before,
                        np.ascontiguousarray(x), psi, dt, self.gains, self.state, self.truth, self._bregman_lyapunov,
                        internals)


_NO_MASS = np.zeros((1, 1, 1))      # an unused matrix argument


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


def rk4_step(model, disturbance, trajectory, substeps, t_ns, period_ns, q, qd, tau, kernel=None):
    """The state (q, q̇) (B, n) one period after ``t_ns`` with τ held: eq. (1) by RK4 with
    ``substeps`` sub-steps (``ArmPlant.step``); u at each stage time with the reference there.
    ``kernel``: a PlantKernel built for these arguments (else built here)."""
    kernel = kernel or PlantKernel(model, disturbance, substeps, period_ns)
    q, qd, tau = (a if a.flags.c_contiguous and a.flags.writeable and a.dtype == np.float64
                  else np.array(a, dtype=float) for a in (q, qd, tau))      # the types kernels.warm_up compiled for
    return kernel.step(t_ns, trajectory, q, qd, tau)


class LoopRun:
    """What ``run_loop`` and ``core.model_loop.run_model_loop`` set up alike for B loops of n
    joints, and return: the state (``final_q``, ``final_qd``, stepped in place), records
    (N, B, ·) of q, q̇, τ, internals (``internals``: a single run's), the references (N, n), the
    sensor noise and effort limits (none: (0, n)), the first divergence per scenario
    (``diverged_step`` (B,), −1 while fine; ``diverged_kind`` ``kernels.loop``'s), and once run
    ``steps_run`` and the law state before the last step (``last``, as ``LawBatch.state_columns``)."""

    def __init__(self, law, q0, qd0, steps, noises, controller_limit, plant_limit, internals):
        size, n = law.size, law.n
        self.final_q, self.final_qd = (np.array(v, dtype=float).reshape(size, n) for v in (q0, qd0))
        self.q, self.qd, self.tau = (np.empty((steps, size, n)) for _ in range(3))
        self.internals = np.empty((steps if internals else 1, size, law.width))
        self.q_d, self.qd_d, self.qdd_d = (np.empty((steps, n)) for _ in range(3))
        self.noises = noises
        self.noisy = np.array([noise is not None for noise in noises], dtype=np.bool_)
        self.sigma = np.array([(0.0, 0.0) if noise is None else (noise.position_sigma, noise.velocity_sigma)
                               for noise in noises], dtype=float).reshape(size, 2)
        no_limit = np.zeros((0, n))
        self.controller_limit, self.plant_limit = (no_limit if limit is None else np.array(limit, dtype=float)
                                                   for limit in (controller_limit, plant_limit))
        self.diverged_step, self.diverged_kind = np.full(size, -1, dtype=np.int64), np.zeros(size, dtype=np.int64)
        self.steps_run, self.last = 0, (law.state_columns() if steps == 0 else None)    # no step: the state as is

    def segment(self, trajectory, period_ns, start, end):
        """Steps ``start`` .. ``end`` − 1: their times (K,) ns, references (K, 3, n) (recorded) and
        sensor noise draws (B, K, 2n) (a (B, 1, 2n) of zeros when no scenario is noisy)."""
        t_ns = np.arange(start, end, dtype=np.int64) * period_ns
        reference = np.ascontiguousarray(np.stack(trajectory.sample_many_ns(t_ns), axis=1))
        self.q_d[start:end], self.qd_d[start:end], self.qdd_d[start:end] = reference.transpose(1, 0, 2)
        width = 2 * self.q.shape[2]
        if not self.noisy.any():
            return t_ns, reference, np.zeros((len(self.noisy), 1, width))
        block = start // BLOCK
        return t_ns, reference, np.stack([np.zeros((end - start, width)) if item is None else
                                          item.block(block)[start - block * BLOCK:end - block * BLOCK]
                                          for item in self.noises])


SEGMENT = BLOCK      # steps per kernel call: one block of sensor noise draws


def loop_kernel(law, plant_kernel, trajectory):
    """The kernel that runs a LawBatch ``law`` with a PlantKernel ``plant_kernel`` over many steps
    and its model arguments (the law's, the true arms', the plant's), or None: the paper arms'
    ``loop.closed_loop`` (their constant rows), or for URDF arms with the Pinocchio shim
    ``pinocchio_loop.closed_loop`` (its handles: an adaptive law with gradient adaptation, arms
    without continuous joints); a trajectory with ``sample_many_ns`` and a disturbance the kernels
    evaluate in either case."""
    if not hasattr(trajectory, "sample_many_ns") or plant_kernel.mixed(trajectory):
        return None
    if law.two_link and law.n == 2 and plant_kernel.compiled:
        return loop.closed_loop, (law.model.constants, law.true_model.constants, plant_kernel.model.constants)
    arms = [law.model.models, law.true_model.models, plant_kernel.model.models]
    if not (law.adaptive and not law.consistent and law.n == plant_kernel.model.n_joints
            and all(type(arm) is UrdfArm and not arm._continuous for group in arms for arm in group)):
        return None
    handles = [[pinocchio_shim.handle(arm, arm.model) for arm in group] for group in arms]
    if any(value is None for group in handles for value in group):
        return None
    # Imported once the shim is loaded: its external functions resolve then.
    from robust_pid_control.core.kernels import pinocchio_loop
    return pinocchio_loop.closed_loop, tuple(np.array(group, dtype=np.int64) for group in handles)


def loop_kernel_runs(law, plant_kernel, trajectory):
    """Whether ``run_loop`` can run a LawBatch ``law`` with a PlantKernel ``plant_kernel``
    (``loop_kernel``)."""
    return loop_kernel(law, plant_kernel, trajectory) is not None


def run_loop(law, plant_kernel, trajectory, q0, qd0, period_ns, steps, noises, controller_limit=None,
                plant_limit=None, state_limit=1e6, dt_first=None, stop=False, internals=False):
    """``steps`` control periods of B closed loops in ``loop_kernel``'s kernel, SEGMENT steps per
    call (``loop_kernel_runs`` must hold). ``noises``: a ``SensorNoise`` or None per scenario;
    limits (B, n) or None; ``dt_first``: the law's first dt (default the period); ``stop``: end at
    the first divergence; ``internals``: record them (else only the last step's)."""
    run = LoopRun(law, q0, qd0, steps, noises, controller_limit, plant_limit, internals)
    size, q, qd, width = law.size, run.final_q, run.final_qd, law.width
    dt = period_ns * 1e-9
    dt_first = dt if dt_first is None else dt_first
    plan = plant_kernel
    kernel, (law_model, true_model, plant_model) = loop_kernel(law, plant_kernel, trajectory)
    u_kind, _, constant, error_gain, velocity_error_gain = plan.stage_arguments(size, law.n,
                                                                                plan.with_errors(trajectory))[:5]
    bounds = [(start, min(start + SEGMENT, steps)) for start in range(0, steps, SEGMENT)]
    if steps > 1:       # the last step alone: the law's state before it is LoopRun.last
        bounds[-1:] = [(bounds[-1][0], steps - 1), (steps - 1, steps)] if bounds[-1][1] - bounds[-1][0] > 1 \
            else bounds[-1:]
    for start, end in (bound for bound in bounds if bound[1] > bound[0]):
        if end == steps:
            run.last = law.state_columns()
        t_ns, reference, noise = run.segment(trajectory, period_ns, start, end)
        stage_reference, table = plan.inputs(trajectory, t_ns)
        rows = slice(start, end) if internals else slice(0, 1)
        scratch = run.internals[rows] if internals else np.empty((end - start, size, width))
        ran = kernel(start, q, qd, law.kind, law.integral, law.with_truth, law_model, true_model, law.gains, law.state,
                     law.truth, dt_first, dt, reference, plant_model, plan.steps, u_kind, constant, error_gain,
                     velocity_error_gain, stage_reference, table, run.noisy, noise, run.sigma, run.controller_limit,
                     run.plant_limit, state_limit, stop, run.q[start:end], run.qd[start:end], run.tau[start:end],
                     scratch, run.diverged_step, run.diverged_kind)
        if not internals and ran:
            run.internals[0] = scratch[ran - 1]
        run.steps_run = start + ran
        if ran < end - start:
            break
    return run
