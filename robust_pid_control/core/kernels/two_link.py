"""The paper's 2-link planar arm, eqs. (40)–(44), and RK4 of eq. (1) on it (``kernels.rk4``'s
stages), as kernels.

A model is a row of ``CONSTANTS`` (``constants_of``); a batch of models is a (B, K) array.
G₁ and ψ₁₁ carry cos q₁ (the paper prints cos q₂: a misprint, NOTES.md). The scalar functions
take one model's row; the ``*_batch`` kernels loop over B rows. Operation order is fixed (the
constant products are those ``constants_of`` computes once), so every caller gets the same bits.
"""

import math

import numpy as np

from robust_pid_control.core.kernels import njit, njit_inline
from robust_pid_control.core.kernels.rk4 import AFFINE_U, GIVEN_U, combine, stage_point

# p1, p2, p3 of (44); g; (m1 + m2) r1 and m2 r2 of G (41); g / r1 of Ψ (44); m2 r1 r2 of C (40).
CONSTANTS = ("p1", "p2", "p3", "g", "g1", "g2", "g_over_r1", "h")
P1, P2, P3, GRAVITY, G1, G2, G_OVER_R1, H = range(len(CONSTANTS))


def constants_of(arm):
    """The (K,) row of ``TwoLinkPlanarArm`` ``arm``."""
    m1, m2, r1, r2, g = arm.m1, arm.m2, arm.r1, arm.r2, arm.g
    return np.array(((m1 + m2) * r1**2, m2 * r2**2, m2 * r1 * r2, g, (m1 + m2) * r1, m2 * r2, g / r1,
                     m2 * r1 * r2))


@njit_inline
def mass(c, q2):
    """(M11, M12, M22) of (41) at q₂ (M21 = M12)."""
    c2 = math.cos(q2)
    return c[P1] + c[P2] + 2.0 * c[P3] * c2, c[P2] + c[P3] * c2, c[P2]


@njit_inline
def coriolis(c, q2, v1, v2):
    """(C11, C12, C21, C22) of (40): [[−h q̇₂, −h (q̇₁ + q̇₂)], [h q̇₁, 0]], h = m2 r1 r2 sin q₂."""
    h = c[H] * math.sin(q2)
    return -h * v2, -h * (v1 + v2), h * v1, 0.0 * h


@njit_inline
def gravity(c, q1, q2):
    """(G1, G2) of (41), cos q₁ in G1."""
    c12 = math.cos(q1 + q2)
    return c[GRAVITY] * (c[G1] * math.cos(q1) + c[G2] * c12), c[GRAVITY] * (c[G2] * c12)


@njit_inline
def regressor(c, q1, q2, v1, v2, k1, k2, a1, a2, psi):
    """Ψ(q, q̇, q̇k, q̈k) of (44) into ``psi`` (2, 3), ψ₁₁ with cos q₁."""
    s2, c2 = math.sin(q2), math.cos(q2)
    g12 = c[G_OVER_R1] * math.cos(q1 + q2)
    psi12 = a1 + a2
    psi[0, 0] = a1 + c[G_OVER_R1] * math.cos(q1)
    psi[0, 1] = psi12
    psi[0, 2] = (2.0 * a1 + a2) * c2 - v2 * k1 * s2 - (v1 + v2) * k2 * s2 + g12
    psi[1, 0] = 0.0
    psi[1, 1] = psi12
    psi[1, 2] = v1 * k1 * s2 + a1 * c2 + g12


@njit_inline
def acceleration(c, q1, q2, v1, v2, f1, f2):
    """q̈ = M⁻¹ (f − C q̇ − G) of eq. (1) for the net torque f = τ − u, by Cramer's rule."""
    c2, s2 = math.cos(q2), math.sin(q2)
    c12 = math.cos(q1 + q2)
    h = c[P3] * s2
    p2, p3 = c[P2], c[P3]
    bias1 = -h * v2 * v1 - h * (v1 + v2) * v2 + c[GRAVITY] * (c[G1] * math.cos(q1) + c[G2] * c12)  # (C q̇ + G)₁
    bias2 = h * v1 * v1 + c[GRAVITY] * c[G2] * c12                                                  # (C q̇ + G)₂
    m11, m12 = c[P1] + p2 + 2.0 * p3 * c2, p2 + p3 * c2                                             # M of (41)
    r1, r2 = f1 - bias1, f2 - bias2
    det = m11 * p2 - m12 * m12
    return (p2 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


# -- batch forms ----------------------------------------------------------------------------
@njit
def regressor_batch(constants, q, qd, qd_k, qdd_k, psi):
    """Ψ (B, 2, 3) of (44) for B models (rows of ``constants``) at (B, 2) arguments."""
    for b in range(q.shape[0]):
        regressor(constants[b], q[b, 0], q[b, 1], qd[b, 0], qd[b, 1], qd_k[b, 0], qd_k[b, 1], qdd_k[b, 0],
                  qdd_k[b, 1], psi[b])


@njit
def terms_batch(constants, q, qd, mass_out, coriolis_out, gravity_out):
    """M (B, 2, 2), C (B, 2, 2), G (B, 2) of (40), (41)."""
    for b in range(q.shape[0]):
        c = constants[b]
        m11, m12, m22 = mass(c, q[b, 1])
        mass_out[b, 0, 0], mass_out[b, 0, 1], mass_out[b, 1, 0], mass_out[b, 1, 1] = m11, m12, m12, m22
        c11, c12, c21, c22 = coriolis(c, q[b, 1], qd[b, 0], qd[b, 1])
        coriolis_out[b, 0, 0], coriolis_out[b, 0, 1], coriolis_out[b, 1, 0], coriolis_out[b, 1, 1] = c11, c12, c21, c22
        gravity_out[b, 0], gravity_out[b, 1] = gravity(c, q[b, 0], q[b, 1])


@njit
def acceleration_batch(constants, q, qd, net_torque, out):
    for b in range(q.shape[0]):
        out[b, 0], out[b, 1] = acceleration(constants[b], q[b, 0], q[b, 1], qd[b, 0], qd[b, 1], net_torque[b, 0],
                                            net_torque[b, 1])


# -- RK4 of eq. (1) with τ held over one period ------------------------------------------------
@njit
def rk4(constants, q, qd, tau, steps, u_kind, constant, error_gain, velocity_error_gain, reference, given,
        velocities, slopes, point, velocity, net_torque, q_out, qd_out):
    """(q, q̇) (B, 2) one control period later into ``q_out``, ``qd_out``: ``kernels.rk4``'s stages
    with q̈ of eq. (1) by ``acceleration``. ``steps`` (S, 3): h, h/2, h/6 (s) of each sub-step; u
    by ``u_kind`` from ``constant``, ``error_gain``, ``velocity_error_gain`` and ``reference``, or
    ``given`` (as ``rk4.stage_point``); ``velocities``, ``slopes`` (4, B, 2), ``point``,
    ``velocity``, ``net_torque`` (B, 2): scratch."""
    for s in range(steps.shape[0]):
        h, half, sixth = steps[s, 0], steps[s, 1], steps[s, 2]
        start_q, start_qd = (q, qd) if s == 0 else (q_out, qd_out)
        for stage in range(4):
            stage_point(stage, s, h, half, start_q, start_qd, velocities, slopes, tau, u_kind, constant, error_gain,
                        velocity_error_gain, reference, given, point, velocity, net_torque)
            for b in range(q.shape[0]):
                slopes[stage, b, 0], slopes[stage, b, 1] = acceleration(
                    constants[b], point[b, 0], point[b, 1], velocity[b, 0], velocity[b, 1], net_torque[b, 0],
                    net_torque[b, 1])
        combine(sixth, start_q, start_qd, velocities, slopes, q_out, qd_out)


def warm_up():
    c = np.ones((1, len(CONSTANTS)))
    c[0, P1] = 2.0          # M non-singular at q = 0 (without compilation a singular one warns)
    two = np.zeros((1, 2))
    regressor_batch(c, two, two, two, two, np.empty((1, 2, 3)))
    terms_batch(c, two, two, np.empty((1, 2, 2)), np.empty((1, 2, 2)), np.empty((1, 2)))
    acceleration_batch(c, two, two, two, np.empty((1, 2)))
    steps, column, stages = np.array([[1e-3, 5e-4, 1e-3 / 6.0]]), np.zeros((1, 1)), np.empty((4, 1, 2))
    for u_kind in (AFFINE_U, GIVEN_U):
        rk4(c, two, two, two, steps, u_kind, two, column, column, np.zeros((1, 3, 2, 2)), np.zeros((1, 3, 1, 2)),
            stages, np.empty((4, 1, 2)), np.empty((1, 2)), np.empty((1, 2)), np.empty((1, 2)), np.empty((1, 2)),
            np.empty((1, 2)))
