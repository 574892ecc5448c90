"""The closed loop of B paper arms as one kernel: what ``simulate_loop`` and ``simulate_batch``
do per step — the measured state (sensor noise), the law (``law_terms``), the effort limits, RK4
of eq. (1) (``two_link.rk4``), the divergence checks — over a run of steps in one call.

Per step k and scenario b, in the order ``ControllerStep.command`` and ``ArmPlant.step`` run:
measured q, q̇ = q + σ_q z, q̇ + σ_q̇ z (when noisy); τ_k from the law (dt: ``dt_first`` for the
run's first step, then ``dt``); a non-finite τ marks the scenario diverged at k (kind 1); τ
clipped at the controller's and then the plant's effort limits (none: a (0, 2) array); the
state, τ and the internals recorded; the state one period on, which out of range (or NaN) marks
the scenario diverged at k (kind 2). ``stop`` ends the run at the first divergence (a single
run raises there), else a diverged scenario is carried on (its values are then meaningless).
"""

import numpy as np

from robust_pid_control.core.kernels import law_terms, njit, njit_inline, two_link
from robust_pid_control.core.kernels.rk4 import AFFINE_U

FINE, BAD_TORQUE, BAD_STATE = 0, 1, 2


@njit_inline
def _clip(tau, limit):
    for b in range(tau.shape[0]):
        for i in range(tau.shape[1]):
            bound = limit[b, i]
            value = tau[b, i]
            if value < -bound:
                tau[b, i] = -bound
            elif value > bound:
                tau[b, i] = bound


@njit_inline
def measure(k, q, qd, noisy, noise, sigma, measured_q, measured_qd):
    """The measured state of step k (of ``noise``'s rows): q + σ_q z, q̇ + σ_q̇ z where noisy."""
    size, n = q.shape
    for b in range(size):
        for i in range(n):
            if noisy[b]:
                measured_q[b, i] = q[b, i] + sigma[b, 0] * noise[b, k, i]
                measured_qd[b, i] = qd[b, i] + sigma[b, 1] * noise[b, k, n + i]
            else:
                measured_q[b, i], measured_qd[b, i] = q[b, i], qd[b, i]


@njit_inline
def take_torque(step, internals, controller_limit, plant_limit, tau, diverged_step, diverged_kind):
    """τ (B, n) of the law's internals (columns 4n:5n), clipped at the controller's and then the
    plant's effort limits; a non-finite τ marks its scenario diverged at ``step`` (BAD_TORQUE).
    Returns whether one did."""
    size, n = tau.shape
    found = False
    for b in range(size):
        for i in range(n):
            tau[b, i] = internals[b, 4 * n + i]
            if not np.isfinite(tau[b, i]) and diverged_step[b] < 0:
                diverged_step[b], diverged_kind[b] = step, BAD_TORQUE
                found = True
    if controller_limit.shape[0]:
        _clip(tau, controller_limit)
    if plant_limit.shape[0]:
        _clip(tau, plant_limit)
    return found


@njit_inline
def mark_state(step, q, qd, state_limit, diverged_step, diverged_kind):
    """A state out of range (or NaN) marks its scenario diverged at ``step`` (BAD_STATE).
    Returns whether one did."""
    size, n = q.shape
    found = False
    for b in range(size):
        fine = True
        for i in range(n):
            fine = fine and abs(q[b, i]) < state_limit and abs(qd[b, i]) < state_limit
        if not fine and diverged_step[b] < 0:
            diverged_step[b], diverged_kind[b] = step, BAD_STATE
            found = True
    return found


@njit
def closed_loop(first_step, q, qd, law_kind, integral, with_truth, law_model, true_model, gains, state, truth,
                dt_first, dt, reference, plant_model, steps, u_kind, constant, error_gain, velocity_error_gain,
                stage_reference, table, noisy, noise, sigma, controller_limit, plant_limit, state_limit, stop,
                record_q, record_qd, record_tau, record_internals, diverged_step, diverged_kind):
    """Steps ``first_step`` .. ``first_step + len(reference) − 1`` of B loops; q, q̇ (B, 2) in place.

    ``reference`` (K, 3, 2): q_d, q̇_d, q̈_d at each step; ``two_link.rk4``'s u by ``u_kind``
    from ``constant``, ``error_gain``, ``velocity_error_gain`` and, per step, ``stage_reference``
    (K, S, 3, 2, 2) or ``table`` (K, S, 3, B, 2) (either K = 1 when unused); ``noise`` (B, K, 4) standard normal
    draws, ``sigma`` (B, 2) = (σ_q, σ_q̇), ``noisy`` (B,) bool; records (K, B, ·); diverged_step
    (B,) −1 while fine. Returns the number of steps run."""
    size = q.shape[0]
    adaptive = law_kind == law_terms.KNOWN_BOUND or law_kind == law_terms.UNKNOWN_BOUND
    measured_q, measured_qd = np.empty((size, 2)), np.empty((size, 2))
    q_next, qd_next = np.empty((size, 2)), np.empty((size, 2))
    velocities, slopes = np.empty((4, size, 2)), np.empty((4, size, 2))
    point, velocity, net_torque = np.empty((size, 2)), np.empty((size, 2)), np.empty((size, 2))
    tau = np.empty((size, 2))
    width = record_internals.shape[2]
    internals = np.empty((size, width))
    for k in range(reference.shape[0]):
        measure(k, q, qd, noisy, noise, sigma, measured_q, measured_qd)
        r = reference[k]
        step_dt = dt_first if first_step + k == 0 else dt
        if adaptive:
            law_terms.two_link_adaptive_step(measured_q, measured_qd, r[0:1], r[1:2], r[2:3], law_model, true_model,
                                             gains, state, truth, law_kind, integral, with_truth, step_dt, internals)
        else:
            law_terms.two_link_classic_step(measured_q, measured_qd, r[0:1], r[1:2], r[2:3], law_model, gains, state,
                                            law_kind, internals)
        if take_torque(first_step + k, internals, controller_limit, plant_limit, tau, diverged_step, diverged_kind) \
                and stop:
            return k
        record_q[k], record_qd[k], record_tau[k], record_internals[k] = q, qd, tau, internals
        two_link.rk4(plant_model, q, qd, tau, steps, u_kind, constant, error_gain, velocity_error_gain,
                     stage_reference[k % len(stage_reference)], table[k % len(table)], velocities,
                     slopes, point, velocity, net_torque, q_next, qd_next)
        q[:], qd[:] = q_next, qd_next
        if mark_state(first_step + k, q, qd, state_limit, diverged_step, diverged_kind) and stop:
            return k + 1
    return reference.shape[0]


def warm_up():
    """Compile for the argument types ``core.whole_run.run_loop`` and ``core.model_loop`` pass."""
    rows, never = np.zeros((1, 2)), np.full(1, -1)
    measure(0, rows, rows, np.zeros(1, dtype=np.bool_), np.zeros((1, 1, 4)), rows, np.empty((1, 2)), np.empty((1, 2)))
    take_torque(0, np.zeros((1, 10)), np.zeros((0, 2)), np.zeros((0, 2)), np.empty((1, 2)), never,
                np.zeros(1, dtype=np.int64))
    mark_state(0, rows, rows, 1e6, never, np.zeros(1, dtype=np.int64))
    constants = np.ones((1, len(two_link.CONSTANTS)))
    n, m = 2, 3
    gains = np.ones((1, law_terms.gains_layout(n, m)[-1]))
    for kind, width in ((law_terms.KNOWN_BOUND, 5 * n + m + 1), (law_terms.UNKNOWN_BOUND, 5 * n + m + 3),
                        (law_terms.PD_GRAVITY, 5 * n), (law_terms.COMPUTED_TORQUE, 5 * n)):
        for integral in (True, False):
            closed_loop(0, np.zeros((1, 2)), np.zeros((1, 2)), kind, integral, kind == law_terms.UNKNOWN_BOUND,
                        constants, constants, gains, np.zeros((1, law_terms.state_size(n, m))), np.zeros((1, m + 1)),
                        1e-3, 1e-3, np.zeros((1, 3, 2)), constants, np.array([[1e-3, 5e-4, 1e-3 / 6.0]]),
                        AFFINE_U, np.zeros((1, 2)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1, 3, 2, 2)),
                        np.zeros((1, 1, 3, 1, 2)), np.zeros(1, dtype=np.bool_), np.zeros((1, 1, 4)), np.zeros((1, 2)),
                        np.zeros((0, 2)), np.zeros((0, 2)), 1e6, True, np.empty((1, 1, 2)), np.empty((1, 1, 2)),
                        np.empty((1, 1, 2)), np.empty((1, 1, width)), np.full(1, -1), np.zeros(1, dtype=np.int64))
