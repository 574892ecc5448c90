"""Physical consistency of barycentric inertial parameters (issue 24).

A link's 10 barycentric parameters θ = (m, m c, I) — Pinocchio's ``toDynamicParameters`` order
(m, mcx, mcy, mcz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz), I about the link frame's origin — are those of a
real body exactly when its pseudo-inertia

    J(θ) = [[Σ, h], [hᵀ, m]],   Σ = ½ tr(I) 1 − I,   h = m c                (Wensing et al. 2017)

is positive definite. Everything here works on stacks of links: ``parameters`` is a flat (10 L,)
vector or (..., L, 10), a pseudo-inertia stack (..., L, 4, 4). Pure numpy; ``test_consistency`` checks it
against ``pin.PseudoInertia``.

Two ways to keep an adaptive estimate consistent:
* ``project``: after the paper's gradient step, clip each Ĵ's eigenvalues to a floor ε.
* ``bregman_step``: the log-det Bregman adaptation (Lee, Wensing & Park 2020), Ĵ̇ = γ⁻¹ Ĵ S Ĵ
  with tr(S X) = gᵀ θ(X), g the gradient law's direction for that link, stepped over T by mirror
  descent, Ĵ⁺⁻¹ = Ĵ⁻¹ − (T/γ) S (the ODE's exact solution for S held over T), positive definite
  while (T/γ) S is small against Ĵ⁻¹; else along the geodesic, Ĵ^½ expm((T/γ) Ĵ^½ S Ĵ^½) Ĵ^½,
  positive definite for any step. Why mirror descent first: ``bregman_step``.
"""

import math

import numpy as np

PARAMETERS_PER_LINK = 10
# θ's inertia entries (Ixx, Ixy, Iyy, Ixz, Iyz, Izz) as (row, column) of the 3×3 I.
_INERTIA_ENTRIES = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))


def per_link(parameters):
    """(10 L,) or (..., L, 10) as (L, 10) or (..., L, 10): a flat vector is always stacked links."""
    parameters = np.asarray(parameters, dtype=float)
    if parameters.ndim == 1 or parameters.shape[-1] != PARAMETERS_PER_LINK:
        if parameters.shape[-1] % PARAMETERS_PER_LINK:
            raise ValueError(f"barycentric parameters come 10 per link, got {parameters.shape[-1]}")
        parameters = parameters.reshape(*parameters.shape[:-1], -1, PARAMETERS_PER_LINK)
    return parameters


def _pseudo_inertia_map():
    """A, (16, 10): vec J(θ) = A θ — the definition above, entry by entry."""
    a = np.zeros((4, 4, PARAMETERS_PER_LINK))
    a[3, 3, 0] = 1.0                                         # m
    for i in range(3):
        a[i, 3, 1 + i] = a[3, i, 1 + i] = 1.0                # h = m c
    for k, (row, column) in enumerate(_INERTIA_ENTRIES):     # Σ = ½ tr(I) 1 − I
        if row == column:
            a[:3, :3, 4 + k] += 0.5 * np.eye(3)
        a[row, column, 4 + k] -= 1.0
        if row != column:
            a[column, row, 4 + k] -= 1.0
    return a.reshape(16, PARAMETERS_PER_LINK)


# J is linear in θ and the 10-dimensional symmetric 4×4 matrices are exactly A's range: θ(J) =
# A⁺ vec J, and the S of ``gradient_matrix`` (tr(S J(θ)) = gᵀθ, S symmetric) is vec S = (A⁺)ᵀ g.
_TO_PSEUDO = _pseudo_inertia_map()
_FROM_PSEUDO = np.linalg.pinv(_TO_PSEUDO)


def pseudo_inertia(parameters):
    """J(θ) of every link, (..., L, 4, 4)."""
    theta = per_link(parameters)
    return (theta @ _TO_PSEUDO.T).reshape(*theta.shape[:-1], 4, 4)


def barycentric(pseudo):
    """θ(J), the inverse of ``pseudo_inertia``: (..., L, 4, 4) → (..., L, 10) (I = tr(Σ) 1 − Σ)."""
    pseudo = np.asarray(pseudo, dtype=float)
    return pseudo.reshape(*pseudo.shape[:-2], 16) @ _FROM_PSEUDO.T


def gradient_matrix(gradient):
    """S with tr(S J(θ)) = gᵀθ for every θ, per link: (..., L, 10) → (..., L, 4, 4), symmetric:
    with G the symmetric 3×3 of g's inertia entries (off-diagonals halved),
    S = [[tr(G) 1 − G, g_h / 2], [g_hᵀ / 2, g_m]]."""
    g = per_link(gradient)
    return (g @ _FROM_PSEUDO).reshape(*g.shape[:-1], 4, 4)


def smallest_eigenvalues(parameters):
    """The smallest eigenvalue of each link's J(θ), (..., L); all > 0 ⇔ θ is a real body."""
    return np.linalg.eigvalsh(pseudo_inertia(parameters))[..., 0]


def is_consistent(parameters):
    """True when every link's pseudo-inertia is positive definite."""
    return bool(np.all(smallest_eigenvalues(parameters) > 0.0))


def _eigen_function(matrices, function):
    """f(A) = V f(Λ) Vᵀ for symmetric A (stacked)."""
    values, vectors = np.linalg.eigh(matrices)
    return (vectors * function(values)[..., None, :]) @ np.swapaxes(vectors, -1, -2)


def _symmetric(matrices):
    return 0.5 * (matrices + np.swapaxes(matrices, -1, -2))


def _expm_symmetric(matrices):
    """expm of symmetric matrices (stacked) by scaling and squaring a Taylor series in Horner form,
    with as many terms as the norm needs for 1e-17: matrix products only (a per-step adaptation's
    argument is ~1e-4 in norm: four or five terms, no squaring)."""
    norm = float(np.abs(matrices).max(initial=0.0)) * matrices.shape[-1]      # ≥ the spectral norm
    squarings = max(0, math.ceil(math.log2(norm / 0.125))) if norm > 0.125 else 0
    scaled, norm = matrices / 2.0**squarings, norm / 2.0**squarings
    terms, bound = 1, norm
    while bound > 1e-17 and terms < 20:
        terms += 1
        bound *= norm / terms
    identity = np.eye(matrices.shape[-1])
    result = identity + scaled / terms
    for k in range(terms - 1, 0, -1):
        result = identity + (scaled @ result) / k
    for _ in range(squarings):
        result = result @ result
    return result


def project(parameters, floor):
    """θ with each link's J(θ) projected onto {J ⪰ floor·1} (eigenvalue clipping: the nearest such
    matrix in the Frobenius norm), in ``parameters``' shape; unchanged when already there."""
    theta = np.asarray(parameters, dtype=float)
    pseudo = pseudo_inertia(theta)
    try:
        np.linalg.cholesky(pseudo - floor * np.eye(4))     # every link above the floor: nothing to do
        return theta
    except np.linalg.LinAlgError:
        projected = barycentric(_eigen_function(pseudo, lambda values: np.maximum(values, floor)))
    return projected.reshape(theta.shape)


def geodesic_step(parameters, gradient, step):
    """Ĵ̇ = (1/γ) Ĵ S Ĵ stepped along the geodesic of the affine-invariant metric, ``step`` = T/γ per
    link ((L,) or scalar): Ĵ⁺ = Ĵ^½ expm(step Ĵ^½ S Ĵ^½) Ĵ^½ = L expm(step Lᵀ S L) Lᵀ with Ĵ = L Lᵀ
    (Cholesky; the same matrix, as Ĵ^½ = L Q with Q orthogonal), S = ``gradient_matrix(gradient)``.
    Positive definite for any step; needs every Ĵ ≻ 0."""
    theta = np.asarray(parameters, dtype=float)
    lower = np.linalg.cholesky(pseudo_inertia(theta))
    upper = np.swapaxes(lower, -1, -2)
    exponent = np.asarray(step, dtype=float)[..., None, None] * (upper @ gradient_matrix(gradient) @ lower)
    updated = lower @ _expm_symmetric(exponent) @ upper
    return barycentric(_symmetric(updated)).reshape(theta.shape)


# The Bregman flow approaches the boundary of the cone only asymptotically; in floating point an
# eigenvalue below ~1e-16 of the largest is noise and the next step's Ĵ⁻¹ garbage. Each stepped
# Ĵ keeps its eigenvalues >= this fraction of its largest (condition number <= 1e12).
NUMERICAL_FLOOR = 1e-12


def bregman_step(parameters, gradient, step):
    """One step of the log-det Bregman adaptation Ĵ̇ = (1/γ) Ĵ S Ĵ, ``step`` = T/γ per link ((L,)
    or scalar): the mirror-descent step of F = −log det, Ĵ⁺⁻¹ = Ĵ⁻¹ − step S, first-order equal to the
    law. Its Lyapunov term changes by exactly the continuous rate's T-multiple plus d(Ĵ ‖ Ĵ⁺) =
    O(T²)·tr((Ĵ S)²) (the three-point identity; the Euclidean step's ½ T² gᵀΦg), as the gradient
    law's does. A link whose Ĵ⁻¹ − step S is not p.d. (the law would escape to infinity within the
    period) takes a geodesic step of at most e-fold growth instead; either keeps cond(Ĵ⁺) <=
    1/NUMERICAL_FLOOR."""
    theta = np.asarray(parameters, dtype=float)
    pseudo = pseudo_inertia(theta)
    step = np.broadcast_to(np.asarray(step, dtype=float), pseudo.shape[:-2])
    values, vectors = np.linalg.eigh(np.linalg.inv(pseudo) - step[..., None, None] * gradient_matrix(gradient))
    safe = values[..., 0] > 0.0
    inverse_values = 1.0 / np.where(safe[..., None], values, 1.0)
    inverse_values = np.maximum(inverse_values, NUMERICAL_FLOOR * inverse_values.max(axis=-1, keepdims=True))
    updated = (vectors * inverse_values[..., None, :]) @ np.swapaxes(vectors, -1, -2)
    stepped = barycentric(_symmetric(updated))
    if not np.all(safe):
        # Ĵ⁻¹ − step S singular within the period: the law itself would grow Ĵ without bound in it
        # (Ĵ̇ = Ĵ S Ĵ / γ escapes in finite time while S > 0). The geodesic step instead, its exponent
        # limited to norm 1: Ĵ grows at most e-fold in one period.
        lower = np.linalg.cholesky(pseudo)
        exponent = np.swapaxes(lower, -1, -2) @ gradient_matrix(gradient) @ lower
        largest = np.abs(np.linalg.eigvalsh(exponent)).max(axis=-1)
        step = np.minimum(step, 1.0 / np.maximum(largest, 1e-300))
        geodesic = pseudo_inertia(geodesic_step(theta, gradient, step))
        floored = _eigen_function(geodesic, lambda v: np.maximum(v, NUMERICAL_FLOOR * v.max(axis=-1, keepdims=True)))
        stepped = np.where(safe[..., None], stepped, barycentric(floored))
    return stepped.reshape(theta.shape)


def _per_estimate(estimate, per_link_values):
    """Σ over links of ``per_link_values(estimate)``, +inf for an estimate (a leading index) whose
    pseudo-inertias are not all p.d. (evaluated there at the identity instead: no singular solve)."""
    positive = np.all(np.linalg.eigvalsh(estimate)[..., 0] > 0.0, axis=-1)
    safe = np.where(positive[..., None, None, None], estimate, np.eye(4))
    result = np.where(positive, np.sum(per_link_values(safe), axis=-1), np.inf)
    return float(result) if result.ndim == 0 else result


def _divergences(estimate, true, true_logdet):
    """d(J ‖ Ĵ) = log det Ĵ − log det J + tr(Ĵ⁻¹ J) − 4 per link, Ĵ p.d. (..., L, 4, 4) → (..., L)."""
    _, logdet = np.linalg.slogdet(estimate)
    trace = np.sum(np.linalg.inv(estimate) * true, axis=(-2, -1))       # tr(Ĵ⁻¹ J), both symmetric
    return logdet - true_logdet + trace - 4.0


def log_det_divergence(parameters, reference):
    """Σ over links of the log-det Bregman divergence of J(θ) from J(θ_ref), the Lyapunov term of
    the Bregman adaptation: d(J_ref ‖ J) = log det(J J_ref⁻¹) + tr(J⁻¹ J_ref) − 4 (≥ 0, 0 iff equal).
    ``parameters`` (..., 10 L) → (...): +inf for an estimate that is not a real body."""
    true = pseudo_inertia(reference)
    true_logdet = np.linalg.slogdet(true)[1]
    return _per_estimate(pseudo_inertia(parameters), lambda estimate: _divergences(estimate, true, true_logdet))


def affine_invariant_distance(parameters, reference):
    """√Σ over links of ‖log(J_ref^{-½} J J_ref^{-½})‖²_F: the Riemannian distance on positive
    definite matrices, the same in any body frame. (..., 10 L) → (...), +inf where not a real body."""
    estimate, true = pseudo_inertia(parameters), pseudo_inertia(reference)
    inverse_root = _eigen_function(true, lambda values: 1.0 / np.sqrt(values))

    def per_link_values(estimate):
        return np.sum(np.log(np.linalg.eigvalsh(inverse_root @ estimate @ inverse_root)) ** 2, axis=-1)

    squared = _per_estimate(estimate, per_link_values)
    return np.sqrt(squared)


# -- the adaptive laws' P̂ update (controller parameter ``adaptation``) ---------------------------

ADAPTATIONS = ("gradient", "projected", "bregman")


def adapted_estimate(adaptation, p_hat, gradient_step, direction, dt, bregman_gain, projection_floor):
    """P̂_{k+1} of one scenario by its ``adaptation``, (m,):
    gradient — the paper's step (10), ``gradient_step`` = P̂ − T Φ Ψᵀx as is;
    projected — that step with each link's Ĵ projected onto {J ⪰ ε 1}, ε = ``projection_floor``;
    bregman — Ĵ̇ = γ⁻¹ Ĵ S Ĵ along the geodesic, S dual to ``direction`` = −Ψᵀx (Φ not used),
    γ = ``bregman_gain`` (one per link)."""
    if adaptation == "projected":
        return project(gradient_step, projection_floor)
    if adaptation == "bregman":
        return bregman_step(p_hat, direction, dt / bregman_gain)
    return gradient_step


class BregmanTerm:
    """Σᵢ γᵢ d(Jᵢ ‖ Ĵᵢ) for a fixed true P: what replaces ½ P̃ᵀ Φ⁻¹ P̃ in (12)/(35) under the Bregman
    adaptation. Its rate along Ĵ̇ = γ⁻¹ Ĵ S Ĵ is tr(S (Ĵ − J)) = (−Ψᵀx)ᵀ P̃, the gradient term's, so
    the proof holds. The truth's pseudo-inertias and log-determinants are computed once."""

    def __init__(self, p_true, bregman_gain):
        self.p_true = np.asarray(p_true, dtype=float)
        self._true = pseudo_inertia(self.p_true)
        self._true_logdet = np.linalg.slogdet(self._true)[1]
        self._gain = np.asarray(bregman_gain, dtype=float)

    def __call__(self, p_hat):
        return float(self._gain @ _divergences(pseudo_inertia(p_hat), self._true, self._true_logdet))


def bregman_lyapunov_term(p_hat, p_true, bregman_gain):
    """``BregmanTerm(p_true, bregman_gain)(p_hat)``."""
    return BregmanTerm(p_true, bregman_gain)(p_hat)


def perturbed_body(parameters, spread, rng):
    """Real bodies near each link of ``parameters`` (themselves real): J' = A J Aᵀ with A = expm(σ W),
    W symmetric with standard normal entries — an initial estimate at affine-invariant distance
    ~ 2σ‖W‖ per link, a body for any σ ≥ 0 (congruence keeps J ≻ 0). Same shape as ``parameters``."""
    theta = np.asarray(parameters, dtype=float)
    pseudo = pseudo_inertia(theta)
    noise = rng.normal(size=pseudo.shape)
    transform = _expm_symmetric(spread * _symmetric(noise))
    return barycentric(_symmetric(transform @ pseudo @ np.swapaxes(transform, -1, -2))).reshape(theta.shape)


def estimate_summary(estimates, true, smallest=None):
    """Consistency of an estimate's history, (M, 10 L) over time, against the true P (None: unknown):
    the share of samples that are a real body, the smallest pseudo-inertia eigenvalue seen, and at
    the end the Euclidean relative error, the log-det divergence and the affine-invariant distance.
    ``smallest``: ``smallest_eigenvalues(estimates)`` when the caller has it already."""
    smallest = smallest_eigenvalues(estimates) if smallest is None else smallest
    summary = {"consistent_fraction": float(np.mean(np.all(smallest > 0.0, axis=-1))),
               "smallest_eigenvalue_min": float(smallest.min()),
               "final_consistent": bool(np.all(smallest[-1] > 0.0))}
    if true is not None:
        final = estimates[-1]
        summary.update(relative_error_final=float(np.linalg.norm(final - true) / np.linalg.norm(true)),
                       log_det_divergence_final=log_det_divergence(final, true),
                       affine_invariant_distance_final=float(affine_invariant_distance(final, true)))
    return summary
