"""One period of command delay — what a loop through ros2_control's topics has at least — with
the paper's gains at 2 kHz: every paper law diverges, the sampling check says so, and the rate
it recommends instead is stable for the known-bound laws (the unknown-bound ones also need the
ε floor and the leakage on b̂).

Two loops give the verdicts: the project's simulator (``ArmPlant`` + ``ControllerStep``, the
command delayed by the plant's ``command_delay_periods``) and a reference loop written here from NOTES.md alone —
the arm of (40)–(41) (cos q1 in G1) as its own closed form, its own RK4 with τ held over each
period, the analytic reference q_d = cos(πt), the disturbance u = [1, 1]ᵀ + 2e + 5ė. Only the
law (the object under test) is shared. No effort limit in either: with the default 2000 N·m the
delayed loops stay bounded at the limit instead (bench/delay_stability.py measures both)."""

import math

import numpy as np
import pytest

from robust_pid_control.core.disturbance import AffineDisturbance
from robust_pid_control.core.laws import make_law, sampling_margin, sampling_warning
from robust_pid_control.core.model import TwoLinkPlanarArm
from robust_pid_control.core.reference import CosineReference, SampledTrajectory
from robust_pid_control.core.simulation import ArmPlant, ControllerStep, DivergenceError, simulate_loop

pytestmark = pytest.mark.core

PAPER_LAWS = ("robust_adaptive_pid_known", "robust_adaptive_pid_unknown", "adaptive_pd_known", "adaptive_pd_unknown")
R1, R2, M1, M2, G = 1.0, 0.8, 0.5, 0.5, 9.81          # Sec. 4
Q0 = (0.6, 0.3)
DIVERGED = 1e6                                          # |q| or |q̇| beyond this: gone


def arm_acceleration(q, qd, net_torque):
    """q̈ = M⁻¹(τ − u − C q̇ − G) for the arm of (40)–(41), point masses at the link tips."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    m11 = (M1 + M2) * R1**2 + M2 * R2**2 + 2 * M2 * R1 * R2 * c2
    m12 = M2 * R2**2 + M2 * R1 * R2 * c2
    m22 = M2 * R2**2
    h = M2 * R1 * R2 * s2
    coriolis = (-h * qd[1] * qd[0] - h * (qd[0] + qd[1]) * qd[1], h * qd[0] * qd[0])
    gravity = ((M1 + M2) * R1 * G * math.cos(q[0]) + M2 * R2 * G * math.cos(q[0] + q[1]),
               M2 * R2 * G * math.cos(q[0] + q[1]))
    b1 = net_torque[0] - coriolis[0] - gravity[0]
    b2 = net_torque[1] - coriolis[1] - gravity[1]
    det = m11 * m22 - m12 * m12
    return np.array([(m22 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det])


def desired(t):
    """q_d = cos(πt) on both joints, with q̇_d and q̈_d."""
    return (np.full(2, math.cos(math.pi * t)), np.full(2, -math.pi * math.sin(math.pi * t)),
            np.full(2, -math.pi**2 * math.cos(math.pi * t)))


def reference_loop(law_name, rate_hz, delay_periods, duration_s, settings=None):
    """The closed loop with each command applied ``delay_periods`` periods late (zero before).
    Returns (q per step (N, 2), time of divergence in s or None)."""
    law = make_law(law_name, TwoLinkPlanarArm(), settings)
    period = 1.0 / rate_hz
    q, qd = np.array(Q0), np.zeros(2)
    pending = [np.zeros(2)] * delay_periods
    history = []

    def derivative(t, q, qd, tau):
        q_d, qd_d, _ = desired(t)
        u = 1.0 + 2.0 * (q - q_d) + 5.0 * (qd - qd_d)
        return qd, arm_acceleration(q, qd, tau - u)

    for k in range(round(duration_s * rate_hz)):
        t = k * period
        history.append(q)
        pending.append(law.update(q, qd, desired(t), period))
        tau = pending.pop(0)
        k1 = derivative(t, q, qd, tau)
        k2 = derivative(t + period / 2, q + period / 2 * k1[0], qd + period / 2 * k1[1], tau)
        k3 = derivative(t + period / 2, q + period / 2 * k2[0], qd + period / 2 * k2[1], tau)
        k4 = derivative(t + period, q + period * k3[0], qd + period * k3[1], tau)
        q = q + period / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qd = qd + period / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if not (np.abs(q).max() < DIVERGED and np.abs(qd).max() < DIVERGED):
            return np.array(history), t + period
    return np.array(history), None


def simulator_loop(law_name, rate_hz, delay_periods, duration_s):
    """The project's offline loop (no effort limit), its plant applying each command
    ``delay_periods`` late, the controller not compensating: (log, None) or
    (None, time of the DivergenceError in s)."""
    model = TwoLinkPlanarArm()
    trajectory = SampledTrajectory.from_reference(CosineReference([1.0, 1.0], [math.pi, math.pi]), duration_s, 0.001)
    period_ns = round(1e9 / rate_hz)
    plant = ArmPlant(model, AffineDisturbance(), trajectory, state_limit=DIVERGED, command_delay_periods=delay_periods)
    step = ControllerStep(make_law(law_name, model), trajectory, None, period_ns)
    try:
        log = simulate_loop(plant, step, np.array(Q0), np.zeros(2), period_ns,
                            round(duration_s * 1e9), ["joint1", "joint2"])
    except DivergenceError as error:
        return None, float(str(error).split("t = ")[1].split(" s")[0])
    return log, None


def tracking_error_after(q, rate_hz, after_s):
    t = np.arange(len(q)) / rate_hz
    return float(np.abs(q - np.cos(math.pi * t)[:, None])[t >= after_s].max())


@pytest.mark.parametrize("law", [*PAPER_LAWS, "pd_gravity", "computed_torque"])
def test_the_reference_loop_reproduces_the_simulator(law):
    """Same loop, two implementations: without delay and with one period the joint angles agree
    to 1e-12 rad over 0.1 s at 4 kHz (measured ≤ 4e-15). Later the unknown-bound laws' V of
    (32) turns into a switching term as ε → 0 (34), which amplifies rounding differences."""
    for delay in (0, 1):
        q_reference, diverged = reference_loop(law, 4000, delay, 0.1)
        log, _ = simulator_loop(law, 4000, delay, 0.1)
        assert diverged is None and log is not None
        assert np.abs(q_reference - log.q).max() < 1e-12, f"delay {delay}"


@pytest.mark.parametrize("law", PAPER_LAWS)
def test_one_period_of_delay_makes_every_paper_law_diverge_at_2kHz(law):
    """Without delay both loops track (max |e| over 0.5..1 s below 0.1 rad; measured 0.005-0.04);
    with one period both diverge within 1 s (measured 0.36-0.43 s); the check predicts it."""
    for loop in (reference_loop, simulator_loop):
        result, diverged = loop(law, 2000, 0, 1.0)
        q = result if loop is reference_loop else result.q
        assert diverged is None and tracking_error_after(q, 2000, 0.5) < 0.1, loop.__name__
        _, diverged = loop(law, 2000, 1, 1.0)
        assert diverged is not None and diverged < 1.0, f"{loop.__name__}: the delayed loop did not diverge"
    model = TwoLinkPlanarArm()
    assert sampling_warning(make_law(law, model), model, 0.0005) is None
    assert "predicted to diverge" in sampling_warning(make_law(law, model), model, 0.0005, delay_periods=1)


def recommended_rate(law):
    """The rate the one-period-delay warning names for the paper's gains at 2 kHz, rounded up."""
    model = TwoLinkPlanarArm()
    message = sampling_warning(make_law(law, model), model, 0.0005, delay_periods=1)
    rate = math.ceil(float(message.split("use >= ")[1].split(" Hz")[0]))
    assert sampling_margin(make_law(law, model), model, 1 / rate, delay_periods=1) >= 1.25
    return rate


@pytest.mark.parametrize("law", ["robust_adaptive_pid_known", "adaptive_pd_known", "pd_gravity"])
def test_the_rate_the_delayed_check_recommends_tracks_with_the_delay(law):
    """The warning's rate (margin 1.25 with one period of delay: 2841 Hz for the paper's gains)
    keeps the delayed reference loop on track: max |e| over 1..5 s below 0.1 rad (measured
    0.022-0.061 rad in bench/delay_stability.py, as without delay)."""
    rate = recommended_rate(law)
    assert 2800 < rate < 2900
    q, diverged = reference_loop(law, rate, 1, 5.0)
    assert diverged is None and tracking_error_after(q, rate, 1.0) < 0.1


@pytest.mark.parametrize("law", ["robust_adaptive_pid_unknown", "adaptive_pd_unknown"])
def test_unknown_bound_laws_need_the_epsilon_floor_and_leakage_with_the_delay(law):
    """At the same rate the unknown-bound laws diverge within 5 s (measured 4.5 s): b̂ of (33)
    only grows and ε of (34) → 0, so the gain of V (32) grows without bound and no linear margin
    holds. With ε floor 0.1 and σ-leakage 0.5 on b̂ the delayed loop tracks."""
    rate = recommended_rate(law)
    _, diverged = reference_loop(law, rate, 1, 5.0)
    assert diverged is not None, "the paper's unknown-bound law survived 5 s of delayed loop"
    q, diverged = reference_loop(law, rate, 1, 5.0, {"epsilon_floor": 0.1, "bound_leakage": 0.5})
    assert diverged is None and tracking_error_after(q, rate, 1.0) < 0.1


def test_the_offline_run_of_a_ros2_control_configuration_applies_each_command_one_period_late():
    # command_type float64_multi_array: what simulate (and experiment's offline comparison) runs
    # for a controller that feeds a JointGroupEffortController; here without compensation.
    from robust_pid_control.core.offline import build_loop, experiment_parameters, run_offline

    law = "robust_adaptive_pid_known"
    direct = experiment_parameters(law, duration_s=0.05)
    ros2_control = experiment_parameters(law, duration_s=0.05, delay_compensation="none")
    ros2_control["controller"]["command_type"] = "float64_multi_array"
    warned = []
    delayed = run_offline(ros2_control, warn=warned.append)
    plant, step, arm = build_loop(direct, warn=False)
    plant.command_delay_periods = 1
    by_hand = simulate_loop(plant, step, np.array(arm.initial_position),
                            np.array(arm.initial_velocity), arm.period_ns, arm.duration_ns, arm.joint_names)
    np.testing.assert_array_equal(delayed.q, by_hand.q)
    np.testing.assert_array_equal(delayed.tau[0], [0.0, 0.0])      # nothing has arrived at step 0
    undelayed = run_offline(direct, warn=lambda message: None)
    assert not np.array_equal(delayed.q, undelayed.q)
    # The first applied command is the one computed at step 0 from the same state.
    np.testing.assert_array_equal(delayed.tau[1], undelayed.tau[0])
    assert any("1 period(s) of command delay" in message and "predicted to diverge" in message
               for message in warned), warned
