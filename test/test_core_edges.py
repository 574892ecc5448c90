"""Edges of core/model.py and core/simulation.py that the main tests did not pin (found by mutation
testing, bench/mutation.sh): the base-class (n-DOF) forms of the model, the plant without a
trajectory, effort clamping at and within the limits, control-period parsing, divergence times."""

import numpy as np
import pytest

from robust_pid_control.core.disturbance import AffineDisturbance, NoDisturbance, SinusoidalDisturbance
from robust_pid_control.core.laws import make_law
from robust_pid_control.core.model import ManipulatorModel, TwoLinkPlanarArm
from robust_pid_control.core.reference import CosineReference, SampledTrajectory
from robust_pid_control.core.simulation import (
    ArmPlant,
    ControllerStep,
    DivergenceError,
    clamp_effort,
    period_ns_from_seconds,
    simulate_loop,
)

pytestmark = pytest.mark.core

ARM = TwoLinkPlanarArm()


class ArrayOnlyArm(ManipulatorModel):
    """The paper's arm through the abstract interface alone (M, C, G, Ψ, P as arrays): every other
    method is the base class's n-DOF form, and the plant integrates it with the generic RK4."""

    n_joints, n_parameters = 2, 3

    def __init__(self):
        self.arm = TwoLinkPlanarArm()

    def mass_matrix(self, q):
        return self.arm.mass_matrix(q)

    def coriolis_matrix(self, q, qd):
        return self.arm.coriolis_matrix(q, qd)

    def gravity_vector(self, q):
        return self.arm.gravity_vector(q)

    def regressor(self, q, qd, qd_k, qdd_k):
        return self.arm.regressor(q, qd, qd_k, qdd_k)

    def parameters(self):
        return self.arm.parameters()


def test_paper_arm_is_the_default_arm():
    """Sec. 4: r1 = 1 m, r2 = 0.8 m, m1 = m2 = 0.5 kg; g = 9.81 m/s² (NOTES.md)."""
    arm = TwoLinkPlanarArm()
    assert (arm.r1, arm.r2, arm.m1, arm.m2, arm.g) == (1.0, 0.8, 0.5, 0.5, 9.81)


@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf")])
def test_bad_gravity_is_rejected_by_name(value):
    with pytest.raises(ValueError, match=r"g = .*: must be a finite number >= 0"):
        TwoLinkPlanarArm(g=value)


def test_base_class_forms_equal_the_closed_forms_of_40_41_44():
    """Inverse and forward dynamics of the base class (any n) against the 2-link closed forms:
    M q̈ + C q̇ + G, and q̈ back from it."""
    generic = ArrayOnlyArm()
    rng = np.random.default_rng(4)
    for _ in range(50):
        q, qd, qdd_k = (rng.uniform(-3, 3, 2) for _ in range(3))
        torque = generic.inverse_dynamics(q, qd, qdd_k)
        by_hand = ARM.mass_matrix(q) @ qdd_k + ARM.coriolis_matrix(q, qd) @ qd + ARM.gravity_vector(q)    # (1)
        assert np.allclose(torque, by_hand, rtol=1e-13, atol=1e-13)
        assert np.allclose(generic.forward_dynamics(q, qd, torque), qdd_k, rtol=1e-9, atol=1e-9)
        assert np.allclose(generic.forward_dynamics(q, qd, torque), ARM.forward_dynamics(q, qd, torque),
                           rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["robust_adaptive_pid_unknown", "adaptive_pd_known", "pd_gravity"])
def test_closed_loop_through_the_base_class_equals_the_closed_form_arm(name):
    """0.3 s of the paper's experiment with the model given only as arrays (generic RK4, base
    regressor closure) equals the run on the closed-form arm: τ to rounding over the first
    50 ms, q within 1e-7 rad throughout (the unknown-bound law's steep (32) amplifies rounding
    differences to ~1e-8 rad by 0.3 s; a wrong term of (1) or (44) moves q by far more)."""
    trajectory = SampledTrajectory.from_reference(CosineReference(), 0.3, 0.001)
    logs = []
    for model in (ArrayOnlyArm(), ARM):
        law = make_law(name, model)
        plant = ArmPlant(model, AffineDisturbance(), trajectory)
        logs.append(simulate_loop(plant, ControllerStep(law, trajectory), (0.6, 0.3), (0.0, 0.0), 500_000,
                                  300_000_000, ["joint1", "joint2"]))
    generic, closed = logs
    np.testing.assert_allclose(generic.q, closed.q, rtol=0, atol=1e-7)
    np.testing.assert_allclose(generic.tau[:100], closed.tau[:100], rtol=1e-9, atol=1e-9)


def test_time_dependent_disturbance_without_a_trajectory_in_both_rk4_forms():
    """u(t) alone (no reference needed): the kernel's table and the array-form RK4 of an arm given
    through the interface evaluate it at t, t + h/2, t + h; u = sin(2π t) at t ≈ 0.123 s moves
    the state, so a wrong t would show."""
    disturbance = SinusoidalDisturbance(amplitude=(50.0, 50.0))
    plant, interface = ArmPlant(ARM, disturbance), ArmPlant(ArrayOnlyArm(), disturbance)
    still = ArmPlant(ArrayOnlyArm(), SinusoidalDisturbance(amplitude=(0.0, 0.0)))
    q, qd, tau = np.array([0.6, 0.3]), np.array([0.4, -1.2]), np.array([3.0, -1.5])
    kernel, generic = plant.step(123_500_000, 500_000, q, qd, tau), interface.step(123_500_000, 500_000, q, qd, tau)
    for a, b in zip(kernel, generic, strict=True):
        assert a == pytest.approx(b, rel=1e-12, abs=1e-14)
    assert np.abs(generic[1] - still.step(123_500_000, 500_000, q, qd, tau)[1]).max() > 1e-3


def test_generic_divergence_names_the_time_at_the_end_of_the_step():
    for model in (ArrayOnlyArm(), ARM):
        plant = ArmPlant(model, NoDisturbance(), state_limit=10.0)
        with pytest.raises(DivergenceError, match=r"diverged at t = 0\.2505 s"):
            plant.step(250_000_000, 500_000, np.zeros(2), np.zeros(2), np.array([1e9, 0.0]))


def test_effort_clamp_returns_the_command_itself_at_and_within_the_limits():
    """clamp_effort's contract: τ itself when no entry exceeds its limit (ends included), for the
    2-joint path and for n joints; asymmetric limits clamp each joint to its own bound."""
    for limit, commands in (([2.0, 3.0], ([-2.0, 3.0], [2.0, -3.0], [0.0, 0.0])),
                            ([1.0, 2.0, 3.0], ([-1.0, 2.0, -3.0], [0.5, 0.0, -0.5]))):
        plant = ArmPlant(ARM, AffineDisturbance(), effort_limit=limit)
        for command in commands:
            tau = np.array(command)
            assert plant.applied_torque(tau) is tau and clamp_effort(tau, np.array(limit)) is tau
    plant = ArmPlant(ARM, AffineDisturbance(), effort_limit=[2.0, 3.0])
    assert plant.applied_torque(np.array([-2.5, 0.0])).tolist() == [-2.0, 0.0]
    assert plant.applied_torque(np.array([0.0, -2.5])).tolist() == [0.0, -2.5]


@pytest.mark.parametrize(("period_s", "period_ns"), [(1e-9, 1), (0.0005, 500_000), (0.00025, 250_000)])
def test_control_period_in_whole_nanoseconds(period_s, period_ns):
    assert period_ns_from_seconds(period_s) == period_ns


@pytest.mark.parametrize("period_s", [0.0, -0.001, 0.4e-9, 1.0005e-6, float("nan"), float("inf")])
def test_control_period_that_is_not_a_positive_whole_number_of_ns_is_rejected(period_s):
    with pytest.raises(ValueError, match=r"control_period = .*: must be > 0 s and a whole number of ns"):
        period_ns_from_seconds(period_s)


@pytest.mark.parametrize("duration_ns", [0, 400_000, 2_000_000])
def test_log_of_a_run_names_its_law_joints_parameters_and_shapes(duration_ns):
    """N = ⌊duration / T⌋ steps (0 when the run is shorter than one period): arrays (N, n) and
    internals (N, len(labels)); the true P of (44); the final state after N periods."""
    trajectory = SampledTrajectory.from_reference(CosineReference(), 0.01, 0.001)
    law = make_law("robust_adaptive_pid_unknown", ARM)
    log = simulate_loop(ArmPlant(ARM, AffineDisturbance(), trajectory), ControllerStep(law, trajectory),
                        (0.6, 0.3), (0.0, 0.0), 500_000, duration_ns, ["shoulder", "elbow"])
    steps = duration_ns // 500_000
    assert (log.law, log.joint_names, log.labels) == ("robust_adaptive_pid_unknown", ["shoulder", "elbow"], law.labels)
    assert log.parameter_true.tolist() == pytest.approx([1.0, 0.5 * 0.8**2, 0.5 * 0.8])   # (44)
    for name in ("q", "qd", "q_d", "qd_d", "qdd_d", "tau"):
        assert getattr(log, name).shape == (steps, 2), name
    assert log.internals.shape == (steps, len(law.labels))
    assert log.t_ns.tolist() == [k * 500_000 for k in range(steps)]
    if steps == 0:
        assert log.final_q.tolist() == [0.6, 0.3]
    else:
        assert log.q[0].tolist() == [0.6, 0.3] and not np.array_equal(log.final_q, log.q[-1])


class CallOnlyDisturbance:
    """u(t) = 50 sin(2πt) with only the array call (no ``evaluate``): the plant wraps it."""

    def __call__(self, t, e, de):
        return SinusoidalDisturbance(amplitude=(50.0, 50.0))(t, e, de)


def test_a_disturbance_with_only_the_array_call_gets_the_stage_times():
    plant = ArmPlant(ARM, CallOnlyDisturbance())
    reference = ArmPlant(ARM, SinusoidalDisturbance(amplitude=(50.0, 50.0)))
    q, qd, tau = np.array([0.6, 0.3]), np.array([0.4, -1.2]), np.array([3.0, -1.5])
    for a, b in zip(plant.step(123_500_000, 500_000, q, qd, tau), reference.step(123_500_000, 500_000, q, qd, tau),
                    strict=True):
        assert a == pytest.approx(b, rel=1e-13, abs=1e-15)


def test_first_command_integrates_over_the_default_period_of_half_a_millisecond():
    """Before any previous state, dt = 500 µs (2 kHz): ∫e after the first command is e(0) · 0.0005."""
    trajectory = SampledTrajectory.from_reference(CosineReference(), 0.01, 0.001)
    law = make_law("robust_adaptive_pid_known", ARM)
    ControllerStep(law, trajectory).command(0, np.array([0.6, 0.3]), np.zeros(2))
    assert law.integral_error == pytest.approx((np.array([0.6, 0.3]) - 1.0) * 0.0005, rel=1e-15)
