"""Manipulator dynamics M(q) q̈ + C(q, q̇) q̇ + G(q) + u = τ (eq. 1) and property (B3).

Arrays in, arrays out: joint vectors have shape (n,), radians and SI units.
"""

import math
from abc import ABC, abstractmethod

import numpy as np


class ManipulatorModel(ABC):
    """An n-DOF rigid manipulator with a linear parameterization (B3).

    Subclasses give M, C, G and the regressor Ψ(q, q̇, α, β) with
    M(q) α + C(q, q̇) β + G(q) = Ψ(q, q̇, β, α) P (argument order of eq. 5: Ψ(q, q̇, q̇k, q̈k)).
    """

    n_joints: int
    n_parameters: int
    # P is 10 barycentric parameters per moving body (a link's m, m c, I): what may be kept physically
    # consistent (core/consistency.py). Not the paper arm's p1..p3, nor base parameters.
    barycentric = False

    @abstractmethod
    def mass_matrix(self, q):
        """Inertia matrix M(q), (n, n), kg·m², symmetric positive definite (B1)."""

    @abstractmethod
    def coriolis_matrix(self, q, qd):
        """Coriolis/centripetal matrix C(q, q̇), (n, n), with Ṁ − 2C skew-symmetric (B2)."""

    @abstractmethod
    def gravity_vector(self, q):
        """Gravity torques G(q), (n,), N·m."""

    @abstractmethod
    def regressor(self, q, qd, qd_k, qdd_k):
        """Ψ(q, q̇, q̇k, q̈k), (n, m): M q̈k + C(q, q̇) q̇k + G = Ψ P (eq. 5)."""

    @abstractmethod
    def parameters(self):
        """The true parameter vector P, (m,)."""

    def mass_rows(self, q):
        """M(q) as a tuple of row tuples of floats (``q`` a float sequence); subclasses may give
        a closed form (the laws' Lyapunov value uses it on every step)."""
        return tuple(map(tuple, self.mass_matrix(np.asarray(q, dtype=float)).tolist()))

    def regressor_rows(self, q, qd, qd_k, qdd_k):
        """Ψ(q, q̇, q̇k, q̈k) as a tuple of row tuples of floats (arguments float sequences);
        subclasses may give a closed form (the adaptive laws call it on every step)."""
        arrays = (np.asarray(a, dtype=float) for a in (q, qd, qd_k, qdd_k))
        return tuple(map(tuple, self.regressor(*arrays).tolist()))

    def mass_function(self):
        """A closure ``mass(q1, …, qn)`` → ``mass_rows``; subclasses may bind their constants."""
        def mass(*q):
            return self.mass_rows(q)
        return mass

    def regressor_function(self):
        """A closure ``psi(q…, q̇…, q̇k…, q̈k…)`` (4n floats) → ``regressor_rows``; subclasses may
        give one with their constants bound (the adaptive laws call it on every step)."""
        n = self.n_joints

        def psi(*values):
            return self.regressor_rows(*(values[i * n:(i + 1) * n] for i in range(4)))
        return psi

    def inverse_dynamics(self, q, qd, qdd):
        """τ without disturbance: M q̈ + C q̇ + G, (n,), N·m."""
        return self.mass_matrix(q) @ qdd + self.coriolis_matrix(q, qd) @ qd + self.gravity_vector(q)

    def forward_dynamics(self, q, qd, net_torque):
        """q̈ = M⁻¹ (τ − u − C q̇ − G) for ``net_torque`` = τ − u, (n,), rad/s²."""
        bias = self.coriolis_matrix(q, qd) @ qd + self.gravity_vector(q)
        return np.linalg.solve(self.mass_matrix(q), net_torque - bias)


class TwoLinkPlanarArm(ManipulatorModel):
    """The paper's 2-link planar arm with point masses at the link tips (eqs. 40, 41, 44).

    Gravity acts along −y with q measured from the x axis, so G₁ carries cos q₁: the paper's
    (41) prints cos q₂ there (and (44) carries it into ψ₁₁); that is a misprint (NOTES.md) —
    Su & Leung (1993) and Pinocchio agree on cos q₁, which is what is implemented.

    >>> arm = TwoLinkPlanarArm()
    >>> arm.parameters().tolist()
    [1.0, 0.32000000000000006, 0.4]
    """

    n_joints = 2
    n_parameters = 3

    def __init__(self, r1=1.0, r2=0.8, m1=0.5, m2=0.5, g=9.81):
        for name, value in (("r1", r1), ("r2", r2), ("m1", m1), ("m2", m2)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} = {value!r}: must be a finite number > 0")
        if not (np.isfinite(g) and g >= 0):
            raise ValueError(f"g = {g!r}: must be a finite number >= 0")
        self.r1, self.r2, self.m1, self.m2, self.g = float(r1), float(r2), float(m1), float(m2), float(g)
        self._p = tuple(self.parameters().tolist())
        self._g1, self._g2 = (self.m1 + self.m2) * self.r1, self.m2 * self.r2
        self._bind()

    _CLOSURES = ("_acceleration", "_mass", "_psi")

    def _bind(self):
        """The float closed forms with the constants bound (the methods below call these)."""
        self._acceleration = self.acceleration_function()
        self._mass = self.mass_function()
        self._psi = self.regressor_function()

    def __getstate__(self):         # closures do not pickle: rebuilt on load
        return {k: v for k, v in self.__dict__.items() if k not in self._CLOSURES}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind()

    def __repr__(self):
        return f"TwoLinkPlanarArm(r1={self.r1}, r2={self.r2}, m1={self.m1}, m2={self.m2}, g={self.g})"

    def parameters(self):
        """P = [(m1+m2) r1², m2 r2², m2 r1 r2] (eq. 44), kg·m²."""
        return np.array([(self.m1 + self.m2) * self.r1**2, self.m2 * self.r2**2,
                         self.m2 * self.r1 * self.r2])

    # The matrices below are the closed forms of eqs. (40), (41), (44) on Python floats: the
    # arrays are built once from the scalar entries (numpy's per-call overhead on 2-vectors
    # dominates otherwise). The ``*_function`` closures are the float fast paths the laws and
    # RK4 use (the ``*_rows`` / ``*_entries`` methods call them); test_model.py checks them
    # against the array forms and against Pinocchio.

    def mass_entries(self, q1, q2):
        """(M11, M12, M22) of eq. (41) at (q1, q2), floats."""
        (m11, m12), (_, m22) = self._mass(q1, q2)
        return m11, m12, m22

    def mass_rows(self, q):
        return self._mass(q[0], q[1])

    def mass_matrix(self, q):
        return np.array(self.mass_rows((float(q[0]), float(q[1]))))

    def coriolis_matrix(self, q, qd):
        h = self.m2 * self.r1 * self.r2 * np.sin(q[1])
        return np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])

    def gravity_vector(self, q):
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        return self.g * np.array([(self.m1 + self.m2) * self.r1 * c1 + self.m2 * self.r2 * c12,
                                  self.m2 * self.r2 * c12])

    def acceleration(self, q1, q2, qd1, qd2, f1, f2):
        """q̈ = M⁻¹ (f − C q̇ − G) of eq. (1) for the net torque f = τ − u, floats in and out:
        the 2×2 system solved in closed form (Cramer's rule; the hot path of RK4)."""
        return self._acceleration(q1, q2, qd1, qd2, f1, f2)

    def acceleration_function(self):
        """``acceleration`` as a closure over the model's constants (the RK4 of ``ArmPlant``
        calls it four times per sub-step). The products and sums of constants it binds, e.g.
        p1 + p2 of p1 + p2 + 2 p3 cos q2, are the first operations Python evaluates in the
        written-out expression, so binding them changes no bit (test_simulation.py checks it
        against eqs. (1), (40), (41) written out in evaluation order)."""
        p1, p2, p3 = self._p
        p12, two_p3, g, g1, g2 = p1 + p2, 2.0 * p3, self.g, self._g1, self._g2
        g_g2 = g * g2
        cos, sin = math.cos, math.sin

        def acceleration(q1, q2, qd1, qd2, f1, f2):
            c2, s2 = cos(q2), sin(q2)
            c12 = cos(q1 + q2)
            h = p3 * s2
            bias1 = -h * qd2 * qd1 - h * (qd1 + qd2) * qd2 + g * (g1 * cos(q1) + g2 * c12)   # (C q̇ + G)_1
            bias2 = h * qd1 * qd1 + g_g2 * c12                                               # (C q̇ + G)_2
            m11, m12 = p12 + two_p3 * c2, p2 + p3 * c2                                       # M of (41)
            r1, r2 = f1 - bias1, f2 - bias2
            det = m11 * p2 - m12 * m12
            return (p2 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det
        return acceleration

    def mass_function(self):
        """``mass_rows`` of eq. (41) as a closure ``mass(q1, q2)`` over P (M11 = (p1 + p2) +
        (2 p3) cos q2, the constant sums bound as in ``acceleration_function``)."""
        p1, p2, p3 = self._p
        p12, two_p3, cos = p1 + p2, 2.0 * p3, math.cos

        def mass(q1, q2):
            c2 = cos(q2)
            m12 = p2 + p3 * c2
            return (p12 + two_p3 * c2, m12), (m12, p2)
        return mass

    def regressor_function(self):
        """``regressor_rows`` of eq. (44) (ψ₁₁ with cos q₁, see the class docstring) as a closure
        on eight floats ``psi(q1, q2, q̇1, q̇2, q̇k1, q̇k2, q̈k1, q̈k2)``, g / r1 bound."""
        g1, cos, sin = self.g / self.r1, math.cos, math.sin

        def psi(q1, q2, qd1, qd2, qdk1, qdk2, qddk1, qddk2):
            s2, c2 = sin(q2), cos(q2)
            gravity_12 = g1 * cos(q1 + q2)
            psi12 = qddk1 + qddk2
            return ((qddk1 + g1 * cos(q1), psi12,
                     (2.0 * qddk1 + qddk2) * c2 - qd2 * qdk1 * s2 - (qd1 + qd2) * qdk2 * s2 + gravity_12),
                    (0.0, psi12, qd1 * qdk1 * s2 + qddk1 * c2 + gravity_12))
        return psi

    def forward_dynamics(self, q, qd, net_torque):
        """q̈ = M⁻¹ (τ − u − C q̇ − G), the 2×2 system solved in closed form (see ``acceleration``)."""
        return np.array(self.acceleration(float(q[0]), float(q[1]), float(qd[0]), float(qd[1]),
                                          float(net_torque[0]), float(net_torque[1])))

    def regressor_rows(self, q, qd, qd_k, qdd_k):
        """Ψ(q, q̇, q̇k, q̈k) of eq. (44) as two row tuples of floats (ψ₁₁ with cos q₁, see the
        class docstring); the arguments are float pairs."""
        (q1, q2), (qd1, qd2), (qdk1, qdk2), (qddk1, qddk2) = q, qd, qd_k, qdd_k
        return self._psi(q1, q2, qd1, qd2, qdk1, qdk2, qddk1, qddk2)

    def regressor(self, q, qd, qd_k, qdd_k):
        """Ψ of eq. (44) (ψ₁₁ with cos q₁, see the class docstring), (2, 3)."""
        return np.array(self.regressor_rows(*(np.asarray(a, dtype=float).tolist() for a in (q, qd, qd_k, qdd_k))))
