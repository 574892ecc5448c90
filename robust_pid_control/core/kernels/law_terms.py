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

from robust_pid_control.core.kernels import njit, two_link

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


@njit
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


@njit
def _norm(v):
    total = v[0] * v[0]
    for i in range(1, v.shape[0]):
        total += v[i] * v[i]
    return math.sqrt(total)


@njit
def _larger(a, b):
    """max(a, b) as Python's: a unless b > a."""
    return b if b > a else a


@njit
def _sign(v):
    """sgn as np.sign: 0 at 0, NaN for NaN."""
    return 1.0 if v > 0.0 else -1.0 if v < 0.0 else v * 0.0


@njit
def robust_known(g, scalars, x, e_norm, de_norm, ie_norm, out):
    """V of (9): v_i = −(b1 + b2‖e‖ + b3‖ė‖ + b4‖∫e‖) sgn(x_i), or sat(x_i/φ) with a boundary layer φ."""
    gain = g[scalars + BOUND] + g[scalars + BOUND + 1] * e_norm + g[scalars + BOUND + 2] * de_norm \
        + g[scalars + BOUND + 3] * ie_norm
    layer = g[scalars + LAYER]
    for i in range(x.shape[0]):
        if layer > 0:
            ratio = x[i] / layer
            out[i] = -gain * (1.0 if ratio > 1.0 else -1.0 if ratio < -1.0 else ratio)
        else:
            out[i] = -gain * _sign(x[i])


@njit
def robust_unknown(b_hat, epsilon, xi, x, x_norm, out):
    """V of (32): −(b̂ξ)² / ((b̂ξ)‖x‖ + ε²) x, 0 for 0/0."""
    bxi = b_hat * xi
    denominator = bxi * x_norm + epsilon * epsilon
    factor = 0.0 if denominator == 0.0 else bxi * bxi / denominator
    for i in range(x.shape[0]):
        out[i] = -factor * x[i]


@njit
def lyapunov(g, n, m, errors_b, ie, p_hat, truth_b, mass_b, integral, bound_adaptive, b_hat, epsilon):
    """V of (12) (known bound) / (35) (unknown bound) at the state τ was computed for:
    ½ (xᵀMx + eᵀ(K_P + γK_D)e + ∫eᵀ(K_P + γK_I)∫e + p̃ᵀΦ⁻¹p̃ [+ b̃²/λ1 + ε²/λ2]); PD: no ∫e."""
    scalars, phi_at, inverse_at = _offsets(n, m)
    x = errors_b[2]
    value = 0.0
    for i in range(n):
        row = mass_b[i, 0] * x[0]
        for j in range(1, n):
            row += mass_b[i, j] * x[j]
        value = x[i] * row if i == 0 else value + x[i] * row
    for i in range(n):
        value += g[3 * n + i] * errors_b[0, i] * errors_b[0, i]
    p_term = 0.0
    if g[scalars + DIAGONAL] != 0.0:
        for j in range(m):
            t = p_hat[j] - truth_b[j]
            p_term += t * t / g[phi_at + j * m + j]
    else:
        for j in range(m):
            row = 0.0
            for k in range(m):
                row += g[inverse_at + j * m + k] * (p_hat[k] - truth_b[k])
            p_term += (p_hat[j] - truth_b[j]) * row
    value += p_term
    if integral:
        ie_term = g[4 * n] * ie[0] * ie[0]
        for i in range(1, n):
            ie_term += g[4 * n + i] * ie[i] * ie[i]
        value += ie_term
    if bound_adaptive:
        b_tilde = truth_b[m] - b_hat
        return 0.5 * (value + (b_tilde * b_tilde / g[scalars + LAMBDA1] + epsilon * epsilon / g[scalars + LAMBDA2]))
    return 0.5 * (value + 0.0)


@njit
def adaptive_update(errors, psi, gains, state, truth, true_mass, kind, integral, with_truth, dt, internals):
    """τ of (7) (known bound, V of (9)) or (31) (unknown bound, V of (32)) for each scenario, its
    internals (V of (12)/(35) ``with_truth``), then ∫e, P̂ by (10), b̂ by (33), ε by (34) over dt.

    ``psi`` (B, n, m) is Ψ(q, q̇, q̇k, q̈k) at the errors' q̇k, q̈k; ``true_mass`` (B, n, n) M(q) of
    the true model (read only ``with_truth``)."""
    size, n, m = psi.shape
    scalars, phi_at, _ = _offsets(n, m)
    bound_adaptive = kind == UNKNOWN_BOUND
    robust = np.empty(n)
    psi_t_x = np.empty(m)
    for b in range(size):
        g, s, errors_b, psi_b, out = gains[b], state[b], errors[b], psi[b], internals[b]
        e, de, x = errors_b[0], errors_b[1], errors_b[2]
        ie, p_hat = s[:n], s[n:n + m]
        e_norm, de_norm = _norm(e), _norm(de)
        ie_norm = _norm(ie) if integral else 0.0
        b_hat, epsilon = s[n + m], s[n + m + 1]
        xi = x_norm = 0.0
        if bound_adaptive:
            xi, x_norm = _larger(_larger(_larger(1.0, e_norm), de_norm), ie_norm), _norm(x)
            robust_unknown(b_hat, epsilon, xi, x, x_norm, robust)
        else:
            robust_known(g, scalars, x, e_norm, de_norm, ie_norm, robust)
        for i in range(n):
            feedback = -g[i] * e[i] - g[n + i] * de[i]
            if integral:
                feedback = feedback - g[2 * n + i] * ie[i]
            estimate = 0.0
            for j in range(m):
                estimate += psi_b[i, j] * p_hat[j]
            out[i], out[n + i], out[2 * n + i], out[3 * n + i] = e[i], de[i], ie[i], x[i]
            out[4 * n + i] = feedback + estimate + robust[i]                   # (7) / (31)
        for j in range(m):
            out[5 * n + j] = p_hat[j]
        at = 5 * n + m
        if bound_adaptive:
            out[at], out[at + 1] = b_hat, epsilon
            at += 2
        if with_truth:
            out[at] = lyapunov(g, n, m, errors_b, ie, p_hat, truth[b], true_mass[b], integral, bound_adaptive,
                               b_hat, epsilon)
        # (10), forward Euler: P̂ ← P̂ − dt Φ Ψᵀx.
        for j in range(m):
            total = x[0] * psi_b[0, j]
            for i in range(1, n):
                total += x[i] * psi_b[i, j]
            psi_t_x[j] = total
        if g[scalars + DIAGONAL] != 0.0:
            for j in range(m):
                p_hat[j] = p_hat[j] - dt * (g[phi_at + j * m + j] * psi_t_x[j])
        else:
            rate = np.empty(m)
            for j in range(m):
                total = 0.0
                for k in range(m):
                    total += g[phi_at + j * m + k] * psi_t_x[k]
                rate[j] = total
            for j in range(m):
                p_hat[j] = p_hat[j] - dt * rate[j]
        if integral:
            for i in range(n):
                ie[i] = ie[i] + dt * e[i]
        if bound_adaptive:
            s[n + m] = b_hat + dt * (g[scalars + LAMBDA1] * xi * x_norm - g[scalars + LEAKAGE] * b_hat)   # (33)
            decayed = epsilon * math.exp(-g[scalars + LAMBDA2] * dt)                                    # (34)
            s[n + m + 1] = _larger(decayed, g[scalars + FLOOR])


@njit
def classic_torque(errors, qdd_d, gains, kind, mass, coriolis, gravity, qd, internals):
    """The two references (not in the paper): PD + gravity τ = −K_P e − K_D ė + Ĝ(q), computed
    torque τ = M̂(q)(q̈_d − K_D ė − K_P e) + Ĉ q̇ + Ĝ; internals e, ė, 0, x = ė + γe, τ."""
    size, _, n = errors.shape
    shared = qdd_d.shape[0] == 1
    acceleration = np.empty(n)
    for b in range(size):
        g, e, de, out = gains[b], errors[b, 0], errors[b, 1], internals[b]
        r = 0 if shared else b
        for i in range(n):
            out[i], out[n + i], out[2 * n + i], out[3 * n + i] = e[i], de[i], 0.0, errors[b, 2, i]
        if kind == PD_GRAVITY:
            for i in range(n):
                out[4 * n + i] = -g[i] * e[i] - g[n + i] * de[i] + gravity[b, i]
        else:
            for i in range(n):
                acceleration[i] = qdd_d[r, i] - g[n + i] * de[i] - g[i] * e[i]
            for i in range(n):
                inertial = mass[b, i, 0] * acceleration[0]
                bias = coriolis[b, i, 0] * qd[b, 0]
                for j in range(1, n):
                    inertial += mass[b, i, j] * acceleration[j]
                    bias += coriolis[b, i, j] * qd[b, j]
                out[4 * n + i] = inertial + bias + gravity[b, i]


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
        k, a = errors[b, 3], errors[b, 4]
        two_link.regressor(model[b], q[b, 0], q[b, 1], qd[b, 0], qd[b, 1], k[0], k[1], a[0], a[1], psi[b])
        if with_truth:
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
