"""Closed loops on URDF arms: the paper arm's URDF reproduces the built-in run, the Lyapunov value
(12) of the known-bound laws falls on every step on every shipped robot (true plant with its
payload / mass error, the law on the nominal URDF), the shipped configs are inside the robots'
limits and sampling margins, and UR5 / Panda track under a payload their model does not know."""

import numpy as np
import pytest

from robust_pid_control.core import config
from robust_pid_control.core.disturbance import AffineDisturbance
from robust_pid_control.core.laws import LAWS, PAPER_LAWS, GainError, make_law, sampling_warning
from robust_pid_control.core.offline import build_loop, experiment_parameters, run_offline
from robust_pid_control.core.robots import ROBOTS
from robust_pid_control.core.simulation import ArmPlant, ControllerStep, simulate_loop

pytestmark = pytest.mark.core


def _same_run(a, b):
    return max(np.abs(a.q - b.q).max(), np.abs(a.qd - b.qd).max(), np.abs(a.tau - b.tau).max())


@pytest.mark.parametrize("law", ["pd_gravity", "computed_torque"])
def test_paper_urdf_reproduces_the_builtin_run_for_the_model_only_laws(law):
    """simulate --robot two_link_paper vs the built-in closed form: q, q̇ and τ over the paper's
    10 s agree to 1e-9 (the two models differ only in rounding)."""
    builtin = run_offline(experiment_parameters(law, duration_s=10.0), warn=pytest.fail)
    urdf = run_offline(experiment_parameters(law, duration_s=10.0, robot="two_link_paper"), warn=pytest.fail)
    assert urdf.t.size == builtin.t.size == 20000
    assert _same_run(urdf, builtin) <= 1e-9


def test_paper_urdf_adapts_20_barycentric_parameters_and_tracks():
    """The adaptive laws differ from eq. (44) by construction (10 parameters per link, not 3): the
    run still tracks the paper's reference (late RMS error below the 2-link test's bounds)."""
    log = run_offline(experiment_parameters("robust_adaptive_pid_known", duration_s=3.0, robot="two_link_paper"),
                      warn=pytest.fail)
    assert sum(label.startswith("p_hat/") for label in log.labels) == 20
    late = log.t >= 1.0
    rms = np.sqrt(np.mean((log.q - log.q_d)[late] ** 2, axis=0))
    assert np.all(rms < [0.016, 0.04])


def _robot_loop(robot, law, duration_s, rate_hz=None, effort_limit=True, truth=True, controller=None):
    """The robot's shipped experiment (at ``rate_hz``, default its config's 2 kHz; ``controller``:
    parameters to change); the law's Lyapunov truth is the true plant (payload included) and Σb.
    Without ``effort_limit`` no saturation (the proofs assume none)."""
    parameters = experiment_parameters(law, duration_s=duration_s, control_rate_hz=rate_hz, robot=robot)
    parameters["controller"].update(controller or {})
    parameters["arm_sim"]["realtime.spin_wait"] = 0.0       # (real-time mode only; must be < T)
    plant, controller, arm = build_loop(parameters, warn=pytest.fail)
    law_object = controller.law
    if truth:
        law_object = make_law(law, law_object.model, config.law_settings(parameters["controller"]),
                              truth=(plant.model, float(sum(parameters["controller"]["bound"]))),
                              joint_names=arm.joint_names)
    limit = arm.effort_limit if effort_limit else None
    plant = ArmPlant(plant.model, plant.disturbance, plant.trajectory, plant.substeps, limit)
    controller = ControllerStep(law_object, controller.trajectory, limit, arm.period_ns)
    return simulate_loop(plant, controller, np.array(arm.initial_position), np.array(arm.initial_velocity),
                         arm.period_ns, round(duration_s * 1e9), arm.joint_names)


# (12) is a continuous-time result: sampled, the held sgn term of (9) overshoots x = 0 and V can
# rise on single steps. Measured over 1 s, steps where V rises (largest rise / V_k), known-bound PID:
# two_link_paper and ur5 none at 2 kHz; three_link_planar 59 (1.0e-4) at 2 kHz, panda 58 (5.8e-6)
# at 2 kHz; both none at 4 kHz. Each robot runs at its first rate with none.
LYAPUNOV_RATE_HZ = {"two_link_paper": 2000, "ur5": 2000, "three_link_planar": 4000, "panda": 4000}


@pytest.mark.parametrize("robot", list(ROBOTS))
@pytest.mark.parametrize("law", ["robust_adaptive_pid_known", "adaptive_pd_known"])
def test_lyapunov_12_does_not_increase_on_any_step_for_every_shipped_robot(robot, law):
    """V of (12) with the true plant's M and P (payload / mass scale included), over 1 s, no
    saturation: V_{k+1} ≤ V_k on every step, and V falls overall. The disturbance of the configs
    satisfies (C2) with their bound (checked first)."""
    parameters = experiment_parameters(law, robot=robot)
    disturbance = config.disturbance_from(parameters["arm_sim"])
    assert isinstance(disturbance, AffineDisturbance)
    b1, b2, b3, _ = disturbance.bound()
    bound = parameters["controller"]["bound"]
    assert b1 <= bound[0] and b2 <= bound[1] and b3 <= bound[2]
    log = _robot_loop(robot, law, 1.0, LYAPUNOV_RATE_HZ[robot], effort_limit=False)
    V = log.internals[:, log.labels.index("lyapunov")]
    assert np.all(np.diff(V) <= 1e-12 * V[:-1])
    assert V[-1] < 0.5 * V[0]


@pytest.mark.parametrize("robot", list(ROBOTS))
def test_shipped_configs_stay_inside_the_joint_limits_and_sampling_margin(robot):
    parameters = experiment_parameters("robust_adaptive_pid_known", robot=robot)
    _, controller, arm = build_loop(parameters, warn=pytest.fail)
    model, trajectory = controller.law.model, controller.trajectory
    lower, upper = model.position_limits.T
    assert np.all(trajectory.positions > lower) and np.all(trajectory.positions < upper)      # every sample
    assert np.all(np.abs(trajectory.velocities) < model.velocity_limit)
    assert np.all(np.array(arm.initial_position) > lower) and np.all(np.array(arm.initial_position) < upper)
    assert parameters["trajectory"]["joint_names"] == model.joint_names == arm.joint_names
    assert np.all(np.array(arm.effort_limit) <= model.effort_limit)
    for law in LAWS:
        law_parameters = experiment_parameters(law, robot=robot)["controller"]
        built = config.law_from(law_parameters, warn=pytest.fail)
        assert sampling_warning(built, built.model, arm.period_ns * 1e-9) is None, (robot, law)


# Late (t ≥ 1 s) RMS error, worst joint, rad, over 10 s at 2 kHz, under the configs' payloads (UR5:
# 2 kg on tool0, Panda: 1 kg on panda_hand) the nominal model does not know. Measured: UR5 0.0104,
# 0.0114, 0.0069, 0.0084 and Panda 0.0092, 0.0089, 0.0152, 0.0119 (the four paper laws in PAPER_LAWS
# order). Bounds: about 1.5x. After 1 s no joint's torque is at its effort limit (measured: none).
TRACKING_BOUND = {"ur5": (0.016, 0.017, 0.011, 0.013), "panda": (0.014, 0.014, 0.023, 0.018)}


@pytest.mark.parametrize("robot", list(TRACKING_BOUND))
@pytest.mark.parametrize("law", PAPER_LAWS)
def test_ur5_and_panda_track_under_an_unknown_payload(robot, law):
    parameters = experiment_parameters(law, duration_s=10.0, robot=robot)
    assert parameters["arm_sim"]["payload.mass"] > 0
    log = run_offline(parameters, warn=pytest.fail)
    late = log.t >= 1.0
    rms = np.sqrt(np.mean((log.q - log.q_d)[late] ** 2, axis=0))
    assert rms.max() < TRACKING_BOUND[robot][PAPER_LAWS.index(law)]
    limit = np.array(parameters["arm_sim"]["effort_limit"])
    assert np.all(np.abs(log.tau) <= limit + 1e-12)
    assert not np.any(np.abs(log.tau[late]) >= limit)


def test_gains_of_the_wrong_length_name_the_robots_joints():
    parameters = experiment_parameters("pd_gravity", robot="ur5")
    parameters["controller"]["kp"] = [1000.0, 400.0]
    with pytest.raises(GainError, match=r"kp = \[1000.0, 400.0\]: must have 6 entries \(one per joint "
                                        r"\(shoulder_pan_joint, .*wrist_3_joint\)\), got 2"):
        build_loop(parameters)
    parameters["controller"]["kp"] = [1.0, 1.0, 1.0, -1.0, 1.0, 1.0]
    with pytest.raises(GainError, match=r"every entry must be a finite number > 0 \(wrist_1_joint: -1.0\)"):
        build_loop(parameters)
