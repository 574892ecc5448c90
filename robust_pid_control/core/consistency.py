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
  with tr(S X) = gᵀ θ(X), g the gradient law's direction for that link, stepped over T along the
  geodesic of the affine-invariant metric, Ĵ⁺ = Ĵ^½ expm((T/γ) Ĵ^½ S Ĵ^½) Ĵ^½: positive definite by
  construction. (For S constant over T the ODE's own solution is (Ĵ⁻¹ − (T/γ) S)⁻¹, equal to second
  order in T, but that one leaves the cone when (T/γ) S is large; the geodesic never does.)
"""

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


def _symmetric_3x3(entries):
    """(..., 6) in θ's inertia order as (..., 3, 3)."""
    matrix = np.empty((*entries.shape[:-1], 3, 3))
    for k, (row, column) in enumerate(_INERTIA_ENTRIES):
        matrix[..., row, column] = matrix[..., column, row] = entries[..., k]
    return matrix


def pseudo_inertia(parameters):
    """J(θ) of every link, (..., L, 4, 4)."""
    theta = per_link(parameters)
    inertia = _symmetric_3x3(theta[..., 4:])
    trace = np.trace(inertia, axis1=-2, axis2=-1)
    pseudo = np.empty((*theta.shape[:-1], 4, 4))
    pseudo[..., :3, :3] = 0.5 * trace[..., None, None] * np.eye(3) - inertia
    pseudo[..., :3, 3] = pseudo[..., 3, :3] = theta[..., 1:4]
    pseudo[..., 3, 3] = theta[..., 0]
    return pseudo


def barycentric(pseudo):
    """θ(J), the inverse of ``pseudo_inertia``: (..., L, 4, 4) → (..., L, 10). I = tr(Σ) 1 − Σ."""
    pseudo = np.asarray(pseudo, dtype=float)
    sigma = pseudo[..., :3, :3]
    inertia = np.trace(sigma, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) - sigma
    theta = np.empty((*pseudo.shape[:-2], PARAMETERS_PER_LINK))
    theta[..., 0] = pseudo[..., 3, 3]
    theta[..., 1:4] = pseudo[..., :3, 3]
    for k, (row, column) in enumerate(_INERTIA_ENTRIES):
        theta[..., 4 + k] = inertia[..., row, column]
    return theta


def gradient_matrix(gradient):
    """S with tr(S J(θ)) = gᵀθ for every θ, per link: (..., L, 10) → (..., L, 4, 4), symmetric.

    With G the symmetric 3×3 of g's inertia entries (off-diagonals halved, so tr(G I) is their
    part of gᵀθ): S = [[tr(G) 1 − G, g_h / 2], [g_hᵀ / 2, g_m]]."""
    g = per_link(gradient)
    halved = g[..., 4:].copy()
    halved[..., [1, 3, 4]] *= 0.5      # Ixy, Ixz, Iyz appear twice in tr(G I)
    weights = _symmetric_3x3(halved)
    trace = np.trace(weights, axis1=-2, axis2=-1)
    s = np.empty((*g.shape[:-1], 4, 4))
    s[..., :3, :3] = trace[..., None, None] * np.eye(3) - weights
    s[..., :3, 3] = s[..., 3, :3] = 0.5 * g[..., 1:4]
    s[..., 3, 3] = g[..., 0]
    return s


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


def project(parameters, floor):
    """θ with each link's J(θ) projected onto {J ⪰ floor·1} (eigenvalue clipping: the nearest such
    matrix in the Frobenius norm), in ``parameters``' shape."""
    theta = np.asarray(parameters, dtype=float)
    projected = barycentric(_eigen_function(pseudo_inertia(theta), lambda values: np.maximum(values, floor)))
    return projected.reshape(theta.shape)


def bregman_step(parameters, gradient, step):
    """One step of Ĵ̇ = (1/γ) Ĵ S Ĵ over T along the geodesic, ``step`` = T/γ per link ((L,) or scalar):
    Ĵ⁺ = Ĵ^½ expm(step Ĵ^½ S Ĵ^½) Ĵ^½, S = ``gradient_matrix(gradient)``. Needs every Ĵ ≻ 0; keeps it so.
    To first order in T this is θ + step · θ-increment of the metric Ĵ S Ĵ: the natural gradient."""
    theta = np.asarray(parameters, dtype=float)
    pseudo = pseudo_inertia(theta)
    root = _eigen_function(pseudo, np.sqrt)
    scaled = np.asarray(step, dtype=float)[..., None, None] * (root @ gradient_matrix(gradient) @ root)
    updated = root @ _eigen_function(0.5 * (scaled + np.swapaxes(scaled, -1, -2)), np.exp) @ root
    return barycentric(updated).reshape(theta.shape)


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
    ``parameters`` (..., 10 L) → (...): +inf for an estimate that is not a real body."""
    estimate, true = pseudo_inertia(parameters), pseudo_inertia(reference)

    def per_link_values(estimate):
        _, logdet = np.linalg.slogdet(estimate)
        trace = np.trace(np.linalg.solve(estimate, np.broadcast_to(true, estimate.shape)), axis1=-2, axis2=-1)
        return logdet - np.linalg.slogdet(true)[1] + trace - 4.0

    return _per_estimate(estimate, per_link_values)


def affine_invariant_distance(parameters, reference):
    """√Σ over links of ‖log(J_ref^{-½} J J_ref^{-½})‖²_F: the Riemannian distance on positive
    definite matrices, the same in any body frame. (..., 10 L) → (...), +inf where not a real body."""
    estimate, true = pseudo_inertia(parameters), pseudo_inertia(reference)
    inverse_root = _eigen_function(true, lambda values: 1.0 / np.sqrt(values))

    def per_link_values(estimate):
        return np.sum(np.log(np.linalg.eigvalsh(inverse_root @ estimate @ inverse_root)) ** 2, axis=-1)

    squared = _per_estimate(estimate, per_link_values)
    return np.sqrt(squared)
