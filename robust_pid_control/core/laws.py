"""The control laws: the paper's two robust adaptive PID laws, the two adaptive PD baselines,
and two classic references, behind a registry keyed by the controller's ``law`` parameter.

Every law is sampled: ``update(q, qd, reference, dt)`` returns τ_k from the state at sample k
and then advances the law's internal state (∫e, P̂, b̂, ε) by one control period with forward
Euler (ε exactly, ε_{k+1} = ε_k e^{−λ₂ dt}). The snapshot holds the values τ_k was computed from.
"""

import math
import warnings
from operator import mul, sub, truediv

import numpy as np

from robust_pid_control.core.base_parameters import convert_estimate, estimate_coordinates
from robust_pid_control.core.batch import LawBatch
from robust_pid_control.core.consistency import (
    ADAPTATIONS,
    PARAMETERS_PER_LINK,
    BregmanTerm,
    is_consistent,
    project,
    smallest_eigenvalues,
)

# Per-joint internals, in publication order: e (rad), ė (rad/s), ∫e (rad·s), x (rad/s), τ (N·m).
PER_JOINT = ("e", "de", "ie", "x", "tau")


class GainError(ValueError):
    """A gain or setting is invalid; the message names it, the value and the rule."""


def _vector(settings, key, length, positive=True, names=None):
    """``settings[key]`` as a (length,) array; ``names`` (one per entry: the joints) are named in
    the error for a wrong length and for the first bad entry."""
    value = np.asarray(settings[key], dtype=float).reshape(-1)
    if value.shape != (length,):
        listing = f" ({', '.join(names)})" if names else ""
        raise GainError(f"{key} = {value.tolist()}: must have {length} entries (one per "
                        f"{'parameter' if key in ('phi', 'p_hat0') else 'joint'}{listing}), got {value.size}")
    good = np.isfinite(value) & (value > 0) if positive else np.isfinite(value)
    if not np.all(good):
        first = int(np.argmin(good))
        where = f" ({names[first]}: {value[first]})" if names else ""
        raise GainError(f"{key} = {value.tolist()}: every entry must be a finite number{' > 0' if positive else ''}"
                        f"{where}")
    return value


def _positive(settings, key):
    value = float(settings[key])
    if not (math.isfinite(value) and value > 0):
        raise GainError(f"{key} = {settings[key]!r}: must be a finite number > 0")
    return value


def _non_negative(settings, key):
    value = float(settings[key])
    if not (math.isfinite(value) and value >= 0):
        raise GainError(f"{key} = {settings[key]!r}: must be a finite number >= 0")
    return value


def _gain_matrix(settings, key, size):
    """Φ: a diagonal (``size`` entries) or a full ``size``×``size`` matrix, symmetric p.d."""
    raw = np.asarray(settings[key], dtype=float)
    if raw.size == 1:                       # one value for every parameter: φ I
        matrix = np.diag(np.full(size, float(raw.reshape(-1)[0])))
    elif raw.size == size:
        matrix = np.diag(raw.reshape(-1))
    elif raw.size == size * size:
        matrix = raw.reshape(size, size)
    else:
        raise GainError(f"{key} has {raw.size} entries: give {size} (diagonal), {size * size} "
                        f"(row-major {size}x{size} matrix) or 1 (the same for every parameter)")
    if not np.all(np.isfinite(matrix)) or not np.allclose(matrix, matrix.T, rtol=0, atol=1e-12):
        raise GainError(f"{key} = {matrix.tolist()}: must be symmetric positive definite (not symmetric)")
    if np.linalg.eigvalsh(matrix).min() <= 0:
        raise GainError(f"{key} = {matrix.tolist()}: must be symmetric positive definite "
                        f"(smallest eigenvalue {np.linalg.eigvalsh(matrix).min():.3g} <= 0)")
    return matrix


DEFAULT_SETTINGS = {
    # The paper's gains, eq. (45), and Sec. 4.2.
    # ki = [] (the default): K_I = K_D, the proof's condition (28); so changing kd alone retunes both.
    "kp": [1000.0, 400.0], "kd": [180.0, 150.0], "ki": [], "gamma": 5.0,
    "phi": [5.0, 5.0, 5.0], "bound": [2.0, 3.0, 6.0, 1.0],
    "lambda1": 40.0, "lambda2": 40.0,
    # Not printed in the paper (NOTES.md): P̂(0) = 0, b̂(0) = 0 (eq. 33), ε(0) = 1.
    "p_hat0": [0.0, 0.0, 0.0], "b_hat0": 0.0, "epsilon0": 1.0,
    # Off by default (paper behaviour); see docs/paper.md.
    "allow_kd_ne_ki": False, "boundary_layer": 0.0, "epsilon_floor": 0.0, "bound_leakage": 0.0,
    # How P̂ adapts (issue 24): the paper's gradient (10), or kept a real body (URDF, barycentric).
    "adaptation": "gradient", "bregman_gain": [1.0], "projection_floor": 1e-8,
}


class ControlLaw:
    """Common state handling. Subclasses set ``name``, ``equations`` and the flags below; the
    equations of every law in array form are ``core.batch.LawBatch``'s."""

    name = ""
    equations = ""
    adaptive = False      # owns P̂ (eq. 10)
    integral = False      # owns ∫e
    bound_adaptive = False  # owns b̂, ε (eqs. 33, 34)

    def __init__(self, model, settings=None, *, truth=None, warn=None, joint_names=None):
        """``model``: the nominal model (its regressor structure for the adaptive laws, all of
        M, C, G for the classic references). ``settings``: overrides of ``DEFAULT_SETTINGS``.
        ``truth``: optional ``(true_model, true_bound_sum)`` for the Lyapunov value.
        ``warn``: callable for warnings (default ``warnings.warn``). ``joint_names`` label the
        snapshot (default joint1..n)."""
        merged = {**DEFAULT_SETTINGS, **(settings or {})}
        unknown = sorted(set(merged) - set(DEFAULT_SETTINGS))
        if unknown:
            raise GainError(f"unknown law settings {unknown}; valid: {sorted(DEFAULT_SETTINGS)}")
        self.model = model
        self.n = model.n_joints
        self.m = model.n_parameters
        self._warn = warn or (lambda message: warnings.warn(message, stacklevel=3))
        self.truth = truth
        self.joint_names = list(joint_names or [f"joint{i + 1}" for i in range(self.n)])
        self.settings = merged
        # (truth, (P true, as a list, true M(q) float closure)) once the Lyapunov value needs it
        self._truth_cache = (None, None)
        self._psi_cache = (None, None)      # (model, its regressor_function())
        self._decay_cache = (None, None, None)  # (λ₂, dt, e^{−λ₂ dt}) of (34)
        self._batch = None      # the law as a batch of one (core/batch.py): the array form
        self._validate(merged)
        self.labels = self._labels()
        self.reset()

    # -- configuration -------------------------------------------------------------------
    def _validate(self, s):
        self.kp = _vector(s, "kp", self.n, names=self.joint_names)
        self.kd = _vector(s, "kd", self.n, names=self.joint_names)
        self.gamma = _positive(s, "gamma")

    def _labels(self):
        labels = [f"{kind}/{joint}" for kind in PER_JOINT for joint in self.joint_names]
        if self.adaptive:
            labels += [f"p_hat/p{i + 1}" for i in range(self.m)]
        if self.bound_adaptive:
            labels += ["b_hat", "epsilon"]
        if self.truth is not None and self.has_lyapunov:
            labels.append("lyapunov")
        return labels

    has_lyapunov = False

    def velocity_gain(self, mass_matrix):
        """Matrix A with v̇ ≈ −A v for the velocity error under this law (sampling estimate)."""
        return np.linalg.solve(mass_matrix, np.diag(self.kd)) + self.gamma * np.eye(self.n)

    # -- state ---------------------------------------------------------------------------
    # ∫e (and P̂ below) are kept as lists of Python floats, the form the 2-joint hot path works
    # on; the public attributes read as fresh arrays and accept any 1-D sequence.
    @property
    def integral_error(self):
        """∫e (rad·s), (n,) array (a copy: assign to change it)."""
        return np.array(self._integral_error, dtype=float)

    @integral_error.setter
    def integral_error(self, value):
        self._integral_error = np.asarray(value, dtype=float).tolist()

    def reset(self):
        """Back to the initial internal state (∫e = 0, P̂ = P̂(0), b̂ = b̂(0), ε = ε(0))."""
        self._integral_error = [0.0] * self.n
        self._snapshot = np.zeros(len(self.labels))

    def carry_over_from(self, other):
        """Take what a run-time switch keeps from the previous law: P̂ when both adapt it.

        ∫e, b̂ and ε restart (they belong to one law's proof and would jolt the new law)."""

    def update(self, q, qd, reference, dt):
        """τ_k for state (q, q̇) and reference (q_d, q̇_d, q̈_d) (float sequences); then advance
        by ``dt`` s."""
        return self.update_generic(q, qd, reference, dt)

    def update_generic(self, q, qd, reference, dt):
        """``update`` in n-DOF array form: the law as a batch of one scenario (``core.batch.LawBatch``,
        the code a sweep's batches run), for any ``ManipulatorModel``."""
        q, qd = (np.asarray(v, dtype=float).reshape(1, -1) for v in (q, qd))
        q_d, qd_d, qdd_d = (np.asarray(v, dtype=float).reshape(1, -1) for v in reference)
        batch = self._batch
        if batch is None or batch.model.models[0] is not self.model:
            batch = self._batch = LawBatch([self])
        else:
            batch.load([self])
        tau, e, de, x, pending = batch.torque(q, qd, q_d, qd_d, qdd_d)
        self._q = q[0]
        self._record(e[0], de[0], x[0], tau[0], batch)
        batch.advance(e, x, pending, dt)
        batch.store([self])
        return tau[0]

    def snapshot(self):
        """The law's internals at the last update, a vector ordered like ``labels``."""
        return np.array(self._snapshot, dtype=float)

    def snapshot_dict(self):
        return dict(zip(self.labels, self.snapshot().tolist(), strict=True))

    def _record(self, e, de, x, tau, batch):
        """The snapshot from the values τ was computed from: the state still in ``batch`` (a
        ``LawBatch`` of this law alone, loaded and not yet advanced)."""
        if not self.adaptive:
            self._snapshot = np.concatenate((e, de, np.zeros(self.n), x, tau))
            return
        ie, p_hat = batch.integral_error[0], batch.parameter_estimate[0]
        parts = [e, de, ie, x, tau, p_hat]
        if self.bound_adaptive:
            parts.append((self.bound_estimate, self.epsilon))
        if self.truth is not None:
            parts.append((self._lyapunov_value(x, e, ie, p_hat, self._q),))
        self._snapshot = np.concatenate(parts)


class PDGravity(ControlLaw):
    """PD plus gravity compensation with the nominal model: τ = −K_P e − K_D ė + Ĝ(q)."""

    name = "pd_gravity"
    equations = "classic reference (not in the paper)"

    def velocity_gain(self, mass_matrix):
        return np.linalg.solve(mass_matrix, np.diag(self.kd))


class ComputedTorque(ControlLaw):
    """Computed torque with the nominal model: τ = M̂(q)(q̈_d − K_D ė − K_P e) + Ĉ q̇ + Ĝ.

    Here K_P (1/s²) and K_D (1/s) are acceleration gains: the error obeys ë + K_D ė + K_P e = 0
    when the nominal model is exact and there is no disturbance."""

    name = "computed_torque"
    equations = "classic reference (not in the paper)"

    def velocity_gain(self, mass_matrix):
        return np.diag(self.kd)


class _AdaptiveLaw(ControlLaw):
    """Shared structure of eqs. (3)–(10), (31)–(34) and their PD analogues ([25], [26])."""

    adaptive = True
    has_lyapunov = True

    def _validate(self, s):
        super()._validate(s)
        self.phi = _gain_matrix(s, "phi", self.m)
        self._phi_inverse = np.linalg.inv(self.phi)
        self._phi_rows, self._phi_inverse_rows = self.phi.tolist(), self._phi_inverse.tolist()
        diagonal = np.array_equal(self.phi, np.diag(np.diag(self.phi)))
        self._phi_diagonal = np.diag(self.phi).tolist() if diagonal else None
        # The 2-joint form unrolls the sums over P̂ for m = 3 (test_laws.py checks it against the
        # loops it replaces, to the bit).
        self._three_parameters = self.m == 3
        # An empty p_hat0 is P̂(0) = 0 whatever the number of parameters.
        self.p_hat0 = _vector(s, "p_hat0", self.m, positive=False) if np.size(s["p_hat0"]) else np.zeros(self.m)
        if self.integral:
            # An empty ki follows kd: K_I = K_D, condition (28).
            self.ki = _vector(s, "ki", self.n, names=self.joint_names) if len(s["ki"]) else self.kd.copy()
            if not np.array_equal(self.ki, self.kd):
                message = (f"kd = {self.kd.tolist()} and ki = {self.ki.tolist()} differ: the stability "
                           f"proof of {self.name} needs K_D = K_I (condition (28))")
                if not bool(s["allow_kd_ne_ki"]):
                    raise GainError(message + "; set allow_kd_ne_ki: true to run anyway, or ki: [] "
                                    "for K_I = K_D")
                self._warn(message + "; running anyway because allow_kd_ne_ki is set")
        bound = np.asarray(s["bound"], dtype=float).reshape(-1)
        if bound.shape != (4,) or not np.all(np.isfinite(bound)) or np.any(bound < 0):
            raise GainError(f"bound = {bound.tolist()}: must be 4 finite numbers b1..b4 >= 0 (C2)")
        self.bound = bound if self.integral else np.append(bound[:3], 0.0)
        # Float copies for the hot path; the weights of e and ∫e in (12).
        self._minus_kp, self._kd = (-self.kp).tolist(), self.kd.tolist()
        self._ki = self.ki.tolist() if self.integral else None
        self._e_weights = self.kp + self.gamma * self.kd
        self._ie_weights = self.kp + self.gamma * self.ki if self.integral else None
        self._e_weight = self._e_weights.tolist()
        self._ie_weight = self._ie_weights.tolist() if self.integral else None
        self._phi_inverse_diagonal = 1.0 / np.diag(self.phi) if diagonal else None
        self._validate_adaptation(s)
        if self.bound_adaptive:
            self.lambda1 = _positive(s, "lambda1")
            self.lambda2 = _positive(s, "lambda2")
            epsilon0 = float(s["epsilon0"])
            if not math.isfinite(epsilon0) or epsilon0 == 0:
                raise GainError(f"epsilon0 = {s['epsilon0']!r}: must be finite and != 0 (eq. 34: ε(0) ≠ 0)")
            self.epsilon0 = epsilon0
            self.b_hat0 = _non_negative(s, "b_hat0")
            self.epsilon_floor = _non_negative(s, "epsilon_floor")
            self.bound_leakage = _non_negative(s, "bound_leakage")
        else:
            self.boundary_layer = _non_negative(s, "boundary_layer")

    def _validate_adaptation(self, s):
        """adaptation, bregman_gain (γ per link) and projection_floor (ε) of issue 24."""
        self.adaptation = s["adaptation"]
        if self.adaptation not in ADAPTATIONS:
            raise GainError(f"adaptation = {self.adaptation!r}: must be one of {', '.join(ADAPTATIONS)}")
        self.projection_floor = _positive(s, "projection_floor")
        barycentric = getattr(self.model, "barycentric", False)
        if self.adaptation != "gradient" and not barycentric:
            raise GainError(f"adaptation = {self.adaptation!r} needs barycentric parameters of a URDF model (10 "
                            "per link: robot ur5, panda, two_link_paper or a URDF file, parameterization: "
                            "barycentric); the paper's closed-form arm and base parameters adapt by gradient only")
        self.bregman_gain = None
        if barycentric:
            links = self.m // PARAMETERS_PER_LINK
            gain = np.asarray(s["bregman_gain"], dtype=float).reshape(-1)
            gain = np.full(links, gain[0]) if gain.size == 1 else gain
            if gain.size != links or not np.all(np.isfinite(gain) & (gain > 0)):
                raise GainError(f"bregman_gain = {np.asarray(s['bregman_gain']).tolist()}: must be one finite "
                                f"number > 0 for every link, or {links} of them (one per link)")
            self.bregman_gain = gain
        if self.adaptation == "gradient":
            return
        if not np.size(s["p_hat0"]):        # P̂(0) = 0 is no body: start from the URDF's own P
            self.p_hat0 = np.asarray(self.model.parameters(), dtype=float)
        if not is_consistent(self.p_hat0):
            worst = smallest_eigenvalues(self.p_hat0)
            raise GainError(f"p_hat0 is not a real body (link {int(np.argmin(worst)) + 1}'s pseudo-inertia has "
                            f"smallest eigenvalue {worst.min():.3g} <= 0): adaptation = {self.adaptation!r} keeps P̂ a "
                            "body and "
                            "must start from one; p_hat0: [] starts from the URDF's own parameters")

    @property
    def parameter_estimate(self):
        """P̂, (m,) array (a copy: assign to change it)."""
        return np.array(self._parameter_estimate, dtype=float)

    @parameter_estimate.setter
    def parameter_estimate(self, value):
        self._parameter_estimate = np.asarray(value, dtype=float).tolist()

    def reset(self):
        super().reset()
        self._parameter_estimate = self.p_hat0.tolist()
        if self.bound_adaptive:
            self.bound_estimate = self.b_hat0
            self.epsilon = self.epsilon0

    def carry_over_from(self, other):
        """P̂ from ``other`` when it adapts one: as is when the sizes agree, converted between the
        barycentric and base parameters of the same model (``core.base_parameters.convert_estimate``:
        Ψ P̂ unchanged), else not at all."""
        if not getattr(other, "adaptive", False):
            return
        estimate = (other.parameter_estimate if other.m == self.m
                    else convert_estimate(other.model, self.model, other.parameter_estimate))
        if estimate is None:
            return
        if self.adaptation != "gradient" and not is_consistent(estimate):
            # a gradient law's P̂ is rarely a body: the nearest one (the Bregman step needs Ĵ ≻ 0)
            self._warn(f"{other.name}'s P̂ is not a real body (smallest pseudo-inertia eigenvalue "
                       f"{smallest_eigenvalues(estimate).min():.3g}): {self.name} with adaptation "
                       f"{self.adaptation} takes its projection onto eigenvalues >= {self.projection_floor:g}")
            estimate = project(estimate, self.projection_floor)
        self.parameter_estimate = estimate

    def lyapunov(self, x, e):
        """(12) / (35) with the true model and bound at the last update's state; the PD analogue
        drops the ∫e terms."""
        return self._lyapunov_value(np.asarray(x, dtype=float), np.asarray(e, dtype=float), self.integral_error,
                                    self.parameter_estimate, np.asarray(self._q, dtype=float))

    def _lyapunov_value(self, x, e, ie, p_hat, q):
        """``lyapunov`` from arrays: x, e, ∫e (n,), P̂ (m,) and the state q τ was computed at."""
        p_tilde = p_hat - self._true_parameters()
        value = x @ (self.truth[0].mass_matrix(q) @ x) + e @ (self._e_weights * e)
        if self.adaptation == "bregman":        # Σ γᵢ d(Jᵢ ‖ Ĵᵢ) in place of ½ P̃ᵀ Φ⁻¹ P̃
            value += 2.0 * self._bregman_term()(p_hat)
        else:
            inverse = self._phi_inverse_diagonal
            value += p_tilde @ (p_tilde * inverse if inverse is not None else self._phi_inverse @ p_tilde)
        if self.integral:
            value += ie @ (self._ie_weights * ie)
        return 0.5 * (value + self._bound_lyapunov_terms())

    def _bound_lyapunov_terms(self):
        """λ1⁻¹ b̃² + λ2⁻¹ ε² of (35) (0 for the known-bound laws)."""
        if not self.bound_adaptive:
            return 0.0
        return (self.truth[1] - self.bound_estimate) ** 2 / self.lambda1 + self.epsilon**2 / self.lambda2

    def _bregman_term(self):
        """The ``BregmanTerm`` of the current truth (built again when the truth changes)."""
        truth = self._true_parameters()
        cached = getattr(self, "_bregman_cache", None)
        if cached is None or cached.p_true is not truth:
            cached = self._bregman_cache = BregmanTerm(truth, self.bregman_gain)
        return cached

    def _true_parameters(self):
        cached = self._truth_cache
        if cached[0] is not self.truth:
            true_model = self.truth[0]
            p_true = estimate_coordinates(self.model, true_model)      # base parameters if P̂ is
            cached = self._truth_cache = (self.truth, (p_true, p_true.tolist(), true_model.mass_function()))
        return cached[1][0]

    # -- the 2-joint scalar form ---------------------------------------------------------
    # numpy's per-call overhead on 2-vectors is several times the arithmetic, so for n = 2 the
    # same equations run on Python floats, in the same operation order as the array form.

    def update(self, q, qd, reference, dt):
        """As ``ControlLaw.update``. A 2-joint law runs the scalar form below: the same
        equations on Python floats (test_batch.py checks it against ``update_generic``, to the bit)."""
        if self.n != 2:
            return self.update_generic(q, qd, reference, dt)
        # Sequences other than arrays are unpacked as two floats (ValueError for another length).
        q1, q2 = q.tolist() if isinstance(q, np.ndarray) else map(float, q)
        v1, v2 = qd.tolist() if isinstance(qd, np.ndarray) else map(float, qd)
        q_d, qd_d, qdd_d = reference
        r1, r2 = q_d.tolist() if isinstance(q_d, np.ndarray) else map(float, q_d)
        rv1, rv2 = qd_d.tolist() if isinstance(qd_d, np.ndarray) else map(float, qd_d)
        ra1, ra2 = qdd_d.tolist() if isinstance(qdd_d, np.ndarray) else map(float, qdd_d)
        self._q = q1, q2
        gamma, (kp1, kp2), (kd1, kd2) = self.gamma, self._minus_kp, self._kd
        e1, e2, de1, de2 = q1 - r1, q2 - r2, v1 - rv1, v2 - rv2
        i1, i2 = self._integral_error
        integral = self.integral
        if integral:
            ki1, ki2 = self._ki
            x1, x2 = de1 + gamma * e1 + i1, de2 + gamma * e2 + i2                   # (3)
            qdk1, qdk2 = rv1 - gamma * e1 - i1, rv2 - gamma * e2 - i2               # (3)
            qddk1, qddk2 = ra1 - gamma * de1 - e1, ra2 - gamma * de2 - e2           # d/dt of (3)
            f1, f2 = kp1 * e1 - kd1 * de1 - ki1 * i1, kp2 * e2 - kd2 * de2 - ki2 * i2
            ie_norm = math.sqrt(i1 * i1 + i2 * i2)
        else:
            x1, x2 = de1 + gamma * e1, de2 + gamma * e2                             # [25], [26]
            qdk1, qdk2 = rv1 - gamma * e1, rv2 - gamma * e2
            qddk1, qddk2 = ra1 - gamma * de1, ra2 - gamma * de2
            f1, f2 = kp1 * e1 - kd1 * de1, kp2 * e2 - kd2 * de2
            ie_norm = 0.0
        model, psi = self._psi_cache
        if model is not self.model:
            psi = self._regressor_function()
        psi1, psi2 = psi(q1, q2, v1, v2, qdk1, qdk2, qddk1, qddk2)                 # Ψ of (5)
        e_norm, de_norm = math.sqrt(e1 * e1 + e2 * e2), math.sqrt(de1 * de1 + de2 * de2)
        bound_adaptive = self.bound_adaptive
        if bound_adaptive:      # (32): (b̂ξ)² / ((b̂ξ)‖x‖ + ε²), 0 for 0/0; ξ and ‖x‖ kept for (33)
            b_hat, epsilon = self.bound_estimate, self.epsilon
            xi, x_norm = max(1.0, e_norm, de_norm, ie_norm), math.sqrt(x1 * x1 + x2 * x2)
            bxi = b_hat * xi
            denominator = bxi * x_norm + epsilon**2
            factor = 0.0 if denominator == 0.0 else bxi * bxi / denominator
            u1, u2 = -factor * x1, -factor * x2
        else:
            u1, u2 = self._robust_pair(x1, x2, e_norm, de_norm, ie_norm)
        p_hat = self._parameter_estimate
        # (7) / (31). ΨP̂ row by row; sum() adds left to right from 0 (in 3.11), so with m = 3
        # parameters (the 2-link arm, eq. 44) it is unrolled as 0.0 + ψ_i1 P̂_1 + ψ_i2 P̂_2 + ψ_i3 P̂_3.
        three = self._three_parameters
        if three:
            (a1, a2, a3), (b1, b2, b3), (h1, h2, h3) = psi1, psi2, p_hat
            tau1 = f1 + (0.0 + a1 * h1 + a2 * h2 + a3 * h3) + u1
            tau2 = f2 + (0.0 + b1 * h1 + b2 * h2 + b3 * h3) + u2
        else:
            tau1 = f1 + sum(map(mul, psi1, p_hat)) + u1
            tau2 = f2 + sum(map(mul, psi2, p_hat)) + u2
        # The snapshot stays a list of floats on this path (``snapshot()`` makes the array).
        snapshot = self._snapshot = [e1, e2, de1, de2, i1, i2, x1, x2, tau1, tau2, *p_hat]
        if bound_adaptive:
            snapshot += (b_hat, epsilon)
        if self.truth is not None:
            snapshot.append(self._lyapunov_two_joint(x1, x2, e1, e2, i1, i2, p_hat, q1, q2))
        # (10), forward Euler: P̂ ← P̂ − dt Φ Ψᵀ x, Ψᵀx = x1 Ψ_1 + x2 Ψ_2 (rows of Ψ).
        phi_diagonal = self._phi_diagonal
        if phi_diagonal is not None and three:      # Φ = diag(φ), as in the paper (45); m = 3
            phi1, phi2, phi3 = phi_diagonal
            self._parameter_estimate = [h1 - dt * (phi1 * (x1 * a1 + x2 * b1)), h2 - dt * (phi2 * (x1 * a2 + x2 * b2)),
                                        h3 - dt * (phi3 * (x1 * a3 + x2 * b3))]
        elif phi_diagonal is not None:
            self._parameter_estimate = [p - dt * (phi * (x1 * a + x2 * b))
                                        for p, phi, a, b in zip(p_hat, phi_diagonal, psi1, psi2, strict=True)]
        else:
            psi_t_x = [x1 * a + x2 * b for a, b in zip(psi1, psi2, strict=True)]
            self._parameter_estimate = [p - dt * sum(map(mul, row, psi_t_x))
                                        for p, row in zip(p_hat, self._phi_rows, strict=True)]
        if integral:
            self._integral_error = [i1 + dt * e1, i2 + dt * e2]
        if bound_adaptive:      # (33), (34) with ξ, ‖x‖ from above
            self.bound_estimate = b_hat + dt * (self.lambda1 * xi * x_norm - self.bound_leakage * b_hat)   # (33)
            # e^{−λ₂ dt} is kept for the last (λ₂, dt): dt is the control period throughout a run.
            lambda2, (cached_lambda2, cached_dt, decay) = self.lambda2, self._decay_cache
            if cached_lambda2 != lambda2 or cached_dt != dt:
                decay = math.exp(-lambda2 * dt)
                self._decay_cache = (lambda2, dt, decay)
            self.epsilon = max(epsilon * decay, self.epsilon_floor)                                # (34)
        return np.array((tau1, tau2))

    def _regressor_function(self):
        """The model's float Ψ closure (``regressor_function``), kept until ``model`` changes."""
        self._psi_cache = (self.model, self.model.regressor_function())
        return self._psi_cache[1]

    def _lyapunov_two_joint(self, x1, x2, e1, e2, i1, i2, p_hat, q1, q2):
        """``lyapunov`` in scalar form, from the values at the state (q1, q2) τ was computed for."""
        truth = self.truth
        cached = self._truth_cache
        if cached[0] is not truth:
            self._true_parameters()
            cached = self._truth_cache
        p_true, mass = cached[1][1], cached[1][2]
        (m11, m12), (m21, m22) = mass(q1, q2)
        w1, w2 = self._e_weight
        value = x1 * (m11 * x1 + m12 * x2) + x2 * (m21 * x1 + m22 * x2) + w1 * e1 * e1 + w2 * e2 * e2
        phi_diagonal = self._phi_diagonal
        if phi_diagonal is not None and self._three_parameters:    # Σ p̃_j² / φ_j, unrolled as sum() adds
            (h1, h2, h3), (t1, t2, t3), (phi1, phi2, phi3) = p_hat, p_true, phi_diagonal
            t1, t2, t3 = h1 - t1, h2 - t2, h3 - t3
            value += 0.0 + t1 * t1 / phi1 + t2 * t2 / phi2 + t3 * t3 / phi3
        elif phi_diagonal is not None:              # Σ p̃_j² / φ_j
            p_tilde = list(map(sub, p_hat, p_true))
            value += sum(map(truediv, map(mul, p_tilde, p_tilde), phi_diagonal))
        else:
            p_tilde = list(map(sub, p_hat, p_true))
            value += sum(map(mul, p_tilde, [sum(map(mul, row, p_tilde)) for row in self._phi_inverse_rows]))
        if self.integral:
            w1, w2 = self._ie_weight
            value += w1 * i1 * i1 + w2 * i2 * i2
        if self.bound_adaptive:                     # _bound_lyapunov_terms: λ1⁻¹ b̃² + λ2⁻¹ ε² of (35)
            return 0.5 * (value + ((truth[1] - self.bound_estimate) ** 2 / self.lambda1
                                   + self.epsilon**2 / self.lambda2))
        return 0.5 * (value + 0.0)


class _KnownBound(_AdaptiveLaw):
    def _robust_pair(self, x1, x2, e_norm, de_norm, ie_norm):
        """(9) for two joints on floats (norms ‖e‖, ‖ė‖, ‖∫e‖): v_i = −(b1 + b2‖e‖ + b3‖ė‖ +
        b4‖∫e‖) sgn(x_i), or sat(x_i/φ) with a boundary layer φ."""
        b1, b2, b3, b4 = self._bound
        gain = b1 + b2 * e_norm + b3 * de_norm + b4 * ie_norm
        if self.boundary_layer > 0:
            layer = self.boundary_layer
            return -gain * min(max(x1 / layer, -1.0), 1.0), -gain * min(max(x2 / layer, -1.0), 1.0)
        # sgn as np.sign: 0 at 0, NaN for NaN.
        return (-gain * (1.0 if x1 > 0.0 else -1.0 if x1 < 0.0 else x1 * 0.0),
                -gain * (1.0 if x2 > 0.0 else -1.0 if x2 < 0.0 else x2 * 0.0))

    def _validate(self, s):
        super()._validate(s)
        self._bound = self.bound.tolist()


class _UnknownBound(_AdaptiveLaw):
    bound_adaptive = True


class RobustAdaptivePIDKnown(_KnownBound):
    """Robust adaptive PID, known disturbance bound: eqs. (3), (7)–(10); V of (12)."""

    name = "robust_adaptive_pid_known"
    equations = "(3), (7)-(10); Lyapunov (12)"
    integral = True


class RobustAdaptivePIDUnknown(_UnknownBound):
    """Robust adaptive PID, unknown bound: eqs. (3), (10), (31)–(34) (misprints corrected:
    Ψ(q, q̇, q̇k, q̈k) P̂ in (31), (33) is the rate of b̂); V of (35)."""

    name = "robust_adaptive_pid_unknown"
    equations = "(3), (10), (31)-(34); Lyapunov (35)"
    integral = True


class AdaptivePDKnown(_KnownBound):
    """Adaptive PD baseline [25], known bound: x = ė + γe, τ = −K_P e − K_D ė + ΨP̂ + V,
    v_i = −(b1 + b2‖e‖ + b3‖ė‖) sgn(x_i), dP̂/dt = −ΦΨᵀx (not printed in the paper; NOTES.md)."""

    name = "adaptive_pd_known"
    equations = "[25] as in NOTES.md (PD analogue of (7)-(10))"


class AdaptivePDUnknown(_UnknownBound):
    """Adaptive PD baseline [26], unknown bound: (32)–(34) with ξ = max(1, ‖e‖, ‖ė‖)."""

    name = "adaptive_pd_unknown"
    equations = "[26] as in NOTES.md (PD analogue of (31)-(34))"


LAWS = {cls.name: cls for cls in (RobustAdaptivePIDKnown, RobustAdaptivePIDUnknown, AdaptivePDKnown,
                                  AdaptivePDUnknown, PDGravity, ComputedTorque)}
PAPER_LAWS = ("robust_adaptive_pid_known", "robust_adaptive_pid_unknown",
              "adaptive_pd_known", "adaptive_pd_unknown")


def law_class(name):
    """The class registered under ``name``; a clear error listing the valid names otherwise."""
    try:
        return LAWS[name]
    except KeyError:
        raise GainError(f"law = {name!r}: unknown law; valid: {', '.join(LAWS)}") from None


def make_law(name, model, settings=None, **kwargs):
    """Build the law registered under ``name`` (see ``ControlLaw.__init__`` for the arguments)."""
    return law_class(name)(model, settings, **kwargs)


def delay_stability_limit(delay_periods):
    """The largest T·a for which v_{k+1} = v_k − T a v_{k−d} is stable: 2 sin(π / (4d + 2)).

    The roots of z^{d+1} − z^d + T a = 0 stay inside the unit circle for 0 < T a below this
    limit: 2 with no delay (d = 0, the zero-order hold alone), 1 with one period (d = 1, a
    command applied at the next update, as through ros2_control's topics), 0.618 with two."""
    d = int(delay_periods)
    if d < 0:
        raise ValueError(f"delay_periods = {delay_periods!r}: must be an integer >= 0")
    return 2.0 * math.sin(math.pi / (4 * d + 2))


def sampling_margin(law, model, period_s, configurations=None, delay_periods=0):
    """limit(d) / (T · max eig(A)) for the law's velocity-loop matrix A over joint configurations.

    A zero-order-hold loop v_{k+1} = (I − T A) v_{k−d}, each command applied ``delay_periods``
    = d periods late, is stable only if every eigenvalue of T·A is below
    ``delay_stability_limit(d)`` (2 for d = 0): a margin below 1 predicts divergence (the
    paper's gains at 1 kHz, or at 2 kHz with one period of delay; NOTES.md)."""
    if configurations is None:
        rng = np.random.default_rng(0)
        configurations = rng.uniform(-np.pi, np.pi, size=(64, model.n_joints))
    worst = max(np.max(np.real(np.linalg.eigvals(law.velocity_gain(model.mass_matrix(q)))))
                for q in configurations)
    return delay_stability_limit(delay_periods) / (period_s * worst)


SAMPLING_MARGIN_WARNING = 1.25


def sampling_warning(law, model, period_s, delay_periods=0):
    """A warning message when the control period is too long for the gains, else None.

    ``delay_periods``: whole periods between a state and the application of its command (0:
    applied at once, as arm_sim's lockstep loop does; 1: at the next update, ros2_control)."""
    margin = sampling_margin(law, model, period_s, delay_periods=delay_periods)
    if margin >= SAMPLING_MARGIN_WARNING:
        return None
    fastest = SAMPLING_MARGIN_WARNING / margin / period_s
    verdict = "the sampled loop is predicted to diverge" if margin < 1 else "the stability margin is thin"
    delay = f" and {delay_periods} period(s) of command delay" if delay_periods else ""
    return (f"control rate {1 / period_s:.0f} Hz is too low for law {law.name} with these gains{delay}: "
            f"{verdict} (margin {margin:.2f}; use >= {fastest:.0f} Hz or lower kd)")


def delay_advice(law, delay_periods):
    """A warning for an unknown-bound law run with command delay without ε floor and σ-leakage,
    else None. Their b̂ (33) only grows and ε (34) → 0: the gain of V (32) grows without bound,
    and with one period of delay they diverged within 5 s even at the rate the sampling check
    accepts (bench/delay_stability.py; test/test_command_delay.py)."""
    settings = law.settings
    if not delay_periods or not law.bound_adaptive or (settings["epsilon_floor"] > 0 and settings["bound_leakage"] > 0):
        return None
    return (f"law {law.name} with {delay_periods} period(s) of command delay: without epsilon_floor and "
            "bound_leakage its robust term's gain grows without bound and the delayed loop diverges even at the "
            "rate the sampling check accepts; set both (0.1 and 0.5 track, docs/architecture.md)")
