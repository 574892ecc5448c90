"""The shared stepping code: integer-ns time, RK4 accuracy, the paper arm's RK4 kernel against
the array form, the kernels compiled and as plain Python (NUMBA_DISABLE_JIT), divergence
detection and effort clamping."""

import json
import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robust_pid_control.core import kernels
from robust_pid_control.core.disturbance import AffineDisturbance, NoDisturbance, SinusoidalDisturbance
from robust_pid_control.core.laws import make_law
from robust_pid_control.core.model import ManipulatorModel, TwoLinkPlanarArm
from robust_pid_control.core.noise import SensorNoise
from robust_pid_control.core.reference import CosineReference, MultiSineReference, SampledTrajectory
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
TRAJECTORY = SampledTrajectory.from_reference(CosineReference(), 1.0, 0.001)


def free_swing(substeps, duration_ns=200_000_000, period_ns=10_000_000):
    """The unactuated arm swinging under gravity (smooth): state after ``duration_ns``."""
    plant = ArmPlant(ARM, NoDisturbance(), substeps=substeps)
    q, qd = np.array([0.6, 0.3]), np.zeros(2)
    for k in range(duration_ns // period_ns):
        q, qd = plant.step(k * period_ns, period_ns, q, qd, np.zeros(2))
    return np.concatenate([q, qd])


def test_rk4_error_falls_sixteenfold_per_halving_of_the_step():
    """Fourth order: halving h divides the global error by 2⁴ = 16 (we accept 12–20)."""
    exact = free_swing(64)
    errors = [np.abs(free_swing(s) - exact).max() for s in (1, 2, 4)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert errors[0] > 1e-9
    assert all(12 < r < 20 for r in ratios), (errors, ratios)


class InterfaceArm(ManipulatorModel):
    """The paper's arm through the model interface alone (M, C, G, Ψ, q̈ as arrays): its plant runs
    the array form of RK4 (core.plant_batch.PlantKernel) and a law on it the kernels' n-joint route, as a
    URDF arm's do (test_laws uses it too)."""

    n_joints, n_parameters = 2, 3

    def mass_matrix(self, q):
        return ARM.mass_matrix(q)

    def coriolis_matrix(self, q, qd):
        return ARM.coriolis_matrix(q, qd)

    def gravity_vector(self, q):
        return ARM.gravity_vector(q)

    def regressor(self, q, qd, qd_k, qdd_k):
        return ARM.regressor(q, qd, qd_k, qdd_k)

    def parameters(self):
        return ARM.parameters()

    def forward_dynamics(self, q, qd, net_torque):
        return ARM.forward_dynamics(q, qd, net_torque)


@pytest.mark.parametrize("disturbance", [AffineDisturbance(), SinusoidalDisturbance(), NoDisturbance()])
@pytest.mark.parametrize("substeps", [1, 3])
def test_rk4_kernel_equals_the_array_form_rk4(disturbance, substeps):
    """The paper arm's plant runs RK4 in a kernel (u affine inside it, or tabulated at the stage
    times); a model given through its interface runs the same stages in array form: same bits."""
    plant = ArmPlant(ARM, disturbance, TRAJECTORY, substeps=substeps)
    interface = ArmPlant(InterfaceArm(), disturbance, TRAJECTORY, substeps=substeps)
    q, qd, tau = np.array([0.6, 0.3]), np.array([0.4, -1.2]), np.array([3.0, -1.5])
    for t_ns in (0, 123_500_000, 999_000_000):
        for a, b in zip(plant.step(t_ns, 500_000, q, qd, tau), interface.step(t_ns, 500_000, q, qd, tau),
                        strict=True):
            assert np.array_equal(a, b)


def test_sample_times_are_integer_nanoseconds():
    plant = ArmPlant(ARM, AffineDisturbance(), TRAJECTORY)
    law = make_law("robust_adaptive_pid_known", ARM)
    log = simulate_loop(plant, ControllerStep(law, TRAJECTORY), [0.6, 0.3], [0.0, 0.0], 500_000, 10_000_000,
                        ["j1", "j2"])
    assert log.t_ns.dtype == np.int64 and log.t_ns.tolist() == list(range(0, 10_000_000, 500_000))
    assert log.tau.shape == (20, 2) and log.internals.shape == (20, len(log.labels))
    assert np.array_equal(log.q_d[7], TRAJECTORY.sample_ns(3_500_000)[0])
    assert period_ns_from_seconds(0.0005) == 500_000
    with pytest.raises(ValueError, match=r"whole number of ns"):
        period_ns_from_seconds(1.5e-10)


def test_controller_integrates_over_the_time_since_the_previous_state():
    law = make_law("robust_adaptive_pid_known", ARM)
    step = ControllerStep(law, TRAJECTORY, default_period_ns=500_000)
    q, qd = np.array([0.6, 0.3]), np.zeros(2)
    step.command(0, q, qd)
    e0 = q - TRAJECTORY.sample_ns(0)[0]
    assert law.integral_error == pytest.approx(0.0005 * e0)        # first state: the default period
    step.command(2_000_000, q, qd)
    assert law.integral_error == pytest.approx(0.0005 * e0 + 0.002 * (q - TRAJECTORY.sample_ns(2_000_000)[0]))


def test_divergence_raises_with_a_clear_message():
    plant = ArmPlant(ARM, NoDisturbance(), state_limit=10.0)
    with pytest.raises(DivergenceError, match=r"diverged at t = 0.0005 s .*unstable — raise the control rate"):
        plant.step(0, 500_000, np.array([0.0, 0.0]), np.array([0.0, 0.0]), np.array([1e6, 0.0]))
    for bad in (np.nan, np.inf):
        with pytest.raises(DivergenceError, match=r"diverged"):
            plant.step(0, 500_000, np.array([bad, 0.0]), np.zeros(2), np.zeros(2))


@pytest.mark.filterwarnings("ignore:invalid value")
@pytest.mark.parametrize("name", ["pd_gravity", "robust_adaptive_pid_unknown"])
def test_non_finite_torque_raises(name):
    law = make_law(name, ARM)
    with pytest.raises(DivergenceError, match=rf"law {name} produced a non-finite torque at t = 0.0000 s"):
        ControllerStep(law, TRAJECTORY).command(0, np.array([np.inf, 0.0]), np.zeros(2))


def test_effort_limits_clamp_command_and_applied_torque():
    assert clamp_effort(np.array([5.0, -7.0]), np.array([2.0, 3.0])).tolist() == [2.0, -3.0]
    assert ArmPlant(ARM, NoDisturbance(), effort_limit=[1.0, 1.0]).applied_torque(np.array([0.5, -9.0])).tolist() \
        == [0.5, -1.0]
    law = make_law("robust_adaptive_pid_known", ARM)
    tau = ControllerStep(law, TRAJECTORY, effort_limit=[10.0, 10.0]).command(0, np.array([0.6, 0.3]), np.zeros(2))
    assert np.abs(tau).max() == 10.0


def test_substeps_must_be_positive():
    with pytest.raises(ValueError, match=r"rk4_substeps = 0: must be an integer >= 1"):
        ArmPlant(ARM, NoDisturbance(), substeps=0)


class OnlySampleNs:
    """A trajectory wrapper with just ``sample_ns`` (like the nodes' anchored trajectory)."""

    def __init__(self, inner):
        self.inner = inner

    def sample_ns(self, t_ns):
        return self.inner.sample_ns(t_ns)


class ArrayOnlyDisturbance:
    """A user disturbance with only the array call (no ``evaluate``, no ``uses_errors``)."""

    def __call__(self, t, e, de):
        return np.array([1.0, -0.5]) + 3.0 * e - 0.2 * de

    def bound(self):
        return (1.2, 3.0, 0.2, 0.0)


def test_a_disturbance_with_only_the_array_call_runs_the_array_form_rk4():
    """A user disturbance without ``uses_errors`` (so error-dependent) and of no type the kernel
    knows runs the array form; it equals the same affine u in the kernel, with a trajectory that
    has ``sample_ns`` alone too."""
    q, qd, tau = np.array([0.6, 0.3]), np.array([0.4, -1.2]), np.array([3.0, -1.5])
    kernel = ArmPlant(ARM, AffineDisturbance((1.0, -0.5), 3.0, -0.2), TRAJECTORY).step(5_000_000, 500_000, q, qd, tau)
    for plant in (ArmPlant(ARM, ArrayOnlyDisturbance(), OnlySampleNs(TRAJECTORY)),
                  ArmPlant(ARM, ArrayOnlyDisturbance(), TRAJECTORY)):
        for a, b in zip(plant.step(5_000_000, 500_000, q, qd, tau), kernel, strict=True):
            assert a == pytest.approx(b, rel=1e-13, abs=1e-15)


def test_offline_loop_equals_a_hand_written_loop_of_the_shared_steps():
    """simulate_loop is exactly: command → applied torque → plant.step, logged per sample."""
    law = make_law("robust_adaptive_pid_unknown", ARM, truth=(ARM, 12.0))
    plant, controller = ArmPlant(ARM, AffineDisturbance(), TRAJECTORY), ControllerStep(law, TRAJECTORY)
    log = simulate_loop(plant, controller, [0.6, 0.3], [0.0, 0.0], 500_000, 5_000_000, ["j1", "j2"])
    controller.reset()
    q, qd = np.array([0.6, 0.3]), np.zeros(2)
    for k in range(10):
        tau = plant.applied_torque(controller.command(k * 500_000, q, qd))
        assert np.array_equal(log.q[k], q) and np.array_equal(log.tau[k], tau)
        assert np.array_equal(log.internals[k], law.snapshot())
        q, qd = plant.step(k * 500_000, 500_000, q, qd, tau)
    assert np.array_equal(log.final_q, q) and np.array_equal(log.final_qd, qd)


REFERENCES = [CosineReference(), CosineReference((0.3, 1.7), (2.1, 0.7), (0.1, -0.2), (0.5, 1.0)), MultiSineReference(),
              MultiSineReference((0.1, 0.2, 0.3), np.linspace(0.1, 1, 11), np.linspace(0.5, 9, 11),
                                 np.linspace(0, 1, 11))]


@pytest.mark.parametrize("reference", REFERENCES)
def test_vectorized_reference_sampling_is_bit_identical_to_the_loop(reference):
    """from_reference uses ``sample_many``: the same values, to the bit, as ``sample`` per point."""
    trajectory = SampledTrajectory.from_reference(reference, 3.3, 0.0007)
    loop = [reference.sample(t * 1e-9) for t in trajectory.times_ns.tolist()]
    for i, array in enumerate((trajectory.positions, trajectory.velocities, trajectory.accelerations)):
        assert np.array_equal(np.array([s[i] for s in loop]), array)


def test_affine_disturbance_float_form_equals_the_array_call():
    u = AffineDisturbance((0.7, -1.1), 2.5, 4.0)
    e, de = np.array([0.3, -0.2]), np.array([-1.5, 0.25])
    assert list(u.evaluate(0.1, e.tolist(), de.tolist())) == u(0.1, e, de).tolist()


def test_controller_exposes_the_sampled_reference_as_arrays():
    law = make_law("adaptive_pd_unknown", ARM)
    for trajectory in (TRAJECTORY, OnlySampleNs(TRAJECTORY)):
        step = ControllerStep(law, trajectory)
        assert step.last_reference is None
        step.command(1_250_000, np.array([0.6, 0.3]), np.zeros(2))
        for a, b in zip(step.last_reference, TRAJECTORY.sample_ns(1_250_000), strict=True):
            assert isinstance(a, np.ndarray) and np.array_equal(a, b)
    assert isinstance(law.snapshot(), np.ndarray) and law.snapshot().shape == (len(law.labels),)


@pytest.mark.parametrize("disturbance", [AffineDisturbance(), ArrayOnlyDisturbance(), SinusoidalDisturbance()])
def test_cached_plant_kernel_follows_a_new_trajectory_disturbance_or_period(disturbance):
    """The plant's kernel set-up is built per configuration: swapping the trajectory (as arm_sim does once it
    arrives) or the disturbance, or changing the period, gives what a fresh plant gives, to the bit."""
    q, qd, tau = np.array([0.6, 0.3]), np.array([0.4, -1.2]), np.array([3.0, -1.5])
    plant = ArmPlant(ARM, NoDisturbance(), None)
    plant.step(0, 500_000, q, qd, tau)
    plant.disturbance, plant.trajectory = disturbance, OnlySampleNs(TRAJECTORY)
    for period_ns in (500_000, 1_000_000):
        fresh = ArmPlant(ARM, disturbance, TRAJECTORY).step(5_000_000, period_ns, q, qd, tau)
        for a, b in zip(plant.step(5_000_000, period_ns, q, qd, tau), fresh, strict=True):
            assert np.array_equal(a, b)


def test_acceleration_kernel_keeps_the_written_out_evaluation_order():
    """The plant's RK4 calls ``kernels.two_link.acceleration``: the same bits as eq. (1) with (40),
    (41) written out in Python's evaluation order (for g = 0 too), and the model survives pickling."""
    rng = np.random.default_rng(21)
    for arm in (ARM, TwoLinkPlanarArm(1.3, 0.7, 0.4, 0.9, 9.7), TwoLinkPlanarArm(g=0.0)):
        p1, p2, p3 = arm.parameters().tolist()
        g1, g2 = (arm.m1 + arm.m2) * arm.r1, arm.m2 * arm.r2
        for _ in range(500):
            q1, q2, v1, v2, f1, f2 = values = rng.uniform(-5, 5, 6).tolist()
            h, c2, c12 = p3 * math.sin(q2), math.cos(q2), math.cos(q1 + q2)
            r1 = f1 - (-h * v2 * v1 - h * (v1 + v2) * v2 + arm.g * (g1 * math.cos(q1) + g2 * c12))
            r2 = f2 - (h * v1 * v1 + arm.g * g2 * c12)
            m11, m12, m22 = p1 + p2 + 2.0 * p3 * c2, p2 + p3 * c2, p2
            det = m11 * m22 - m12 * m12
            expected = (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det
            assert arm.acceleration(*values) == expected
        copy = pickle.loads(pickle.dumps(arm))
        assert copy.acceleration(*values) == expected
        assert np.array_equal(copy.regressor(*[values[:2]] * 4), arm.regressor(*[values[:2]] * 4))


@pytest.mark.parametrize("uniform", [True, False])
def test_float_sampling_across_coefficient_chunks_equals_the_vectorized_form(uniform):
    """``sample_floats_ns`` converts the segment coefficients a chunk at a time: every sample,
    in order, backwards and jumping between chunks (and past both ends), equals
    ``sample_many_ns`` to the bit, for uniform and non-uniform point times."""
    times = np.arange(3000, dtype=np.int64) * 1_000_000
    if not uniform:
        times = times + np.arange(3000, dtype=np.int64) % 7 * 1000
    positions = np.stack([np.sin(times * 1e-9), np.cos(2 * times * 1e-9)], axis=1)
    velocities = np.stack([np.cos(times * 1e-9), -2 * np.sin(2 * times * 1e-9)], axis=1)
    accelerations = np.stack([-np.sin(times * 1e-9), -4 * np.cos(2 * times * 1e-9)], axis=1)
    trajectory = SampledTrajectory(times, positions, velocities, accelerations)
    rng = np.random.default_rng(4)
    query = np.concatenate([np.arange(-1_000_000, 3_002_000_000, 250_000 + 333),
                            np.arange(3_000_000_000, 0, -7_777_777), rng.integers(0, 3_000_000_000, 500),
                            [0, 1_023_999_999, 1_024_000_000, 1_024_000_001, 2_048_000_000, 2_999_000_000]])
    expected = trajectory.sample_many_ns(query)
    for i, t_ns in enumerate(query.tolist()):
        got = trajectory.sample_floats_ns(t_ns)
        for values, array in zip(got, expected, strict=True):
            assert values == array[i].tolist(), t_ns


def test_two_joint_effort_clamp_equals_clamp_effort():
    """The 2-joint clamp (bounds kept per limit array) against ``clamp_effort``: inside, on and
    beyond the limits, NaN, and a limit array replaced at run time."""
    plant = ArmPlant(ARM, NoDisturbance(), effort_limit=[2.0, 3.0])
    nan = float("nan")
    for tau in ([1.0, -1.0], [2.0, -3.0], [2.5, 0.0], [0.0, -3.5], [nan, 0.0], [0.0, nan], [-9.0, 9.0]):
        tau = np.array(tau)
        got, expected = plant.applied_torque(tau), clamp_effort(tau, plant.effort_limit)
        assert np.array_equal(got, expected, equal_nan=True)
        assert (got is tau) == (expected is tau)
    plant.effort_limit = np.array([0.5, 10.0])
    assert plant.applied_torque(np.array([1.0, 5.0])).tolist() == [0.5, 5.0]
    three = ArmPlant(ARM, NoDisturbance(), effort_limit=[1.0, 1.0, 1.0])
    assert three.applied_torque(np.array([2.0, 0.0, -2.0])).tolist() == [1.0, 0.0, -1.0]


def test_sensor_noise_is_seen_by_the_controller_only_and_is_seeded():
    """With σ > 0 the law sees q + σ_q z, q̇ + σ_q̇ z for z of default_rng([seed, k // 1024]) (row
    k % 1024); the log keeps the true state, which the plant integrates. σ = 0 is no noise at all."""
    def run(noise):
        law = make_law("adaptive_pd_known", ARM)
        plant = ArmPlant(ARM, AffineDisturbance(), TRAJECTORY, sensor_noise=noise)
        log = simulate_loop(plant, ControllerStep(law, TRAJECTORY), [0.6, 0.3], [0.0, 0.0], 500_000, 600_000_000,
                            ["j1", "j2"])
        return log, law

    clean, _ = run(None)
    silent, _ = run(SensorNoise(0.0, 0.0, seed=9))
    assert np.array_equal(clean.q, silent.q) and np.array_equal(clean.tau, silent.tau)
    noisy, law = run(SensorNoise(1e-3, 2e-2, seed=9))
    z = np.concatenate([np.random.default_rng([9, 0]).standard_normal((1024, 4)),
                        np.random.default_rng([9, 1]).standard_normal((1024, 4))])[:1200]
    e = noisy.internals[:, [law.labels.index("e/joint1"), law.labels.index("e/joint2")]]
    de = noisy.internals[:, [law.labels.index("de/joint1"), law.labels.index("de/joint2")]]
    assert np.allclose(e, noisy.q + 1e-3 * z[:, :2] - noisy.q_d, rtol=0, atol=1e-15)
    assert np.allclose(de, noisy.qd + 2e-2 * z[:, 2:] - noisy.qd_d, rtol=0, atol=1e-14)
    assert np.array_equal(noisy.q[0], clean.q[0]) and not np.array_equal(noisy.q[1], clean.q[1])
    again, _ = run(SensorNoise(1e-3, 2e-2, seed=9))
    assert np.array_equal(again.q, noisy.q)
    with pytest.raises(ValueError, match=r"sensor_noise\.position_sigma = -1\.0: must be a finite number >= 0"):
        SensorNoise(-1.0, 0.0)


# A short closed loop of every law family (with V, noise, an effort limit), printed as JSON: run
# once compiled and once with NUMBA_DISABLE_JIT=1 (the kernels as the Python they are written in).
JIT_PROBE = """
import json, sys
import numba
from robust_pid_control.core.disturbance import AffineDisturbance
from robust_pid_control.core.laws import make_law
from robust_pid_control.core.model import TwoLinkPlanarArm
from robust_pid_control.core.noise import SensorNoise
from robust_pid_control.core.reference import CosineReference, SampledTrajectory
from robust_pid_control.core.simulation import ArmPlant, ControllerStep, simulate_batch, simulate_loop
arm, nominal = TwoLinkPlanarArm(), TwoLinkPlanarArm(r1=1.1)
trajectory = SampledTrajectory.from_reference(CosineReference(), 0.2, 0.001)
out = {"jit_disabled": bool(numba.config.DISABLE_JIT)}
for name in ("robust_adaptive_pid_unknown", "adaptive_pd_known", "computed_torque"):
    plant = ArmPlant(arm, AffineDisturbance(), trajectory, effort_limit=[300.0, 60.0],
                     sensor_noise=SensorNoise(1e-4, 1e-3, seed=2))
    law = make_law(name, nominal, truth=(arm, 12.0))
    log = simulate_loop(plant, ControllerStep(law, trajectory, [300.0, 60.0]), [0.6, 0.3], [0.0, 0.0],
                        500_000, 100_000_000, ["j1", "j2"])
    run = simulate_batch([make_law(name, model) for model in (nominal, arm)], [plant, plant], trajectory,
                         [[0.6, 0.3]] * 2, [[0.0, 0.0]] * 2, 500_000, 200)
    out[name] = [log.q.tolist(), log.tau.tolist(), log.internals.tolist(), run.q.tolist(), run.tau.tolist()]
json.dump(out, sys.stdout)
"""


def probe_run(disable_jit):
    environment = {key: value for key, value in os.environ.items() if key != "NUMBA_DISABLE_JIT"}
    if disable_jit:
        environment["NUMBA_DISABLE_JIT"] = "1"
    result = subprocess.run([sys.executable, "-c", JIT_PROBE], env=environment, capture_output=True, text=True,
                            check=False, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    # Nothing on stderr: without JIT the kernels' start-up warm-up (dummy arguments) must not run.
    assert not result.stderr.strip(), result.stderr[-3000:]
    return json.loads(result.stdout)


def test_the_kernels_run_the_same_as_plain_python_with_numba_disable_jit():
    """NUMBA_DISABLE_JIT=1 runs the kernels' source as Python (for debugging, coverage, mutation
    tools): a single run and a batch of every law family give the compiled numbers (1e-12)."""
    compiled, python = probe_run(False), probe_run(True)
    assert compiled.pop("jit_disabled") is False and python.pop("jit_disabled") is True
    assert compiled.keys() == python.keys()
    for name in compiled:
        for a, b in zip(compiled[name], python[name], strict=True):
            np.testing.assert_allclose(np.array(b), np.array(a), rtol=1e-12, atol=1e-12, err_msg=name)
        assert np.abs(np.array(compiled[name][1])).max() > 1.0      # the loop did something


class PerStep:
    """A ControllerStep seen through a wrapper: ``simulate_loop`` then runs step by step (as the
    nodes do: ``ControllerStep.command`` and ``ArmPlant.step`` per period) instead of the loop kernel."""

    def __init__(self, step):
        self.step, self.law, self.trajectory = step, step.law, step.trajectory

    def command(self, t_ns, q, qd):
        return self.step.command(t_ns, q, qd)

    @property
    def _reference(self):
        return self.step._reference


LOOP_CASES = [
    ("robust_adaptive_pid_known", AffineDisturbance(), 1, None, None),
    ("robust_adaptive_pid_unknown", AffineDisturbance((0.5, -1.0), 3.0, 2.0), 2, SensorNoise(1e-3, 1e-2, seed=5), None),
    ("adaptive_pd_known", SinusoidalDisturbance((3.0, 2.0), 4.0), 1, SensorNoise(0.0, 5e-3, seed=1), [300.0, 30.0]),
    ("adaptive_pd_unknown", NoDisturbance(), 3, None, [200.0, 40.0]),
    ("pd_gravity", AffineDisturbance(), 1, SensorNoise(1e-3, 0.0, seed=2), [200.0, 40.0]),
    ("computed_torque", SinusoidalDisturbance(), 1, None, None),
]


@pytest.mark.parametrize(("name", "disturbance", "substeps", "noise", "limit"), LOOP_CASES)
def test_the_loop_kernel_equals_the_per_step_path_the_nodes_run(name, disturbance, substeps, noise, limit):
    """``simulate`` runs the whole loop in one kernel; the nodes step it period by period. Over
    1.2 s (two noise blocks) with sensor noise, effort limits, sub-steps and each disturbance kind
    the kernel evaluates: the same q, q̇, τ, internals (V included), references, final state and
    law state, to the bit."""
    trajectory = SampledTrajectory.from_reference(CosineReference(), 1.2, 0.001)
    runs = []
    for wrap in (False, True):
        law = make_law(name, TwoLinkPlanarArm(r1=1.1), truth=(ARM, 12.0))
        plant = ArmPlant(ARM, disturbance, trajectory, substeps, effort_limit=limit, sensor_noise=noise)
        step = ControllerStep(law, trajectory, limit)
        log = simulate_loop(plant, PerStep(step) if wrap else step, [0.6, 0.3], [0.1, 0.0], 500_000,
                            1_200_000_000, ["j1", "j2"])
        runs.append((log, law))
    (kernel, kernel_law), (per_step, per_step_law) = runs
    for field in ("q", "qd", "tau", "internals", "q_d", "qd_d", "qdd_d", "final_q", "final_qd"):
        assert np.array_equal(getattr(kernel, field), getattr(per_step, field)), field
    assert np.array_equal(kernel_law.state, per_step_law.state)
    assert np.array_equal(kernel_law.snapshot(), per_step_law.snapshot())
    assert np.abs(kernel.tau).max() > 1.0


def test_a_diverging_loop_stops_with_the_same_error_in_the_kernel_and_per_step():
    """1 kHz with the paper's gains and no effort limit diverges (NOTES.md): both paths stop at the
    same step with the same line, and the observer saw the same steps."""
    trajectory = SampledTrajectory.from_reference(CosineReference(), 1.0, 0.001)
    results = []
    for wrap in (False, True):
        seen = []
        plant = ArmPlant(ARM, AffineDisturbance(), trajectory)
        step = ControllerStep(make_law("robust_adaptive_pid_known", ARM), trajectory, default_period_ns=1_000_000)
        with pytest.raises(DivergenceError) as raised:
            simulate_loop(plant, PerStep(step) if wrap else step, [0.6, 0.3], [0.0, 0.0], 1_000_000, 1_000_000_000,
                          ["j1", "j2"], on_step=lambda k, *rest, seen=seen: seen.append(k))
        assert seen == list(range(len(seen))) and 10 < len(seen) < 1000
        results.append((str(raised.value), raised.value.t_s, len(seen)))
    assert results[0] == results[1]


# Builds a law and a plant (their start-up warm-up), notes every kernel's compiled signatures,
# then runs closed-loop steps: the paper arm and the UR5 (Pinocchio), with delay prediction.
NO_COMPILE_PROBE = """
import json, numba
import numpy as np
from robust_pid_control.core.config import loop_parameters
from robust_pid_control.core.offline import build_loop, experiment_parameters
loops = [build_loop(loop_parameters(experiment_parameters(law, robot=robot, duration_s=0.01, command_delay=delay)),
                    warn=False) for law, robot, delay in (("robust_adaptive_pid_unknown", None, 0),
                                                        ("adaptive_pd_known", "ur5", 2), ("computed_torque", "ur5", 0))]
def dispatchers():
    import robust_pid_control.core.kernels as package, pkgutil, importlib
    found = {}
    for info in pkgutil.iter_modules(package.__path__):
        module = importlib.import_module(f"robust_pid_control.core.kernels.{info.name}")
        for name, value in vars(module).items():
            if isinstance(value, numba.core.registry.CPUDispatcher):
                found[f"{info.name}.{name}"] = len(value.signatures)
    return found
before = dispatchers()
for plant, controller, arm in loops:
    q, qd = np.array(arm.initial_position, dtype=float), np.array(arm.initial_velocity, dtype=float)
    for k in range(3):
        tau = controller.command(k * arm.period_ns, q, qd)
        q, qd = plant.step(k * arm.period_ns, arm.period_ns, q, qd, plant.applied_torque(tau))
after = dispatchers()
print(json.dumps({name: [before.get(name, 0), count] for name, count in after.items() if count != before.get(name, 0)}))
"""


def test_no_kernel_compiles_after_a_law_and_a_plant_are_built():
    """The nodes' rule: compiled at start-up, never in a control step (a first compilation takes
    seconds). Every kernel a closed-loop step of the paper arm or a URDF arm calls, with delay
    prediction, has its argument types compiled by ``kernels.warm_up``."""
    environment = {key: value for key, value in os.environ.items() if key != "NUMBA_DISABLE_JIT"}
    result = subprocess.run([sys.executable, "-c", NO_COMPILE_PROBE], env=environment, capture_output=True,
                            text=True, check=False, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert json.loads(result.stdout) == {}, "compiled during the steps: " + result.stdout


def test_the_default_kernel_cache_is_one_per_version_of_all_kernel_sources(tmp_path, monkeypatch):
    """numba invalidates a cached kernel when its own file changes, not when a kernel it calls from
    another file does: the loop kernel (loop.py) would run an edited law (law_terms.py) as its old
    machine code. The default cache directory is named for all the kernels' sources together."""
    sources = Path(kernels.__file__).parent
    copy = tmp_path / "kernels"
    copy.mkdir()
    for path in sources.glob("*.py"):
        (copy / path.name).write_bytes(path.read_bytes())
    assert kernels.sources_digest(copy) == kernels.sources_digest(sources)
    law_terms_source = copy / "law_terms.py"
    law_terms_source.write_text(law_terms_source.read_text().replace("x / layer", "x / (2.0 * layer)"))
    assert kernels.sources_digest(copy) != kernels.sources_digest(sources)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert Path(kernels.default_cache_dir()) == tmp_path / "cache" / "robust_pid_control" / "numba" / \
        kernels.sources_digest(sources)
