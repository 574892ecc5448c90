"""The laws and the plant in array form with a leading scenario axis: B closed loops of one law
class stepped together (a sweep's batch), and the n-DOF form of single runs (B = 1).

Arrays are (B, n) per joint, (B, m) per parameter, (B,) per scenario. Every expression follows
the operation order of the 2-joint scalar fast path (``_AdaptiveLaw.update``,
``ArmPlant._two_link_rk4``), sums left to right and ε² by ``pow`` as Python does, so a batch
of the paper's arm reproduces single runs to the bit (test_batch.py).

``model_batch(models)`` vectorizes ``TwoLinkPlanarArm``s; any other ``ManipulatorModel`` (n
joints, e.g. a URDF model) is evaluated scenario by scenario through its own methods.
"""

import math

import numpy as np

from robust_pid_control.core.consistency import adapted_estimate
from robust_pid_control.core.disturbance import AffineDisturbance, NoDisturbance, SinusoidalDisturbance
from robust_pid_control.core.model import TwoLinkPlanarArm
from robust_pid_control.core.reference import NS_PER_S


def _sum(terms):
    """t0 + t1 + ... left to right (the order of the scalar code)."""
    terms = iter(terms)
    total = next(terms)
    for term in terms:
        total = total + term
    return total


# Row-wise products for the n-joint form. numpy >= 2.2's gufuncs dispatch in half einsum's time
# (a UR5 step makes five such calls); the numpy 1.26 of a ROS Jazzy install has einsum only. Each
# treats every row alike, so a batch of one and a batch of many agree to the bit either way.
_vecdot = getattr(np, "vecdot", None) or (lambda a, b: np.einsum("...i,...i->...", a, b))
_matvec = getattr(np, "matvec", None) or (lambda m, v: np.einsum("...ij,...j->...i", m, v))
_vecmat = getattr(np, "vecmat", None) or (lambda v, m: np.einsum("...i,...ij->...j", v, m))


def _norms(a, ordered):
    """‖a_b‖ per scenario of (B, n): left to right as the scalar path when ``ordered``, else one
    row-wise dot (n-joint models have no scalar path; 2n − 1 numpy calls per norm were a tenth of a UR5 step)."""
    if ordered:
        return np.sqrt(_sum(a[:, j] * a[:, j] for j in range(a.shape[1])))
    return np.sqrt(_vecdot(a, a))


def _one(value):
    """A single model's result as a batch of one (models may return any float sequence)."""
    return np.asarray(value, dtype=float)[None]


class ModelBatch:
    """B ``ManipulatorModel``s with n joints, evaluated one by one (the generic form)."""

    def __init__(self, models):
        self.models = list(models)
        self.n_joints, self.n_parameters = self.models[0].n_joints, self.models[0].n_parameters

    def _each(self, method, *arrays):
        return np.stack([getattr(model, method)(*(a[i] for a in arrays)) for i, model in enumerate(self.models)])

    def regressor(self, q, qd, qd_k, qdd_k):
        """Ψ (B, n, m) of eq. (5)."""
        return self._each("regressor", q, qd, qd_k, qdd_k)

    def gravity_vector(self, q):
        return self._each("gravity_vector", q)

    def mass_matrix(self, q):
        return self._each("mass_matrix", q)

    def coriolis_matrix(self, q, qd):
        return self._each("coriolis_matrix", q, qd)

    def forward_dynamics(self, q, qd, net_torque):
        """q̈ (B, n) of eq. (1) for net torques τ − u (B, n)."""
        return self._each("forward_dynamics", q, qd, net_torque)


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

    def forward_dynamics(self, q, qd, net_torque):
        return _one(self.model.forward_dynamics(q[0], qd[0], net_torque[0]))


class TwoLinkBatch(ModelBatch):
    """B ``TwoLinkPlanarArm``s in closed form, vectorized (the models' float closures, same order)."""

    def __init__(self, models):
        super().__init__(models)
        column = lambda values: np.array(values, dtype=float)   # noqa: E731
        p = [model._p for model in self.models]
        self.p1, self.p2, self.p3 = (column([v[i] for v in p]) for i in range(3))
        self.p12 = column([v[0] + v[1] for v in p])
        self.two_p3 = column([2.0 * v[2] for v in p])
        self.g = column([m.g for m in self.models])
        self.g1, self.g2 = column([m._g1 for m in self.models]), column([m._g2 for m in self.models])
        self.g_g2 = column([m.g * m._g2 for m in self.models])
        self.g_over_r1 = column([m.g / m.r1 for m in self.models])
        self.h_coefficient = column([m.m2 * m.r1 * m.r2 for m in self.models])
        self.gravity_1 = column([(m.m1 + m.m2) * m.r1 for m in self.models])
        self.gravity_2 = column([m.m2 * m.r2 for m in self.models])

    def regressor(self, q, qd, qd_k, qdd_k):
        """Ψ of eq. (44) as ``TwoLinkPlanarArm.regressor_function``."""
        q1, q2, v1, v2 = q[:, 0], q[:, 1], qd[:, 0], qd[:, 1]
        k1, k2, a1, a2 = qd_k[:, 0], qd_k[:, 1], qdd_k[:, 0], qdd_k[:, 1]
        s2, c2 = np.sin(q2), np.cos(q2)
        gravity_12 = self.g_over_r1 * np.cos(q1 + q2)
        psi12 = a1 + a2
        psi = np.empty((len(q1), 2, 3))
        psi[:, 0, 0] = a1 + self.g_over_r1 * np.cos(q1)
        psi[:, 0, 1] = psi12
        psi[:, 0, 2] = (2.0 * a1 + a2) * c2 - v2 * k1 * s2 - (v1 + v2) * k2 * s2 + gravity_12
        psi[:, 1, 0] = 0.0
        psi[:, 1, 1] = psi12
        psi[:, 1, 2] = v1 * k1 * s2 + a1 * c2 + gravity_12
        return psi

    def mass_matrix(self, q):
        c2 = np.cos(q[:, 1])
        m12 = self.p2 + self.p3 * c2
        return np.stack([np.stack([self.p12 + self.two_p3 * c2, m12], axis=1),
                         np.stack([m12, self.p2 + 0.0 * c2], axis=1)], axis=1)

    def coriolis_matrix(self, q, qd):
        h = self.h_coefficient * np.sin(q[:, 1])
        zero = 0.0 * h
        return np.stack([np.stack([-h * qd[:, 1], -h * (qd[:, 0] + qd[:, 1])], axis=1),
                         np.stack([h * qd[:, 0], zero], axis=1)], axis=1)

    def gravity_vector(self, q):
        c1, c12 = np.cos(q[:, 0]), np.cos(q[:, 0] + q[:, 1])
        return self.g[:, None] * np.stack([self.gravity_1 * c1 + self.gravity_2 * c12, self.gravity_2 * c12], axis=1)

    def forward_dynamics(self, q, qd, net_torque):
        """q̈ = M⁻¹(f − C q̇ − G) by Cramer's rule, as ``TwoLinkPlanarArm.acceleration_function``."""
        q1, q2, qd1, qd2 = q[:, 0], q[:, 1], qd[:, 0], qd[:, 1]
        c2, s2 = np.cos(q2), np.sin(q2)
        c12 = np.cos(q1 + q2)
        h = self.p3 * s2
        bias1 = -h * qd2 * qd1 - h * (qd1 + qd2) * qd2 + self.g * (self.g1 * np.cos(q1) + self.g2 * c12)
        bias2 = h * qd1 * qd1 + self.g_g2 * c12
        m11, m12 = self.p12 + self.two_p3 * c2, self.p2 + self.p3 * c2
        r1, r2 = net_torque[:, 0] - bias1, net_torque[:, 1] - bias2
        det = m11 * self.p2 - m12 * m12
        return np.stack([(self.p2 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det], axis=1)


def model_batch(models):
    """The fastest batch form for ``models``: closed form for the paper's arm, else one by one."""
    models = list(models)
    if all(type(model) is TwoLinkPlanarArm for model in models):
        return TwoLinkBatch(models)
    return SingleModelBatch(models) if len(models) == 1 else ModelBatch(models)


def _matrix_vector(matrix, vector):
    """(B, n, n) @ (B, n) as left-to-right sums."""
    return _sum(matrix[:, :, j] * vector[:, j, None] for j in range(vector.shape[1]))


def _state_of(law):
    """The objects that hold an adaptive law's state: its ∫e and P̂ lists (replaced, never mutated,
    on every update or assignment) and the floats b̂, ε. Kept (not their ids, which a new object
    may reuse) and compared by identity."""
    return (law, law._integral_error, law._parameter_estimate, getattr(law, "bound_estimate", None),
            getattr(law, "epsilon", None))


def _same_objects(first, second):
    return all(a is b for a, b in zip(first, second, strict=True))


class LawBatch:
    """B laws of one class (each with its own gains and nominal model), stepped together.

    ``torque`` gives τ_k and what the update needs; ``advance`` moves ∫e, P̂, b̂, ε one control
    period on (forward Euler, ε exactly); ``load``/``store`` exchange the state with law objects."""

    def __init__(self, laws, models=None):
        laws = list(laws)
        first = laws[0]
        if any(type(law) is not type(first) for law in laws):
            raise ValueError("a LawBatch holds laws of one class")
        self.kind, self.size = type(first), len(laws)
        self.adaptive, self.integral, self.bound_adaptive = first.adaptive, first.integral, first.bound_adaptive
        self.model = models if models is not None else model_batch(law.model for law in laws)
        # The paper arm's batch must equal its scalar float path bit for bit: sums left to right.
        # Other models (URDF arms: m = 10 per body) have no scalar path; einsum there, as the
        # left-to-right loop over 60-70 parameters cost ~25x a UR5 step's model calls.
        self._ordered = isinstance(self.model, TwoLinkBatch)
        stack = lambda name: np.array([getattr(law, name) for law in laws], dtype=float)   # noqa: E731
        self.kp, self.kd, self.gamma = stack("kp"), stack("kd"), stack("gamma")[:, None]
        self.minus_kp = -self.kp
        if not self.adaptive:
            return
        self.ki = stack("ki") if self.integral else None
        phi = stack("phi")
        self.phi = phi
        diagonal = all(law._phi_diagonal is not None for law in laws)
        self.phi_diagonal = np.array([law._phi_diagonal for law in laws]) if diagonal else None
        # Scenarios whose P̂ is kept a real body (issue 24): numpy steps after the gradient step.
        self.adaptations = [(i, law.adaptation, law.bregman_gain, law.projection_floor)
                            for i, law in enumerate(laws) if law.adaptation != "gradient"]
        self.bound = stack("bound")
        self.bound_columns = tuple(self.bound.T.copy())       # b1..b4 per scenario, (B,) each
        self.no_integral = np.zeros(self.size)                 # ‖∫e‖ of the PD laws
        if self.bound_adaptive:
            self.lambda1, self.lambda2 = stack("lambda1"), stack("lambda2")
            self.epsilon_floor, self.bound_leakage = stack("epsilon_floor"), stack("bound_leakage")
            self._decay = (None, None)
        else:
            self.boundary_layer = stack("boundary_layer")
            self.any_boundary_layer = bool(self.boundary_layer.any())
        self._stored = None
        self.load(laws)

    def load(self, laws):
        if not self.adaptive:
            return
        stored = self._stored       # a single law's state as the last ``store`` left it: still here
        if stored is not None and len(laws) == 1 and _same_objects(stored, _state_of(laws[0])):
            return
        self.integral_error = np.array([law._integral_error for law in laws], dtype=float)
        self.parameter_estimate = np.array([law._parameter_estimate for law in laws], dtype=float)
        if self.bound_adaptive:
            self.bound_estimate = np.array([law.bound_estimate for law in laws], dtype=float)
            self.epsilon = np.array([law.epsilon for law in laws], dtype=float)

    def store(self, laws):
        if not self.adaptive:
            return
        for i, law in enumerate(laws):
            law._integral_error = self.integral_error[i].tolist()
            law._parameter_estimate = self.parameter_estimate[i].tolist()
            if self.bound_adaptive:
                law.bound_estimate, law.epsilon = float(self.bound_estimate[i]), float(self.epsilon[i])
        self._stored = _state_of(laws[0]) if len(laws) == 1 else None

    def torque(self, q, qd, q_d, qd_d, qdd_d):
        """(τ, e, ė, x, pending) at states q, q̇ (B, n) for the references q_d, q̇_d, q̈_d (B, n)."""
        e, de = q - q_d, qd - qd_d
        gamma = self.gamma
        if not self.adaptive:
            x = de + gamma * e
            if self.kind.name == "computed_torque":       # M̂(q)(q̈_d − K_D ė − K_P e) + Ĉ q̇ + Ĝ
                acceleration = qdd_d - self.kd * de - self.kp * e
                model = self.model
                tau = (_matrix_vector(model.mass_matrix(q), acceleration)
                       + _matrix_vector(model.coriolis_matrix(q, qd), qd) + model.gravity_vector(q))
            else:                                          # −K_P e − K_D ė + Ĝ(q)
                tau = -self.kp * e - self.kd * de + self.model.gravity_vector(q)
            return tau, e, de, x, None
        ie = self.integral_error
        if self.integral:
            x = de + gamma * e + ie                        # (3)
            qd_k = qd_d - gamma * e - ie                   # (3)
            qdd_k = qdd_d - gamma * de - e                 # d/dt of (3)
            feedback = self.minus_kp * e - self.kd * de - self.ki * ie
            ie_norm = _norms(ie, self._ordered)
        else:
            x = de + gamma * e                             # [25], [26]
            qd_k = qd_d - gamma * e
            qdd_k = qdd_d - gamma * de
            feedback = self.minus_kp * e - self.kd * de
            ie_norm = self.no_integral
        psi = self.model.regressor(q, qd, qd_k, qdd_k)     # Ψ of (5)
        e_norm, de_norm = _norms(e, self._ordered), _norms(de, self._ordered)
        x_norm = xi = None
        if self.bound_adaptive:                            # (32): −(b̂ξ)²/((b̂ξ)‖x‖ + ε²) x
            xi = np.maximum(np.maximum(np.maximum(1.0, e_norm), de_norm), ie_norm)
            x_norm = _norms(x, self._ordered)
            bxi = self.bound_estimate * xi
            denominator = bxi * x_norm + np.float_power(self.epsilon, 2.0)
            factor = np.divide(bxi * bxi, denominator, out=np.zeros(len(q)), where=denominator != 0.0)
            robust = -factor[:, None] * x
        else:                                              # (9), sat(x/φ) with a boundary layer
            b1, b2, b3, b4 = self.bound_columns
            gain = (b1 + b2 * e_norm + b3 * de_norm + b4 * ie_norm)[:, None]
            if self.any_boundary_layer:
                layer = self.boundary_layer[:, None]
                ratio = np.divide(x, layer, out=np.zeros_like(x), where=layer > 0)
                robust = np.where(layer > 0, -gain * np.clip(ratio, -1.0, 1.0), -gain * np.sign(x))
            else:
                robust = -gain * np.sign(x)
        p_hat = self.parameter_estimate
        if self._ordered:
            estimate = _sum([0.0, *(psi[:, :, j] * p_hat[:, j, None] for j in range(p_hat.shape[1]))])
        else:
            estimate = _matvec(psi, p_hat)
        tau = feedback + estimate + robust                 # (7) / (31)
        return tau, e, de, x, (psi, xi, x_norm)

    def advance(self, e, x, pending, dt):
        """∫e, P̂ by (10), b̂ by (33), ε by (34) over one control period ``dt`` s."""
        if not self.adaptive:
            return
        psi, xi, x_norm = pending
        p_hat = self.parameter_estimate
        if self._ordered:
            psi_t_x = np.stack([_sum(x[:, i] * psi[:, i, j] for i in range(x.shape[1]))
                                for j in range(p_hat.shape[1])], axis=1)                      # Ψᵀx
        else:
            psi_t_x = _vecmat(x, psi)
        if self.phi_diagonal is not None:
            self.parameter_estimate = p_hat - dt * (self.phi_diagonal * psi_t_x)     # (10)
        else:
            rate = (_sum([0.0, *(self.phi[:, :, j] * psi_t_x[:, j, None] for j in range(psi_t_x.shape[1]))])
                    if self._ordered else _matvec(self.phi, psi_t_x))
            self.parameter_estimate = p_hat - dt * rate
        for i, adaptation, gain, floor in self.adaptations:
            self.parameter_estimate[i] = adapted_estimate(adaptation, p_hat[i], self.parameter_estimate[i],
                                                          -psi_t_x[i], dt, gain, floor)
        if self.integral:
            self.integral_error = self.integral_error + dt * e
        if self.bound_adaptive:
            b_hat = self.bound_estimate
            self.bound_estimate = b_hat + dt * (self.lambda1 * xi * x_norm - self.bound_leakage * b_hat)   # (33)
            if self._decay[0] != dt:      # e^{−λ₂ dt} with math.exp, as the scalar path
                self._decay = (dt, np.array([math.exp(-lam * dt) for lam in self.lambda2.tolist()]))
            self.epsilon = np.maximum(self.epsilon * self._decay[1], self.epsilon_floor)        # (34)


class DisturbanceBatch:
    """u(t, e, ė) of B disturbance models, (B, n): affine, none and sinusoidal ones vectorized,
    others one by one. ``uses_errors``: whether any needs e, ė."""

    def __init__(self, disturbances, n_joints):
        self.items = list(disturbances)
        kinds = {type(d) for d in self.items}
        self.uses_errors = any(getattr(d, "uses_errors", True) for d in self.items)
        self.kind = kinds.pop() if len(kinds) == 1 else None
        if self.kind is not None and issubclass(self.kind, AffineDisturbance):
            self.constant = np.array([d.constant for d in self.items], dtype=float)
            self.error_gain = np.array([d.error_gain for d in self.items])[:, None]
            self.velocity_error_gain = np.array([d.velocity_error_gain for d in self.items])[:, None]
        elif self.kind is SinusoidalDisturbance:
            self.amplitude = np.array([d.amplitude for d in self.items], dtype=float)
            self.omega = np.array([d.omega for d in self.items])[:, None]
            self.shift = self.items[0]._shift
        self.zero = np.zeros((len(self.items), n_joints))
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


def rk4_step(model, disturbance, trajectory, substeps, t_ns, period_ns, q, qd, tau):
    """The state (q, q̇) (B, n) one period after ``t_ns`` with τ held: eq. (1) by RK4 with
    ``substeps`` sub-steps (``ArmPlant.step``); u at each stage time with the reference there."""
    h_ns = period_ns // substeps
    reference = trajectory is not None and disturbance.uses_errors

    def acceleration(stage_ns, p, v):
        if reference:
            r, w, _ = trajectory.sample_ns(stage_ns)       # cached arrays: stages share times
            u = disturbance(stage_ns * 1e-9, p - r, v - w)
        else:
            u = disturbance(stage_ns * 1e-9, None, None)
        return model.forward_dynamics(p, v, tau - u)

    for i in range(substeps):
        t0 = t_ns + i * h_ns
        h = (h_ns if i < substeps - 1 else period_ns - (substeps - 1) * h_ns) * 1e-9
        half, sixth = 0.5 * h, h / 6.0
        t_half, t_end = t0 + round(h * NS_PER_S / 2), t0 + round(h * NS_PER_S)
        # dq/dt = q̇, so the position stages are the velocity stages of the previous slope.
        a1 = acceleration(t0, q, qd)
        v2 = qd + half * a1
        a2 = acceleration(t_half, q + half * qd, v2)
        v3 = qd + half * a2
        a3 = acceleration(t_half, q + half * v2, v3)
        v4 = qd + h * a3
        a4 = acceleration(t_end, q + h * v3, v4)
        q = q + sixth * (qd + 2.0 * (v2 + v3) + v4)
        qd = qd + sixth * (a1 + 2.0 * (a2 + a3) + a4)
    return q, qd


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


def simulate_batch(laws, plants, trajectory, q0, qd0, period_ns, steps, sensor_noise=None, state_limit=1e6):
    """B closed loops of ``simulate_loop`` stepped together: ``laws`` (one class) and ``plants``
    (``ArmPlant``s sharing substeps) per scenario, one sampled ``trajectory``, q(0), q̇(0) (B, n).

    Per step k, as ``ControllerStep.command`` and ``ArmPlant.step``: the reference at t_k, τ_k from
    the measured state, saturation at each plant's effort limit, RK4 over the period. A scenario
    that diverges is marked and carried on (its values are then meaningless)."""
    size, n = np.shape(q0)
    law = LawBatch(laws)
    model = model_batch(plant.model for plant in plants)
    disturbance = DisturbanceBatch([plant.disturbance for plant in plants], n)
    substeps = plants[0].substeps
    limits = [plant.effort_limit for plant in plants]
    limit = None if any(v is None for v in limits) else np.array(limits, dtype=float)
    noise = [plant.sensor_noise for plant in plants] if sensor_noise is None else sensor_noise
    noisy = any(v is not None for v in noise)
    if noisy:
        sigma_q = np.array([0.0 if v is None else v.position_sigma for v in noise])[:, None]
        sigma_qd = np.array([0.0 if v is None else v.velocity_sigma for v in noise])[:, None]
    record = {name: np.empty((steps, size, n)) for name in ("q", "qd", "tau")}
    record.update((name, np.empty((steps, n))) for name in ("q_d", "qd_d"))
    diverged_at = np.full(size, np.nan)
    q, qd = np.array(q0, dtype=float), np.array(qd0, dtype=float)
    dt = period_ns * 1e-9
    last = None
    with np.errstate(all="ignore"):
        for k in range(steps):
            t_ns = k * period_ns
            reference = [np.array(v, dtype=float)[None, :] for v in trajectory.sample_floats_ns(t_ns)]
            measured_q, measured_qd = q, qd
            if noisy:
                if k % 1024 == 0:
                    zero = np.zeros((1024, 2 * n))
                    block = np.stack([zero if v is None else v.block(k // 1024) for v in noise])
                row = block[:, k % 1024]
                measured_q, measured_qd = q + sigma_q * row[:, :n], qd + sigma_qd * row[:, n:]
            if k == steps - 1:
                last = {name: getattr(law, name, None) for name in ("parameter_estimate", "bound_estimate", "epsilon")}
            tau, e, _, x, pending = law.torque(measured_q, measured_qd, *reference)
            law.advance(e, x, pending, dt)
            bad = ~np.isfinite(tau).all(axis=1) & np.isnan(diverged_at)
            diverged_at[bad] = t_ns * 1e-9
            if limit is not None:
                tau = np.minimum(np.maximum(tau, -limit), limit)
            record["q"][k], record["qd"][k], record["tau"][k] = q, qd, tau
            record["q_d"][k], record["qd_d"][k] = reference[0][0], reference[1][0]
            q, qd = rk4_step(model, disturbance, trajectory, substeps, t_ns, period_ns, q, qd, tau)
            out = ~((np.abs(q) < state_limit).all(axis=1) & (np.abs(qd) < state_limit).all(axis=1))
            out &= np.isnan(diverged_at)
            diverged_at[out] = (t_ns + period_ns) * 1e-9
    return BatchRun(t_ns=np.arange(steps, dtype=np.int64) * period_ns, diverged_at_s=diverged_at, last=last,
                    final_q=q, final_qd=qd, **record)
