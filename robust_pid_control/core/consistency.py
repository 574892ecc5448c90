"""Physical consistency of barycentric inertial parameters (issue 24).

A link's 10 barycentric parameters θ = (m, m c, I) — Pinocchio's ``toDynamicParameters`` order
(m, mcx, mcy, mcz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz), I about the link frame's origin — are those of a
real body exactly when its pseudo-inertia

    J(θ) = [[Σ, h], [hᵀ, m]],   Σ = ½ tr(I) 1 − I,   h = m c                (Wensing et al. 2017)

is positive definite. Everything here works on stacks of links: ``parameters`` is a flat (10 L,)
vector or (..., L, 10), a pseudo-inertia stack (..., L, 4, 4). The per-link 4×4 work is the compiled
``core.kernels.consistency``'s; ``test_consistency`` checks it against ``pin.PseudoInertia`` and numpy.

Two ways to keep an adaptive estimate consistent:
* ``project``: after the paper's gradient step, clip each Ĵ's eigenvalues to a floor ε.
* ``bregman_step``: the log-det Bregman adaptation (Lee, Wensing & Park 2020), Ĵ̇ = γ⁻¹ Ĵ S Ĵ
  with tr(S X) = gᵀ θ(X), g the gradient law's direction for that link, stepped over T by mirror
  descent, Ĵ⁺⁻¹ = Ĵ⁻¹ − (T/γ) S (the ODE's exact solution for S held over T), positive definite
  while (T/γ) S is small against Ĵ⁻¹; else along the geodesic, Ĵ^½ expm((T/γ) Ĵ^½ S Ĵ^½) Ĵ^½,
  positive definite for any step. Why mirror descent first: ``bregman_step``.
"""

import numpy as np

from robust_pid_control.core.kernels import consistency as kernel

PARAMETERS_PER_LINK = 10


def per_link(parameters):
    """(10 L,) or (..., L, 10) as (L, 10) or (..., L, 10): a flat vector is always stacked links."""
    parameters = np.asarray(parameters, dtype=float)
    if parameters.ndim == 1 or parameters.shape[-1] != PARAMETERS_PER_LINK:
        if parameters.shape[-1] % PARAMETERS_PER_LINK:
            raise ValueError(f"barycentric parameters come 10 per link, got {parameters.shape[-1]}")
        parameters = parameters.reshape(*parameters.shape[:-1], -1, PARAMETERS_PER_LINK)
    return parameters


def _kernel_array(array):
    """``array`` as the kernels were compiled for (``kernels.consistency.warm_up``): C-contiguous and
    writeable (a read-only array, as a bag's, is another type to numba: a compilation at first use)."""
    return array if array.flags.c_contiguous and array.flags.writeable else np.array(array, order="C")


def _links(parameters):
    """``per_link(parameters)`` as the kernels take it, (N, 10), and its (..., L) shape."""
    theta = _kernel_array(per_link(parameters))
    return theta.reshape(-1, PARAMETERS_PER_LINK), theta.shape[:-1]


def _per_link_values(values, shape):
    """A value per link ((..., L) or anything broadcasting to it) as the kernels take it, (N,)."""
    values = np.asarray(values, dtype=float)
    if values.shape != shape:
        broadcast = np.empty(shape)
        broadcast[...] = values
        values = broadcast
    return _kernel_array(values).reshape(-1)


def pseudo_inertia(parameters):
    """J(θ) of every link, (..., L, 4, 4)."""
    theta, shape = _links(parameters)
    out = np.empty((len(theta), 4, 4))
    kernel.pseudo_inertia(theta, out)
    return out.reshape(*shape, 4, 4)


def barycentric(pseudo):
    """θ(J), the inverse of ``pseudo_inertia``: (..., L, 4, 4) → (..., L, 10) (I = tr(Σ) 1 − Σ)."""
    pseudo = np.asarray(pseudo, dtype=float)
    out = np.empty((*pseudo.shape[:-2], PARAMETERS_PER_LINK))
    kernel.barycentric(_kernel_array(pseudo).reshape(-1, 4, 4), out.reshape(-1, PARAMETERS_PER_LINK))
    return out


def gradient_matrix(gradient):
    """S with tr(S J(θ)) = gᵀθ for every θ, per link: (..., L, 10) → (..., L, 4, 4), symmetric:
    with G the symmetric 3×3 of g's inertia entries (off-diagonals halved),
    S = [[tr(G) 1 − G, g_h / 2], [g_hᵀ / 2, g_m]]."""
    g, shape = _links(gradient)
    out = np.empty((len(g), 4, 4))
    kernel.gradient_matrix(g, out)
    return out.reshape(*shape, 4, 4)


def smallest_eigenvalues(parameters):
    """The smallest eigenvalue of each link's J(θ), (..., L); all > 0 ⇔ θ is a real body."""
    return np.linalg.eigvalsh(pseudo_inertia(parameters))[..., 0]


def is_consistent(parameters):
    """True when every link's pseudo-inertia is positive definite."""
    return bool(np.all(smallest_eigenvalues(parameters) > 0.0))


def project(parameters, floor):
    """θ with each link's J(θ) projected onto {J ⪰ floor·1} (eigenvalue clipping: the nearest such
    matrix in the Frobenius norm), in ``parameters``' shape; a link already there unchanged."""
    theta, shape = _links(parameters)
    out = np.empty_like(theta)
    kernel.project(theta, _per_link_values(floor, shape), out)
    return out.reshape(np.shape(parameters))


def _stepped(step_kernel, parameters, gradient, step):
    theta, shape = _links(parameters)
    g, _ = _links(gradient)
    if g.shape != theta.shape:
        raise ValueError(f"a gradient of {len(g)} links for {len(theta)}")
    out = np.empty_like(theta)
    if step_kernel(theta, g, _per_link_values(step, shape), out):
        raise np.linalg.LinAlgError("a link's pseudo-inertia is not positive definite: no real body to step")
    return out.reshape(np.shape(parameters))


def geodesic_step(parameters, gradient, step):
    """Ĵ̇ = (1/γ) Ĵ S Ĵ stepped along the geodesic of the affine-invariant metric, ``step`` = T/γ per
    link ((L,) or scalar): Ĵ⁺ = Ĵ^½ expm(step Ĵ^½ S Ĵ^½) Ĵ^½ = L expm(step Lᵀ S L) Lᵀ with Ĵ = L Lᵀ
    (Cholesky; the same matrix, as Ĵ^½ = L Q with Q orthogonal), S = ``gradient_matrix(gradient)``.
    Positive definite for any step; needs every Ĵ ≻ 0 (else LinAlgError)."""
    return _stepped(kernel.geodesic_step, parameters, gradient, step)


def bregman_step(parameters, gradient, step):
    """One step of the log-det Bregman adaptation Ĵ̇ = (1/γ) Ĵ S Ĵ, ``step`` = T/γ per link ((L,)
    or scalar): the mirror-descent step of F = −log det, Ĵ⁺⁻¹ = Ĵ⁻¹ − step S, first-order equal to the
    law. Its Lyapunov term changes by exactly the continuous rate's T-multiple plus d(Ĵ ‖ Ĵ⁺) =
    O(T²)·tr((Ĵ S)²) (the three-point identity; the Euclidean step's ½ T² gᵀΦg), as the gradient
    law's does. A link whose Ĵ⁻¹ − step S is not p.d. (the law would escape to infinity within the
    period) takes a geodesic step of at most e-fold growth instead; either keeps cond(Ĵ⁺) <= 1e12
    (``kernels.consistency.NUMERICAL_FLOOR``). Needs every Ĵ ≻ 0 (else LinAlgError)."""
    return _stepped(kernel.bregman_step, parameters, gradient, step)


def _per_estimate(estimate, per_link_values):
    """Σ over links of ``per_link_values(estimate)``, +inf for an estimate (a leading index) whose
    pseudo-inertias are not all p.d. (evaluated there at the identity instead: no singular solve)."""
    positive = np.all(np.linalg.eigvalsh(estimate)[..., 0] > 0.0, axis=-1)
    safe = np.where(positive[..., None, None, None], estimate, np.eye(4))
    result = np.where(positive, np.sum(per_link_values(safe), axis=-1), np.inf)
    return float(result) if result.ndim == 0 else result


def log_det_divergence(parameters, reference):
    """Σ over links of the log-det Bregman divergence of J(θ) from J(θ_ref), the Lyapunov term of
    the Bregman adaptation: d(J_ref ‖ J) = log det(J J_ref⁻¹) + tr(J⁻¹ J_ref) − 4 (≥ 0, 0 iff equal).
    ``parameters`` (..., 10 L) → (...): +inf for an estimate that is not a real body, NaN against a
    reference that is not."""
    theta, shape = _links(parameters)
    true, true_shape = _links(reference)
    if shape[-1:] != true_shape:
        raise ValueError(f"{shape[-1]} links against a reference of {true_shape[0]}")
    divergences = np.empty(len(theta))
    kernel.log_det_divergences(theta, true, divergences)
    result = divergences.reshape(shape).sum(axis=-1)
    return float(result) if result.ndim == 0 else result


def affine_invariant_distance(parameters, reference):
    """√Σ over links of ‖log(J_ref^{-½} J J_ref^{-½})‖²_F: the Riemannian distance on positive
    definite matrices, the same in any body frame. (..., 10 L) → (...), +inf where not a real body,
    NaN against a reference that is not. (J_ref = C Cᵀ: C⁻¹ J C⁻ᵀ is similar to J_ref^{-½} J J_ref^{-½},
    the same eigenvalues.)"""
    estimate = pseudo_inertia(parameters)
    try:
        inverse_factor = np.linalg.inv(np.linalg.cholesky(pseudo_inertia(reference)))
    except np.linalg.LinAlgError:
        result = np.full(estimate.shape[:-3], np.nan)
        return float(result) if result.ndim == 0 else result

    def per_link_values(estimate):
        congruent = inverse_factor @ estimate @ np.swapaxes(inverse_factor, -1, -2)
        return np.sum(np.log(np.linalg.eigvalsh(congruent)) ** 2, axis=-1)

    return np.sqrt(_per_estimate(estimate, per_link_values))


# -- the adaptive laws' P̂ update (controller parameter ``adaptation``) ---------------------------

ADAPTATIONS = ("gradient", "projected", "bregman")


def consistent_step(rows, bregman, settings, before, x, psi, dt, gains, state, truth, with_truth, internals):
    """P̂_{k+1} by their ``adaptation`` of a law batch's scenarios ``rows`` (C,), in place in ``state``
    (B, S) (``kernels.law_terms``' layouts, as ``gains`` (B, G) and ``truth`` (B, m + 1)), where P̂ is
    the paper's step (10), P̂_k − T Φ Ψᵀx, on entry:
    projected (``bregman[c]`` False) — that step with each link's Ĵ projected onto {J ⪰ ε 1},
    ε = settings[c, 0] (``projection_floor``);
    bregman — Ĵ̇ = γ⁻¹ Ĵ S Ĵ stepped from P̂_k = ``before`` (B, m) by ``bregman_step``, S dual to −Ψᵀx
    (x (B, n), Ψ (B, n, m); Φ not used), γ = settings[c] (``bregman_gain``, one per link); and
    ``with_truth`` its V (``internals``' last column, (12)/(35)) with ``BregmanTerm``'s Σᵢ γᵢ d(Jᵢ ‖ Ĵᵢ)
    at P̂_k in place of ½ P̃ᵀΦ⁻¹P̃.
    One kernel call for all of them; every array C-contiguous, ``rows`` int64, ``bregman`` bool."""
    if kernel.keep_consistent(rows, bregman, settings, before, x, psi, dt, gains, state, truth, with_truth, internals):
        raise np.linalg.LinAlgError("a link's pseudo-inertia is not positive definite: no real body to step")


class BregmanTerm:
    """Σᵢ γᵢ d(Jᵢ ‖ Ĵᵢ) for a fixed true P: what replaces ½ P̃ᵀ Φ⁻¹ P̃ in (12)/(35) under the Bregman
    adaptation. Its rate along Ĵ̇ = γ⁻¹ Ĵ S Ĵ is tr(S (Ĵ − J)) = (−Ψᵀx)ᵀ P̃, the gradient term's, so
    the proof holds."""

    def __init__(self, p_true, bregman_gain):
        self.p_true = np.asarray(p_true, dtype=float)
        self._true, _ = _links(self.p_true)
        self._gain = np.asarray(bregman_gain, dtype=float)

    def __call__(self, p_hat):
        theta, _ = _links(p_hat)
        divergences = np.empty(len(theta))
        kernel.log_det_divergences(theta, self._true, divergences)
        return float(self._gain @ divergences)


def bregman_lyapunov_term(p_hat, p_true, bregman_gain):
    """``BregmanTerm(p_true, bregman_gain)(p_hat)``."""
    return BregmanTerm(p_true, bregman_gain)(p_hat)


def perturbed_body(parameters, spread, rng):
    """Real bodies near each link of ``parameters`` (themselves real): J' = A J Aᵀ with A = expm(σ W),
    W symmetric with standard normal entries — an initial estimate at affine-invariant distance
    ~ 2σ‖W‖ per link, a body for any σ ≥ 0 (congruence keeps J ≻ 0). Same shape as ``parameters``."""
    theta = np.asarray(parameters, dtype=float)
    pseudo = pseudo_inertia(theta)
    transform = np.empty_like(pseudo)
    kernel.expm_symmetric(spread * rng.normal(size=pseudo.shape).reshape(-1, 4, 4), transform.reshape(-1, 4, 4))
    return barycentric(transform @ pseudo @ np.swapaxes(transform, -1, -2)).reshape(theta.shape)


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
