"""The closed loop of B URDF arms in one kernel, Pinocchio called through ``core.pinocchio_shim``:
``core.model_loop``'s steps — the measured state, the law (``law_terms``), the effort limits, RK4
(``rk4``'s stages around ABA), the divergence checks — in its order with its operations, so the
same bits, without a Python call per step (``loop.closed_loop`` is the paper arm's).

Per step: Ψ(q, q̇, q̇k, q̈k) of eq. (5) by ``UrdfArm.regressor``'s polarisation, 2 Y(q, (q̇ + q̇k)/(2√2),
q̈k/2) − Y(q, (q̇ − q̇k)/2, 0), for the measured state; M(q) of the true arm for V (with a truth);
then ``law_terms.adaptive_update``. Models are the shim's handles (ints), one per scenario: the
law's nominal arm, the true arm (for V) and the plant. Only what ``core.model_loop`` runs for an
adaptive law with gradient adaptation on arms without continuous joints comes here
(``core.model_loop.compiled_loop_runs``). Imported once the shim is loaded (its symbols resolve
by name, so the kernel caches on disk like the others).
"""

import numpy as np
from numba import types

from robust_pid_control.core.kernels import law_terms, njit
from robust_pid_control.core.kernels.loop import mark_state, measure, take_torque
from robust_pid_control.core.kernels.rk4 import combine, stage_point
from robust_pid_control.core.urdf_model import POLAR

_FOUR_POINTERS = types.void(types.voidptr, types.voidptr, types.voidptr, types.voidptr, types.voidptr)
aba = types.ExternalFunction("rpc_shim_aba", _FOUR_POINTERS)
regressor = types.ExternalFunction("rpc_shim_regressor", _FOUR_POINTERS)
crba = types.ExternalFunction("rpc_shim_crba", types.void(types.voidptr, types.voidptr, types.voidptr))



@njit
def _psi(handles, q, qd, errors, first, second, velocity, acceleration, zero, psi):
    """Ψ (B, n, m) of each scenario's arm at (q, q̇) and the errors' q̇k, q̈k: ``UrdfArm.regressor``'s
    operations in its order (the nodes' per-step path runs that one; test_pinocchio_loop.py holds
    the two to the bit)."""
    size, n = q.shape
    for b in range(size):
        for i in range(n):
            velocity[i] = (qd[b, i] + errors[b, 3, i]) * POLAR
            acceleration[i] = 0.5 * errors[b, 4, i]
        regressor(handles[b], q[b].ctypes.data, velocity.ctypes.data, acceleration.ctypes.data, first.ctypes.data)
        for i in range(n):
            velocity[i] = 0.5 * (qd[b, i] - errors[b, 3, i])
        regressor(handles[b], q[b].ctypes.data, velocity.ctypes.data, zero.ctypes.data, second.ctypes.data)
        for i in range(n):
            for j in range(psi.shape[2]):
                psi[b, i, j] = 2.0 * first[i, j] - second[i, j]


@njit
def closed_loop(first_step, q, qd, law_kind, integral, with_truth, law_handles, true_handles, gains, state, truth,
                dt_first, dt, reference, plant_handles, steps, u_kind, constant, error_gain, velocity_error_gain,
                stage_reference, table, noisy, noise, sigma, controller_limit, plant_limit, state_limit, stop,
                record_q, record_qd, record_tau, record_internals, diverged_step, diverged_kind):
    """``loop.closed_loop`` (same arguments in the same order, records and result) for B arms of n
    joints whose Ψ, M and q̈ come from the shim's ``law_handles``, ``true_handles`` and
    ``plant_handles`` (B,) in the place of the paper arms' constant rows."""
    size, n = q.shape
    m = state.shape[1] - n - 2
    measured_q, measured_qd, tau = np.empty((size, n)), np.empty((size, n)), np.empty((size, n))
    q_next, qd_next = np.empty((size, n)), np.empty((size, n))
    velocities, slopes = np.empty((4, size, n)), np.empty((4, size, n))
    point, velocity, net_torque = np.empty((size, n)), np.empty((size, n)), np.empty((size, n))
    errors, psi, true_mass = np.empty((size, 5, n)), np.empty((size, n, m)), np.empty((size, n, n))
    first, second = np.empty((n, m)), np.empty((n, m))
    polar_velocity, polar_acceleration, zero = np.empty(n), np.empty(n), np.zeros(n)
    internals = np.empty((size, record_internals.shape[2]))
    for k in range(reference.shape[0]):
        measure(k, q, qd, noisy, noise, sigma, measured_q, measured_qd)
        r = reference[k]
        law_terms.tracking_errors(measured_q, measured_qd, r[0:1], r[1:2], r[2:3], gains, state, integral, errors)
        _psi(law_handles, measured_q, measured_qd, errors, first, second, polar_velocity, polar_acceleration, zero,
             psi)
        if with_truth:
            for b in range(size):
                crba(true_handles[b], measured_q[b].ctypes.data, true_mass[b].ctypes.data)
        law_terms.adaptive_update(errors, psi, gains, state, truth, true_mass, law_kind, integral, with_truth,
                                  dt_first if first_step + k == 0 else dt, internals)
        if take_torque(first_step + k, internals, controller_limit, plant_limit, tau, diverged_step, diverged_kind) \
                and stop:
            return k
        record_q[k], record_qd[k], record_tau[k], record_internals[k] = q, qd, tau, internals
        rows_reference, rows_table = stage_reference[k % len(stage_reference)], table[k % len(table)]
        for s in range(steps.shape[0]):
            h, half, sixth = steps[s, 0], steps[s, 1], steps[s, 2]
            start_q, start_qd = (q, qd) if s == 0 else (q_next, qd_next)
            for stage in range(4):
                stage_point(stage, s, h, half, start_q, start_qd, velocities, slopes, tau, u_kind, constant,
                            error_gain, velocity_error_gain, rows_reference, rows_table, point, velocity, net_torque)
                for b in range(size):
                    aba(plant_handles[b], point[b].ctypes.data, velocity[b].ctypes.data, net_torque[b].ctypes.data,
                        slopes[stage, b].ctypes.data)
            combine(sixth, start_q, start_qd, velocities, slopes, q_next, qd_next)
        q[:], qd[:] = q_next, qd_next
        if mark_state(first_step + k, q, qd, state_limit, diverged_step, diverged_kind) and stop:
            return k + 1
    return reference.shape[0]
