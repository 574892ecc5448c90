"""The laws and the models over a leading scenario axis: B laws of one class stepped together (a
sweep's batch), and a single run (B = 1): both call the same kernels (``core.kernels``), so a
batch of one is a single run by construction (the plant's: ``core.plant_batch``).

Arrays are (B, n) per joint, (B, m) per parameter, (B,) per scenario. ``model_batch(models)``
gives the paper arms' closed form (``kernels.two_link``); any other ``ManipulatorModel`` (n
joints, e.g. a URDF model: Pinocchio cannot run inside a kernel) is evaluated scenario by scenario
through its own methods, and the kernels do the rest.
"""

import functools

import numpy as np

from robust_pid_control.core.base_parameters import estimate_coordinates
from robust_pid_control.core.consistency import consistent_step
from robust_pid_control.core.kernels import law_terms, two_link
from robust_pid_control.core.model import TwoLinkPlanarArm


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
