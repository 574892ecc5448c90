"""The closed loop of URDF arms over a whole run (``core.model_loop``, what ``simulate`` runs)
against the per-step path the nodes run (``ControllerStep.command`` and ``ArmPlant.step`` each
period): the same numbers to the bit, and the same failure at the same step."""

import numpy as np
import pytest
from test_simulation import PerStep

from robust_pid_control.core.offline import _envelope_check, build_loop, experiment_parameters
from robust_pid_control.core.simulation import DivergenceError, simulate_batch, simulate_loop

pytestmark = pytest.mark.core

FIELDS = ("q", "qd", "tau", "internals", "q_d", "qd_d", "qdd_d", "final_q", "final_qd")


def _loop(robot, law, duration_s, rate_hz=None, arm_sim=None, controller=None, files=()):
    parameters = experiment_parameters(law, files, duration_s, rate_hz, robot)
    parameters["arm_sim"].update(arm_sim or {})
    parameters["controller"].update(controller or {})
    return build_loop(parameters, warn=lambda message: None)


def _both(robot, law, duration_s, envelope=False, **changes):
    """(whole-run result, per-step result): a SimulationLog or the DivergenceError's (line, t),
    with the steps the observer saw (``envelope``: it checks arm_sim's safety envelope, as
    ``run_offline``'s), and each law's final state."""
    results = []
    for wrap in (False, True):
        plant, controller, arm = _loop(robot, law, duration_s, **changes)
        seen = []
        check = _envelope_check(arm.envelope, controller.trajectory, arm.period_ns) if envelope else None

        def observe(k, *rest, seen=seen, check=check):
            seen.append(k)
            if check is not None:
                check(k, *rest)

        if check is not None:
            observe.quiet = check.quiet
        try:
            outcome = simulate_loop(plant, PerStep(controller) if wrap else controller,
                                    np.array(arm.initial_position), np.array(arm.initial_velocity), arm.period_ns,
                                    round(duration_s * 1e9), arm.joint_names, on_step=observe)
        except DivergenceError as error:
            outcome = (str(error), error.t_s)
        results.append((outcome, seen, controller.law.state.copy()))
    return results


NOISE = {"sensor_noise.position_sigma": 1e-3, "sensor_noise.velocity_sigma": 1e-2, "sensor_noise.seed": 4}
CASES = [
    # robot, law, duration, what changes: noise over two of its blocks, saturation at both limits and
    # sub-steps; each disturbance kind (affine in the errors, of time alone, none); every law family.
    ("ur5", "robust_adaptive_pid_known", 1.1, {"arm_sim": {**NOISE, "effort_limit": [9.0] * 6, "rk4_substeps": 2},
                                               "controller": {"effort_limit": [11.0] * 6}}),
    ("ur5", "robust_adaptive_pid_unknown", 0.3, {"arm_sim": {"disturbance.type": "sinusoidal",
                                                             "disturbance.amplitude": [1.0] * 6}}),
    ("ur5", "adaptive_pd_known", 0.3, {"arm_sim": {"disturbance.type": "random", "disturbance.amplitude": [1.0] * 6}}),
    ("ur5", "computed_torque", 0.3, {"arm_sim": {"disturbance.type": "none"}}),
    ("three_link_planar", "pd_gravity", 0.3, {"arm_sim": NOISE}),
    ("ur5", "robust_adaptive_pid_unknown", 0.2, {"controller": {"adaptation": "bregman"}}),
    ("two_link_paper", "adaptive_pd_unknown", 0.3, {}),
    ("panda", "robust_adaptive_pid_known", 0.1, {"controller": {"adaptation": "projected"}}),
]


@pytest.mark.parametrize(("robot", "law", "duration_s", "changes"), CASES)
def test_the_whole_run_loop_equals_the_per_step_path_the_nodes_run(robot, law, duration_s, changes):
    (whole, whole_seen, whole_state), (per_step, per_step_seen, per_step_state) = _both(robot, law, duration_s,
                                                                                          **changes)
    for field in FIELDS:
        assert np.array_equal(getattr(whole, field), getattr(per_step, field)), field
    assert whole_seen == per_step_seen == list(range(len(whole.t_ns)))
    assert np.array_equal(whole_state, per_step_state)
    assert np.abs(whole.tau).max() > 1.0


@pytest.mark.parametrize(("rate_hz", "envelope", "line"), [
    (50.0, False, "the arm's state diverged at t = "),
    (100.0, True, "safety envelope broken at sim time "),
])
def test_a_failing_urdf_run_stops_with_the_same_line_at_the_same_step(rate_hz, envelope, line):
    """At 50 Hz without effort limits the UR5's state diverges; at 100 Hz with them its torque
    stays at the limit until arm_sim's safety envelope stops the run. Both paths stop at the same
    step with the same line, their observers having seen the same steps. (After an envelope stop
    the whole-run law has run on: its observer replays a computed run, as the paper arm's kernel.)"""
    limits = {} if envelope else {"arm_sim": {"effort_limit": [1e9] * 6}, "controller": {"effort_limit": [1e9] * 6}}
    (whole, whole_seen, whole_state), (per_step, per_step_seen, per_step_state) = _both(
        "ur5", "robust_adaptive_pid_known", 3.0, envelope, rate_hz=rate_hz, **limits)
    assert isinstance(whole, tuple) and whole[0].startswith(line), whole
    assert whole == per_step
    assert whole_seen == per_step_seen == list(range(len(whole_seen))) and 0 < len(whole_seen) < 300
    assert envelope or np.array_equal(whole_state, per_step_state)


def test_a_urdf_batch_gives_each_scenarios_single_run_and_marks_the_one_that_diverges():
    """``simulate_batch`` of UR5 scenarios (the sweep's batches) runs them together through the
    model loop: each scenario's q, q̇, τ and final P̂ are its single run's to the bit (sensor noise
    of its own seed, its own effort limit and payload); the one whose effort limits are lifted at 50 Hz
    diverges, is marked at the time its single run's DivergenceError names, and the others are
    unaffected."""
    noise = {"sensor_noise.position_sigma": 1e-3}
    changes = [({**noise, "sensor_noise.seed": 1}, {}),
               ({**noise, "sensor_noise.seed": 2, "effort_limit": [20.0] * 6, "payload.mass": 1.0},
                {"effort_limit": [20.0] * 6}),
               ({"effort_limit": [1e9] * 6}, {"effort_limit": [1e9] * 6})]

    def loops():
        return [_loop("ur5", "robust_adaptive_pid_known", 1.0, 50.0, arm_sim=arm_sim, controller=controller)
                for arm_sim, controller in changes]


    singles = []
    for plant, controller, arm in loops():
        try:
            singles.append(simulate_loop(plant, controller, np.array(arm.initial_position),
                                         np.array(arm.initial_velocity), arm.period_ns, 10**9, arm.joint_names))
        except DivergenceError as error:
            singles.append(error.t_s)
    assert isinstance(singles[2], float) and not isinstance(singles[0], float)
    plants, controllers, arms = zip(*loops(), strict=True)
    run = simulate_batch([controller.law for controller in controllers], plants, controllers[0].trajectory,
                         [arm.initial_position for arm in arms], [arm.initial_velocity for arm in arms],
                         arms[0].period_ns, 50)
    for i in (0, 1):
        for field in ("q", "qd", "tau"):
            assert np.array_equal(getattr(run, field)[:, i], getattr(singles[i], field)), (i, field)
        assert np.isnan(run.diverged_at_s[i])
        assert np.array_equal(run.last["parameter_estimate"][i], singles[i].internals[-1, 30:90])
    assert run.diverged_at_s[2] == singles[2]
    assert not np.array_equal(run.tau[:, 0], run.tau[:, 1])      # the limits and the noise made a difference
