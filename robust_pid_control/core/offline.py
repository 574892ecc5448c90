"""The offline closed loop wired from node parameters: what a lockstep ROS run of arm_sim +
trajectory + controller computes, without ROS."""

import warnings
from pathlib import Path

import numpy as np

from robust_pid_control.core import config
from robust_pid_control.core.delay import DelayCompensator
from robust_pid_control.core.laws import delay_advice, sampling_warning
from robust_pid_control.core.metrics import DEFAULT_TRANSIENT_S, run_summary
from robust_pid_control.core.robots import is_shipped, looks_like_path, robot_config_files
from robust_pid_control.core.simulation import ArmPlant, ControllerStep, DivergenceError, simulate_loop


def experiment_parameters(law=None, files=(), duration_s=None, control_rate_hz=None, robot=None,
                          command_delay=None, delay_compensation=None, plant=None):
    """{node: parameters} for arm_sim, controller and trajectory: defaults, then ``files``,
    then the explicit options (law, duration — applied to the sim and the reference —, rate).

    ``robot``: a shipped robot's name puts its config/robots/<name>/ files (sim.yaml and the
    law's) before ``files``; a URDF file path sets arm_sim's and the controller's ``robot``
    (the gains then come from ``files``). ``command_delay``: arm_sim's and the controller's
    ``command_delay_periods`` (one D for both); ``delay_compensation`` the controller's; ``plant``
    arm_sim's ``plant.engine`` (model or mujoco)."""
    overrides = {}
    if robot and is_shipped(robot):
        files = [*robot_config_files(robot, law or config.defaults(config.CONTROLLER)["law"]), *files]
    elif robot:     # a path as given on the command line, or a name config.urdf_arm will refuse
        overrides = {"robot": str(Path(robot).resolve()) if looks_like_path(robot) else robot}
    parameters = {node: config.node_parameters(node, files, overrides if node != "trajectory" else None)
                  for node in config.NODE_PARAMETERS}
    if law is not None:
        parameters["controller"]["law"] = law
    if command_delay is not None:
        for node in ("arm_sim", "controller"):
            parameters[node]["command_delay_periods"] = command_delay
    if delay_compensation is not None:
        parameters["controller"]["delay_compensation"] = delay_compensation
    if plant is not None:
        parameters["arm_sim"]["plant.engine"] = plant
    if duration_s is not None:
        parameters["arm_sim"]["duration"] = float(duration_s)
        parameters["trajectory"]["duration"] = float(duration_s)
    if control_rate_hz is not None:
        if not control_rate_hz > 0:
            raise ValueError(f"control rate = {control_rate_hz!r}: must be > 0 Hz")
        # Sample times are whole nanoseconds: 1.5 kHz runs at a period of 666,667 ns.
        period_s = round(1e9 / float(control_rate_hz)) / 1e9
        for node in ("arm_sim", "controller"):
            parameters[node]["control_period"] = period_s
        # arm_sim's real-time busy wait must be shorter than the period (offline it never waits).
        arm = parameters["arm_sim"]
        arm["realtime.spin_wait"] = min(float(arm["realtime.spin_wait"]), period_s / 2)
    return parameters


def build_loop(parameters, warn=None, trajectory=None):
    """(plant, controller step, arm setup) from {node: parameters}; ValueError on bad values.
    ``trajectory``: the reference already built from ``parameters["trajectory"]`` (a sweep shares
    one); without ``warn`` the sampling-margin check is also skipped when ``warn`` is False.

    Command delay (issue 20): the plant applies each answer arm_sim's ``command_delay_periods``
    periods late, plus one with the controller's ``command_type`` float64_multi_array (ros2_control's
    JointGroupEffortController applies a command at its next update); the controller compensates its
    own ``command_delay_periods`` (+ the same one) with a ``DelayCompensator``. The sampling check
    judges the loop the law sees: undelayed when it predicts, delayed when it does not."""
    check_sampling = warn is not False
    warn = warn or (lambda message: warnings.warn(message, stacklevel=2))
    arm = config.arm_setup(parameters["arm_sim"])
    trajectory = trajectory or config.trajectory_from(parameters["trajectory"])
    controller_parameters = parameters["controller"]
    period_ns, effort_limit, _ = config.controller_checks(controller_parameters)
    delay, compensation = config.controller_delay(controller_parameters)
    law = config.law_from(controller_parameters, warn=warn)
    if check_sampling:
        for message in delay_warnings(law, period_ns, delay, compensation):
            warn(message)
    plant = ArmPlant(arm.model, arm.disturbance, trajectory, arm.substeps, arm.effort_limit,
                     sensor_noise=arm.sensor_noise, command_delay_periods=arm.command_delay_periods
                     + config.command_delay_periods(controller_parameters), engine=arm.engine)
    controller = ControllerStep(law, trajectory, effort_limit, period_ns)
    if delay:
        controller = DelayCompensator(controller, delay, compensation, period_ns)
    return plant, controller, arm


def delay_warnings(law, period_ns, delay, compensation):
    """The sampling check and the delay advice for the loop the law sees: a predicting controller's
    law acts as if undelayed; without prediction it meets the whole delay."""
    seen = 0 if compensation == "predict" else delay
    messages = (sampling_warning(law, law.model, period_ns * 1e-9, seen), delay_advice(law, seen))
    return [message for message in messages if message]


def run_offline(parameters, warn=None, check_envelope=True):
    """Simulate the configured experiment; returns a ``SimulationLog``.

    Runs for arm_sim's ``duration`` (or the reference's when that is 0). arm_sim's safety envelope
    is checked on every state as the node checks it: a broken one is a ``DivergenceError`` (a run
    that lost control — a saturated, chattering arm — never reads as a result). A sweep keeps such
    runs as rows (``check_envelope=False``; sweep/rows.py finds the breach in the log)."""
    plant, controller, arm = build_loop(parameters, warn)
    duration_ns = arm.duration_ns or controller.trajectory.duration_ns
    return simulate_loop(plant, controller, np.array(arm.initial_position), np.array(arm.initial_velocity),
                         arm.period_ns, duration_ns, arm.joint_names,
                         on_step=_envelope_check(arm.envelope, controller.trajectory, arm.period_ns)
                         if check_envelope else None)


def _envelope_check(envelope, trajectory, period_ns):
    """``on_step`` checking state k (k >= 1) with the torque applied over [t_{k−1}, t_k], as arm_sim."""
    if not (envelope.max_tracking_error or envelope.max_velocity or envelope.max_saturated_ns):
        return None
    previous = []

    def check(k, t_ns, q, qd, tau, _snapshot):
        if previous:
            q_d = trajectory.sample_floats_ns(t_ns)[0] if envelope.max_tracking_error else None
            broken = envelope.check(t_ns, period_ns, q.tolist(), qd.tolist(), previous[0], q_d)
            if broken:
                raise DivergenceError(broken, t_ns * 1e-9)
        previous[:] = [tau.tolist()]

    def quiet(q, qd, tau, q_d):
        """True when no state of a whole run (arrays (N, n)) breaks the envelope, so that every
        ``check`` would return None (NaN breaks it): simulate_loop then skips the calls."""
        return envelope.first_breach(period_ns, q, qd, q_d, tau) is None

    check.quiet = quiet
    return check


def final_estimates(labels, internals_last):
    """{label: value} of b̂ and ε at the end of the run, for the laws that have them."""
    return {label: float(value) for label, value in zip(labels, internals_last, strict=True)
            if label in ("b_hat", "epsilon")}


def summarize(log, transient_s=DEFAULT_TRANSIENT_S):
    """The ``simulate --json`` object for a log (errors from q and the sampled reference)."""
    labels = log.labels
    p_hat = [i for i, label in enumerate(labels) if label.startswith("p_hat/")]
    last = log.internals[-1]
    return summary_of(log.law, log.joint_names, log.t, log.q - log.q_d, log.qd - log.qd_d, log.tau,
                      last[p_hat] if p_hat else None, final_estimates(labels, last), log.parameter_true,
                      transient_s)


def summary_of(law, joint_names, t, error, velocity_error, tau, p_hat_last, estimates, parameter_true,
               transient_s=DEFAULT_TRANSIENT_S):
    """``summarize`` from the arrays (what a batch of runs has instead of logs): t (N,) s, e, ė
    (N, n), τ (N, n), P̂ and {b_hat, epsilon} of the last sample (None / {} when the law has none)."""
    return run_summary(law, joint_names, t, error, velocity_error, tau, p_hat_last, parameter_true, transient_s,
                       extra={"final_estimates": estimates} if estimates else None)
