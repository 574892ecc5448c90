"""The base-parameter option (``parameterization: base``): Ψ_b P_b = Ψ P on every shipped robot,
the number of base parameters is the rank of the stacked regressor (by numpy's SVD, not the QR
the selection uses), a plant with a payload projects onto the same structure, and the laws run,
track and keep (12) non-increasing on the smaller P."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_urdf_loop import _robot_loop

from robust_pid_control.core import config
from robust_pid_control.core.base_parameters import BaseParameterModel, estimate_coordinates, sample_states
from robust_pid_control.core.offline import experiment_parameters, run_offline
from robust_pid_control.core.robots import ROBOTS, load_arm
from robust_pid_control.core.urdf_model import Payload

pytestmark = pytest.mark.core

# Base parameters per shipped robot (of 10 per moving body).
BASE_COUNT = {"two_link_paper": 6, "three_link_planar": 9, "ur5": 36, "panda": 43}


@pytest.mark.parametrize("robot", list(ROBOTS))
def test_the_base_parameters_are_as_many_as_the_rank_of_the_stacked_regressor(robot):
    arm = load_arm(robot)
    base = BaseParameterModel(arm)
    stacked = np.vstack([arm.regressor(*state) for state in sample_states(arm, 150, np.random.default_rng(7))])
    assert base.n_parameters == np.linalg.matrix_rank(stacked) == BASE_COUNT[robot]
    assert len(base.parameter_names) == base.n_parameters
    assert BaseParameterModel(arm).independent.tolist() == base.independent.tolist()     # the same in every process


@pytest.mark.parametrize("robot", list(ROBOTS))
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_base_regressor_times_base_parameters_is_the_full_product(robot, seed):
    """Ψ_b(q, q̇, q̇k, q̈k) P_b = Ψ P = M q̈k + C q̇k + G at random states, for the nominal arm and
    for a plant with a payload projected onto the nominal's structure."""
    arm = load_arm(robot)
    base = BaseParameterModel(arm)
    link = {"two_link_paper": "link2", "three_link_planar": "link3", "ur5": "tool0", "panda": "panda_hand"}[robot]
    plant = load_arm(robot, payload=Payload(link, 1.5, (0.01, 0.02, 0.03)))
    q, qd, qd_k, qdd_k = sample_states(arm, 1, np.random.default_rng(seed))[0]
    psi_b = base.regressor(q, qd, qd_k, qdd_k)
    for model in (arm, plant):
        full = model.regressor(q, qd, qd_k, qdd_k) @ model.parameters()
        dynamics = model.mass_matrix(q) @ qdd_k + model.coriolis_matrix(q, qd) @ qd_k + model.gravity_vector(q)
        assert psi_b @ base.project(model.parameters()) == pytest.approx(full, abs=1e-10 * max(1, abs(full).max()))
        assert full == pytest.approx(dynamics, abs=1e-9 * max(1, abs(dynamics).max()))


def test_the_controller_parameter_chooses_the_model_and_refuses_the_closed_form_arm():
    parameters = experiment_parameters("adaptive_pd_known", robot="ur5")["controller"]
    law = config.law_from({**parameters, "parameterization": "base"})
    assert law.m == 36 and isinstance(law.model, BaseParameterModel)
    assert sum(label.startswith("p_hat/") for label in law.labels) == 36
    assert config.law_from(parameters).m == 60
    with pytest.raises(ValueError, match=r"parameterization = 'base' needs a URDF model .* eq. \(44\)"):
        config.law_from({**config.defaults(config.CONTROLLER), "parameterization": "base"})
    with pytest.raises(ValueError, match=r"parameterization = 'minimal': must be one of barycentric, base"):
        config.law_from({**parameters, "parameterization": "minimal"})
    with pytest.raises(ValueError, match=r"p_hat0 = .*must have 36 entries \(one per parameter\), got 60"):
        config.law_from({**parameters, "parameterization": "base", "p_hat0": [0.0] * 60})


def _ur5_run(law, duration_s, **controller):
    parameters = experiment_parameters(law, duration_s=duration_s, robot="ur5")
    parameters["controller"].update(controller)
    return parameters, run_offline(parameters, warn=pytest.fail)


def _late_rms(log):
    late = log.t >= 1.0
    return np.sqrt(np.mean((log.q - log.q_d)[late] ** 2, axis=0)).max()


@pytest.mark.parametrize("law", ["robust_adaptive_pid_known", "adaptive_pd_unknown"])
def test_the_barycentric_law_is_the_base_law_with_the_gain_T_phi_T_transposed(law):
    """Ψ P̂ = Ψ_b T P̂, so the law on 60 barycentric parameters with Φ = I is the law on the 36 base
    parameters with Φ_b = T Tᵀ: the same closed loop to rounding, and P̂_b = T P̂ throughout."""
    parameters, barycentric = _ur5_run(law, 1.0)
    base = config.nominal_model({**parameters["controller"], "parameterization": "base"})
    T = base.projection()
    assert T @ base.full_model.parameters() == pytest.approx(base.parameters(), rel=1e-12, abs=1e-12)
    _, equivalent = _ur5_run(law, 1.0, parameterization="base", phi=(T @ T.T).ravel().tolist())
    assert np.abs(equivalent.q - barycentric.q).max() < 1e-9
    assert np.abs(equivalent.tau - barycentric.tau).max() < 1e-6
    p_hat = [i for i, label in enumerate(barycentric.labels) if label.startswith("p_hat/")]
    p_hat_b = [i for i, label in enumerate(equivalent.labels) if label.startswith("p_hat/")]
    assert np.abs(equivalent.internals[:, p_hat_b] - barycentric.internals[:, p_hat] @ T.T).max() < 1e-9


@pytest.mark.parametrize("law", ["robust_adaptive_pid_known", "adaptive_pd_unknown"])
def test_ur5_tracks_with_base_parameters_and_its_log_holds_the_true_base_parameters(law):
    """3 s under the config's unknown 2 kg payload with Φ_b = I (a smaller gain than the barycentric
    law's T Tᵀ): the late RMS error within 1.5x the barycentric run's (measured 0.86-1.35x over 10 s,
    docs/results.md), and the log's true P is the plant's projected onto the 36 base parameters."""
    parameters, log = _ur5_run(law, 3.0, parameterization="base")
    _, barycentric = _ur5_run(law, 3.0)
    assert _late_rms(log) < 1.5 * _late_rms(barycentric)
    plant = config.model_from(parameters["arm_sim"], "plant")
    nominal = config.nominal_model(parameters["controller"])
    assert log.parameter_true.shape == (36,)
    assert np.array_equal(log.parameter_true, estimate_coordinates(nominal, plant))
    assert not np.array_equal(log.parameter_true, nominal.parameters())       # the payload moved P_b


def test_lyapunov_12_does_not_increase_with_base_parameters_on_the_ur5():
    """As test_urdf_loop's check for the barycentric P: V of (12) with the true plant (payload)
    projected onto the base parameters, 1 s at 2 kHz without saturation."""
    log = _robot_loop("ur5", "robust_adaptive_pid_known", 1.0, effort_limit=False,
                      controller={"parameterization": "base"})
    assert sum(label.startswith("p_hat/") for label in log.labels) == 36
    V = log.internals[:, log.labels.index("lyapunov")]
    assert np.all(np.diff(V) <= 1e-12 * V[:-1])
    assert V[-1] < 0.5 * V[0]


def test_analyze_compares_a_base_run_with_the_plants_base_parameters():
    """A bag's true P (analysis/run.py, from the configs arm_sim and the controller publish) is in
    the coordinates of the controller's P̂: projected for a base run, the plant's own otherwise."""
    from robust_pid_control.analysis.run import true_parameters

    parameters = experiment_parameters("adaptive_pd_known", robot="ur5")
    arm, controller = parameters["arm_sim"], parameters["controller"]
    plant = config.model_from(arm, "plant")
    assert np.array_equal(true_parameters({"arm_sim": arm, "controller": controller}), plant.parameters())
    base = {**controller, "parameterization": "base"}
    projected = true_parameters({"arm_sim": arm, "controller": base})
    assert np.array_equal(projected, config.nominal_model(base).project(plant.parameters()))


def test_a_run_time_switch_of_parameterization_keeps_the_estimates_torque():
    """The controller node's switch (new.carry_over_from(old)) between barycentric and base on the
    same URDF converts P̂ so that Ψ P̂ is unchanged both ways (T P̂ in, the least-norm T⁺ P̂_b out)."""
    parameters = experiment_parameters("adaptive_pd_known", robot="ur5")["controller"]
    barycentric = config.law_from(parameters)
    base = config.law_from({**parameters, "parameterization": "base"})
    rng = np.random.default_rng(11)
    barycentric.parameter_estimate = rng.uniform(-1, 1, 60)
    base.carry_over_from(barycentric)
    back = config.law_from(parameters)
    back.carry_over_from(base)
    for q, qd, qd_k, qdd_k in sample_states(barycentric.model, 5, rng):
        torque = barycentric.model.regressor(q, qd, qd_k, qdd_k) @ barycentric.parameter_estimate
        assert base.model.regressor(q, qd, qd_k, qdd_k) @ base.parameter_estimate == pytest.approx(torque, abs=1e-9)
        assert back.model.regressor(q, qd, qd_k, qdd_k) @ back.parameter_estimate == pytest.approx(torque, abs=1e-9)
    other = config.law_from(experiment_parameters("adaptive_pd_known", robot="panda")["controller"])
    other.carry_over_from(base)         # another arm: nothing to convert, P̂ stays
    assert not other.parameter_estimate.any()


def test_a_true_model_of_another_arm_is_refused_in_one_line():
    base = BaseParameterModel(load_arm("ur5"))
    with pytest.raises(ValueError, match=r"the true model .* has 7 joints and 70 parameters, the nominal .* 6 and 60"):
        estimate_coordinates(base, load_arm("panda"))
