"""The identifiable (base) parameters of a model: a smaller P for the adaptive laws.

The 10 barycentric parameters per body of a URDF arm (``UrdfArm``) are not all identifiable:
some never enter M, C or G (a first link turning about a fixed axis has only its inertia about
that axis in the dynamics), others only in fixed combinations. Adapting all of them (eq. 10)
drives estimates that no motion can inform. The base parameters are the standard remedy
(Gautier & Khalil 1990): stack the regressor at random states, W (N n × m); a column of W that
lies in the span of the columns before it is dependent, W_D = W_I β; then

    Ψ P = Ψ_I P_I + Ψ_D P_D = Ψ_I (P_I + β P_D),    so    Ψ_b = Ψ_I,  P_b = P_I + β P_D.

The column test is the diagonal of the triangular factor of W's QR decomposition (|R_jj| is the
part of column j outside the span of the columns before it), so the base parameters are the
first independent barycentric parameters in model order, each absorbing the dependent ones that
follow it. Which columns, and β, depend on the kinematics only: a payload or a mass error changes
P but not the structure, so the true plant's base parameters are ``project(plant.parameters())``.
"""

from functools import lru_cache

import numpy as np

from robust_pid_control.core.model import ManipulatorModel

# States sampled for W, the relative size of |R_jj| below which a column counts as dependent,
# and the seed that makes the structure (and so P̂'s meaning) the same in every process.
SAMPLES, TOLERANCE, SEED = 100, 1e-8, 2013


def independent_columns(stacked, tolerance=TOLERANCE):
    """Indices of the columns of ``stacked`` (rows × m) not in the span of the columns before them."""
    diagonal = np.abs(np.diag(np.linalg.qr(stacked, mode="r")))
    return np.flatnonzero(diagonal > tolerance * max(diagonal.max(), 1.0))


def sample_states(model, count, rng):
    """(q, q̇, q̇k, q̈k) rows at random: q inside the joint limits (±π where a joint has none)."""
    limits = getattr(model, "position_limits", None)
    n = model.n_joints
    low, high = (np.full(n, -np.pi), np.full(n, np.pi)) if limits is None else (limits[:, 0], limits[:, 1])
    low, high = np.where(np.isfinite(low), low, -np.pi), np.where(np.isfinite(high), high, np.pi)
    return [(rng.uniform(low, high), *rng.uniform(-2.0, 2.0, (3, n))) for _ in range(count)]


class BaseParameterModel(ManipulatorModel):
    """``model`` with its base parameters: Ψ_b = Ψ_I (n, r) and P_b = P_I + β P_D (module
    docstring); M, C, G and the forward dynamics are the model's own."""

    def __init__(self, model, samples=SAMPLES, seed=SEED):
        self.full_model = model
        self.n_joints = model.n_joints
        rng = np.random.default_rng(seed)
        stacked = np.vstack([model.regressor(*state) for state in sample_states(model, samples, rng)])
        self.independent = independent_columns(stacked)
        self.dependent = np.setdiff1d(np.arange(model.n_parameters), self.independent)
        if self.independent.size == 0:
            raise ValueError(f"{model!r}: no parameter enters the dynamics (the regressor is zero)")
        basis, dependent = stacked[:, self.independent], stacked[:, self.dependent]
        combination = np.linalg.lstsq(basis, dependent, rcond=None)[0]             # β, (r, m − r)
        # Entries at rounding level are structural zeros: dropped, so that P_b has no 1e-16 terms.
        combination[np.abs(combination) < 1e-10] = 0.0
        self.combination = combination
        residual = np.abs(basis @ self.combination - dependent).max(initial=0.0)
        if residual > 1e-6 * max(np.abs(stacked).max(), 1.0):
            raise ValueError(f"{model!r}: the dependent regressor columns are not combinations of the "
                             f"independent ones (residual {residual:.3g}); the base parameters are ill-defined")
        self.n_parameters = int(self.independent.size)
        names = getattr(model, "parameter_names", [f"p{i + 1}" for i in range(model.n_parameters)])
        # A base parameter that absorbs others is named after its first barycentric one, with a +.
        absorbs = self.combination != 0.0
        self.parameter_names = [names[j] + ("+" if absorbs[i].any() else "")
                                for i, j in enumerate(self.independent.tolist())]

    def __getattr__(self, name):        # joint names, limits, source, ...: the model's
        if name == "full_model":        # not set yet (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.full_model, name)

    def __repr__(self):
        return (f"BaseParameterModel({self.full_model!r}, {self.n_parameters} of "
                f"{self.full_model.n_parameters} parameters)")

    def projection(self):
        """T (r, m) with P_b = T P and Ψ = Ψ_b T: identity columns at the independent parameters, β at
        the dependent ones. A law on the full P with gain Φ is the base law with Φ_b = T Φ Tᵀ (its
        P̂ moves by T Φ Ψᵀ x = T Φ Tᵀ Ψ_bᵀ x in base coordinates): test_base_parameters.py."""
        matrix = np.zeros((self.n_parameters, self.full_model.n_parameters))
        matrix[np.arange(self.n_parameters), self.independent] = 1.0
        matrix[:, self.dependent] = self.combination
        return matrix

    def project(self, full):
        """P_b = P_I + β P_D of a full parameter vector (the model's, or a plant's of the same kinematics)."""
        full = np.asarray(full, dtype=float)
        return full[self.independent] + self.combination @ full[self.dependent]

    def parameters(self):
        return self.project(self.full_model.parameters())

    def regressor(self, q, qd, qd_k, qdd_k):
        return self.full_model.regressor(q, qd, qd_k, qdd_k)[:, self.independent]

    def mass_matrix(self, q):
        return self.full_model.mass_matrix(q)

    def coriolis_matrix(self, q, qd):
        return self.full_model.coriolis_matrix(q, qd)

    def gravity_vector(self, q):
        return self.full_model.gravity_vector(q)

    def forward_dynamics(self, q, qd, net_torque):
        return self.full_model.forward_dynamics(q, qd, net_torque)

    def inverse_dynamics(self, q, qd, qdd):
        return self.full_model.inverse_dynamics(q, qd, qdd)


def estimate_coordinates(nominal, true_model):
    """The true P in the coordinates of the estimates of a law on ``nominal``: ``true_model``'s P
    (its full one if it has base parameters itself) projected onto ``nominal``'s base parameters when
    ``nominal`` is a ``BaseParameterModel``, else ``true_model``'s P."""
    if not isinstance(nominal, BaseParameterModel):
        return true_model.parameters()
    full = true_model.full_model if isinstance(true_model, BaseParameterModel) else true_model
    if full.n_parameters != nominal.full_model.n_parameters or full.n_joints != nominal.n_joints:
        raise ValueError(f"the true model {full!r} has {full.n_joints} joints and {full.n_parameters} parameters, "
                         f"the nominal {nominal.full_model!r} {nominal.n_joints} and "
                         f"{nominal.full_model.n_parameters}: P cannot be put in its base parameters")
    return nominal.project(full.parameters())


def convert_estimate(source, target, estimate):
    """P̂ of a law on ``source`` as the P̂ of a law on ``target`` with the same Ψ P̂, when one is
    the other's ``BaseParameterModel``: T P̂ into the base parameters, the least-norm T⁺ P̂_b out
    of them (T has full row rank, so T T⁺ = I); None for unrelated models."""
    if isinstance(target, BaseParameterModel) and target.full_model is source:
        return target.project(estimate)
    if isinstance(source, BaseParameterModel) and source.full_model is target:
        return np.linalg.pinv(source.projection()) @ np.asarray(estimate, dtype=float)
    return None


@lru_cache(maxsize=16)
def base_parameter_model(model):
    """``BaseParameterModel(model)``, built once per model object (``load_arm`` caches those)."""
    return BaseParameterModel(model)
