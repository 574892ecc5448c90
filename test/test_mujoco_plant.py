"""MuJoCo as the plant (core/mujoco_plant.py, issue 23) against what we did not write: Pinocchio's
M, C q̇ + G and G of the same URDF (payload and mass scale included), the package's own RK4 plant in
closed loop, and the physics each joint effect must have (armature on M's diagonal, damping as a
velocity-proportional torque, Coulomb friction holding a joint, limits stopping it)."""

import itertools
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="mujoco is optional (plant.engine: mujoco): pip install mujoco")

from robust_pid_control.core.config import loop_parameters  # noqa: E402
from robust_pid_control.core.model import TwoLinkPlanarArm  # noqa: E402
from robust_pid_control.core.mujoco_plant import JointEffects, MujocoEngine, MujocoError  # noqa: E402
from robust_pid_control.core.offline import build_loop, experiment_parameters, run_offline, summarize  # noqa: E402
from robust_pid_control.core.robots import load_arm  # noqa: E402
from robust_pid_control.core.urdf_model import Payload  # noqa: E402

pytestmark = pytest.mark.core

# Every shipped robot, as its config ships it (UR5 and Panda with their payloads, three_link_planar scaled).
PLANTS = {
    "two_link_paper": {},
    "three_link_planar": {"mass_scale": 1.2},
    "ur5": {"payload": Payload("tool0", 2.0, (0.0, 0.0, 0.05))},
    "panda": {"payload": Payload("panda_hand", 1.0, (0.0, 0.0, 0.1))},
}


def random_states(arm, count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-math.pi, math.pi, arm.n_joints), rng.uniform(-3.0, 3.0, arm.n_joints)


@pytest.mark.parametrize("robot", list(PLANTS))
def test_mujoco_dynamics_equal_pinocchio_at_random_states(robot):
    arm = load_arm(robot, **PLANTS[robot])
    engine = MujocoEngine(arm)
    for q, qd in random_states(arm, 25, seed=len(robot)):
        np.testing.assert_allclose(engine.mass_matrix(q), arm.mass_matrix(q), rtol=0, atol=1e-9)
        np.testing.assert_allclose(engine.bias(q, qd), arm.coriolis_matrix(q, qd) @ qd + arm.gravity_vector(q),
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(engine.gravity(q), arm.gravity_vector(q), rtol=0, atol=1e-9)


def test_the_payload_and_mass_scale_reach_mujoco():
    """Parity above is not parity by accident: MuJoCo's M moves with the payload as Pinocchio's does."""
    bare, loaded = load_arm("ur5"), load_arm("ur5", **PLANTS["ur5"])
    q = np.array([0.3, -0.9, 1.7, -1.3, -1.27, 0.3])
    change = MujocoEngine(loaded).gravity(q) - MujocoEngine(bare).gravity(q)
    assert np.abs(change).max() > 1.0       # 2 kg 0.8 m out: N·m, not round-off
    np.testing.assert_allclose(change, loaded.gravity_vector(q) - bare.gravity_vector(q), atol=1e-9)


def test_armature_adds_to_the_diagonal_of_m():
    arm = load_arm("panda")
    armature = tuple(0.1 * (i + 1) for i in range(arm.n_joints))
    engine = MujocoEngine(arm, JointEffects(armature, (0.0,) * 7, (0.0,) * 7))
    for q, _ in random_states(arm, 5, seed=3):
        np.testing.assert_allclose(engine.mass_matrix(q), arm.mass_matrix(q) + np.diag(armature), atol=1e-9)


def loop(robot, plant, law="pd_gravity", duration=0.5, arm_sim=None, trajectory=None):
    parameters = experiment_parameters(law, [], duration, None, robot, plant=plant)
    parameters["arm_sim"].update(arm_sim or {})
    parameters["trajectory"].update(trajectory or {})
    return run_offline(loop_parameters(parameters), warn=False)


@pytest.mark.parametrize("robot", ["two_link_paper", "ur5"])
def test_without_disturbance_the_mujoco_loop_is_the_rk4_loop(robot):
    """u = 0, effects off: MuJoCo's RK4 at the control period is the package's RK4 on the same
    dynamics — the runs agree to round-off (measured 3e-14 / 2e-12 rad over 2 s)."""
    effects_off = {"disturbance.type": "none", "mujoco.armature": [], "mujoco.damping": [], "mujoco.frictionloss": []}
    model, mujoco_run = (loop(robot, plant, arm_sim=effects_off) for plant in ("model", "mujoco"))
    assert np.abs(model.q - model.q_d).max() > 0.1          # a real transient, not a resting arm
    assert np.abs(mujoco_run.q - model.q).max() < 1e-9
    assert np.abs(mujoco_run.qd - model.qd).max() < 1e-7


def test_with_the_papers_disturbance_the_difference_is_its_sampling_first_order_in_the_step():
    """MuJoCo holds u(t, e, ė) over each of its steps (sampled at the start, as τ); the model plant
    evaluates it at every RK4 stage. That is the whole difference: it halves when the step halves."""
    differences = []
    for substeps in (1, 2, 4):
        runs = [loop("two_link_paper", plant, arm_sim={"rk4_substeps": substeps}) for plant in ("model", "mujoco")]
        differences.append(np.abs(runs[0].q - runs[1].q).max())
    assert 1e-7 < differences[0] < 1e-3, differences
    for coarse, fine in itertools.pairwise(differences):
        assert 0.4 < fine / coarse < 0.6, differences


def test_mujoco_damping_is_the_viscous_torque_the_model_plant_gets_as_a_disturbance():
    """damping d on the MuJoCo plant = the model plant with u = d ė against a zero reference
    (ė = q̇): both evaluate it at every RK4 stage, so the runs agree to round-off."""
    damping, rest = 3.0, {"cosine.amplitude": [0.0, 0.0], "cosine.offset": [0.0, 0.0]}
    model = loop("two_link_paper", "model", trajectory=rest, arm_sim={
        "disturbance.type": "affine", "disturbance.constant": [0.0, 0.0], "disturbance.error_gain": 0.0,
        "disturbance.velocity_error_gain": damping})
    damped = loop("two_link_paper", "mujoco", trajectory=rest, arm_sim={
        "disturbance.type": "none", "mujoco.damping": [damping, damping]})
    undamped = loop("two_link_paper", "mujoco", trajectory=rest, arm_sim={"disturbance.type": "none"})
    assert np.abs(undamped.q - damped.q).max() > 1e-3      # the damping acts
    assert np.abs(damped.q - model.q).max() < 1e-9


def hold_still(engine, q, extra, steps=200, period_ns=500_000):
    """|q − q(0)| after ``steps`` periods at rest with τ = G(q) + ``extra``."""
    tau = engine.gravity(q) + extra
    state = (q.copy(), np.zeros_like(q))
    for k in range(steps):
        state = engine.step(k * period_ns, period_ns, *state, tau, None)
    return np.abs(state[0] - q).max()


def test_coulomb_friction_holds_a_joint_below_its_level_and_not_above():
    arm = load_arm("two_link_paper")
    friction = (2.0, 2.0)
    engine = MujocoEngine(arm, JointEffects((0.0, 0.0), (0.0, 0.0), friction))
    free = MujocoEngine(arm)
    q = np.array([0.6, 0.3])
    push = np.array([0.0, 1.0])       # half the friction level on joint 2
    assert hold_still(free, q, push) > 1e-2
    # MuJoCo's dry friction is a soft constraint (solref 0.02 s): it creeps, 2 % of the free motion here.
    assert hold_still(engine, q, push) < 0.05 * hold_still(free, q, push)
    assert hold_still(engine, q, 3.0 * push) > 1e-2                          # 1.5 × the level: it slides


def test_joint_limits_stop_the_joint_only_when_asked():
    arm = load_arm("panda")
    n, zero = arm.n_joints, (0.0,) * arm.n_joints
    upper = arm.position_limits[3][1]          # joint 4: [−3.07, −0.07] rad
    q = np.array([0.0, 0.0, 0.0, upper - 0.05, 0.0, 1.5, 0.0])
    push = np.zeros(n)
    push[3] = 20.0
    limited = MujocoEngine(arm, JointEffects(zero, zero, zero, joint_limits=True))
    free = MujocoEngine(arm, JointEffects(zero, zero, zero, joint_limits=False))
    for engine, passes in ((free, True), (limited, False)):
        tau, state = engine.gravity(q) + push, (q.copy(), np.zeros(n))
        for k in range(400):
            state = engine.step(k * 500_000, 500_000, *state, tau, None)
        assert (state[0][3] > upper + 0.02) == passes, state[0][3]


def arm_sim_parameters(**values):
    parameters = experiment_parameters("pd_gravity", [], 0.5, None, "ur5", plant="mujoco")
    parameters["arm_sim"].update(values)
    return parameters


@pytest.mark.parametrize(("values", "message"), [
    ({"mujoco.damping": [1.0, -0.5, 0.0, 0.0, 0.0, 0.0]},
     "mujoco.damping = -0.5 for joint shoulder_lift_joint of ur5: must be a finite number >= 0"),
    ({"mujoco.frictionloss": [0.0, 0.0, 0.0, 30.0, 0.0, 0.0]},
     "mujoco.frictionloss = 30.0 for joint wrist_1_joint of ur5: must be below its effort_limit 28.0 N·m"),
    ({"mujoco.armature": [0.1, 0.1]}, "mujoco.armature = [0.1, 0.1]: must have 6 entries"),
    ({"mujoco.integrator": "verlet"}, "mujoco.integrator = 'verlet': must be one of rk4, implicitfast, euler"),
])
def test_bad_joint_effects_are_one_line_naming_robot_joint_and_value(values, message):
    with pytest.raises(ValueError, match="^arm_sim: " + re.escape(message)):
        loop_parameters(arm_sim_parameters(**values))


def test_the_closed_form_arm_on_mujoco_is_eqs_40_41_with_the_plant_parameters():
    """robot '': MuJoCo compiles the paper arm's URDF with plant.r1..m2 and g — the closed form's
    M, C q̇ + G (eqs. 40–41, TwoLinkPlanarArm) for other values than the URDF's too."""
    values = {"plant.r1": 1.2, "plant.r2": 0.6, "plant.m1": 0.9, "plant.m2": 1.4, "plant.g": 9.0}
    parameters = experiment_parameters("pd_gravity", [], 0.5, None, None, plant="mujoco")
    parameters["arm_sim"].update(values)
    plant, _, _ = build_loop(loop_parameters(parameters), warn=False)
    closed_form = TwoLinkPlanarArm(**{name.split(".")[1]: value for name, value in values.items()})
    for q, qd in random_states(closed_form, 25, seed=7):
        np.testing.assert_allclose(plant.engine.mass_matrix(q), closed_form.mass_matrix(q), atol=1e-9)
        np.testing.assert_allclose(plant.engine.bias(q, qd), closed_form.coriolis_matrix(q, qd) @ qd
                                   + closed_form.gravity_vector(q), atol=1e-9)


def test_a_urdf_mujoco_cannot_compile_is_one_line_naming_it():
    arm = load_arm("two_link_paper")
    xml = arm._arguments[0].replace('<mass value="0.5"/>', '<mass value="0"/>', 1)
    from robust_pid_control.core.urdf_model import UrdfArm
    broken = UrdfArm.__new__(UrdfArm)
    broken._arguments, broken.joint_names = (xml, "broken.urdf", {}, None, 1.0), arm.joint_names
    with pytest.raises(MujocoError, match=r"^MuJoCo cannot compile the URDF from broken\.urdf: .*mass"):
        MujocoEngine(broken)


def test_without_mujoco_plant_mujoco_is_one_line_and_the_model_plant_runs(tmp_path):
    shim = tmp_path / "mujoco"
    shim.mkdir()
    (shim / "__init__.py").write_text("raise ModuleNotFoundError(\"No module named 'mujoco'\", name='mujoco')\n")
    # The test's environment otherwise: its numba cache too (without it each child compiles, ~20 s).
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")]))}
    simulate = [sys.executable, "-m", "robust_pid_control.cli.simulate", "--duration", "0.05", "--json"]
    refused = subprocess.run([*simulate, "--plant", "mujoco"], capture_output=True, text=True, env=env, timeout=120)
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs the Python package mujoco" in lines[0] and "pip install mujoco" in lines[0]
    ran = subprocess.run(simulate, capture_output=True, text=True, env=env, timeout=120)
    assert ran.returncode == 0, ran.stderr


def test_the_sweep_factor_plant_runs_mujoco_scenarios_as_simulate_plant_mujoco():
    """factor plant: a MuJoCo scenario (no batched form) runs one by one, its row = run_offline's."""
    from robust_pid_control.sweep.runner import run_chunk
    from robust_pid_control.sweep.scenarios import scenario, scenario_parameters
    from robust_pid_control.sweep.spec import normalize

    spec = normalize({"laws": ["adaptive_pd_known"], "duration": 0.3, "samples": 1,
                      "factors": {"plant": {"values": ["model", "mujoco"]}}})
    rows = run_chunk(spec, range(2), engine="auto")
    metric = "rms_error/joint1"
    assert rows["plant"] == ["model", "mujoco"]
    expected = [summarize(run_offline(loop_parameters(scenario_parameters(spec, scenario(spec, i))), warn=False))
                for i in range(2)]
    assert [row["metrics"]["rms_error"][0] for row in expected] == rows[metric]
    assert rows[metric][0] != rows[metric][1]      # the two plants differ (u is held on MuJoCo)
