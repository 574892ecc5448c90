"""RK4 of eq. (1) over one control period with τ held, for B arms of n joints: the stages,
written once.

A sub-step of size h from (q, q̇) has four stages: each stage's point from the slopes before it
and τ − u there (``stage_point``), the model's q̈ at that point (the stage's slope), and then the
combination (``combine``). dq/dt = q̇, so the position stages are the velocity stages of the
previous slope. The paper arm's q̈ is a kernel (``two_link.rk4`` runs a whole period inside one
call); a model whose q̈ comes from outside a kernel (Pinocchio for a URDF arm) runs the same
stages between its calls (``core.plant_batch.PlantKernel``).

Stage 0 is at the sub-step's start, stages 1 and 2 at its middle, stage 3 at its end:
``stage_time(stage)`` indexes the per-time inputs, (S, 3, ·) for S sub-steps. u at a stage is
affine in the errors against the reference there (AFFINE_U: c (B, n), k_e, k_ė (B, 1);
``reference`` (S, 3, 2, n) = (q_d, q̇_d) per sub-step and time), or given (GIVEN_U: ``given``
(S, 3, B, n), a u of time alone).
"""

import numpy as np

from robust_pid_control.core.kernels import njit_inline

AFFINE_U, GIVEN_U = 0, 1


@njit_inline
def stage_time(stage):
    """The time (0: start, 1: middle, 2: end of the sub-step) of RK4 stage 0..3."""
    return (stage + 1) // 2


@njit_inline
def stage_point(stage, substep, h, half, q, qd, velocities, slopes, tau, u_kind, constant, error_gain,
                velocity_error_gain, reference, given, point, velocity, net_torque):
    """Stage ``stage`` (0..3) of sub-step ``substep`` from its start (q, q̇): the point (``point``,
    ``velocity``, kept in ``velocities[stage]``) from the slopes before it, and τ − u there
    (``net_torque``). (Indices, not row views: a view costs numba two atomic reference counts.)"""
    size, n = q.shape
    t = stage_time(stage)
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
                u = (constant[b, i] + error_gain[b, 0] * (p - reference[substep, t, 0, i])
                     + velocity_error_gain[b, 0] * (v - reference[substep, t, 1, i]))
            else:
                u = given[substep, t, b, i]
            net_torque[b, i] = tau[b, i] - u


@njit_inline
def combine(sixth, q, qd, velocities, slopes, q_out, qd_out):
    """(q, q̇) after the sub-step from its start and its four stages' velocities and slopes
    (``q_out`` may be ``q``: each entry is read before it is written)."""
    size, n = q.shape
    for b in range(size):
        for i in range(n):
            q_out[b, i] = q[b, i] + sixth * (qd[b, i] + 2.0 * (velocities[1, b, i] + velocities[2, b, i])
                                             + velocities[3, b, i])
            qd_out[b, i] = qd[b, i] + sixth * (slopes[0, b, i] + 2.0 * (slopes[1, b, i] + slopes[2, b, i])
                                               + slopes[3, b, i])


def warm_up():
    """Compile for the argument types ``core.plant_batch.PlantKernel`` passes."""
    rows, column, stages = np.zeros((1, 2)), np.zeros((1, 1)), np.zeros((4, 1, 2))
    for u_kind in (AFFINE_U, GIVEN_U):
        stage_point(0, 0, 1e-3, 5e-4, rows, rows, stages, stages, rows, u_kind, rows, column, column,
                    np.zeros((1, 3, 2, 2)), np.zeros((1, 3, 1, 2)), np.empty((1, 2)), np.empty((1, 2)),
                    np.empty((1, 2)))
    combine(1e-3 / 6.0, rows, rows, stages, stages, np.empty((1, 2)), np.empty((1, 2)))
