"""Pinocchio called from compiled code (``core.pinocchio_shim``, ``kernels.pinocchio_loop``):
the shim's ABA, regressor and CRBA are Pinocchio's Python calls to the bit; the compiled loop of
URDF arms is the Python model loop's to the bit (whole runs against the per-step path are
test_model_loop.py's); what it does not run goes to the Python loop; without the shim (turned off,
or a compiler that fails) simulate prints the same numbers."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from robust_pid_control.core import pinocchio_shim
from robust_pid_control.core.batch import LawBatch, model_batch
from robust_pid_control.core.model_loop import run_model_loop
from robust_pid_control.core.offline import build_loop, experiment_parameters
from robust_pid_control.core.plant_batch import DisturbanceBatch, PlantKernel
from robust_pid_control.core.robots import load_arm
from robust_pid_control.core.whole_run import loop_kernel, run_loop


@pytest.fixture(scope="module")
def shim():
    library = pinocchio_shim.library()
    if library is None:
        pytest.skip(f"the Pinocchio shim cannot be built here: {pinocchio_shim.unavailable()}")
    from robust_pid_control.core.kernels import pinocchio_loop
    return pinocchio_loop


@pytest.mark.core
@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_the_shims_aba_regressor_and_crba_are_pinocchios_python_calls_to_the_bit(shim, robot):
    from numba import njit

    aba, regressor, crba = shim.aba, shim.regressor, shim.crba

    @njit
    def calls(handle, q, v, a, acceleration, y, mass):
        aba(handle, q.ctypes.data, v.ctypes.data, a.ctypes.data, acceleration.ctypes.data)
        regressor(handle, q.ctypes.data, v.ctypes.data, a.ctypes.data, y.ctypes.data)
        crba(handle, q.ctypes.data, mass.ctypes.data)

    arm = load_arm(robot)
    handle, n = pinocchio_shim.handle(arm, arm.model), arm.n_joints
    assert pinocchio_shim.handle(arm, arm.model) == handle          # one per arm
    rng = np.random.default_rng(3)
    acceleration, y, mass = np.empty(n), np.empty((n, 10 * n)), np.empty((n, n))
    for _ in range(300):
        q, v, a = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-40, 40, n)
        calls(handle, q, v, a, acceleration, y, mass)
        assert np.array_equal(acceleration, arm.forward_dynamics(q, v, a))
        assert np.array_equal(y, arm.joint_torque_regressor(q, v, a))
        assert np.array_equal(mass, arm.mass_matrix(q))


def _batch(changes, law="robust_adaptive_pid_known", duration_s=0.3, rate_hz=None, robot="ur5"):
    """(LawBatch, PlantKernel, trajectory, q0, q̇0, period, steps, noises, limit) of a scenario each."""
    loops = []
    for arm_sim in changes:
        parameters = experiment_parameters(law, (), duration_s, rate_hz, robot)
        parameters["arm_sim"].update(arm_sim)
        loops.append(build_loop(parameters, warn=lambda message: None))
    plants, controllers, arms = zip(*loops, strict=True)
    laws = [controller.law for controller in controllers]
    for law_object in laws:
        law_object.reset()
    model = model_batch(plant.model for plant in plants)
    kernel = PlantKernel(model, DisturbanceBatch([plant.disturbance for plant in plants], model.n_joints),
                         plants[0].substeps, arms[0].period_ns)
    limits = [plant.effort_limit for plant in plants]
    return (LawBatch(laws), kernel, controllers[0].trajectory, [arm.initial_position for arm in arms],
            [arm.initial_velocity for arm in arms], arms[0].period_ns, round(duration_s * 1e9) // arms[0].period_ns,
            [plant.sensor_noise for plant in plants], None if any(v is None for v in limits) else np.array(limits))


FIELDS = ("q", "qd", "tau", "internals", "q_d", "qd_d", "qdd_d", "final_q", "final_qd", "diverged_step",
          "diverged_kind")


@pytest.mark.core
@pytest.mark.parametrize(("law", "changes", "rate_hz"), [
    # A batch: noise of two seeds, an effort limit, a payload (its own true arm); no disturbance and
    # two RK4 sub-steps; the unknown-bound law with a u of time alone; one that diverges at 50 Hz.
    ("robust_adaptive_pid_known", [{"sensor_noise.position_sigma": 1e-3, "sensor_noise.seed": 1},
                                   {"sensor_noise.position_sigma": 1e-3, "sensor_noise.seed": 2,
                                    "effort_limit": [15.0] * 6, "payload.mass": 1.5}, {}], None),
    ("adaptive_pd_unknown", [{"disturbance.type": "none", "rk4_substeps": 2}], None),
    ("robust_adaptive_pid_unknown", [{"disturbance.type": "sinusoidal", "disturbance.amplitude": [2.0] * 6}], None),
    ("adaptive_pd_known", [{}, {"effort_limit": [1e9] * 6}], 50.0),
])
def test_the_compiled_loop_is_the_python_model_loop_to_the_bit(shim, law, changes, rate_hz):
    arguments = _batch(changes, law, 1.0 if rate_hz else 0.3, rate_hz)
    kernel, _ = loop_kernel(*arguments[:3])
    assert kernel is shim.closed_loop
    compiled = run_loop(*arguments[:8], plant_limit=arguments[8], internals=True)
    python = run_model_loop(*_batch(changes, law, 1.0 if rate_hz else 0.3, rate_hz)[:8],
                            plant_limit=arguments[8], internals=True)
    for field in FIELDS:        # a diverged scenario is carried on: NaN in both
        assert np.array_equal(getattr(compiled, field), getattr(python, field), equal_nan=True), field
    assert compiled.steps_run == python.steps_run
    for name, value in compiled.last.items():
        assert (value is None and python.last[name] is None) or np.array_equal(value, python.last[name], equal_nan=True)
    assert np.nanmax(np.abs(compiled.tau)) > 1.0
    assert (compiled.diverged_step >= 0).tolist() == ([False, True] if rate_hz else [False] * len(changes))


@pytest.mark.core
@pytest.mark.parametrize(("robot", "law", "controller"), [
    ("ur5", "computed_torque", {}),                          # a classic law: M, C, G
    ("ur5", "robust_adaptive_pid_known", {"adaptation": "bregman"}),     # the consistent step
    ("ur5", "robust_adaptive_pid_known", {"parameterization": "base"}),  # Ψ projected on the base parameters
])
def test_what_the_compiled_loop_does_not_run_goes_to_the_python_model_loop(robot, law, controller):
    parameters = experiment_parameters(law, (), 0.05, None, robot)
    parameters["controller"].update(controller)
    plant, step, arm = build_loop(parameters, warn=lambda message: None)
    batch = step.law.batch()
    assert loop_kernel(batch, plant.kernel(arm.period_ns), step.trajectory) is None


def _simulate(environment, robot="ur5"):
    completed = subprocess.run([sys.executable, "-m", "robust_pid_control.cli.simulate", "--robot", robot,
                                "--duration", "0.2", "--json"], capture_output=True, text=True,
                               env={**os.environ, **environment}, timeout=300)
    assert completed.returncode == 0, completed.stderr
    return json.loads(completed.stdout)


def test_without_the_shim_simulate_prints_the_same_numbers(shim, tmp_path):
    """Turned off, or with a compiler that fails (a cache of its own, so that it builds), the
    Python loop runs: the same JSON to the digit; ``unavailable()`` says why, and a failed build
    is remembered (the next process does not compile again)."""
    with_shim = _simulate({})
    assert with_shim == _simulate({"ROBUST_PID_PINOCCHIO_SHIM": "0"})
    assert with_shim == _simulate({"CXX": "false", "XDG_CACHE_HOME": str(tmp_path)})
    reason = subprocess.run([sys.executable, "-c", "from robust_pid_control.core import pinocchio_shim as s; "
                             "print(s.unavailable())"], capture_output=True, text=True, timeout=120,
                            env={**os.environ, "CXX": "false", "XDG_CACHE_HOME": str(tmp_path)}).stdout.strip()
    assert reason.startswith("g++ failed") and "an earlier build" in reason, reason     # not built again
