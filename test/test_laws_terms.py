"""Terms of the laws that a loose tracking bound cannot see, each against its own equation:
the σ-leakage on b̂ and the floor on ε (docs/paper.md), ξ = max(1, ‖e‖, ‖ė‖, ‖∫e‖) of (32),
(33), and the Ĝ(q) of PD + gravity. Each check runs the laws' one form, the kernels of
core/kernels/law_terms.py, against the equation written out here."""

import math

import numpy as np
import pytest
from test_laws import ARM, GAMMA, KD, KI, KP, Q0, REFERENCE, STATE, B, psi_by_hand

from robust_pid_control.core.disturbance import AffineDisturbance, NoDisturbance
from robust_pid_control.core.laws import make_law, sampling_margin, sampling_warning
from robust_pid_control.core.reference import CosineReference, SampledTrajectory
from robust_pid_control.core.simulation import ArmPlant, ControllerStep, simulate_loop

pytestmark = pytest.mark.core

LAMBDA1 = LAMBDA2 = 40.0                     # Sec. 4.2
DT = 0.0005                                  # 2 kHz
R1, R2, M1, M2, G = 1.0, 0.8, 0.5, 0.5, 9.81



def unknown_bound_step_by_hand(ie, p_hat, b_hat, epsilon, sigma=0.0, floor=0.0, integral=True):
    """τ of (31) with V of (32), and b̂, ε one step later by (33) with σ-leakage and (34) with a
    floor: db̂/dt = λ1 ξ ‖x‖ − σ b̂, ε_{k+1} = max(ε_k e^{−λ2 T}, floor), ξ = max(1, ‖e‖, ‖ė‖, ‖∫e‖)."""
    q, qd = STATE["q"], STATE["qd"]
    q_d, qd_d, qdd_d = REFERENCE
    e, de = q - q_d, qd - qd_d
    ie = np.asarray(ie) if integral else np.zeros(2)
    x = de + GAMMA * e + ie                                                   # (3)
    qd_k, qdd_k = qd_d - GAMMA * e - ie, qdd_d - GAMMA * de - (e if integral else 0.0)
    xi = max(1.0, np.linalg.norm(e), np.linalg.norm(de), np.linalg.norm(ie))
    bxi = b_hat * xi
    V = -(bxi**2) / (bxi * np.linalg.norm(x) + epsilon**2) * x                # (32)
    ki = np.array(KI) if integral else np.zeros(2)
    tau = -np.array(KP) * e - np.array(KD) * de - ki * ie + psi_by_hand(q, qd, qd_k, qdd_k) @ p_hat + V
    b_next = b_hat + DT * (LAMBDA1 * xi * np.linalg.norm(x) - sigma * b_hat)
    eps_next = max(epsilon * math.exp(-LAMBDA2 * DT), floor)
    return tau, b_next, eps_next, xi


def prepared(name, settings, ie, p_hat=(0.9, 0.3, 0.35), b_hat=3.0, epsilon=0.5):
    law = make_law(name, ARM, settings)
    law.parameter_estimate = np.array(p_hat)
    if law.integral:
        law.integral_error = np.array(ie)
    law.bound_estimate, law.epsilon = b_hat, epsilon
    return law


# -- one step, off the reference ----------------------------------------------------------

LARGE_IE = (1.5, -2.0)      # ‖∫e‖ = 2.5 > 1, ‖e‖ = 0.14, ‖ė‖ = 0.36: ξ is ‖∫e‖


def test_xi_of_32_and_33_is_the_integral_error_norm_when_that_is_largest():
    """ξ = max(1, ‖e‖, ‖ė‖, ‖∫e‖) (Sec. 3.2): with ‖∫e‖ = 2.5 the largest, V of (32) and the
    rate (33) use ξ = 2.5 (without ‖∫e‖ they would use 1: b̂ would grow 2.5× slower)."""
    law = prepared("robust_adaptive_pid_unknown", {}, LARGE_IE)
    tau, b_next, eps_next, xi = unknown_bound_step_by_hand(LARGE_IE, law.parameter_estimate, 3.0, 0.5)
    assert xi == pytest.approx(2.5)
    assert law.update(STATE["q"], STATE["qd"], REFERENCE, DT) == pytest.approx(tau, rel=1e-12, abs=1e-12)
    assert law.bound_estimate == pytest.approx(b_next, rel=1e-12)
    assert law.epsilon == pytest.approx(eps_next, rel=1e-12)


def test_pd_unknown_bound_xi_leaves_out_the_integral():
    """[26]: ξ = max(1, ‖e‖, ‖ė‖) — the PD law has no ∫e, so a ∫e assigned to it changes nothing."""
    law = prepared("adaptive_pd_unknown", {}, LARGE_IE)
    law.integral_error = np.array(LARGE_IE)
    tau, b_next, _, xi = unknown_bound_step_by_hand(LARGE_IE, law.parameter_estimate, 3.0, 0.5, integral=False)
    assert xi == 1.0
    assert law.update(STATE["q"], STATE["qd"], REFERENCE, DT) == pytest.approx(tau, rel=1e-12, abs=1e-12)
    assert law.bound_estimate == pytest.approx(b_next, rel=1e-12)


@pytest.mark.parametrize("name", ["robust_adaptive_pid_unknown", "adaptive_pd_unknown"])
def test_bound_leakage_subtracts_sigma_b_hat_from_the_rate_33(name):
    """σ-modification (docs/paper.md): db̂/dt = λ1 ξ ‖x‖ − σ b̂. With σ = 5, b̂ = 3 the step
    is 2 σ b̂ T = 0.015 lower than with the sign flipped, against a rel. tolerance of 1e-12."""
    law = prepared(name, {"bound_leakage": 5.0}, LARGE_IE)
    _, b_next, _, _ = unknown_bound_step_by_hand(LARGE_IE, law.parameter_estimate, 3.0, 0.5, sigma=5.0,
                                                 integral=law.integral)
    law.update(STATE["q"], STATE["qd"], REFERENCE, DT)
    assert law.bound_estimate == pytest.approx(b_next, rel=1e-12)


@pytest.mark.parametrize("name", ["robust_adaptive_pid_unknown", "adaptive_pd_unknown"])
def test_epsilon_floor_holds_epsilon_when_the_decay_34_would_pass_below_it(name):
    """ε_{k+1} = max(ε_k e^{−λ2 T}, floor): 0.5 e^{−0.02} = 0.490 < floor 0.495 → 0.495."""
    law = prepared(name, {"epsilon_floor": 0.495}, LARGE_IE)
    _, _, eps_next, _ = unknown_bound_step_by_hand(LARGE_IE, law.parameter_estimate, 3.0, 0.5, floor=0.495)
    law.update(STATE["q"], STATE["qd"], REFERENCE, DT)
    assert eps_next == 0.495 and law.epsilon == 0.495


# -- many steps on the reference: closed forms --------------------------------------------

def on_reference(name, settings, steps):
    """Run ``steps`` updates with the arm exactly on q_d = cos πt (e = ė = ∫e = 0, so x = 0):
    (33) reduces to db̂/dt = −σ b̂ and (34) to the decay of ε alone. Returns [(b̂_k, ε_k)]."""
    law = make_law(name, ARM, settings)
    values = [(law.bound_estimate, law.epsilon)]
    for k in range(steps):
        q_d, qd_d, qdd_d = CosineReference().sample(k * DT)
        law.update(q_d.copy(), qd_d.copy(), (q_d, qd_d, qdd_d), DT)
        values.append((law.bound_estimate, law.epsilon))
    return np.array(values)


def test_with_zero_error_leakage_decays_b_hat_geometrically():
    """Forward Euler of db̂/dt = −σ b̂: b̂_k = b̂(0) (1 − σT)^k. With σ = 5, b̂(0) = 3 over 2 s
    b̂ falls to 3·0.9975⁴⁰⁰⁰ = 1.3e-4 (the flipped sign would give 3·1.0025⁴⁰⁰⁰ ≈ 6.6e4)."""
    steps = 4000
    values = on_reference("robust_adaptive_pid_unknown", {"b_hat0": 3.0, "bound_leakage": 5.0}, steps)
    expected = 3.0 * (1.0 - 5.0 * DT) ** np.arange(steps + 1)
    np.testing.assert_allclose(values[:, 0], expected, rtol=1e-9)


def test_epsilon_decays_as_34_and_stays_at_the_floor():
    """ε_k = max(ε(0) e^{−λ2 kT}, floor): from 1 it reaches the floor 0.05 at t = ln 20 / 40 =
    74.9 ms and stays there (without the floor it would be e^{−80} = 1.8e-35 at 2 s)."""
    steps = 4000
    values = on_reference("robust_adaptive_pid_unknown", {"epsilon_floor": 0.05}, steps)
    t = np.arange(steps + 1) * DT
    np.testing.assert_allclose(values[:, 1], np.maximum(np.exp(-LAMBDA2 * t), 0.05), rtol=1e-9)
    assert values[-1, 1] == 0.05
    first_at_floor = np.argmax(values[:, 1] == 0.05)
    assert first_at_floor == math.ceil(math.log(20.0) / LAMBDA2 / DT)


# -- the paper's experiment with the remedies on ------------------------------------------

def paper_run(name, settings, duration_s=1.5):
    trajectory = SampledTrajectory.from_reference(CosineReference(), duration_s, 0.001)
    law = make_law(name, ARM, settings, warn=lambda message: None)
    plant = ArmPlant(ARM, AffineDisturbance(), trajectory)
    return simulate_loop(plant, ControllerStep(law, trajectory, None, 500_000), np.array(Q0), np.zeros(2),
                         500_000, round(duration_s * 1e9), ["joint1", "joint2"])


def _columns(log, kind):
    return log.internals[:, [log.labels.index(f"{kind}/joint{i}") for i in (1, 2)]]


@pytest.mark.parametrize("name", ["robust_adaptive_pid_unknown", "adaptive_pd_unknown"])
def test_leakage_and_floor_follow_33_34_on_every_step_of_the_papers_run(name):
    """The paper's run with σ = 5 and an ε floor of 0.1 (docs/results.md's remedy) for 1.5 s:
    on every logged step b̂_{k+1} = b̂_k + T(λ1 ξ_k ‖x_k‖ − σ b̂_k) with ξ_k = max(1, ‖e_k‖,
    ‖ė_k‖, ‖∫e_k‖) recomputed from the logged e, ė, ∫e, x, and ε_{k+1} = max(ε_k e^{−λ2 T}, 0.1).
    Because b̂_{k+1} is a convex combination of b̂_k and λ1 ξ_k ‖x_k‖ / σ (σT < 1), b̂ never exceeds
    max(b̂(0), max_k λ1 ξ_k ‖x_k‖ / σ). (With the sign of σ flipped the loop diverges at 0.57 s.)"""
    sigma = 5.0
    log = paper_run(name, {"bound_leakage": sigma, "epsilon_floor": 0.1})
    e, de, ie, x = (_columns(log, kind) for kind in ("e", "de", "ie", "x"))
    assert np.array_equal(e, log.q - log.q_d)
    b_hat, epsilon = (log.internals[:, log.labels.index(label)] for label in ("b_hat", "epsilon"))
    xi = np.maximum.reduce([np.ones(len(e)), *(np.linalg.norm(v, axis=1) for v in (e, de, ie))])
    drive = LAMBDA1 * xi * np.linalg.norm(x, axis=1)
    np.testing.assert_allclose(b_hat[1:], b_hat[:-1] + DT * (drive[:-1] - sigma * b_hat[:-1]), rtol=1e-12)
    np.testing.assert_allclose(epsilon[1:], np.maximum(epsilon[:-1] * math.exp(-LAMBDA2 * DT), 0.1), rtol=1e-12)
    assert b_hat.max() <= max(b_hat[0], drive.max() / sigma) * (1 + 1e-12)
    late = log.t >= 1.0
    assert np.abs(e[late]).max() < 0.05


# -- PD + gravity -------------------------------------------------------------------------

def gravity_by_hand(q):
    """G(q) of eq. (41) with cos q₁ in G₁ (NOTES.md): G₁ = (m1+m2) r1 g cos q1 + m2 r2 g cos(q1+q2)."""
    q1, q2 = q
    g12 = M2 * R2 * G * math.cos(q1 + q2)
    return np.array([(M1 + M2) * R1 * G * math.cos(q1) + g12, g12])


def test_pd_gravity_torque_is_pd_plus_the_gravity_of_41():
    """τ = −K_P e − K_D ė + Ĝ(q): Ĝ is ≈ 12 N·m here, far above the 1e-12 tolerance."""
    law = make_law("pd_gravity", ARM)
    q_d, qd_d, _ = REFERENCE
    expected = -np.array(KP) * (STATE["q"] - q_d) - np.array(KD) * (STATE["qd"] - qd_d) + gravity_by_hand(STATE["q"])
    assert law.update(STATE["q"], STATE["qd"], REFERENCE, DT) == pytest.approx(expected, rel=1e-12)


def test_pd_gravity_holds_the_arm_at_rest_at_a_set_point():
    """Regulation (Takegaki & Arimoto): with Ĝ = G and no disturbance, q = q_d, q̇ = 0 is an
    equilibrium, so an arm started there stays there (to rounding) under the sampled law. Without
    Ĝ the arm would sag to e ≈ −K_P⁻¹ G(q_d) = (−0.012, −0.009) rad."""
    set_point = np.array([0.5, -0.3])
    trajectory = SampledTrajectory([0], [set_point], [np.zeros(2)], [np.zeros(2)])
    law = make_law("pd_gravity", ARM)
    log = simulate_loop(ArmPlant(ARM, NoDisturbance()), ControllerStep(law, trajectory, None, 500_000),
                        set_point, np.zeros(2), 500_000, 1_000_000_000, ["joint1", "joint2"])
    assert np.abs(log.q - set_point).max() < 1e-9
    assert np.abs(log.tau - gravity_by_hand(set_point)).max() < 1e-5


# -- the other laws' internals, sgn(0), and the 0/0 guard of (32) ------------------------

@pytest.mark.parametrize("name", ["pd_gravity", "computed_torque", "adaptive_pd_known", "adaptive_pd_unknown",
                                  "robust_adaptive_pid_known"])
def test_published_x_is_the_sliding_variable_of_each_law(name):
    """x = ė + γe for the PD-type laws and the references ([25], [26]), x = ė + γe + ∫e for PID (3)."""
    law = make_law(name, ARM)
    law.integral_error = np.array(LARGE_IE)
    law.update(STATE["q"], STATE["qd"], REFERENCE, DT)
    e, de = STATE["q"] - REFERENCE[0], STATE["qd"] - REFERENCE[1]
    expected = de + GAMMA * e + (np.array(LARGE_IE) if law.integral else 0.0)
    snapshot = law.snapshot_dict()
    assert [snapshot["x/joint1"], snapshot["x/joint2"]] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("joint", [0, 1])
@pytest.mark.parametrize("name", ["robust_adaptive_pid_known", "adaptive_pd_known"])
def test_sgn_of_a_zero_sliding_variable_is_zero_in_9(name, joint):
    """v_i = −(b1 + …) sgn(x_i) with sgn(0) = 0: with one joint exactly on the reference (e_i =
    ė_i = 0, ∫e = 0, so x_i = 0) the robust term adds nothing there, and the torque stays finite."""
    law = make_law(name, ARM)
    q, qd = STATE["q"].copy(), STATE["qd"].copy()
    q[joint], qd[joint] = REFERENCE[0][joint], REFERENCE[1][joint]
    tau = law.update(q, qd, REFERENCE, DT)
    e, de = q - REFERENCE[0], qd - REFERENCE[1]
    x = de + GAMMA * e
    assert x[joint] == 0.0 and x[1 - joint] != 0.0
    qd_k, qdd_k = REFERENCE[1] - GAMMA * e, REFERENCE[2] - GAMMA * de - (e if law.integral else 0.0)
    gain = B[0] + B[1] * np.linalg.norm(e) + B[2] * np.linalg.norm(de)          # ∫e = 0: no b4 term
    expected = -np.array(KP) * e - np.array(KD) * de + psi_by_hand(q, qd, qd_k, qdd_k) @ np.zeros(3) \
        - gain * np.sign(x)
    assert np.sign(x)[joint] == 0.0
    assert tau == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_robust_term_32_is_zero_when_b_hat_and_epsilon_are_zero():
    """(32) is 0/0 for b̂ = 0 and ε = 0 (ε underflows to 0.0 after ≈ 18.6 s at λ2 = 40 without a
    floor): the law takes V = 0, and τ is the PID part alone, finite."""
    law = prepared("robust_adaptive_pid_unknown", {}, (0.0, 0.0), p_hat=(0.0, 0.0, 0.0), b_hat=0.0, epsilon=0.0)
    tau = law.update(STATE["q"], STATE["qd"], REFERENCE, DT)
    e, de = STATE["q"] - REFERENCE[0], STATE["qd"] - REFERENCE[1]
    assert tau == pytest.approx(-np.array(KP) * e - np.array(KD) * de, rel=1e-12)


# -- the sampling warning ------------------------------------------------------------------

def largest_eigenvalue_of_m_inverse_k(q, k1, k2):
    """λ_max of M(q)⁻¹ diag(k1, k2) for the arm of (41), from det(K − λM) = 0 (a quadratic)."""
    p1, p2, p3 = ARM.parameters()
    m11, m12, m22 = p1 + p2 + 2 * p3 * math.cos(q[1]), p2 + p3 * math.cos(q[1]), p2
    a, b, c = m11 * m22 - m12**2, -(k1 * m22 + k2 * m11), k1 * k2
    return (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)


@pytest.mark.parametrize(("name", "gamma_term"), [("robust_adaptive_pid_unknown", GAMMA), ("adaptive_pd_known", GAMMA),
                                                  ("pd_gravity", 0.0)])
def test_sampling_margin_is_two_over_T_times_the_fastest_velocity_pole(name, gamma_term):
    """ZOH on v̇ = −A v: stable iff T λ(A) < 2, A = M⁻¹K_D + γI (adaptive laws) or M⁻¹K_D (PD +
    gravity): margin = 2 / (T max_q λ_max(A)), here over two configurations given explicitly."""
    law = make_law(name, ARM)
    configurations = [(0.3, 0.0), (0.0, 2.0)]
    worst = max(largest_eigenvalue_of_m_inverse_k(q, *KD) for q in configurations) + gamma_term
    assert sampling_margin(law, ARM, 0.001, np.array(configurations)) == pytest.approx(2 / (0.001 * worst), rel=1e-9)


def test_default_configurations_find_the_worst_case_of_the_arm():
    """λ(M⁻¹K_D) depends on q2 only and is largest where M is lightest (cos q2 = −1): the 64 sampled
    configurations get within 0.5 % of the exact worst case over q2 ∈ [−π, π] (measured 0.03 %)."""
    law = make_law("robust_adaptive_pid_known", ARM)
    worst = max(largest_eigenvalue_of_m_inverse_k((0.0, q2), *KD) for q2 in np.linspace(-math.pi, math.pi, 4001))
    exact = 2 / (0.001 * (worst + GAMMA))
    assert exact <= sampling_margin(law, ARM, 0.001) <= 1.005 * exact


def test_sampling_margin_of_computed_torque_is_that_of_its_acceleration_gain():
    """Computed torque cancels M: A = K_D, margin = 2 / (T max k_D) at any configuration."""
    law = make_law("computed_torque", ARM, {"kd": [160.0, 100.0]})
    assert sampling_margin(law, ARM, 0.001) == pytest.approx(2 / (0.001 * 160.0), rel=1e-12)


@pytest.mark.parametrize(("rate_hz", "expected"), [
    (101, None),                                       # margin 2·101/160 = 1.2625 >= 1.25
    (99, "the stability margin is thin (margin 1.24; use >= 100 Hz or lower kd)"),
    (85, "the stability margin is thin (margin 1.06; use >= 100 Hz or lower kd)"),
    (75, "the sampled loop is predicted to diverge (margin 0.94; use >= 100 Hz or lower kd)"),
])
def test_sampling_warning_thresholds_and_the_rate_it_recommends(rate_hz, expected):
    """Warning below margin 1.25, "diverge" below 1; the rate it names gives margin 1.25:
    f = 1.25 · max k_D / 2 = 100 Hz for computed torque with k_D = (160, 100) 1/s."""
    law = make_law("computed_torque", ARM, {"kd": [160.0, 100.0]})
    message = sampling_warning(law, ARM, 1.0 / rate_hz)
    if expected is None:
        assert message is None
    else:
        assert message == f"control rate {rate_hz} Hz is too low for law computed_torque with these gains: {expected}"


# -- the sampling check with command delay -------------------------------------------------

@pytest.mark.parametrize("delay", [0, 1, 2, 3])
def test_delay_stability_limit_is_where_the_delayed_loop_poles_cross_the_unit_circle(delay):
    """v_{k+1} = v_k − T a v_{k−d}: characteristic polynomial z^{d+1} − z^d + T a. Its largest
    root modulus (numpy.roots) is below 1 just under the limit and above 1 just over it."""
    from robust_pid_control.core.laws import delay_stability_limit

    limit = delay_stability_limit(delay)

    def largest_root(ta):
        coefficients = np.zeros(delay + 2)          # z^{d+1}, z^d, ..., z^0
        coefficients[0] = 1.0
        coefficients[1] -= 1.0
        coefficients[-1] += ta
        return max(abs(np.roots(coefficients)))

    assert largest_root(0.999 * limit) < 1.0 < largest_root(1.001 * limit)


def test_delay_stability_limit_values_and_bad_delay():
    from robust_pid_control.core.laws import delay_stability_limit

    assert delay_stability_limit(0) == 2.0
    assert delay_stability_limit(1) == pytest.approx(1.0, rel=1e-15)        # 2 sin(π/6)
    with pytest.raises(ValueError, match="delay_periods = -1: must be an integer >= 0"):
        delay_stability_limit(-1)


@pytest.mark.parametrize("name", ["robust_adaptive_pid_known", "pd_gravity", "computed_torque"])
def test_one_period_of_delay_halves_the_sampling_margin(name):
    law = make_law(name, ARM)
    assert sampling_margin(law, ARM, DT, delay_periods=1) == pytest.approx(sampling_margin(law, ARM, DT) / 2, rel=1e-12)


def test_paper_gains_at_2kHz_warn_only_with_one_period_of_delay():
    """No delay: margin 1.76 at 2 kHz, no warning. One period (ros2_control): half of it, 0.88 <
    1, predicted to diverge, and the rate it names gives margin 1.25 with the delay."""
    law = make_law("robust_adaptive_pid_known", ARM)
    assert sampling_warning(law, ARM, DT) is None
    message = sampling_warning(law, ARM, DT, delay_periods=1)
    assert "and 1 period(s) of command delay: the sampled loop is predicted to diverge (margin 0.88;" in message
    fastest = float(message.split("use >= ")[1].split(" Hz")[0])
    assert sampling_margin(law, ARM, 1 / fastest, delay_periods=1) == pytest.approx(1.25, abs=0.001)
    assert sampling_warning(law, ARM, 1 / (fastest + 1), delay_periods=1) is None
