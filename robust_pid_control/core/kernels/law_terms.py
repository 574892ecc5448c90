"""The laws' equations, each once, as kernels over B scenarios.

Per scenario b, packed rows (``gains_layout``, ``state_layout``; n joints, m parameters):

- gains (G,): K_P, K_D, K_I (n each; K_I = 0 for the PD laws), the weights K_P + γK_D and
  K_P + γK_I of e and ∫e in (12)/(35) (n each), γ, b1..b4, the boundary layer, λ1, λ2, the ε
  floor, the σ-leakage, 1 if Φ is diagonal, Φ and Φ⁻¹ (m² each, row-major);
- state (S,): ∫e (n), P̂ (m), b̂, ε;
- truth (m + 1,): the true P (in P̂'s coordinates) and b1 + b2 + b3 + b4 (for V only);
- internals (L,): the snapshot, in the order of ``ControlLaw.labels``: e, ė, ∫e, x, τ (n each),
  then for an adaptive law P̂ (m), b̂ and ε (bound-adaptive laws), V (with a truth).

``tracking_errors`` is (3); ``adaptive_update`` evaluates (7)/(31) with the robust term (9) or
(32), records the internals with V of (12)/(35), then advances the state by (10), (33), (34) over
dt (forward Euler; ε exactly, ε_{k+1} = ε_k e^{−λ2 dt}). The 2-link kernels compose them with Ψ
and M of ``two_link``; for any other model the caller fills Ψ (and M of the true model for V).
"""

import math

import numpy as np

from robust_pid_control.core.kernels import njit, njit_inline, two_link

KNOWN_BOUND, UNKNOWN_BOUND, PD_GRAVITY, COMPUTED_TORQUE = range(4)


def gains_layout(n, m):
    """Offsets of the gains row: (kp, kd, ki, e_weight, ie_weight, scalars, phi, phi_inverse, size)."""
    scalars = 5 * n
    phi = scalars + 11
    return 0, n, 2 * n, 3 * n, 4 * n, scalars, phi, phi + m * m, phi + 2 * m * m


# Offsets within the scalars block of the gains row.
GAMMA, BOUND, LAYER, LAMBDA1, LAMBDA2, FLOOR, LEAKAGE, DIAGONAL = 0, 1, 5, 6, 7, 8, 9, 10


def state_size(n, m):
    return n + m + 2


@njit_inline
def _offsets(n, m):
    scalars = 5 * n
    return scalars, scalars + 11, scalars + 11 + m * m


@njit
def tracking_errors(q, qd, q_d, qd_d, qdd_d, gains, state, integral, errors):
    """(3): e = q − q_d, ė = q̇ − q̇_d, x = ė + γe + ∫e, q̇k = q̇_d − γe − ∫e, q̈k = q̈_d − γė − e
    (the PD laws [25], [26]: without ∫e and its derivative e) into ``errors`` (B, 5, n) as
    (e, ė, x, q̇k, q̈k). References are (1, n), shared, or (B, n)."""
    n = q.shape[1]
    scalars = 5 * n
    shared = q_d.shape[0] == 1
    for b in range(q.shape[0]):
        r = 0 if shared else b
        gamma = gains[b, scalars + GAMMA]
        for i in range(n):
            e = q[b, i] - q_d[r, i]
            de = qd[b, i] - qd_d[r, i]
            if integral:
                ie = state[b, i]
                errors[b, 2, i] = de + gamma * e + ie
                errors[b, 3, i] = qd_d[r, i] - gamma * e - ie
                errors[b, 4, i] = qdd_d[r, i] - gamma * de - e
            else:
                errors[b, 2, i] = de + gamma * e
                errors[b, 3, i] = qd_d[r, i] - gamma * e
                errors[b, 4, i] = qdd_d[r, i] - gamma * de
            errors[b, 0, i], errors[b, 1, i] = e, de


@njit_inline
def _norm(a, b, start, count):
    """‖a[b, start:start + count]‖, summed in index order. The kernels index their 2-D arrays by
    row (here and below) rather than take row views: numba counts a reference for each view, two
    atomic calls that it cannot prune inside these loops and that cost more than the arithmetic."""
    total = a[b, start] * a[b, start]
    for i in range(start + 1, start + count):
        total += a[b, i] * a[b, i]
    return math.sqrt(total)


@njit
def _larger(a, b):
    """max(a, b) as Python's: a unless b > a."""
    return b if b > a else a


@njit
def _sign(v):
    """sgn as np.sign: 0 at 0, NaN for NaN."""
    return 1.0 if v > 0.0 else -1.0 if v < 0.0 else v * 0.0


@njit_inline
def robust_known(g, b, scalars, x, e_norm, de_norm, ie_norm, layer):
    """v_i of (9) for x_i: −(b1 + b2‖e‖ + b3‖ė‖ + b4‖∫e‖) sgn(x_i), or sat(x_i/φ) with a boundary
    layer φ (``g`` the gains rows, b the scenario)."""
    gain = g[b, scalars + BOUND] + g[b, scalars + BOUND + 1] * e_norm + g[b, scalars + BOUND + 2] * de_norm \
        + g[b, scalars + BOUND + 3] * ie_norm
    if layer > 0:
        ratio = x / layer
        return -gain * (1.0 if ratio > 1.0 else -1.0 if ratio < -1.0 else ratio)
    return -gain * _sign(x)


@njit
def robust_unknown_factor(b_hat, epsilon, xi, x_norm):
    """f of (32)'s v = −f x: (b̂ξ)² / ((b̂ξ)‖x‖ + ε²), 0 for 0/0."""
    bxi = b_hat * xi
    denominator = bxi * x_norm + epsilon * epsilon
    return 0.0 if denominator == 0.0 else bxi * bxi / denominator


@njit_inline
def parameter_term(g, b, n, m, estimate, row, at, truth):
    """P̃ᵀΦ⁻¹P̃ of scenario b for P̂ = estimate[row, at:at + m] and P = truth[b, :m]. (Each form is its
    own function: with both loops in one body the compiled code ran ten times slower.)"""
    if g[b, 5 * n + DIAGONAL] != 0.0:
        return _diagonal_quadratic(g, b, n, m, estimate, row, at, truth)
    return _full_quadratic(g, b, n, m, estimate, row, at, truth)


@njit_inline
def _diagonal_quadratic(g, b, n, m, estimate, row, at, truth):
    """P̃ᵀΦ⁻¹P̃ for a diagonal Φ: Σ p̃_j² / Φ_jj."""
    _, phi_at, _ = _offsets(n, m)
    total = 0.0
    for j in range(m):
        t = estimate[row, at + j] - truth[b, j]
        total += t * t / g[b, phi_at + j * m + j]
    return total


@njit_inline
def _full_quadratic(g, b, n, m, estimate, row, at, truth):
    """P̃ᵀΦ⁻¹P̃ with the stored Φ⁻¹."""
    _, _, inverse_at = _offsets(n, m)
    total = 0.0
    for j in range(m):
        weighted = 0.0
        for k in range(m):
            weighted += g[b, inverse_at + j * m + k] * (estimate[row, at + k] - truth[b, k])
        total += (estimate[row, at + j] - truth[b, j]) * weighted
    return total


@njit_inline
def _mass_row(mass, b, i, x, at, n):
    """(M x)_i of scenario b for x = x[b, at:at + n]."""
    total = mass[b, i, 0] * x[b, at]
    for j in range(1, n):
        total += mass[b, i, j] * x[b, at + j]
    return total


@njit_inline
def _add_weighted_squares(total, g, b, at, a, start, n):
    """total + Σ_i g[b, at + i] a[b, start + i]² (i < n), added term by term."""
    for i in range(n):
        total += g[b, at + i] * a[b, start + i] * a[b, start + i]
    return total


@njit_inline
def kinetic_terms(mass, errors, n, out):
    """xᵀMx of (12)/(35) for each scenario: M (B, n, n), x of ``errors`` (B, 5n) rows. (A loop of
    its own: inside the adaptation's loop the same arithmetic took ~70 ns per scenario.)"""
    for b in range(out.shape[0]):
        value = errors[b, 2 * n] * _mass_row(mass, b, 0, errors, 2 * n, n)
        for i in range(1, n):
            value += errors[b, 2 * n + i] * _mass_row(mass, b, i, errors, 2 * n, n)
        out[b] = value


@njit_inline
def lyapunov(g, b, n, m, errors, state, truth, kinetic, integral, bound_adaptive):
    """V of (12) (known bound) / (35) (unknown bound) of scenario b at the state τ was computed
    for: ½ (xᵀMx + eᵀ(K_P + γK_D)e + ∫eᵀ(K_P + γK_I)∫e + p̃ᵀΦ⁻¹p̃ [+ b̃²/λ1 + ε²/λ2]); PD: no ∫e.
    ``errors`` (B, 5n) as ``tracking_errors``' rows, ``state`` (B, S), ``kinetic`` xᵀMx."""
    scalars = 5 * n
    value = _add_weighted_squares(kinetic, g, b, 3 * n, errors, 0, n)              # eᵀ(K_P + γK_D)e
    value += parameter_term(g, b, n, m, state, b, n, truth)
    if integral:
        value += _add_weighted_squares(g[b, 4 * n] * state[b, 0] * state[b, 0], g, b, 4 * n + 1, state, 1,
                                       n - 1)                                      # ∫eᵀ(K_P + γK_I)∫e
    if bound_adaptive:
        b_tilde = truth[b, m] - state[b, n + m]
        epsilon = state[b, n + m + 1]
        return 0.5 * (value + (b_tilde * b_tilde / g[b, scalars + LAMBDA1]
                               + epsilon * epsilon / g[b, scalars + LAMBDA2]))
    return 0.5 * (value + 0.0)


@njit
def adaptive_update(errors, psi, gains, state, truth, true_mass, kind, integral, with_truth, dt, internals):
    """τ of (7) (known bound, V of (9)) or (31) (unknown bound, V of (32)) for each scenario, its
    internals (V of (12)/(35) ``with_truth``), then ∫e, P̂ by (10), b̂ by (33), ε by (34) over dt.

    ``psi`` (B, n, m) is Ψ(q, q̇, q̇k, q̈k) at the errors' q̇k, q̈k; ``true_mass`` (B, n, n) M(q) of
    the true model (read only ``with_truth``)."""
    size, n, m = psi.shape
    scalars = 5 * n
    bound_adaptive = kind == UNKNOWN_BOUND
    rows = errors.reshape((size, 5 * n))        # e, ė, x, q̇k, q̈k at columns 0, n, 2n, 3n, 4n
    psi_t_x = np.empty(m)
    rate = np.empty(m)
    kinetic = np.empty(size)
    if with_truth:
        kinetic_terms(true_mass, rows, n, kinetic)
    for b in range(size):
        e_norm, de_norm = _norm(rows, b, 0, n), _norm(rows, b, n, n)
        ie_norm = _norm(state, b, 0, n) if integral else 0.0
        b_hat, epsilon = state[b, n + m], state[b, n + m + 1]
        xi = x_norm = factor = 0.0
        if bound_adaptive:
            xi, x_norm = _larger(_larger(_larger(1.0, e_norm), de_norm), ie_norm), _norm(rows, b, 2 * n, n)
            factor = robust_unknown_factor(b_hat, epsilon, xi, x_norm)
        layer = gains[b, scalars + LAYER]
        for i in range(n):
            e, de, x = rows[b, i], rows[b, n + i], rows[b, 2 * n + i]
            ie = state[b, i]
            feedback = -gains[b, i] * e - gains[b, n + i] * de
            if integral:
                feedback = feedback - gains[b, 2 * n + i] * ie
            estimate = 0.0
            for j in range(m):
                estimate += psi[b, i, j] * state[b, n + j]
            robust = -factor * x if bound_adaptive else robust_known(gains, b, scalars, x, e_norm, de_norm, ie_norm,
                                                                     layer)
            internals[b, i], internals[b, n + i], internals[b, 2 * n + i], internals[b, 3 * n + i] = e, de, ie, x
            internals[b, 4 * n + i] = feedback + estimate + robust                   # (7) / (31)
        for j in range(m):
            internals[b, 5 * n + j] = state[b, n + j]
        at = 5 * n + m
        if bound_adaptive:
            internals[b, at], internals[b, at + 1] = b_hat, epsilon
            at += 2
        if with_truth:
            internals[b, at] = lyapunov(gains, b, n, m, rows, state, truth, kinetic[b], integral, bound_adaptive)
        # (10), forward Euler: P̂ ← P̂ − dt Φ Ψᵀx.
        for j in range(m):
            total = rows[b, 2 * n] * psi[b, 0, j]
            for i in range(1, n):
                total += rows[b, 2 * n + i] * psi[b, i, j]
            psi_t_x[j] = total
        if gains[b, scalars + DIAGONAL] != 0.0:
            _diagonal_gradient_step(gains, b, n, m, psi_t_x, dt, state)
        else:
            _full_gradient_step(gains, b, n, m, psi_t_x, dt, rate, state)
        if integral:
            for i in range(n):
                state[b, i] = state[b, i] + dt * rows[b, i]
        if bound_adaptive:
            state[b, n + m] = b_hat + dt * (gains[b, scalars + LAMBDA1] * xi * x_norm
                                            - gains[b, scalars + LEAKAGE] * b_hat)                      # (33)
            decayed = epsilon * math.exp(-gains[b, scalars + LAMBDA2] * dt)                            # (34)
            state[b, n + m + 1] = _larger(decayed, gains[b, scalars + FLOOR])


@njit_inline
def _diagonal_gradient_step(g, b, n, m, psi_t_x, dt, state):
    """P̂ ← P̂ − dt Φ Ψᵀx of (10) for a diagonal Φ."""
    _, phi_at, _ = _offsets(n, m)
    for j in range(m):
        state[b, n + j] = state[b, n + j] - dt * (g[b, phi_at + j * m + j] * psi_t_x[j])


@njit_inline
def _full_gradient_step(g, b, n, m, psi_t_x, dt, rate, state):
    """P̂ ← P̂ − dt Φ Ψᵀx of (10); ``rate`` (m,) scratch."""
    _, phi_at, _ = _offsets(n, m)
    for j in range(m):
        total = 0.0
        for k in range(m):
            total += g[b, phi_at + j * m + k] * psi_t_x[k]
        rate[j] = total
    for j in range(m):
        state[b, n + j] = state[b, n + j] - dt * rate[j]


@njit
def classic_torque(errors, qdd_d, gains, kind, mass, coriolis, gravity, qd, internals):
    """The two references (not in the paper): PD + gravity τ = −K_P e − K_D ė + Ĝ(q), computed
    torque τ = M̂(q)(q̈_d − K_D ė − K_P e) + Ĉ q̇ + Ĝ; internals e, ė, 0, x = ė + γe, τ."""
    size, _, n = errors.shape
    shared = qdd_d.shape[0] == 1
    acceleration = np.empty(n)
    for b in range(size):
        r = 0 if shared else b
        for i in range(n):
            internals[b, i], internals[b, n + i] = errors[b, 0, i], errors[b, 1, i]
            internals[b, 2 * n + i], internals[b, 3 * n + i] = 0.0, errors[b, 2, i]
        if kind == PD_GRAVITY:
            for i in range(n):
                feedback = -gains[b, i] * errors[b, 0, i] - gains[b, n + i] * errors[b, 1, i]
                internals[b, 4 * n + i] = feedback + gravity[b, i]
        else:
            for i in range(n):
                acceleration[i] = qdd_d[r, i] - gains[b, n + i] * errors[b, 1, i] - gains[b, i] * errors[b, 0, i]
            for i in range(n):
                inertial = mass[b, i, 0] * acceleration[0]
                bias = coriolis[b, i, 0] * qd[b, 0]
                for j in range(1, n):
                    inertial += mass[b, i, j] * acceleration[j]
                    bias += coriolis[b, i, j] * qd[b, j]
                internals[b, 4 * n + i] = inertial + bias + gravity[b, i]


# -- the paper arm: everything in one call ---------------------------------------------------
@njit
def two_link_adaptive_step(q, qd, q_d, qd_d, qdd_d, model, true_model, gains, state, truth, kind, integral,
                           with_truth, dt, internals):
    """``adaptive_update`` for B paper arms: (3), Ψ of (44) from ``model`` (B, K), M(q) of (41)
    from ``true_model`` (B, K) for V."""
    size = q.shape[0]
    errors = np.empty((size, 5, 2))
    tracking_errors(q, qd, q_d, qd_d, qdd_d, gains, state, integral, errors)
    psi = np.empty((size, 2, 3))
    true_mass = np.empty((size, 2, 2))
    for b in range(size):
        two_link.regressor(model[b], q[b, 0], q[b, 1], qd[b, 0], qd[b, 1], errors[b, 3, 0], errors[b, 3, 1],
                           errors[b, 4, 0], errors[b, 4, 1], psi[b])
    if with_truth:      # a loop of its own: in the regressor's loop, this branch slowed both
        for b in range(size):
            m11, m12, m22 = two_link.mass(true_model[b], q[b, 1])
            true_mass[b, 0, 0], true_mass[b, 0, 1], true_mass[b, 1, 0], true_mass[b, 1, 1] = m11, m12, m12, m22
    adaptive_update(errors, psi, gains, state, truth, true_mass, kind, integral, with_truth, dt, internals)


@njit
def two_link_classic_step(q, qd, q_d, qd_d, qdd_d, model, gains, state, kind, internals):
    """``classic_torque`` for B paper arms, M̂, Ĉ, Ĝ of (40), (41) from ``model`` (B, K)."""
    size = q.shape[0]
    errors = np.empty((size, 5, 2))
    tracking_errors(q, qd, q_d, qd_d, qdd_d, gains, state, False, errors)
    mass, coriolis, gravity = np.empty((size, 2, 2)), np.empty((size, 2, 2)), np.empty((size, 2))
    two_link.terms_batch(model, q, qd, mass, coriolis, gravity)
    classic_torque(errors, qdd_d, gains, kind, mass, coriolis, gravity, qd, internals)


def warm_up():
    """Compile the kernels for the argument types the laws pass (float64 C arrays, int, bool, float)."""
    n, m = 2, 3
    size = gains_layout(n, m)[-1]
    two = np.zeros((1, n))
    gains = np.ones((1, size))
    model = np.ones((1, len(two_link.CONSTANTS)))
    for kind in (KNOWN_BOUND, UNKNOWN_BOUND):
        for integral in (True, False):
            for with_truth in (True, False):
                state = np.zeros((1, state_size(n, m)))
                two_link_adaptive_step(two, two, two, two, two, model, model, gains, state, np.zeros((1, m + 1)),
                                       kind, integral, with_truth, 1e-3, np.empty((1, 5 * n + m + 3)))
    for kind in (PD_GRAVITY, COMPUTED_TORQUE):
        two_link_classic_step(two, two, two, two, two, model, gains, np.zeros((1, state_size(n, 0))), kind,
                              np.empty((1, 5 * n)))
    errors = np.empty((1, 5, n))
    tracking_errors(two, two, two, two, two, gains, np.zeros((1, state_size(n, m))), True, errors)
    tracking_errors(two, two, two, two, two, gains, np.zeros((1, state_size(n, m))), False, errors)
    for kind in (KNOWN_BOUND, UNKNOWN_BOUND):
        adaptive_update(errors, np.zeros((1, n, m)), gains, np.zeros((1, state_size(n, m))), np.zeros((1, m + 1)),
                        np.zeros((1, n, n)), kind, True, True, 1e-3, np.empty((1, 5 * n + m + 3)))
    classic_torque(errors, two, gains, PD_GRAVITY, np.zeros((1, n, n)), np.zeros((1, n, n)), two, two,
                   np.empty((1, 5 * n)))
