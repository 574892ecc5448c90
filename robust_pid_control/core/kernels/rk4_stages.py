"""RK4 of eq. (1) for models whose q̈ comes from outside a kernel (Pinocchio for a URDF arm):
the stage points, the net torque τ − u there, and the combination, each a kernel over (B, n)
arrays, called between the model's q̈ evaluations (``core.batch.rk4_step``).

The same operations, in the same order, as the paper arm's ``two_link.rk4`` writes out for its
two joints: dq/dt = q̇, so the position stages are the velocity stages of the previous slope.
u is affine in the errors against the reference at the stage time (``affine``: c (B, n), k_e,
k_ė (B, 1)), or given there (``given`` (B, n), a u of time alone).
"""

import numpy as np

from robust_pid_control.core.kernels import njit

AFFINE_U, GIVEN_U = 0, 1


@njit
def stage_point(stage, h, half, q, qd, velocities, slopes, tau, u_kind, constant, error_gain,
                velocity_error_gain, reference, reference_velocity, given, point, velocity, net_torque):
    """Stage ``stage`` (0..3) of one RK4 sub-step from (q, q̇): its point (``point``, ``velocity``,
    kept in ``velocities[stage]``) from the slopes before it, and τ − u there (``net_torque``)."""
    size, n = q.shape
    for b in range(size):
        for i in range(n):
            if stage == 0:
                p, v = q[b, i], qd[b, i]
            elif stage == 1:
                p, v = q[b, i] + half * qd[b, i], qd[b, i] + half * slopes[0, b, i]
            elif stage == 2:
                p, v = q[b, i] + half * velocities[1, b, i], qd[b, i] + half * slopes[1, b, i]
            else:
                p, v = q[b, i] + h * velocities[2, b, i], qd[b, i] + h * slopes[2, b, i]
            point[b, i], velocity[b, i], velocities[stage, b, i] = p, v, v
            if u_kind == AFFINE_U:
                u = (constant[b, i] + error_gain[b, 0] * (p - reference[i])
                     + velocity_error_gain[b, 0] * (v - reference_velocity[i]))
            else:
                u = given[b, i]
            net_torque[b, i] = tau[b, i] - u


@njit
def combine(sixth, q, qd, velocities, slopes, q_out, qd_out):
    """(q, q̇) after the sub-step from its four stages' velocities and slopes."""
    size, n = q.shape
    for b in range(size):
        for i in range(n):
            q_out[b, i] = q[b, i] + sixth * (qd[b, i] + 2.0 * (velocities[1, b, i] + velocities[2, b, i])
                                             + velocities[3, b, i])
            qd_out[b, i] = qd[b, i] + sixth * (slopes[0, b, i] + 2.0 * (slopes[1, b, i] + slopes[2, b, i])
                                               + slopes[3, b, i])


def warm_up():
    """Compile for the argument types ``core.batch.rk4_step`` passes."""
    rows, column, joints, stages = np.zeros((1, 2)), np.zeros((1, 1)), np.zeros(2), np.zeros((4, 1, 2))
    for u_kind in (AFFINE_U, GIVEN_U):
        stage_point(0, 1e-3, 5e-4, rows, rows, stages, stages, rows, u_kind, rows, column, column, joints, joints,
                    rows, np.empty((1, 2)), np.empty((1, 2)), np.empty((1, 2)))
    combine(1e-3 / 6.0, rows, rows, stages, stages, np.empty((1, 2)), np.empty((1, 2)))
