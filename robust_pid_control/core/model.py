"""Manipulator dynamics M(q) q̈ + C(q, q̇) q̇ + G(q) + u = τ (eq. 1) and property (B3).

Arrays in, arrays out: joint vectors have shape (n,), radians and SI units.
"""

from abc import ABC, abstractmethod

import numpy as np

from robust_pid_control.core.kernels import two_link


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
        self.constants = two_link.constants_of(self)

    def __repr__(self):
        return f"TwoLinkPlanarArm(r1={self.r1}, r2={self.r2}, m1={self.m1}, m2={self.m2}, g={self.g})"

    def parameters(self):
        """P = [(m1+m2) r1², m2 r2², m2 r1 r2] (eq. 44), kg·m²."""
        return self.constants[:3].copy()

    # The closed forms of eqs. (40), (41), (44) are the kernels of ``core.kernels.two_link``
    # (one implementation, which the laws and the plant run too); test_model.py checks them
    # against the written-out equations and against Pinocchio.

    def mass_matrix(self, q):
        """M(q) of eq. (41)."""
        m11, m12, m22 = two_link.mass(self.constants, float(q[1]))
        return np.array(((m11, m12), (m12, m22)))

    def coriolis_matrix(self, q, qd):
        """C(q, q̇) of eq. (40)."""
        c11, c12, c21, c22 = two_link.coriolis(self.constants, float(q[1]), float(qd[0]), float(qd[1]))
        return np.array(((c11, c12), (c21, c22)))

    def gravity_vector(self, q):
        """G(q) of eq. (41), cos q₁ in G₁."""
        return np.array(two_link.gravity(self.constants, float(q[0]), float(q[1])))

    def acceleration(self, q1, q2, qd1, qd2, f1, f2):
        """q̈ = M⁻¹ (f − C q̇ − G) of eq. (1) for the net torque f = τ − u, floats in and out."""
        return two_link.acceleration(self.constants, q1, q2, qd1, qd2, f1, f2)

    def forward_dynamics(self, q, qd, net_torque):
        """q̈ = M⁻¹ (τ − u − C q̇ − G), the 2×2 system solved in closed form (Cramer's rule)."""
        return np.array(self.acceleration(float(q[0]), float(q[1]), float(qd[0]), float(qd[1]),
                                          float(net_torque[0]), float(net_torque[1])))

    def regressor(self, q, qd, qd_k, qdd_k):
        """Ψ of eq. (44) (ψ₁₁ with cos q₁, see the class docstring), (2, 3)."""
        psi = np.empty((2, 3))
        two_link.regressor(self.constants, *(float(v) for a in (q, qd, qd_k, qdd_k) for v in a[:2]), psi)
        return psi
