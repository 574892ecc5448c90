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

from robust_pid_control.core.base_parameters import estimate_coordinates
from robust_pid_control.core.consistency import consistent_step
from robust_pid_control.core.disturbance import AffineDisturbance, NoDisturbance, SinusoidalDisturbance
from robust_pid_control.core.kernels import law_terms, loop, rk4_stages, two_link
from robust_pid_control.core.model import TwoLinkPlanarArm
from robust_pid_control.core.noise import BLOCK
from robust_pid_control.core.reference import NS_PER_S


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
        # How the plant kernel evaluates u (kernels.two_link): affine rows (c1, c2, k_e, k_ė), or
        # tabulated at the stage times for a u of t alone; None: the array form of rk4_step.
        self.kernel_kind = None
        if self.kind is not None and issubclass(self.kind, AffineDisturbance) and n_joints == 2:
            self.kernel_kind = two_link.AFFINE
            self.affine_rows = np.column_stack((self.constant, self.error_gain, self.velocity_error_gain))
        elif not self.uses_errors:
            self.kernel_kind = two_link.TABULATED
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
    """What ``rk4_stages_step`` passes each stage: how u is evaluated (``kernels.rk4_stages``), the
    scratch arrays, and per stage the model's q̈ of the point into its slope row."""

    u_kind: int
    constant: np.ndarray
    error_gain: np.ndarray
    velocity_error_gain: np.ndarray
    unused_rows: np.ndarray
    unused_joints: np.ndarray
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
    """RK4 of ``kernels.two_link`` for B paper arms with a disturbance it can evaluate: affine
    (u from the errors inside the kernel) or one of the time alone (u tabulated at the stage
    times here). ``available`` is False for other disturbances (the array form runs them)."""

    def __init__(self, model, disturbance, substeps, period_ns):
        self.model, self.disturbance = model, disturbance
        self.available = isinstance(model, TwoLinkBatch) and disturbance.kernel_kind is not None
        self.plan = stage_plan(substeps, period_ns)
        self.steps = np.array([plan[1:4] for plan in self.plan])
        self.offsets = [(plan[0], plan[4], plan[5]) for plan in self.plan]
        size = len(model.models)
        self.no_reference = np.zeros((substeps, 12))
        self.zero_table = np.zeros((size, substeps, 3, 2))
        self.affine = disturbance.affine_rows if disturbance.kernel_kind == two_link.AFFINE else np.zeros((size, 4))
        # rk4_stages_step's plan: (h, h/2, h/6, ((stage, its time offset), ...)) per sub-step.
        self.stage_plan = [(h, half, sixth, ((0, t0), (1, t_half), (2, t_half), (3, t_end)))
                           for t0, h, half, sixth, t_half, t_end in self.plan]
        self._stage_arguments = {}

    def stage_arguments(self, size, n, with_errors):
        """``rk4_stages_step``'s u arguments for this disturbance (affine in the errors inside the
        kernel, else given) and its scratch arrays for B = ``size`` states of n joints, kept between
        steps (a plant's own: nodes and runs in other threads have theirs)."""
        key = (size, n, with_errors)
        arguments = self._stage_arguments.get(key)
        if arguments is None:
            disturbance = self.disturbance
            affine = with_errors and disturbance.kind is not None and issubclass(disturbance.kind, AffineDisturbance)
            unused_rows, unused_column = np.zeros((size, n)), np.zeros((size, 1))
            velocities, slopes = np.empty((4, size, n)), np.empty((4, size, n))
            point, velocity, net_torque = np.empty((size, n)), np.empty((size, n)), np.empty((size, n))
            arguments = self._stage_arguments[key] = StageArguments(
                rk4_stages.AFFINE_U if affine else rk4_stages.GIVEN_U,
                *((disturbance.constant, disturbance.error_gain, disturbance.velocity_error_gain) if affine
                  else (unused_rows, unused_column, unused_column)),
                unused_rows, np.zeros(n), velocities, slopes, list(slopes), point, velocity, net_torque,
                [self.model.forward_dynamics_of(point, velocity, net_torque, slope) for slope in slopes])
        return arguments

    def step(self, t_ns, trajectory, q, qd, tau):
        """``rk4_step`` of (B, 2) float arrays."""
        q, qd, tau = (a if a.flags.c_contiguous and a.flags.writeable else np.array(a, dtype=float)
                      for a in (q, qd, tau))
        disturbance, kind = self.disturbance, self.disturbance.kernel_kind
        reference, table = self.no_reference, self.zero_table
        if kind == two_link.AFFINE:
            sample = trajectory.sample_ns
            reference = np.array([np.concatenate([part for offset in offsets for part in sample(t_ns + offset)[:2]])
                                  for offsets in self.offsets])
        elif disturbance.kind is not NoDisturbance:
            table = np.ascontiguousarray(np.array(
                [[disturbance((t_ns + offset) * 1e-9, None, None) for offset in offsets] for offsets in self.offsets],
                dtype=float).transpose(2, 0, 1, 3))
        q_out, qd_out = np.empty_like(q), np.empty_like(qd)
        two_link.rk4(self.model.constants, q, qd, tau, self.steps, reference, kind, table, self.affine, q_out,
                     qd_out)
        return q_out, qd_out


def rk4_step(model, disturbance, trajectory, substeps, t_ns, period_ns, q, qd, tau, kernel=None):
    """The state (q, q̇) (B, n) one period after ``t_ns`` with τ held: eq. (1) by RK4 with
    ``substeps`` sub-steps (``ArmPlant.step``); u at each stage time with the reference there.

    The paper arms run ``PlantKernel`` (``kernel``: one built for these arguments, else built
    here); other models (Pinocchio's q̈ per stage) the same stages in array form."""
    kernel = kernel or PlantKernel(model, disturbance, substeps, period_ns)
    if kernel.available and (trajectory is not None or disturbance.kernel_kind != two_link.AFFINE):
        return kernel.step(t_ns, trajectory, q, qd, tau)
    q, qd, tau = (np.ascontiguousarray(a, dtype=float) for a in (q, qd, tau))
    return rk4_stages_step(kernel, trajectory, t_ns, q, qd, tau)


def rk4_stages_step(kernel, trajectory, t_ns, q, qd, tau, stage_reference=None):
    """``rk4_step`` of float C arrays for the PlantKernel's model and disturbance, the model's q̈
    from its own ``forward_dynamics`` (Pinocchio): ``kernels.rk4_stages`` makes each stage's point
    and τ − u. The reference at the stage times is sampled here, or given: ``stage_reference``
    (S, 4, 2, n), (q_d, q̇_d) per sub-step and stage (``core.model_loop`` samples a run's at once)."""
    disturbance = kernel.disturbance
    size, n = q.shape
    with_errors = trajectory is not None and disturbance.uses_errors
    (u_kind, constant, error_gain, velocity_error_gain, unused_rows, unused_joints, velocities, slopes, slope_rows,
     point, velocity, net_torque, stage_accelerations) = kernel.stage_arguments(size, n, with_errors)
    mixed = with_errors and u_kind == rk4_stages.GIVEN_U      # each disturbance's u of the errors, in numpy
    stage_point, forward_dynamics = rk4_stages.stage_point, kernel.model.forward_dynamics
    for substep, (h, half, sixth, stages) in enumerate(kernel.stage_plan):
        for stage, offset in stages:
            if not with_errors:
                reference = reference_velocity = unused_joints
                given = np.ascontiguousarray(disturbance((t_ns + offset) * 1e-9, None, None), dtype=float)
            else:
                given = unused_rows
                if stage_reference is None:
                    reference, reference_velocity = trajectory.sample_ns(t_ns + offset)[:2]
                else:
                    reference, reference_velocity = stage_reference[substep, stage]
            stage_point(stage, h, half, q, qd, velocities, slopes, tau, u_kind, constant, error_gain,
                        velocity_error_gain, reference, reference_velocity, given, point, velocity, net_torque)
            if mixed:
                forward_dynamics(point, velocity, tau - disturbance((t_ns + offset) * 1e-9, point - reference,
                                                                    velocity - reference_velocity), slope_rows[stage])
            else:
                stage_accelerations[stage]()        # forward_dynamics(point, velocity, net_torque, slope_rows[stage])
        q_out, qd_out = np.empty((size, n)), np.empty((size, n))      # fresh: callers keep the states
        rk4_stages.combine(sixth, q, qd, velocities, slopes, q_out, qd_out)
        q, qd = q_out, qd_out
    return q, qd


class LoopRun:
    """What ``run_loop`` returns: records (N, B, ·) of q, q̇, τ, internals (``internals``: a
    single run's), the references (N, n), ``steps_run``, the first divergence per scenario
    (``diverged_step`` (B,), −1 while fine; ``diverged_kind`` ``kernels.loop``'s), the final
    state and the law state before the last step (``last``, as ``LawBatch.state_columns``)."""

    def __init__(self, **arrays):
        self.__dict__.update(arrays)


SEGMENT = BLOCK      # steps per kernel call: one block of sensor noise draws


def loop_kernel_runs(law, plant_kernel, trajectory):
    """Whether ``run_loop`` can run a LawBatch ``law`` with a PlantKernel ``plant_kernel``:
    paper arms on both sides, a disturbance the kernel evaluates, a trajectory with
    ``sample_many_ns``."""
    return (law.two_link and law.n == 2 and plant_kernel.available
            and hasattr(trajectory, "sample_many_ns")
            and (trajectory is not None or plant_kernel.disturbance.kernel_kind != two_link.AFFINE))


def run_loop(law, plant_kernel, trajectory, q0, qd0, period_ns, steps, noises, controller_limit=None,
                plant_limit=None, state_limit=1e6, dt_first=None, stop=False, internals=False):
    """``steps`` control periods of B closed loops in ``kernels.loop.closed_loop``, SEGMENT steps
    per call (``loop_kernel_runs`` must hold). ``noises``: a ``SensorNoise`` or None per scenario;
    limits (B, 2) or None; ``dt_first``: the law's first dt (default the period); ``stop``: end at
    the first divergence; ``internals``: record them (else only the last step's)."""
    size = len(q0)
    q, qd = np.array(q0, dtype=float).reshape(size, 2), np.array(qd0, dtype=float).reshape(size, 2)
    dt = period_ns * 1e-9
    dt_first = dt if dt_first is None else dt_first
    record = {name: np.empty((steps, size, 2)) for name in ("q", "qd", "tau")}
    width = law.width
    record_internals = np.empty((steps if internals else 1, size, width))
    references = [np.empty((steps, 2)) for _ in range(3)]
    noisy = np.array([noise is not None for noise in noises], dtype=np.bool_)
    sigma = np.array([(0.0, 0.0) if noise is None else (noise.position_sigma, noise.velocity_sigma)
                      for noise in noises], dtype=float).reshape(size, 2)
    no_limit = np.zeros((0, 2))
    controller_limit = no_limit if controller_limit is None else np.array(controller_limit, dtype=float)
    plant_limit = no_limit if plant_limit is None else np.array(plant_limit, dtype=float)
    diverged_step, diverged_kind = np.full(size, -1, dtype=np.int64), np.zeros(size, dtype=np.int64)
    kind, plan = plant_kernel.disturbance.kernel_kind, plant_kernel
    offsets = np.array(plan.offsets, dtype=np.int64)                       # (S, 3) stage offsets, ns
    no_table = np.zeros((size, 1, len(offsets), 3, 2))
    tabulate = kind == two_link.TABULATED and plan.disturbance.kind is not NoDisturbance
    bounds = [(start, min(start + SEGMENT, steps)) for start in range(0, steps, SEGMENT)]
    if steps > 1:       # the last step alone: the law's state before it is BatchRun.last
        bounds[-1:] = [(bounds[-1][0], steps - 1), (steps - 1, steps)] if bounds[-1][1] - bounds[-1][0] > 1 \
            else bounds[-1:]
    last, steps_run = (law.state_columns() if steps == 0 else None), 0      # no step: the state as it is
    for start, end in (bound for bound in bounds if bound[1] > bound[0]):
        if end == steps:
            last = law.state_columns()
        t_ns = np.arange(start, end, dtype=np.int64) * period_ns
        reference = np.ascontiguousarray(np.stack(trajectory.sample_many_ns(t_ns), axis=1))   # (K, 3, 2)
        for i in range(3):
            references[i][start:end] = reference[:, i]
        stage_times = t_ns[:, None, None] + offsets[None]                  # (K, S, 3)
        if kind == two_link.AFFINE:
            positions, velocities, _ = trajectory.sample_many_ns(stage_times.reshape(-1))
            stage_reference = np.concatenate((positions.reshape(*stage_times.shape, 2),
                                              velocities.reshape(*stage_times.shape, 2)), axis=3)
            stage_reference = stage_reference.reshape(len(t_ns), len(offsets), 12)
        else:
            stage_reference = np.zeros((len(t_ns), len(offsets), 12))
        table = no_table
        if tabulate:
            disturbance = plan.disturbance
            table = np.array([[[disturbance(t * 1e-9, None, None) for t in stage] for stage in times]
                              for times in stage_times.tolist()], dtype=float).transpose(3, 0, 1, 2, 4).copy()
        if noisy.any():
            block = start // BLOCK
            noise = np.stack([np.zeros((end - start, 4)) if item is None else
                              item.block(block)[start - block * BLOCK:end - block * BLOCK] for item in noises])
        else:
            noise = np.zeros((size, 1, 4))
        rows = slice(start, end) if internals else slice(0, 1)
        scratch = record_internals[rows] if internals else np.empty((end - start, size, width))
        ran = loop.closed_loop(start, q, qd, law.kind, law.integral, law.with_truth, law.model.constants,
                               law.true_model.constants, law.gains, law.state, law.truth, dt_first, dt,
                               reference, stage_reference, plan.model.constants, plan.steps, kind, table,
                               plan.affine, noisy, noise, sigma, controller_limit, plant_limit, state_limit, stop,
                               record["q"][start:end], record["qd"][start:end], record["tau"][start:end],
                               scratch, diverged_step, diverged_kind)
        if not internals and ran:
            record_internals[0] = scratch[ran - 1]
        steps_run = start + ran
        if ran < end - start:
            break
    return LoopRun(steps_run=steps_run, diverged_step=diverged_step, diverged_kind=diverged_kind, final_q=q,
                   final_qd=qd, last=last, internals=record_internals, q_d=references[0], qd_d=references[1],
                   qdd_d=references[2], **record)
