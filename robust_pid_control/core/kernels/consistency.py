"""Physical consistency (core.consistency, issue 24) as kernels: each link's 4×4 pseudo-inertia work in
plain loops, for every link of B scenarios in one call.

Links come flat: θ rows (N, 10) in Pinocchio's order (m, mcx, mcy, mcz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz),
N = B L (a scenario's L links one after another), per-link steps and floors (N,). Two factorizations
of a symmetric 4×4 carry everything: ``cholesky`` (the positive-definiteness test, the inverse, log det)
and ``eigh`` (cyclic Jacobi to full relative precision), from which f(A) = V f(Λ) Vᵀ (``compose``) gives
expm of a symmetric matrix, eigenvalue clipping and the floors. Every matrix a function builds is
exactly symmetric (one triangle computed, mirrored). The ``*_link`` functions are one link's
equations; the kernels below them loop over links, ``keep_consistent`` over a law batch's scenarios
(``law_terms``' row layouts).
"""

import math

import numpy as np

from robust_pid_control.core.kernels import law_terms, njit

# The Bregman flow approaches the boundary of the cone only asymptotically; in floating point an
# eigenvalue below ~1e-16 of the largest is noise and the next step's Ĵ⁻¹ garbage. Each stepped
# Ĵ keeps its eigenvalues >= this fraction of its largest (condition number <= 1e12).
NUMERICAL_FLOOR = 1e-12

# Jacobi: a rotation zeroes a_pq unless |a_pq| <= this · √|a_pp a_qq| already (then its effect on
# the eigenvalues is below their last bit: relative accuracy, Demmel & Veselić 1992); a 4×4 converges
# quadratically, in a few sweeps (a NaN entry stops it at once); the sweep count only bounds the loop.
JACOBI_TOLERANCE = 1e-17
JACOBI_SWEEPS = 50


@njit
def to_pseudo(t, j):
    """J(θ) = [[Σ, h], [hᵀ, m]], Σ = ½ tr(I) 1 − I, h = m c of one link's θ ``t`` (10,) into ``j`` (4, 4)."""
    half_trace = 0.5 * (t[4] + t[6] + t[9])
    j[0, 0], j[1, 1], j[2, 2], j[3, 3] = half_trace - t[4], half_trace - t[6], half_trace - t[9], t[0]
    j[0, 1] = j[1, 0] = -t[5]
    j[0, 2] = j[2, 0] = -t[7]
    j[1, 2] = j[2, 1] = -t[8]
    for i in range(3):
        j[i, 3] = j[3, i] = t[1 + i]


@njit
def to_barycentric(j, t):
    """θ(J), the inverse of ``to_pseudo`` (I = tr(Σ) 1 − Σ), into ``t`` (10,); J's two triangles
    averaged (the least-squares θ of a J that is not exactly symmetric)."""
    t[0] = j[3, 3]
    for i in range(3):
        t[1 + i] = 0.5 * (j[i, 3] + j[3, i])
    t[4], t[6], t[9] = j[1, 1] + j[2, 2], j[0, 0] + j[2, 2], j[0, 0] + j[1, 1]
    t[5], t[7], t[8] = -0.5 * (j[0, 1] + j[1, 0]), -0.5 * (j[0, 2] + j[2, 0]), -0.5 * (j[1, 2] + j[2, 1])


@njit
def to_gradient_matrix(g, s):
    """S with tr(S J(θ)) = gᵀθ for every θ, symmetric, of one link's ``g`` (10,) into ``s`` (4, 4):
    with G the symmetric 3×3 of g's inertia entries (off-diagonals halved),
    S = [[tr(G) 1 − G, g_h / 2], [g_hᵀ / 2, g_m]]."""
    s[0, 0], s[1, 1], s[2, 2], s[3, 3] = g[6] + g[9], g[4] + g[9], g[4] + g[6], g[0]
    s[0, 1] = s[1, 0] = -0.5 * g[5]
    s[0, 2] = s[2, 0] = -0.5 * g[7]
    s[1, 2] = s[2, 1] = -0.5 * g[8]
    for i in range(3):
        s[i, 3] = s[3, i] = 0.5 * g[1 + i]


@njit
def cholesky(a, shift, lower):
    """``lower`` with a − shift·1 = L Lᵀ (L lower triangular, read from a's lower triangle); False (L
    unfinished) unless positive definite, LAPACK's test: every pivot > 0 (a NaN fails)."""
    for j in range(4):
        pivot = a[j, j] - shift
        for k in range(j):
            pivot -= lower[j, k] * lower[j, k]
        if not pivot > 0.0:
            return False
        root = math.sqrt(pivot)
        lower[j, j] = root
        for i in range(j + 1, 4):
            total = a[i, j]
            for k in range(j):
                total -= lower[i, k] * lower[j, k]
            lower[i, j] = total / root
            lower[j, i] = 0.0
    return True


@njit
def cholesky_inverse(lower, inverse, work):
    """(L Lᵀ)⁻¹ = L⁻ᵀ L⁻¹ into ``inverse`` (symmetric) from a ``cholesky`` factor (``work`` (4, 4): L⁻¹)."""
    for j in range(4):
        work[j, j] = 1.0 / lower[j, j]
        for i in range(j + 1, 4):
            total = lower[i, j] * work[j, j]
            for k in range(j + 1, i):
                total += lower[i, k] * work[k, j]
            work[i, j] = -total / lower[i, i]
    for i in range(4):
        for j in range(i, 4):
            total = work[j, i] * work[j, j]
            for k in range(j + 1, 4):
                total += work[k, i] * work[k, j]
            inverse[i, j] = inverse[j, i] = total


@njit
def eigh(a, values, vectors):
    """a = V diag(values) Vᵀ for a symmetric 4×4 ``a`` (both triangles read; overwritten), by cyclic
    Jacobi: ``values`` (4,) unsorted, ``vectors`` (4, 4) orthonormal columns."""
    for i in range(4):
        for j in range(4):
            vectors[i, j] = 1.0 if i == j else 0.0
    for _ in range(JACOBI_SWEEPS):
        rotated = False
        for p in range(3):
            for q in range(p + 1, 4):
                apq, app, aqq = a[p, q], a[p, p], a[q, q]
                if not abs(apq) > JACOBI_TOLERANCE * math.sqrt(abs(app)) * math.sqrt(abs(aqq)):
                    continue
                # the rotation (c, s) that zeroes a_pq, its smaller angle (Golub & Van Loan 8.5.2)
                tau = 0.5 * (aqq - app) / apq
                t = 1.0 / (abs(tau) + math.hypot(1.0, tau))
                if tau < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                a[p, p], a[q, q] = app - t * apq, aqq + t * apq
                a[p, q] = a[q, p] = 0.0
                for r in range(4):
                    if r != p and r != q:
                        arp, arq = a[r, p], a[r, q]
                        a[r, p] = a[p, r] = c * arp - s * arq
                        a[r, q] = a[q, r] = s * arp + c * arq
                    vrp, vrq = vectors[r, p], vectors[r, q]
                    vectors[r, p], vectors[r, q] = c * vrp - s * vrq, s * vrp + c * vrq
                rotated = True
        if not rotated:
            break
    for i in range(4):
        values[i] = a[i, i]


@njit
def compose(vectors, values, out):
    """V diag(values) Vᵀ into ``out`` (symmetric)."""
    for i in range(4):
        for j in range(i, 4):
            total = vectors[i, 0] * values[0] * vectors[j, 0]
            for k in range(1, 4):
                total += vectors[i, k] * values[k] * vectors[j, k]
            out[i, j] = out[j, i] = total


@njit
def _floor_relative(values, fraction):
    """values floored at ``fraction`` of their largest, in place."""
    top = max(values[0], values[1], values[2], values[3])
    for i in range(4):
        if values[i] < fraction * top:
            values[i] = fraction * top


@njit
def _congruence(lower, middle, out):
    """L M Lᵀ into ``out``, symmetric, for L lower triangular, M symmetric."""
    for i in range(4):
        for j in range(i, 4):
            total = 0.0
            for k in range(i + 1):
                row = 0.0
                for r in range(j + 1):
                    row += middle[k, r] * lower[j, r]
                total += lower[i, k] * row
            out[i, j] = out[j, i] = total


@njit
def _transposed_congruence(lower, middle, out):
    """Lᵀ M L into ``out``, symmetric, for L lower triangular, M symmetric."""
    for i in range(4):
        for j in range(i, 4):
            total = 0.0
            for k in range(i, 4):
                row = 0.0
                for r in range(j, 4):
                    row += middle[k, r] * lower[r, j]
                total += lower[k, i] * row
            out[i, j] = out[j, i] = total


@njit
def _geodesic(lower, s, step, limited, work, values, vectors, out):
    """Ĵ⁺ = L expm(step Lᵀ S L) Lᵀ (= Ĵ^½ expm(step Ĵ^½ S Ĵ^½) Ĵ^½, Ĵ = L Lᵀ) into ``out``; ``limited``:
    step at most 1 / (the exponent Lᵀ S L's spectral norm), Ĵ grows at most e-fold. ``work`` (4, 4)."""
    _transposed_congruence(lower, s, work)
    eigh(work, values, vectors)
    if limited:
        largest = max(abs(values[0]), abs(values[1]), abs(values[2]), abs(values[3]))
        step = min(step, 1.0 / max(largest, 1e-300))
    for i in range(4):
        values[i] = math.exp(step * values[i])
    compose(vectors, values, work)
    _congruence(lower, work, out)


@njit
def _trace(a):
    return a[0, 0] + a[1, 1] + a[2, 2] + a[3, 3]


@njit
def bregman_link(theta, gradient, step, work, values, vectors, out):
    """One link's step of the log-det Bregman adaptation Ĵ̇ = Ĵ S Ĵ / γ (``core.consistency.bregman_step``),
    ``step`` = T/γ, into θ ``out`` (10,): mirror descent, Ĵ⁺⁻¹ = Ĵ⁻¹ − step S, where that is positive
    definite; else the geodesic step, its exponent limited to norm 1; Ĵ⁺'s eigenvalues floored at
    NUMERICAL_FLOOR of its largest. False (``out`` untouched) when Ĵ itself is not positive definite.
    ``work`` (7, 4, 4), ``values`` (4,), ``vectors`` (4, 4): scratch."""
    pseudo, lower, inverse, s, stepped, spare, factor = work[0], work[1], work[2], work[3], work[4], work[5], work[6]
    to_pseudo(theta, pseudo)
    if not cholesky(pseudo, 0.0, lower):
        return False
    cholesky_inverse(lower, inverse, spare)
    to_gradient_matrix(gradient, s)
    for i in range(4):
        for j in range(4):
            stepped[i, j] = inverse[i, j] - step * s[i, j]        # Ĵ⁺⁻¹ = Ĵ⁻¹ − step S
    # Ĵ⁺⁻¹ positive definite with cond <= tr(Ĵ⁺⁻¹) tr(Ĵ⁺) <= 1/NUMERICAL_FLOOR: the floor below cannot
    # bind, Ĵ⁺ its inverse as it is (no eigen-decomposition needed: the usual case)
    if cholesky(stepped, 0.0, factor):
        cholesky_inverse(factor, pseudo, spare)
        if _trace(stepped) * _trace(pseudo) <= 1.0 / NUMERICAL_FLOOR:
            to_barycentric(pseudo, out)
            return True
    eigh(stepped, values, vectors)
    if min(values[0], values[1], values[2], values[3]) > 0.0:
        for i in range(4):
            values[i] = 1.0 / values[i]
    else:
        # Ĵ⁻¹ − step S singular within the period: the law itself would grow Ĵ without bound in it
        # (Ĵ̇ = Ĵ S Ĵ / γ escapes in finite time while S > 0). The geodesic step instead, its exponent
        # limited to norm 1: Ĵ grows at most e-fold in one period.
        _geodesic(lower, s, step, True, inverse, values, vectors, stepped)
        eigh(stepped, values, vectors)
    _floor_relative(values, NUMERICAL_FLOOR)
    compose(vectors, values, stepped)
    to_barycentric(stepped, out)
    return True


@njit
def project_link(theta, floor, work, values, vectors, out):
    """One link's θ with J(θ) projected onto {J ⪰ floor·1} into ``out`` (10,; may be ``theta``):
    unchanged where J − floor·1 is positive definite (True returned), else its eigenvalues clipped at
    the floor, the nearest such matrix in the Frobenius norm (False). ``work`` (2, 4, 4): scratch."""
    pseudo, lower = work[0], work[1]
    to_pseudo(theta, pseudo)
    if cholesky(pseudo, floor, lower):
        for i in range(10):
            out[i] = theta[i]
        return True
    eigh(pseudo, values, vectors)
    for i in range(4):
        values[i] = max(values[i], floor)
    compose(vectors, values, pseudo)
    to_barycentric(pseudo, out)
    return False


@njit
def divergence_link(theta, true, work):
    """d(J ‖ Ĵ) = log det Ĵ − log det J + tr(Ĵ⁻¹ J) − 4 of one link's estimate θ from the truth
    ``true`` (10,) (log det Ĵ − log det J = 2 log(Π L̂ᵢᵢ / Π Lᵢᵢ), the Cholesky factors' diagonals):
    +inf where Ĵ is not positive definite (no body), NaN where J is not. ``work`` (4, 4, 4): scratch."""
    estimate, lower, inverse, truth = work[0], work[1], work[2], work[3]
    to_pseudo(true, truth)
    if not cholesky(truth, 0.0, lower):
        return np.nan
    true_root_det = lower[0, 0] * lower[1, 1] * lower[2, 2] * lower[3, 3]
    to_pseudo(theta, estimate)
    if not cholesky(estimate, 0.0, lower):
        return np.inf
    root_det = lower[0, 0] * lower[1, 1] * lower[2, 2] * lower[3, 3]
    cholesky_inverse(lower, inverse, estimate)
    trace = 0.0
    for i in range(4):
        for j in range(4):
            trace += inverse[i, j] * truth[i, j]                        # tr(Ĵ⁻¹ J), both symmetric
    return 2.0 * math.log(root_det / true_root_det) + trace - 4.0


# -- over N links -----------------------------------------------------------------------------

@njit
def pseudo_inertia(theta, out):
    """J(θ) of every link: θ (N, 10) → ``out`` (N, 4, 4)."""
    for k in range(theta.shape[0]):
        to_pseudo(theta[k], out[k])


@njit
def barycentric(pseudo, out):
    """θ(J) of every link: (N, 4, 4) → ``out`` (N, 10)."""
    for k in range(pseudo.shape[0]):
        to_barycentric(pseudo[k], out[k])


@njit
def gradient_matrix(gradient, out):
    """S of every link's g: (N, 10) → ``out`` (N, 4, 4)."""
    for k in range(gradient.shape[0]):
        to_gradient_matrix(gradient[k], out[k])


@njit
def project(theta, floor, out):
    """``project_link`` of every link θ (N, 10), floor (N,), into ``out`` (N, 10)."""
    work, values, vectors = np.empty((2, 4, 4)), np.empty(4), np.empty((4, 4))
    for k in range(theta.shape[0]):
        project_link(theta[k], floor[k], work, values, vectors, out[k])


@njit
def geodesic_step(theta, gradient, step, out):
    """Ĵ̇ = (1/γ) Ĵ S Ĵ along the geodesic of the affine-invariant metric, ``step`` (N,) = T/γ:
    Ĵ⁺ = L expm(step Lᵀ S L) Lᵀ of every link into ``out`` (N, 10). The number of links whose Ĵ is not
    positive definite returned (their rows NaN)."""
    work, values, vectors = np.empty((4, 4, 4)), np.empty(4), np.empty((4, 4))
    pseudo, lower, s, stepped = work[0], work[1], work[2], work[3]
    failed = 0
    for k in range(theta.shape[0]):
        to_pseudo(theta[k], pseudo)
        if not cholesky(pseudo, 0.0, lower):
            out[k, :] = np.nan
            failed += 1
            continue
        to_gradient_matrix(gradient[k], s)
        _geodesic(lower, s, step[k], False, pseudo, values, vectors, stepped)
        to_barycentric(stepped, out[k])
    return failed


@njit
def bregman_step(theta, gradient, step, out):
    """``bregman_link`` of every link θ (N, 10), g (N, 10), step (N,) = T/γ, into ``out`` (N, 10).
    The number of links whose Ĵ is not positive definite returned (their rows NaN)."""
    work, values, vectors = np.empty((7, 4, 4)), np.empty(4), np.empty((4, 4))
    failed = 0
    for k in range(theta.shape[0]):
        if not bregman_link(theta[k], gradient[k], step[k], work, values, vectors, out[k]):
            out[k, :] = np.nan
            failed += 1
    return failed


@njit
def log_det_divergences(theta, true, out):
    """``divergence_link`` of every link's estimate θ (N, 10) from the truth ``true`` (L, 10), link k
    against true[k mod L], into ``out`` (N,)."""
    links = true.shape[0]
    work = np.empty((4, 4, 4))
    for k in range(theta.shape[0]):
        out[k] = divergence_link(theta[k], true[k % links], work)


@njit
def expm_symmetric(matrices, out):
    """expm of symmetric 4×4s (N, 4, 4), V diag(e^λ) Vᵀ, into ``out`` (N, 4, 4); a matrix's two
    triangles averaged."""
    a, values, vectors = np.empty((4, 4)), np.empty(4), np.empty((4, 4))
    for k in range(matrices.shape[0]):
        for i in range(4):
            for j in range(4):
                a[i, j] = 0.5 * (matrices[k, i, j] + matrices[k, j, i])
        eigh(a, values, vectors)
        for i in range(4):
            values[i] = math.exp(values[i])
        compose(vectors, values, out[k])


# -- a law batch's step ------------------------------------------------------------------------

@njit
def keep_consistent(rows, bregman, settings, before, x, psi, dt, gains, state, truth, with_truth, internals):
    """P̂_{k+1} of the consistent scenarios ``rows`` (C,) of a batch of B (``law_terms``' layouts), in
    place in ``state`` (B, S), whose P̂ holds the paper's step (10) on entry, from P̂_k ``before`` (B, m),
    x (B, n), Ψ (B, n, m):
    projected (``bregman[c]`` False) — each link of the step projected onto {J ⪰ settings[c, 0]·1};
    bregman — each link's ``bregman_link`` from P̂_k with g = −Ψᵀx, step = dt / settings[c, l] (γ_l);
    ``with_truth`` its V (the last internal) with Σ_l γ_l d(J_l ‖ Ĵ_l) at P̂_k in place of ½ P̃ᵀΦ⁻¹P̃
    (``law_terms.parameter_term``; J from truth (B, m + 1)).
    The number of links whose Ĵ is not positive definite returned (their P̂ NaN)."""
    n, m = psi.shape[1], psi.shape[2]
    work, values, vectors = np.empty((7, 4, 4)), np.empty(4), np.empty((4, 4))
    gradient = np.empty(10)
    failed = 0
    for c in range(rows.shape[0]):
        b = rows[c]
        bregman_term = 0.0
        for at in range(0, m, 10):
            estimate = state[b, n + at:n + at + 10]
            if not bregman[c]:
                project_link(estimate, settings[c, 0], work, values, vectors, estimate)
                continue
            p_hat = before[b, at:at + 10]
            for j in range(10):
                total = x[b, 0] * psi[b, 0, at + j]
                for i in range(1, n):
                    total += x[b, i] * psi[b, i, at + j]
                gradient[j] = -total                                          # −Ψᵀx
            gain = settings[c, at // 10]
            if not bregman_link(p_hat, gradient, dt / gain, work, values, vectors, estimate):
                estimate[:] = np.nan
                failed += 1
            if with_truth:
                bregman_term += gain * divergence_link(p_hat, truth[b, at:at + 10], work)
        if with_truth and bregman[c]:
            quadratic = 0.5 * law_terms.parameter_term(gains, b, n, m, before, b, 0, truth)     # ½ P̃ᵀΦ⁻¹P̃
            internals[b, internals.shape[1] - 1] += bregman_term - quadratic
    return failed


def warm_up():
    """Compile (or load) what a law and its batch call, for the argument types they pass (float64 C
    arrays; int64 rows, bool flags): ``pseudo_inertia`` (a law's validation), ``project`` (its
    carry-over), ``log_det_divergences`` (``BregmanTerm``) and ``keep_consistent`` (every step). The
    others (analysis, a sweep's scenarios, tests) compile at their first call, then load from the cache."""
    theta = np.zeros((1, 10))
    theta[0, 0] = theta[0, 4] = theta[0, 6] = theta[0, 9] = 1.0
    pseudo_inertia(theta, np.empty((1, 4, 4)))
    project(theta, np.ones(1), np.empty((1, 10)))
    log_det_divergences(theta, theta, np.empty(1))
    n, m = 1, 10
    keep_consistent(np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.bool_), np.ones((1, 1)), theta, np.zeros((1, n)),
                    np.zeros((1, n, m)), 1e-3, np.ones((1, law_terms.gains_layout(n, m)[-1])),
                    np.zeros((1, law_terms.state_size(n, m))), np.ones((1, m + 1)), True, np.zeros((1, 1)))
