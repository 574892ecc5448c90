"""Command delay and its compensation by prediction (issue 20, core/delay.py): the paper's
gains at 2 kHz with D periods between a state and the application of its command."""

import warnings

import numpy as np
import pytest

from robust_pid_control.core.delay import MAX_DELAY_PERIODS, DelayCompensator
from robust_pid_control.core.disturbance import NoDisturbance
from robust_pid_control.core.laws import make_law
from robust_pid_control.core.model import TwoLinkPlanarArm
from robust_pid_control.core.offline import build_loop, experiment_parameters, run_offline
from robust_pid_control.core.reference import CosineReference, SampledTrajectory
from robust_pid_control.core.simulation import ArmPlant, CommandPipeline, ControllerStep, DivergenceError, simulate_loop

pytestmark = pytest.mark.core

PAPER_LAWS = ("robust_adaptive_pid_known", "robust_adaptive_pid_unknown", "adaptive_pd_known", "adaptive_pd_unknown")
DURATION_S = 3.0


def late_rms(delay, law, compensation="predict", duration_s=DURATION_S):
    """RMS tracking error per joint after 1 s (rad) of the paper's experiment with ``delay``."""
    parameters = experiment_parameters(law, duration_s=duration_s, command_delay=delay,
                                       delay_compensation=compensation)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_offline(parameters)
    error = (log.q - log.q_d)[log.t >= 1.0]
    return np.sqrt((error ** 2).mean(axis=0))


@pytest.mark.parametrize("law", PAPER_LAWS)
def test_with_prediction_every_paper_law_tracks_as_without_delay(law):
    # Measured (3 s): within 0.1 % (D = 1, 2) and 0.4 % (D = 6) of D = 0 for every law and joint.
    undelayed = late_rms(0, law)
    for delay, tolerance in ((1, 0.10), (2, 0.10), (6, 0.25)):
        ratio = late_rms(delay, law) / undelayed
        assert np.all(np.abs(ratio - 1) <= tolerance), (delay, ratio)


@pytest.mark.parametrize("law", PAPER_LAWS)
def test_without_compensation_one_period_of_delay_loses_the_arm_and_the_run_says_so(law):
    with pytest.raises(DivergenceError, match="safety envelope broken"):
        late_rms(1, law, "none")


def test_the_prediction_is_the_plants_future_when_the_model_is_the_plant():
    """No disturbance, nominal model = plant: the state predicted for t + D·T over the commands
    in flight is the state the plant reaches there, to rounding."""
    model = TwoLinkPlanarArm()
    trajectory = SampledTrajectory.from_reference(CosineReference([1.0, 1.0], [np.pi, np.pi]), 1.0, 0.001)
    period_ns, delay = 500_000, 3
    plant = ArmPlant(model, NoDisturbance(), trajectory, command_delay_periods=delay)
    compensator = DelayCompensator(ControllerStep(make_law("adaptive_pd_known", model), trajectory, None, period_ns),
                                   delay, "predict", period_ns)
    predictions = {}
    original = compensator.predict

    def recording_predict(t_ns, q, qd):
        predicted = original(t_ns, q, qd)
        predictions[t_ns + delay * period_ns] = predicted
        return predicted
    compensator.predict = recording_predict
    log = simulate_loop(plant, compensator, np.array([0.6, 0.3]), np.zeros(2), period_ns, 200 * period_ns,
                        ["joint1", "joint2"])
    checked = 0
    for k, t_ns in enumerate(log.t_ns.tolist()):
        if t_ns in predictions:
            np.testing.assert_allclose(predictions[t_ns][0], log.q[k], atol=1e-12)
            np.testing.assert_allclose(predictions[t_ns][1], log.qd[k], atol=1e-10)
            checked += 1
    assert checked == 200 - delay


def test_the_last_prediction_error_corrects_the_next_prediction():
    model = TwoLinkPlanarArm()
    trajectory = SampledTrajectory.from_reference(CosineReference([1.0, 1.0], [np.pi, np.pi]), 1.0, 0.001)
    compensator = DelayCompensator(ControllerStep(make_law("pd_gravity", model), trajectory, None, 500_000), 1)
    q0, qd0 = np.array([0.6, 0.3]), np.zeros(2)
    first_q, _ = compensator.predict(0, q0, qd0)           # for t = T; no correction yet
    measured = first_q + np.array([0.01, -0.02])
    second_q, _ = compensator.predict(500_000, measured, qd0)
    uncorrected = DelayCompensator(ControllerStep(make_law("pd_gravity", model), trajectory, None, 500_000), 1)
    plain_q, _ = uncorrected.predict(500_000, measured, qd0)
    np.testing.assert_allclose(second_q - plain_q, [0.01, -0.02], atol=1e-15)


def test_the_torque_the_plant_reports_replaces_the_oldest_command_in_flight():
    model = TwoLinkPlanarArm()
    trajectory = SampledTrajectory.from_reference(CosineReference([1.0, 1.0], [np.pi, np.pi]), 1.0, 0.001)
    compensator = DelayCompensator(ControllerStep(make_law("pd_gravity", model), trajectory, None, 500_000), 3)
    compensator.observe_applied([5.0, -5.0])            # joining a running pipeline: the plant holds this
    assert [list(t) for t in compensator.pending] == [[5.0, -5.0]] * 3
    tau = compensator.command(0, np.array([0.6, 0.3]), np.zeros(2))
    compensator.observe_applied([1.0, 2.0])
    assert [list(t) for t in compensator.pending] == [[1.0, 2.0], [5.0, -5.0], list(tau)]


def test_the_plants_pipeline_applies_each_answer_d_ticks_late_and_zero_before():
    pipeline = CommandPipeline(2, 2)
    applied = []
    for k in range(5):
        applied.append(list(pipeline.due()))
        pipeline.push(np.array([k, k], dtype=float))
    assert applied == [[0, 0], [0, 0], [0, 0], [1, 1], [2, 2]]


@pytest.mark.parametrize("value", [-1, 1.5, MAX_DELAY_PERIODS + 1, "2", True])
@pytest.mark.parametrize("node", ["arm_sim", "controller"])
def test_a_bad_delay_names_the_parameter_and_the_valid_range(node, value):
    parameters = experiment_parameters("adaptive_pd_known", duration_s=0.01)
    parameters[node]["command_delay_periods"] = value
    rule = rf"^command_delay_periods = .*: must be an integer from 0 to {MAX_DELAY_PERIODS}"
    with pytest.raises(ValueError, match=rule):
        build_loop(parameters, warn=False)


def test_a_misspelled_compensation_is_refused_with_the_choices():
    parameters = experiment_parameters("adaptive_pd_known", duration_s=0.01, command_delay=1,
                                       delay_compensation="predcit")
    with pytest.raises(ValueError, match="delay_compensation = 'predcit': must be one of predict, none"):
        build_loop(parameters, warn=False)


def test_the_sampling_check_judges_the_loop_the_law_sees():
    warned = {}
    for compensation in ("predict", "none"):
        parameters = experiment_parameters("adaptive_pd_known", duration_s=0.01, command_delay=1,
                                           delay_compensation=compensation)
        warned[compensation] = []
        build_loop(parameters, warn=warned[compensation].append)
    assert warned["predict"] == []
    assert any("predicted to diverge" in message for message in warned["none"])
