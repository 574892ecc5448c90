"""The control laws against the paper: eqs. (7)–(10) and (31)–(34) computed by hand, the
Lyapunov functions (12) and (35) along simulated runs, tracking of the paper's experiment by
all six laws, and every validation rule (each error names its rule)."""

import math
from functools import cache

import numpy as np
import pytest
from test_simulation import InterfaceArm

from robust_pid_control.core.disturbance import AffineDisturbance
from robust_pid_control.core.kernels.law_terms import DIAGONAL, gains_layout
from robust_pid_control.core.laws import (
    LAWS,
    PAPER_LAWS,
    GainError,
    law_class,
    make_law,
    sampling_warning,
)
from robust_pid_control.core.model import TwoLinkPlanarArm
from robust_pid_control.core.reference import CosineReference, SampledTrajectory
from robust_pid_control.core.simulation import ArmPlant, ControllerStep, DivergenceError, simulate_loop

pytestmark = pytest.mark.core

ARM = TwoLinkPlanarArm()                     # the paper's plant, Sec. 4
R1, R2, M1, M2, G = 1.0, 0.8, 0.5, 0.5, 9.81
KP, KD, KI, GAMMA = (1000.0, 400.0), (180.0, 150.0), (180.0, 150.0), 5.0   # (45)
B = (2.0, 3.0, 6.0, 1.0)                     # b1..b4, Sec. 4
Q0 = (0.6, 0.3)


@cache
def paper_run(name, rate_hz=2000, duration_s=3.0, effort_limit=None):
    """The paper's experiment (u = [1,1]ᵀ + 2e + 5ė, q_d = cos πt, q(0) = (0.6, 0.3), gains (45))
    with the true model and b = Σb_i as the Lyapunov truth."""
    period_ns = round(1e9 / rate_hz)
    trajectory = SampledTrajectory.from_reference(CosineReference(), duration_s, 0.001)
    law = make_law(name, ARM, truth=(ARM, sum(B)), warn=lambda message: None)
    limit = None if effort_limit is None else [effort_limit, effort_limit]
    plant = ArmPlant(ARM, AffineDisturbance(), trajectory, effort_limit=limit)
    return simulate_loop(plant, ControllerStep(law, trajectory, limit, period_ns), np.array(Q0), np.zeros(2),
                         period_ns, round(duration_s * 1e9), ["joint1", "joint2"])


def test_paper_disturbance_satisfies_C2_with_the_papers_bound():
    """‖[1,1] + 2e + 5ė‖ ≤ √2 + 2‖e‖ + 5‖ė‖ ≤ 2 + 3‖e‖ + 6‖ė‖: the scenario the proof covers."""
    b1, b2, b3, _ = AffineDisturbance().bound()
    assert (b1, b2, b3) == (pytest.approx(math.sqrt(2)), 2.0, 5.0)
    assert b1 <= B[0] and b2 <= B[1] and b3 <= B[2]


def _dissipation_and_V(log):
    """V_k (the law's 'lyapunov' label) and γ Σ k_Pi ∫ e_i² dt over each step (trapezoid)."""
    V = log.internals[:, log.labels.index("lyapunov")]
    e = log.q - log.q_d
    w = GAMMA * (e**2 * np.array(KP)).sum(axis=1)
    dt = np.diff(log.t)
    return V, 0.5 * (w[:-1] + w[1:]) * dt


def test_lyapunov_12_decreases_at_the_dissipation_rate_29_known_bound():
    """(29): dV/dt ≤ −γ Σ k_Pi e_i². Measured at 2 kHz over 3 s: V falls on every step and
    V_k − V_{k+1} ≥ γ Σ k_Pi ∫ e_i² dt on every step (smallest slack 2.4e-5·V_k; V from 445 to 5.6);
    the tolerance 1e-6·V_k covers the trapezoid rule on ∫e² and the one-step Euler of P̂."""
    V, dissipation = _dissipation_and_V(paper_run("robust_adaptive_pid_known"))
    assert V[0] > 400 and V[-1] < 0.05 * V[0]
    assert np.all(np.diff(V) < 0)
    assert np.all(V[:-1] - V[1:] >= dissipation - 1e-6 * V[:-1])


def test_lyapunov_35_unknown_bound_decreases_over_10ms_windows_at_2kHz():
    """(39): dV/dt ≤ −γ Σ k_Pi e_i² − ε⁴/(b̂ξ‖x‖ + ε²). Sampled at 2 kHz the inequality fails on
    single steps (measured over 3 s: 426 of 5999 steps, worst slack −6.3e-4, 8e-5 of V) because
    the held sgn-like term of (32) overshoots x = 0; over every 20-step (10 ms) window it holds
    (smallest window slack +0.0086). V itself never rises over these 3 s."""
    V, dissipation = _dissipation_and_V(paper_run("robust_adaptive_pid_unknown"))
    window = 20
    n = (V.size - 1) // window * window
    drop = V[:n:window] - V[window:n + 1:window]
    assert np.all(drop >= dissipation[:n].reshape(-1, window).sum(axis=1) - 1e-6 * V[:n:window])
    assert np.all(np.diff(V) <= 0)


def test_lyapunov_35_unknown_bound_holds_only_cumulatively_over_10s_at_2kHz():
    """Over the paper's 10 s the sampled law's x chatters at O(T) instead of reaching 0, so b̂
    keeps growing (db̂/dt = λ1ξ‖x‖ ≥ 0; past b = 12 from t ≈ 0.76 s, 61 at 10 s) and the
    b̃²/λ1 term of (35) makes V rise again: V is smallest (≈ 4.0) at t ≈ 4.4 s and ≈ 30.5 at 10 s.
    Measured: the integrated inequality V(0) − V(t) ≥ ∫₀ᵗ γ Σ k_Pi e_i² dt still holds at every t
    (smallest margin 0.11, final 229 for V(0) ≈ 447). We check it with 1 % of V(0) slack, which
    leaves room for the unknown-bound run's sensitivity to rounding (chaotic chattering)."""
    log = paper_run("robust_adaptive_pid_unknown", 2000, 10.0)
    V, dissipation = _dissipation_and_V(log)
    cumulative_slack = (V[0] - V[1:]) - np.cumsum(dissipation)
    assert cumulative_slack.min() >= -0.01 * V[0]
    b_hat = log.internals[:, log.labels.index("b_hat")]
    assert np.all(np.diff(b_hat) >= 0) and b_hat[-1] > sum(B)      # (33): b̂ only grows, past b
    assert V[-1] > 2 * V.min()                                      # V is not monotone over 10 s


def test_lyapunov_35_decreases_per_step_when_sampled_fast_enough():
    """At 10 kHz the sampled unknown-bound law behaves like the continuous one over 1 s: V of
    (35) falls on every step at the rate (39) (measured smallest slack ≈ 1e-4)."""
    V, dissipation = _dissipation_and_V(paper_run("robust_adaptive_pid_unknown", 10000, 1.0))
    assert np.all(V[:-1] - V[1:] >= dissipation - 1e-6 * V[:-1])


# Late (t ≥ 1 s) RMS tracking error per joint, rad, at 2 kHz over 3 s: measured
# [0.0104 0.0261], [0.0102 0.0264], [0.0031 0.0054], [0.0024 0.0056], [0.0166 0.0232],
# [0.0019 0.0365]; bounds are about 1.5x the measured values.
LATE_RMS_BOUND = {
    "robust_adaptive_pid_known": (0.016, 0.04), "robust_adaptive_pid_unknown": (0.016, 0.04),
    "adaptive_pd_known": (0.005, 0.008), "adaptive_pd_unknown": (0.004, 0.008),
    "pd_gravity": (0.025, 0.035), "computed_torque": (0.003, 0.055),
}


@pytest.mark.parametrize("name", list(LAWS))
def test_every_law_tracks_the_papers_reference_at_2kHz(name):
    log = paper_run(name)
    e = log.q - log.q_d
    late = log.t >= 1.0
    rms = np.sqrt((e[late] ** 2).mean(axis=0))
    assert np.all(np.isfinite(log.tau))
    assert np.all(rms < np.array(LATE_RMS_BOUND[name])), rms
    assert np.all(np.abs(e[late]).max(axis=0) < 0.1)


def test_registry_holds_the_six_laws_with_the_paper_four_first():
    assert set(PAPER_LAWS) <= set(LAWS) and len(LAWS) == 6
    assert {"pd_gravity", "computed_torque"} == set(LAWS) - set(PAPER_LAWS)
    for name, cls in LAWS.items():
        assert cls.name == name and law_class(name) is cls


# -- equations line by line --------------------------------------------------------------

STATE = dict(q=np.array([0.4, -0.7]), qd=np.array([0.3, 0.5]))
REFERENCE = (np.array([0.5, -0.6]), np.array([0.1, 0.2]), np.array([-0.3, 0.4]))
IE0, P_HAT0, PHI = np.array([0.02, -0.01]), np.array([0.9, 0.3, 0.35]), [[5.0, 1.0, 0.0], [1.0, 4.0, 0.5],
                                                                          [0.0, 0.5, 3.0]]
DT = 0.0005


def psi_by_hand(q, qd, qd_k, qdd_k):
    """Eq. (44) entry by entry, with cos q₁ in ψ₁₁ (the corrected misprint)."""
    q1, q2 = q
    s2, c2 = math.sin(q2), math.cos(q2)
    psi11 = qdd_k[0] + G / R1 * math.cos(q1)
    psi12 = qdd_k[0] + qdd_k[1]
    psi13 = (2 * qdd_k[0] * c2 + qdd_k[1] * c2 - qd[1] * qd_k[0] * s2 - (qd[0] + qd[1]) * qd_k[1] * s2
             + G / R1 * math.cos(q1 + q2))
    psi23 = qd[0] * qd_k[0] * s2 + qdd_k[0] * c2 + G / R1 * math.cos(q1 + q2)
    return np.array([[psi11, psi12, psi13], [0.0, psi12, psi23]])


def by_hand(integral, known, b_hat=3.0, epsilon=0.5):
    """τ of (7)/(31) (or the PD analogue) and the next P̂, ∫e, b̂, ε from (10), (33), (34)."""
    q, qd = STATE["q"], STATE["qd"]
    q_d, qd_d, qdd_d = REFERENCE
    e, de = q - q_d, qd - qd_d
    ie = IE0 if integral else np.zeros(2)
    x = de + GAMMA * e + ie                          # (3)
    qd_k = qd_d - GAMMA * e - ie                     # (3)
    qdd_k = qdd_d - GAMMA * de - (e if integral else 0.0)
    psi = psi_by_hand(q, qd, qd_k, qdd_k)
    ne, nde, nie = np.linalg.norm(e), np.linalg.norm(de), np.linalg.norm(ie)
    if known:
        b4 = B[3] if integral else 0.0
        V = -(B[0] + B[1] * ne + B[2] * nde + b4 * nie) * np.sign(x)         # (9)
    else:
        bxi = b_hat * max(1.0, ne, nde, nie)
        V = -(bxi**2) / (bxi * np.linalg.norm(x) + epsilon**2) * x          # (32)
    tau = -np.array(KP) * e - np.array(KD) * de - np.array(KI) * ie + psi @ P_HAT0 + V   # (7)/(31)
    p_next = P_HAT0 - DT * np.array(PHI) @ psi.T @ x                         # (10)
    b_next = b_hat + DT * 40.0 * max(1.0, ne, nde, nie) * np.linalg.norm(x)  # (33), λ1 = 40
    eps_next = epsilon * math.exp(-40.0 * DT)                               # (34), λ2 = 40
    return tau, x, p_next, ie + DT * e, b_next, eps_next


def prepared(name):
    law = make_law(name, ARM, {"phi": [v for row in PHI for v in row]})
    law.parameter_estimate = P_HAT0.copy()
    if law.integral:
        law.integral_error = IE0.copy()
    if law.bound_adaptive:
        law.bound_estimate, law.epsilon = 3.0, 0.5
    return law


@pytest.mark.parametrize("name", PAPER_LAWS)
def test_torque_and_adaptation_step_match_the_papers_equations(name):
    law = prepared(name)
    tau, x, p_next, ie_next, b_next, eps_next = by_hand(law.integral, not law.bound_adaptive)
    assert law.update(STATE["q"], STATE["qd"], REFERENCE, DT) == pytest.approx(tau, rel=1e-12, abs=1e-12)
    snapshot = law.snapshot_dict()
    assert [snapshot["x/joint1"], snapshot["x/joint2"]] == pytest.approx(x, rel=1e-12)
    assert law.parameter_estimate == pytest.approx(p_next, rel=1e-12, abs=1e-14)
    if law.integral:
        assert law.integral_error == pytest.approx(ie_next, rel=1e-12)
    else:
        assert np.array_equal(law.integral_error, np.zeros(2))
    if law.bound_adaptive:
        assert law.bound_estimate == pytest.approx(b_next, rel=1e-12)
        assert law.epsilon == pytest.approx(eps_next, rel=1e-12)


def test_snapshot_holds_the_values_tau_was_computed_from():
    law = prepared("robust_adaptive_pid_unknown")
    law.truth = (ARM, sum(B))
    law.labels = law._labels()
    tau = law.update(STATE["q"], STATE["qd"], REFERENCE, DT)
    s = law.snapshot_dict()
    assert list(s) == law.labels and law.labels[-1] == "lyapunov"
    assert [s["tau/joint1"], s["tau/joint2"]] == tau.tolist()
    assert [s["ie/joint1"], s["ie/joint2"]] == IE0.tolist()                   # before the step
    assert [s[f"p_hat/p{i}"] for i in (1, 2, 3)] == P_HAT0.tolist()
    assert (s["b_hat"], s["epsilon"]) == (3.0, 0.5)
    _, x, *_ = by_hand(True, False)
    e = STATE["q"] - REFERENCE[0]
    p_tilde = P_HAT0 - ARM.parameters()
    V = 0.5 * (x @ ARM.mass_matrix(STATE["q"]) @ x + e @ ((np.array(KP) + GAMMA * np.array(KD)) * e)
               + IE0 @ ((np.array(KP) + GAMMA * np.array(KI)) * IE0) + p_tilde @ np.linalg.inv(PHI) @ p_tilde
               + (sum(B) - 3.0) ** 2 / 40.0 + 0.5**2 / 40.0)                # (35)
    assert s["lyapunov"] == pytest.approx(V, rel=1e-12)


def test_boundary_layer_replaces_sgn_by_saturation():
    law = make_law("robust_adaptive_pid_known", ARM, {"boundary_layer": 1e6})
    law.update(STATE["q"], STATE["qd"], REFERENCE, DT)
    paper = make_law("robust_adaptive_pid_known", ARM)
    paper.update(STATE["q"], STATE["qd"], REFERENCE, DT)
    x = np.array([law.snapshot_dict()[f"x/joint{i}"] for i in (1, 2)])
    gain = B[0] + B[1] * np.linalg.norm(STATE["q"] - REFERENCE[0]) + B[2] * np.linalg.norm(STATE["qd"] - REFERENCE[1])
    tau_paper = np.array([paper.snapshot_dict()[f"tau/joint{i}"] for i in (1, 2)])
    tau_layer = np.array([law.snapshot_dict()[f"tau/joint{i}"] for i in (1, 2)])
    # ∫e = 0 on the first step, so the b4 term vanishes: the difference is gain·(sgn x − x/φ).
    assert tau_layer - tau_paper == pytest.approx(gain * (np.sign(x) - x / 1e6), rel=1e-9)


@pytest.mark.parametrize("name", list(LAWS))
def test_reset_restores_the_initial_state(name):
    law = make_law(name, ARM, {"p_hat0": [0.1, 0.2, 0.3]})
    first = law.update(STATE["q"], STATE["qd"], REFERENCE, DT)
    for _ in range(5):
        law.update(STATE["q"], STATE["qd"], REFERENCE, DT)
    law.reset()
    assert np.array_equal(law.integral_error, np.zeros(2))
    if law.adaptive:
        assert law.parameter_estimate.tolist() == [0.1, 0.2, 0.3]
    if law.bound_adaptive:
        assert (law.bound_estimate, law.epsilon) == (0.0, 1.0)
    assert np.array_equal(law.update(STATE["q"], STATE["qd"], REFERENCE, DT), first)


def test_carry_over_keeps_p_hat_between_adaptive_laws_only():
    source = prepared("robust_adaptive_pid_known")
    for _ in range(3):
        source.update(STATE["q"], STATE["qd"], REFERENCE, DT)
    target = make_law("adaptive_pd_unknown", ARM)
    target.carry_over_from(source)
    assert np.array_equal(target.parameter_estimate, source.parameter_estimate)
    assert target.parameter_estimate is not source.parameter_estimate
    assert (target.bound_estimate, target.epsilon) == (0.0, 1.0)      # restart with the new law
    untouched = make_law("adaptive_pd_known", ARM)
    untouched.carry_over_from(make_law("pd_gravity", ARM))
    assert untouched.parameter_estimate.tolist() == [0.0, 0.0, 0.0]


# -- validation ---------------------------------------------------------------------------

def test_unknown_law_lists_the_valid_names():
    with pytest.raises(GainError, match=r"unknown law; valid: .*robust_adaptive_pid_known.*computed_torque"):
        law_class("pid")


@pytest.mark.parametrize("key", ["kp", "kd"])
def test_gains_of_wrong_length_are_rejected(key):
    with pytest.raises(GainError, match=rf"{key} = .*must have 2 entries"):
        make_law("adaptive_pd_known", ARM, {key: [1.0, 2.0, 3.0]})


@pytest.mark.parametrize("key", ["kp", "kd", "ki"])
@pytest.mark.parametrize("value", [[-1.0, 2.0], [0.0, 2.0], [float("nan"), 2.0]])
def test_gains_must_be_positive(key, value):
    settings = {"kd": value, "ki": value} if key == "kd" else {key: value}    # kd = ki: only the sign is wrong
    with pytest.raises(GainError, match=rf"{key} = \[[-0-9.nan]+, 2.0\]: every entry must be a finite number > 0"):
        make_law("robust_adaptive_pid_known", ARM, settings)


def test_phi_must_be_symmetric():
    with pytest.raises(GainError, match=r"phi = .*symmetric positive definite \(not symmetric\)"):
        make_law("adaptive_pd_known", ARM, {"phi": [1, 2, 0, 0, 1, 0, 0, 0, 1]})


def test_phi_must_be_positive_definite():
    with pytest.raises(GainError, match=r"phi = .*positive definite \(smallest eigenvalue"):
        make_law("adaptive_pd_known", ARM, {"phi": [1, 2, 0, 2, 1, 0, 0, 0, 1]})
    with pytest.raises(GainError, match=r"phi = .*positive definite"):
        make_law("adaptive_pd_known", ARM, {"phi": [5.0, -1.0, 5.0]})


def test_phi_of_wrong_size_names_the_sizes():
    with pytest.raises(GainError, match=r"phi has 4 entries: give 3 \(diagonal\), 9 .* or 1 \(the same for every"):
        make_law("adaptive_pd_known", ARM, {"phi": [1, 1, 1, 1]})


def test_one_phi_value_is_that_value_for_every_parameter_and_an_empty_p_hat0_is_zero():
    law = make_law("adaptive_pd_known", ARM, {"phi": [2.5], "p_hat0": []})
    assert np.array_equal(law.phi, 2.5 * np.eye(3)) and np.array_equal(law.parameter_estimate, np.zeros(3))
    with pytest.raises(GainError, match=r"p_hat0 = \[1.0\]: must have 3 entries \(one per parameter\)"):
        make_law("adaptive_pd_known", ARM, {"p_hat0": [1.0]})


@pytest.mark.parametrize("key", ["lambda1", "lambda2"])
@pytest.mark.parametrize("value", [0.0, -40.0])
def test_lambdas_must_be_positive(key, value):
    with pytest.raises(GainError, match=rf"{key} = .*must be a finite number > 0"):
        make_law("robust_adaptive_pid_unknown", ARM, {key: value})


def test_epsilon0_must_not_be_zero_eq_34():
    with pytest.raises(GainError, match=r"epsilon0 = .*ε\(0\) ≠ 0"):
        make_law("adaptive_pd_unknown", ARM, {"epsilon0": 0.0})


def test_bound_must_be_four_non_negative_numbers_C2():
    with pytest.raises(GainError, match=r"bound = .*4 finite numbers b1..b4 >= 0 \(C2\)"):
        make_law("robust_adaptive_pid_known", ARM, {"bound": [1.0, -1.0, 0.0, 0.0]})


def test_unknown_setting_is_rejected_by_name():
    with pytest.raises(GainError, match=r"unknown law settings \['kx'\]"):
        make_law("pd_gravity", ARM, {"kx": 1.0})


@pytest.mark.parametrize("name", ["robust_adaptive_pid_known", "robust_adaptive_pid_unknown"])
def test_kd_ne_ki_is_rejected_for_pid_laws_naming_condition_28(name):
    with pytest.raises(GainError, match=r"K_D = K_I \(condition \(28\)\); set allow_kd_ne_ki"):
        make_law(name, ARM, {"ki": [100.0, 100.0]})


@pytest.mark.parametrize("name", ["robust_adaptive_pid_known", "robust_adaptive_pid_unknown"])
def test_allow_kd_ne_ki_runs_with_a_warning(name):
    warnings = []
    law = make_law(name, ARM, {"ki": [100.0, 100.0], "allow_kd_ne_ki": True}, warn=warnings.append)
    assert law.ki.tolist() == [100.0, 100.0]
    assert len(warnings) == 1 and "condition (28)" in warnings[0] and "running anyway" in warnings[0]


@pytest.mark.parametrize("name", ["robust_adaptive_pid_known", "robust_adaptive_pid_unknown"])
def test_empty_ki_follows_kd_so_changing_kd_alone_keeps_condition_28(name):
    kd = [100.0, 120.0]
    follows = make_law(name, ARM, {"kd": kd})          # ki = [] (the default): K_I = K_D
    explicit = make_law(name, ARM, {"kd": kd, "ki": kd})
    other = make_law(name, ARM, {"kd": kd, "ki": [50.0, 60.0], "allow_kd_ne_ki": True}, warn=lambda m: None)
    assert follows.ki.tolist() == kd
    q, qd = np.array([0.6, 0.3]), np.array([0.0, 0.1])
    reference = (np.array([0.1, -0.2]), np.array([0.3, 0.1]), np.array([-0.5, 0.2]))
    for _ in range(4):  # from the 2nd step on ∫e ≠ 0, so the −K_I ∫e term of (7) shows K_I
        taus = [law.update(q, qd, reference, 0.0005) for law in (follows, explicit, other)]
        np.testing.assert_array_equal(taus[0], taus[1])
    assert not np.array_equal(taus[0], taus[2]), "the comparison must be sensitive to K_I"


def test_pd_laws_ignore_ki():
    warnings = []
    make_law("adaptive_pd_known", ARM, {"ki": [1.0, 1.0]}, warn=warnings.append)
    assert warnings == []


@pytest.mark.parametrize("name", PAPER_LAWS)
def test_sampling_warning_at_1kHz_and_none_at_2kHz(name):
    law = make_law(name, ARM)
    message = sampling_warning(law, ARM, 0.001)
    assert message and "1000 Hz is too low" in message and "predicted to diverge" in message
    assert sampling_warning(law, ARM, 0.0005) is None


@pytest.mark.parametrize("name", PAPER_LAWS)
def test_1kHz_diverges_when_the_effort_limit_does_not_bind(name):
    """NOTES.md: with the paper's gains a 1 kHz zero-order-hold loop diverges (the warning's
    prediction). With a huge effort limit (1e12 N·m) the state blows up within 0.5 s."""
    with pytest.raises(DivergenceError, match=r"diverged at t = 0.[0-4].*raise the control rate"):
        paper_run(name, 1000, 1.0, effort_limit=1e12)


@pytest.mark.parametrize("name", PAPER_LAWS)
@pytest.mark.parametrize("settings", [{}, {"phi": [v for row in PHI for v in row]}, {"boundary_layer": 0.05}])
def test_the_closed_form_route_equals_the_model_interface_route(name, settings):
    """A law on the paper arm runs Ψ and M inside the kernel; on a model given only through its
    methods (any n, a URDF arm) the caller fills them. Over 200 steps of a varying state both
    give the same τ, snapshot, P̂, ∫e, b̂, ε (to the bit: the same equations, the same numbers)."""
    closed = make_law(name, ARM, settings, truth=(ARM, sum(B)))
    interface = InterfaceArm()      # the kernels' n-joint route (Ψ and M filled by the model, as a URDF arm's)
    generic = make_law(name, interface, settings, truth=(interface, sum(B)))
    rng = np.random.default_rng(5)
    for k in range(200):
        q, qd = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
        reference = CosineReference().sample(k * DT)
        assert np.array_equal(closed.update(q, qd, reference, DT), generic.update(q, qd, reference, DT))
        assert np.array_equal(closed.snapshot(), generic.snapshot())
    assert np.array_equal(closed.state, generic.state)


@pytest.mark.parametrize("name", PAPER_LAWS)
def test_two_joint_form_takes_float_lists_and_arrays_alike(name):
    """The controller hands the law the trajectory's float lists; arrays give the same bits."""
    lists, arrays = (make_law(name, ARM, truth=(ARM, sum(B))) for _ in range(2))
    trajectory = SampledTrajectory.from_reference(CosineReference(), 1.0, 0.001)
    rng = np.random.default_rng(3)
    for k in range(50):
        q, qd = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
        t_ns = k * 500_000 + 123
        tau_lists = lists.update(q.tolist(), qd.tolist(), trajectory.sample_floats_ns(t_ns), DT)
        tau_arrays = arrays.update(q, qd, trajectory.sample_ns(t_ns), DT)
        assert isinstance(tau_lists, np.ndarray) and np.array_equal(tau_lists, tau_arrays)
        assert np.array_equal(lists.snapshot(), arrays.snapshot())
    assert lists.snapshot_dict() == arrays.snapshot_dict()
    assert np.array_equal(lists.parameter_estimate, arrays.parameter_estimate)


@pytest.mark.parametrize("name", PAPER_LAWS)
def test_state_attributes_read_as_array_copies_and_accept_assignment(name):
    """P̂ and ∫e are kept as float lists; the public attributes still read as (copied) arrays."""
    law = make_law(name, ARM)
    law.parameter_estimate, law.integral_error = np.array([0.5, -0.25, 2.0]), (0.125, -1.0)
    p_hat, ie = law.parameter_estimate, law.integral_error
    assert isinstance(p_hat, np.ndarray) and p_hat.dtype == float and p_hat.tolist() == [0.5, -0.25, 2.0]
    assert isinstance(ie, np.ndarray) and ie.dtype == float and ie.tolist() == [0.125, -1.0]
    p_hat[0] = ie[0] = 99.0                          # a copy: the law's state is untouched
    assert law.parameter_estimate.tolist() == [0.5, -0.25, 2.0] and law.integral_error.tolist() == [0.125, -1.0]
    law.update(np.array(Q0), np.zeros(2), CosineReference().sample(0.0), DT)
    assert law.snapshot_dict()["p_hat/p1"] == 0.5 and law.snapshot_dict()["ie/joint1"] == 0.125
    law.reset()
    assert law.parameter_estimate.tolist() == [0.0, 0.0, 0.0] and law.integral_error.tolist() == [0.0, 0.0]


@pytest.mark.parametrize("name", PAPER_LAWS)
@pytest.mark.parametrize("settings", [{}, {"phi": [2.0, 3.0, 7.0]}])
def test_a_diagonal_phi_takes_the_same_values_through_the_full_matrix_form(name, settings):
    """(10) and p̃ᵀΦ⁻¹p̃ of V have a diagonal branch (φ_j ψᵀx_j, p̃_j²/φ_j) and a full-matrix one
    (Φ ψᵀx, p̃ᵀ Φ⁻¹ p̃): with the diagonal flag off, a diagonal Φ must give the same closed-loop
    run to rounding (1e-9 relative over 0.3 s), and the flag must be set for a diagonal Φ."""
    runs = []
    for diagonal in (True, False):
        law = make_law(name, ARM, settings, truth=(ARM, sum(B)))
        scalars = gains_layout(law.n, law.m)[5]
        assert law.gains[0, scalars + DIAGONAL] == 1.0
        law.gains[0, scalars + DIAGONAL] = float(diagonal)
        trajectory = SampledTrajectory.from_reference(CosineReference(), 0.3, 0.001)
        log = simulate_loop(ArmPlant(ARM, AffineDisturbance(), trajectory), ControllerStep(law, trajectory),
                            Q0, (0.0, 0.0), 500_000, 300_000_000, ["joint1", "joint2"])
        runs.append((log.tau, log.internals, log.final_q, log.final_qd, law.parameter_estimate))
    for diagonal, full in zip(*runs, strict=True):
        np.testing.assert_allclose(diagonal, full, rtol=1e-9, atol=1e-12)
    assert make_law(name, ARM, {"phi": [v for row in PHI for v in row]}).gains[0, scalars + DIAGONAL] == 0.0


def test_model_kernels_keep_the_written_out_evaluation_order():
    """The kernels of (41), (44) (core/kernels/two_link.py) must equal the equations written out
    term by term in Python's evaluation order, to the bit."""
    rng = np.random.default_rng(11)
    arm = TwoLinkPlanarArm(1.3, 0.7, 0.4, 0.9, 9.7)
    p1, p2, p3 = arm.parameters().tolist()
    for _ in range(500):
        q, qd, qd_k, qdd_k = (rng.uniform(-4, 4, 2).tolist() for _ in range(4))
        (q1, q2), (v1, v2), (w1, w2), (a1, a2) = q, qd, qd_k, qdd_k
        s2, c2 = math.sin(q2), math.cos(q2)
        g12 = arm.g / arm.r1 * math.cos(q1 + q2)
        rows = ((a1 + arm.g / arm.r1 * math.cos(q1), a1 + a2,
                 (2.0 * a1 + a2) * c2 - v2 * w1 * s2 - (v1 + v2) * w2 * s2 + g12),
                (0.0, a1 + a2, v1 * w1 * s2 + a1 * c2 + g12))                        # (44)
        assert arm.regressor(q, qd, qd_k, qdd_k).tolist() == [list(row) for row in rows]
        m = ((p1 + p2 + 2.0 * p3 * c2, p2 + p3 * c2), (p2 + p3 * c2, p2))            # (41)
        assert arm.mass_matrix(q).tolist() == [list(row) for row in m]
