"""core/consistency.py against Pinocchio's PseudoInertia and the definitions it implements."""

import numpy as np
import pytest

from robust_pid_control.core import consistency

pin = pytest.importorskip("pinocchio")


def random_bodies(rng, links):
    """Barycentric parameters of ``links`` random real bodies, (10 L,), Pinocchio's order."""
    bodies = []
    for _ in range(links):
        mass = rng.uniform(0.5, 5.0)
        # a body's rotational inertia about its centre: I = m (tr(D) 1 − D), D = its density's
        # second moments (p.d.): what makes it a body, not just any s.p.d. matrix
        rotation = pin.exp3(rng.normal(size=3))
        moments = rotation @ np.diag(rng.uniform(0.001, 0.04, size=3)) @ rotation.T
        centre_inertia = mass * (np.trace(moments) * np.eye(3) - moments)
        bodies.append(pin.Inertia(mass, rng.normal(size=3) * 0.2, centre_inertia).toDynamicParameters())
    return np.concatenate(bodies)


def test_the_pseudo_inertia_is_pinocchios_and_inverts_exactly():
    rng = np.random.default_rng(1)
    theta = random_bodies(rng, 3)
    pseudo = consistency.pseudo_inertia(theta)
    for link in range(3):
        expected = pin.PseudoInertia.FromDynamicParameters(theta[10 * link:10 * link + 10]).toMatrix()
        np.testing.assert_allclose(pseudo[link], expected, atol=1e-15)
    np.testing.assert_allclose(consistency.barycentric(pseudo).reshape(-1), theta, atol=1e-15)


def test_a_real_body_is_consistent_and_a_negative_mass_or_zero_estimate_is_not():
    rng = np.random.default_rng(2)
    theta = random_bodies(rng, 2)
    assert consistency.is_consistent(theta)
    assert np.all(consistency.smallest_eigenvalues(theta) > 0)
    negative_mass = theta.copy()
    negative_mass[10] = -1.0
    assert not consistency.is_consistent(negative_mass)
    assert consistency.smallest_eigenvalues(negative_mass)[1] < 0 < consistency.smallest_eigenvalues(negative_mass)[0]
    assert not consistency.is_consistent(np.zeros(20))     # P̂(0) = 0, the paper's start: no body


def test_the_gradient_matrix_pairs_with_every_pseudo_inertia_as_the_gradient_with_theta():
    rng = np.random.default_rng(3)
    gradient, theta = rng.normal(size=(4, 10)), rng.normal(size=(4, 10))
    s = consistency.gradient_matrix(gradient)
    np.testing.assert_allclose(s, np.swapaxes(s, -1, -2))
    paired = np.einsum("lij,lji->l", s, consistency.pseudo_inertia(theta))
    np.testing.assert_allclose(paired, np.einsum("li,li->l", gradient, theta), rtol=1e-12)


def taylor_expm(matrix, terms=40):
    result, term = np.eye(len(matrix)), np.eye(len(matrix))
    for k in range(1, terms):
        term = term @ matrix / k
        result = result + term
    return result


def test_the_geodesic_step_is_the_closed_form_along_j_s_j():
    """Ĵ⁺ = Ĵ^½ expm(step Ĵ^½ S Ĵ^½) Ĵ^½ (expm by its series here), whose rate at step 0 is Ĵ S Ĵ, and
    which agrees with the ODE's solution for constant S, (Ĵ⁻¹ − step S)⁻¹, to second order."""
    rng = np.random.default_rng(4)
    theta, gradient = random_bodies(rng, 1), rng.normal(size=10)
    j, s = consistency.pseudo_inertia(theta)[0], consistency.gradient_matrix(gradient)[0]
    values, vectors = np.linalg.eigh(j)
    root = vectors @ np.diag(np.sqrt(values)) @ vectors.T
    np.testing.assert_allclose(root @ root, j, atol=1e-14)
    step = 0.3
    stepped = consistency.pseudo_inertia(consistency.geodesic_step(theta, gradient, step))[0]
    np.testing.assert_allclose(stepped, root @ taylor_expm(step * root @ s @ root) @ root, rtol=1e-10, atol=1e-13)
    h = 1e-6
    rate = (consistency.pseudo_inertia(consistency.geodesic_step(theta, gradient, h))[0] - j) / h
    np.testing.assert_allclose(rate, j @ s @ j, rtol=1e-4, atol=1e-8)
    gaps = [np.abs(consistency.pseudo_inertia(consistency.geodesic_step(theta, gradient, t))[0]
                   - np.linalg.inv(np.linalg.inv(j) - t * s)).max() for t in (1e-2, 5e-3)]
    assert 3.0 < gaps[0] / gaps[1] < 5.0        # O(step²): halving the step quarters the gap


def test_the_bregman_step_is_mirror_descent_of_log_det_with_rate_j_s_j():
    """Ĵ⁺⁻¹ = Ĵ⁻¹ − step S per link; its rate at step 0 is the law's Ĵ S Ĵ (a finite difference);
    a link for which that is not p.d. (a huge step) takes the geodesic step, at most e-fold."""
    rng = np.random.default_rng(8)
    theta, gradient = random_bodies(rng, 2), rng.normal(size=20)
    j, s = consistency.pseudo_inertia(theta), consistency.gradient_matrix(gradient)
    steps = np.array([1e-3, 2e-3])
    stepped = consistency.pseudo_inertia(consistency.bregman_step(theta, gradient, steps))
    np.testing.assert_allclose(stepped, np.linalg.inv(np.linalg.inv(j) - steps[:, None, None] * s), rtol=1e-10)
    h = 1e-7
    rate = (consistency.pseudo_inertia(consistency.bregman_step(theta, gradient, h)) - j) / h
    np.testing.assert_allclose(rate, j @ s @ j, rtol=1e-5, atol=1e-9)
    # link 2: S = v vᵀ (g_k = vᵀ J(e_k) v); Ĵ⁻¹ − step v vᵀ is p.d. iff step vᵀĴv < 1: take 3× that
    v = rng.normal(size=4)
    units = consistency.pseudo_inertia(np.eye(10))
    gradient[10:] = [v @ unit @ v for unit in units]
    huge = np.array([1e-3, 3.0 / (v @ j[1] @ v)])
    assert np.linalg.eigvalsh(np.linalg.inv(j[1]) - huge[1] * consistency.gradient_matrix(gradient)[1])[0] < 0
    mixed = consistency.per_link(consistency.bregman_step(theta, gradient, huge))
    np.testing.assert_allclose(mixed[0], consistency.per_link(consistency.bregman_step(theta, gradient, 1e-3))[0])
    # there: the geodesic step, its exponent vᵀĴv·step = 3 limited to 1 (step / 3)
    np.testing.assert_allclose(mixed[1], consistency.per_link(consistency.geodesic_step(theta, gradient, huge / 3))[1],
                               rtol=1e-9)
    assert consistency.is_consistent(mixed)


def test_the_bregman_step_obeys_the_three_point_identity_of_its_lyapunov_term():
    """d(J‖Ĵ⁺) − d(J‖Ĵ) = d(Ĵ‖Ĵ⁺) − step·tr(S (J − Ĵ)) exactly: the continuous law's rate times T
    (which the proof of (12)/(35) cancels) plus a second-order term ≥ 0, as ½T²gᵀΦg for (10)."""
    rng = np.random.default_rng(9)
    truth, estimate, gradient = random_bodies(rng, 1), random_bodies(rng, 1), rng.normal(size=10)
    step = 2e-3
    after = consistency.bregman_step(estimate, gradient, step)
    change = consistency.log_det_divergence(after, truth) - consistency.log_det_divergence(estimate, truth)
    s = consistency.gradient_matrix(gradient)[0]
    cross = step * np.trace(s @ (consistency.pseudo_inertia(truth)[0] - consistency.pseudo_inertia(estimate)[0]))
    second_order = consistency.log_det_divergence(after, estimate)
    assert second_order > 0
    assert change == pytest.approx(second_order - cross, rel=1e-8, abs=1e-13)


def test_the_bregman_step_keeps_a_body_physical_where_the_gradient_step_does_not():
    rng = np.random.default_rng(5)
    theta = random_bodies(rng, 2)
    gradient = -50.0 * np.abs(rng.normal(size=20))
    gradient[[0, 10]] = -200.0                             # pushes both masses down hard
    assert not consistency.is_consistent(theta + 0.1 * gradient)
    stepped = theta
    for _ in range(100):
        stepped = consistency.bregman_step(stepped, gradient, 0.01)
    assert consistency.is_consistent(stepped)
    assert np.all(stepped[[0, 10]] < theta[[0, 10]])     # still moved the way the gradient says


def test_projection_floors_the_eigenvalues_and_leaves_a_body_above_the_floor_alone():
    rng = np.random.default_rng(6)
    theta = random_bodies(rng, 2)
    np.testing.assert_allclose(consistency.project(theta, 1e-6), theta, atol=1e-13)
    broken = theta + rng.normal(size=20)
    broken[0] = -0.5
    projected = consistency.project(broken, 1e-3)
    assert projected.shape == broken.shape
    np.testing.assert_allclose(consistency.smallest_eigenvalues(projected).min(), 1e-3, rtol=1e-9)
    # the nearest matrix in Frobenius norm: no other p.s.d.-floored candidate is closer (spot check)
    j_broken, j_projected = consistency.pseudo_inertia(broken), consistency.pseudo_inertia(projected)
    candidate = consistency.pseudo_inertia(theta)
    assert np.linalg.norm(j_broken - j_projected) <= np.linalg.norm(j_broken - candidate)


def test_the_divergence_and_distance_are_zero_at_the_truth_and_frame_invariant():
    rng = np.random.default_rng(7)
    truth, estimate = random_bodies(rng, 2), random_bodies(rng, 2)
    assert consistency.log_det_divergence(truth, truth) == pytest.approx(0.0, abs=1e-12)
    assert consistency.affine_invariant_distance(truth, truth) == pytest.approx(0.0, abs=1e-7)
    assert consistency.log_det_divergence(estimate, truth) > 0
    distance = consistency.affine_invariant_distance(estimate, truth)
    # the same from the generalised eigenvalues λ of (J, J_ref): √Σ log² λ
    relative = [np.linalg.eigvals(np.linalg.solve(jt, je)).real
                for je, jt in zip(consistency.pseudo_inertia(estimate), consistency.pseudo_inertia(truth), strict=True)]
    assert distance == pytest.approx(np.sqrt(np.sum(np.log(relative) ** 2)), rel=1e-9)
    # the same bodies seen from another link frame: J → T J Tᵀ, T = [[R, p], [0, 1]]
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = pin.exp3(rng.normal(size=3)), rng.normal(size=3)
    moved = [consistency.barycentric(transform @ j @ transform.T)
             for j in (consistency.pseudo_inertia(estimate), consistency.pseudo_inertia(truth))]
    assert consistency.affine_invariant_distance(*moved) == pytest.approx(distance, rel=1e-9)
    assert consistency.log_det_divergence(*moved) == pytest.approx(consistency.log_det_divergence(estimate, truth),
                                                                   rel=1e-9)
    assert consistency.log_det_divergence(np.zeros(20), truth) == np.inf
    # over a time axis: one value per estimate, +inf where one is not a body
    series = np.vstack([estimate, truth, np.zeros(20)])
    np.testing.assert_allclose(consistency.affine_invariant_distance(series, truth), [distance, 0.0, np.inf],
                               atol=1e-7)
    np.testing.assert_allclose(consistency.log_det_divergence(series, truth)[[0, 2]],
                               [consistency.log_det_divergence(estimate, truth), np.inf])


def test_parameters_not_ten_per_link_are_refused():
    with pytest.raises(ValueError, match="10 per link"):
        consistency.pseudo_inertia(np.zeros(15))
