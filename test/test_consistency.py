"""core/consistency.py against Pinocchio's PseudoInertia and the definitions it implements; its
kernel's (core/kernels/consistency.py) eigen-decomposition, expm and Cholesky against numpy."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from robust_pid_control.core import consistency
from robust_pid_control.core.kernels import consistency as kernels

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


# -- the kernel's own factorizations against numpy, and its batch step against the step functions --

def _symmetric_matrices(rng):
    """SPD ones of condition up to 1e14, indefinite, singular, diagonal, repeated eigenvalues, zero."""
    matrices = []
    for exponent in (0, 4, 8, 12, 14):
        q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
        matrices.append(q @ np.diag(10.0 ** -rng.uniform(0, exponent, size=4)) @ q.T)
    a = rng.normal(size=(4, 4))
    q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    matrices += [a + a.T, q @ np.diag([-1.0, 0.0, 1e-9, 3.0]) @ q.T, q @ np.diag([2.0, 2.0, 2.0, -5.0]) @ q.T,
                 np.diag([3.0, -1.0, 2.0, 1e-20]), np.zeros((4, 4)), np.eye(4)]
    return matrices


def test_the_kernels_jacobi_eigendecomposition_is_numpys_to_full_precision():
    rng = np.random.default_rng(10)
    for _ in range(20):
        for matrix in _symmetric_matrices(rng):
            matrix = 0.5 * (matrix + matrix.T)
            values, vectors = np.empty(4), np.empty((4, 4))
            kernels.eigh(matrix.copy(), values, vectors)
            expected = np.linalg.eigvalsh(matrix)
            scale = max(np.abs(expected).max(), 1e-300)                   # the spectral norm
            np.testing.assert_allclose(np.sort(values), expected, rtol=0, atol=2e-15 * scale)
            np.testing.assert_allclose(vectors.T @ vectors, np.eye(4), atol=2e-15)
            np.testing.assert_allclose(vectors @ np.diag(values) @ vectors.T, matrix, rtol=0, atol=2e-15 * scale)


def test_the_kernels_jacobi_eigenvalues_of_an_spd_matrix_are_relatively_accurate():
    """The one-sided Jacobi stopping rule (|a_pq| <= 1e-17 √|a_pp a_qq|): for a graded SPD matrix,
    the tiny eigenvalues keep their relative accuracy (numpy's are only accurate to 1e-16·‖A‖)."""
    rng = np.random.default_rng(11)
    for _ in range(50):
        scales = np.diag(10.0 ** rng.uniform(-6, 0, size=4))
        q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
        core = q @ np.diag(rng.uniform(0.5, 2.0, size=4)) @ q.T            # well conditioned
        matrix = scales @ core @ scales
        values, vectors = np.empty(4), np.empty((4, 4))
        kernels.eigh(matrix.copy(), values, vectors)
        # Cholesky's determinant is relatively accurate for such a matrix: so must the product be
        assert np.prod(values) == pytest.approx(np.prod(np.diag(np.linalg.cholesky(matrix))) ** 2, rel=1e-12)


def test_the_kernels_expm_of_a_symmetric_matrix_is_the_series_and_numpys_eigen_form():
    rng = np.random.default_rng(12)
    for norm in (1e-6, 1e-2, 0.5, 3.0):
        a = rng.normal(size=(5, 4, 4))
        matrices = norm * (a + np.swapaxes(a, -1, -2)) / 2
        out = np.empty_like(matrices)
        kernels.expm_symmetric(matrices, out)
        for matrix, result in zip(matrices, out, strict=True):
            values, vectors = np.linalg.eigh(matrix)
            scale = np.abs(result).max()
            eigen_form = vectors @ np.diag(np.exp(values)) @ vectors.T
            np.testing.assert_allclose(result, eigen_form, rtol=0, atol=1e-14 * scale)
            squarings = 6
            series = np.linalg.matrix_power(taylor_expm(matrix / 2**squarings), 2**squarings)
            np.testing.assert_allclose(result, series, rtol=0, atol=1e-13 * scale)


def test_the_kernels_cholesky_and_inverse_are_numpys_and_refuse_what_is_not_positive_definite():
    rng = np.random.default_rng(13)
    lower, inverse, work = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    for matrix in _symmetric_matrices(rng):
        positive = np.linalg.eigvalsh(matrix)[0] > 0 and np.linalg.cond(matrix) < 1e13
        if positive:
            assert kernels.cholesky(matrix, 0.0, lower)
            np.testing.assert_array_equal(np.triu(lower, 1), 0.0)
            scale, cond = np.abs(matrix).max(), np.linalg.cond(matrix)
            np.testing.assert_allclose(lower @ lower.T, matrix, rtol=0, atol=4e-16 * scale)      # backward stable
            np.testing.assert_allclose(lower, np.linalg.cholesky(matrix), rtol=0,
                                       atol=1e-15 * cond * np.abs(lower).max())
            kernels.cholesky_inverse(lower, inverse, work)
            np.testing.assert_array_equal(inverse, inverse.T)
            np.testing.assert_allclose(inverse @ matrix, np.eye(4), rtol=0, atol=1e-15 * cond)
        elif np.linalg.eigvalsh(matrix)[0] < 0:
            assert not kernels.cholesky(matrix, 0.0, lower)
    assert not kernels.cholesky(np.full((4, 4), np.nan), 0.0, lower)
    assert not kernels.cholesky(np.eye(4), 1.0, lower)                  # 1 − shift: not > 0


def test_the_bregman_steps_floor_binds_where_cond_would_pass_1e12():
    """A step that leaves Ĵ⁻¹ − step S p.d. but nearly singular (S = v vᵀ, step just under 1/vᵀĴv):
    Ĵ⁺ = (Ĵ⁻¹ − step S)⁻¹ (the two-Cholesky route) while its condition stays small; at ~1e16 (the
    eigen route) its eigenvalues floored at 1e-12 of the largest, which lies along Ĵ v. (There the
    tiny eigenvalue of Ĵ⁻¹ − step S is known to ~1e-16 ‖Ĵ⁻¹‖ only, in numpy as in the kernel: the
    floored result is compared by its spectrum, not entry by entry.)"""
    rng = np.random.default_rng(14)
    theta = random_bodies(rng, 1)
    j = consistency.pseudo_inertia(theta)[0]
    v = rng.normal(size=4)
    gradient = np.array([v @ unit @ v for unit in consistency.pseudo_inertia(np.eye(10))])
    s = consistency.gradient_matrix(gradient)[0]
    np.testing.assert_allclose(s, np.outer(v, v), rtol=1e-14)
    step = (1.0 - 1e-3) / (v @ j @ v)                         # cond(Ĵ⁺) ~ 1e4: as is
    expected = np.linalg.inv(np.linalg.inv(j) - step * s)
    stepped = consistency.pseudo_inertia(consistency.bregman_step(theta, gradient, step))[0]
    np.testing.assert_allclose(stepped, expected, rtol=1e-10, atol=1e-12 * np.abs(expected).max())
    step = (1.0 - 1e-14) / (v @ j @ v)                        # cond ~ 1e16: floored
    assert np.linalg.eigvalsh(np.linalg.inv(j) - step * s)[0] > 0
    stepped = consistency.pseudo_inertia(consistency.bregman_step(theta, gradient, step))[0]
    values, vectors = np.linalg.eigh(stepped)
    assert values[0] > 0 and 0.5e-12 < values[0] / values[-1] < 2e-12
    assert abs(vectors[:, -1] @ (j @ v)) / np.linalg.norm(j @ v) > 1 - 1e-9


def test_a_batch_step_is_the_step_functions_and_its_v_the_bregman_term_for_the_quadratic():
    """``consistent_step`` (the law batch's one kernel call) against ``bregman_step``, ``project`` and
    ``BregmanTerm`` scenario by scenario: rows 0 and 2 bregman (with V), row 1 projected, row 3 not kept."""
    from robust_pid_control.core.kernels import law_terms

    rng = np.random.default_rng(15)
    size, n, links = 4, 3, 2
    m = 10 * links
    before = np.array([random_bodies(rng, links) for _ in range(size)])
    truth = np.column_stack([np.array([random_bodies(rng, links) for _ in range(size)]), np.ones(size)])
    x, psi = rng.normal(size=(size, n)), rng.normal(size=(size, n, m))
    gains = np.zeros((size, law_terms.gains_layout(n, m)[-1]))
    *_, phi_at, inverse_at, _ = law_terms.gains_layout(n, m)
    phi_inverse = []
    for b in range(size):
        a = rng.normal(size=(m, m))
        phi_inverse.append(a @ a.T + m * np.eye(m))
        gains[b, inverse_at:inverse_at + m * m] = phi_inverse[b].reshape(-1)      # DIAGONAL 0: Φ⁻¹ read
        gains[b, phi_at:phi_at + m * m] = np.linalg.inv(phi_inverse[b]).reshape(-1)
    state = np.zeros((size, law_terms.state_size(n, m)))
    state[:, n:n + m] = before + 0.3 * rng.normal(size=(size, m))               # "the gradient step"
    original = state.copy()
    internals = rng.normal(size=(size, 7))
    rows, bregman = np.array([0, 1, 2], dtype=np.int64), np.array([True, False, True])
    settings = np.array([[0.5, 2.0], [1e-3, 1e-3], [1.0, 1.0]])
    expected_v = internals[:, -1].copy()
    consistency.consistent_step(rows, bregman, settings, before, x, psi, 1e-3, gains, state, truth, True, internals)
    for c, b in enumerate(rows):
        if bregman[c]:
            direction = -(x[b] @ psi[b])
            stepped = consistency.bregman_step(before[b], direction, 1e-3 / settings[c])
            np.testing.assert_allclose(state[b, n:n + m], stepped, rtol=1e-13, atol=1e-15)
            p_tilde = before[b] - truth[b, :m]
            expected_v[b] += (consistency.BregmanTerm(truth[b, :m], settings[c])(before[b])
                              - 0.5 * p_tilde @ phi_inverse[b] @ p_tilde)
        else:
            np.testing.assert_allclose(state[b, n:n + m], consistency.project(original[b, n:n + m], 1e-3), rtol=1e-15)
    np.testing.assert_array_equal(state[3], original[3])
    np.testing.assert_array_equal(np.delete(state, np.s_[n:n + m], axis=1), np.delete(original, np.s_[n:n + m], axis=1))
    np.testing.assert_allclose(internals[:, -1], expected_v, rtol=1e-12)
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        consistency.consistent_step(rows, bregman, settings, np.zeros_like(before), x, psi, 1e-3, gains, state, truth,
                                     False, internals)


# The consistency kernels on fixed inputs, printed as JSON: run once compiled and once with
# NUMBA_DISABLE_JIT=1 (their source as plain Python).
JIT_PROBE = """
import json, sys
import numba
import numpy as np
from robust_pid_control.core import consistency
from robust_pid_control.core.robots import load_arm
rng = np.random.default_rng(16)
theta = load_arm("ur5").parameters()
gradient = 30.0 * rng.normal(size=theta.size)
broken = theta + 0.05 * rng.normal(size=theta.size)
steps = np.array([1e-4, 1e-3, 1e-2, 0.1, 1.0, 10.0])          # the last ones: the geodesic fallback
out = {"jit_disabled": bool(numba.config.DISABLE_JIT),
       "bregman": consistency.bregman_step(theta, gradient, steps).tolist(),
       "geodesic": consistency.geodesic_step(theta, gradient, steps).tolist(),
       "project": consistency.project(broken, 1e-3).tolist(),
       "divergence": consistency.log_det_divergence(consistency.bregman_step(theta, gradient, 1e-3), theta),
       "perturbed": consistency.perturbed_body(theta, 0.2, np.random.default_rng(1)).tolist()}
json.dump(out, sys.stdout)
"""


def test_the_consistency_kernels_run_the_same_as_plain_python_with_numba_disable_jit():
    environment = {key: value for key, value in os.environ.items() if key != "NUMBA_DISABLE_JIT"}
    results = []
    for disable_jit in (False, True):
        if disable_jit:
            environment["NUMBA_DISABLE_JIT"] = "1"
        result = subprocess.run([sys.executable, "-c", JIT_PROBE], env=environment, capture_output=True, text=True,
                                check=False, timeout=300)
        assert result.returncode == 0, result.stderr[-3000:]
        results.append(json.loads(result.stdout))
    compiled, python = results
    assert compiled.pop("jit_disabled") is False and python.pop("jit_disabled") is True
    for name in compiled:
        np.testing.assert_allclose(np.array(python[name]), np.array(compiled[name]), rtol=1e-13, atol=1e-15,
                                   err_msg=name)
