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

    def __repr__(self):
        return f"TwoLinkPlanarArm(r1={self.r1}, r2={self.r2}, m1={self.m1}, m2={self.m2}, g={self.g})"

    def parameters(self):
        """P = [(m1+m2) r1², m2 r2², m2 r1 r2] (eq. 44), kg·m²."""
        return np.array([(self.m1 + self.m2) * self.r1**2, self.m2 * self.r2**2,
                         self.m2 * self.r1 * self.r2])

    def mass_matrix(self, q):
        p1, p2, p3 = self.parameters()
        c2 = np.cos(q[1])
        m12 = p2 + p3 * c2
        return np.array([[p1 + p2 + 2.0 * p3 * c2, m12], [m12, p2]])

    def coriolis_matrix(self, q, qd):
        h = self.m2 * self.r1 * self.r2 * np.sin(q[1])
        return np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])

    def gravity_vector(self, q):
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        return self.g * np.array([(self.m1 + self.m2) * self.r1 * c1 + self.m2 * self.r2 * c12,
                                  self.m2 * self.r2 * c12])

    def forward_dynamics(self, q, qd, net_torque):
        """q̈ = M⁻¹ (τ − u − C q̇ − G), the 2×2 system solved in closed form (hot path of RK4)."""
        p1, p2, p3 = self._p
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        qd1, qd2 = qd[0], qd[1]
        c12 = math.cos(q[0] + q[1])
        h = p3 * s2
        g = self.g
        bias1 = -h * qd2 * qd1 - h * (qd1 + qd2) * qd2 + g * (self._g1 * math.cos(q[0]) + self._g2 * c12)
        bias2 = h * qd1 * qd1 + g * self._g2 * c12
        m11, m12, m22 = p1 + p2 + 2.0 * p3 * c2, p2 + p3 * c2, p2
        r1, r2 = net_torque[0] - bias1, net_torque[1] - bias2
        det = m11 * m22 - m12 * m12
        return np.array([(m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det])

    def regressor(self, q, qd, qd_k, qdd_k):
        """Ψ of eq. (44) (ψ₁₁ with cos q₁, see the class docstring), (2, 3)."""
        s2, c2 = np.sin(q[1]), np.cos(q[1])
        g1 = self.g / self.r1
        gravity_12 = g1 * np.cos(q[0] + q[1])
        psi12 = qdd_k[0] + qdd_k[1]
        return np.array([
            [qdd_k[0] + g1 * np.cos(q[0]), psi12,
             (2.0 * qdd_k[0] + qdd_k[1]) * c2 - qd[1] * qd_k[0] * s2 - (qd[0] + qd[1]) * qd_k[1] * s2
             + gravity_12],
            [0.0, psi12, qd[0] * qd_k[0] * s2 + qdd_k[0] * c2 + gravity_12],
        ])
