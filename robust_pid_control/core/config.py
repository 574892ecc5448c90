"""Every node's parameters in one place: names, defaults, descriptions, and the builders that
turn a parameter dict into core objects (raising ``ValueError`` that names the parameter).

The nodes declare exactly these parameters (with these defaults and descriptions) and build
their core objects with these functions; the offline simulator reads the same ``--params-file``
YAML files into the same dicts. The defaults are the paper's experiment (NOTES.md).
"""

import difflib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import yaml

from robust_pid_control.core.base_parameters import base_parameter_model
from robust_pid_control.core.delay import COMPENSATIONS, MAX_DELAY_PERIODS, delay_periods_from
from robust_pid_control.core.disturbance import DISTURBANCE_TYPES
from robust_pid_control.core.envelope import SafetyEnvelope, envelope_from
from robust_pid_control.core.law_settings import DEFAULT_SETTINGS, SETTINGS, GainError
from robust_pid_control.core.law_settings import problems as law_setting_problems
from robust_pid_control.core.laws import LAWS, law_class
from robust_pid_control.core.model import ManipulatorModel, TwoLinkPlanarArm
from robust_pid_control.core.mujoco_plant import INTEGRATORS, JointEffects, MujocoEngine, paper_arm_urdf
from robust_pid_control.core.noise import SensorNoise
from robust_pid_control.core.parameter_types import coerce
from robust_pid_control.core.reference import REFERENCE_TYPES, SampledTrajectory
from robust_pid_control.core.robots import ROBOTS, Payload, is_shipped, load_arm, load_urdf, looks_like_path, resolve
from robust_pid_control.core.simulation import period_ns_from_seconds
from robust_pid_control.interface import DEFAULT_JOINT_NAMES


@dataclass(frozen=True)
class Param:
    """One ROS parameter: its name, default (which also fixes its type) and description."""

    name: str
    default: object
    description: str
    choices: tuple = ()
    element: object = None  # a list's element type when its default is empty (a str: string[])


JOINTS = Param("joint_names", list(DEFAULT_JOINT_NAMES), "joint names, in model order")
CONTROL_PERIOD = Param("control_period", 0.0005, "control period T, s (0.5 ms = 2 kHz; the paper's "
                       "gains need >= 1.5 kHz)")
PLANT_ENGINES = ("model", "mujoco")
EFFORT_LIMIT = Param("effort_limit", [2000.0, 2000.0], "torque saturation per joint, N·m (> 0); left at this "
                     "default with a URDF model (robot / robot_description): the URDF's <limit effort>")


def _model_params(prefix, role):
    return (
        Param(f"{prefix}.r1", 1.0, f"{role}: link 1 length r1, m"),
        Param(f"{prefix}.r2", 0.8, f"{role}: link 2 length r2, m"),
        Param(f"{prefix}.m1", 0.5, f"{role}: tip mass m1, kg"),
        Param(f"{prefix}.m2", 0.5, f"{role}: tip mass m2, kg"),
        Param(f"{prefix}.g", 9.81, f"{role}: gravity g, m/s² (not printed in the paper)"),
    )


def _urdf_params(role):
    """The URDF model's parameters (issue 13): they replace the ``plant.*`` / ``nominal.*`` arm."""
    return (
        Param("robot", "", f"{role}: a shipped robot ({', '.join(ROBOTS)}) or a URDF file path; '' = the "
              "paper's closed-form 2-link arm of the r1..g parameters"),
        Param("robot_description", "", f"{role}: URDF XML (as robot_state_publisher takes it); wins over robot"),
        Param("robot_description_topic", "", f"{role}: node only: when robot and robot_description are empty, "
              "wait at start-up for the URDF on this topic (e.g. /robot_description: std_msgs/String, reliable + "
              "transient local, as robot_state_publisher publishes it); '' = off"),
        Param("locked_joints", "", f"{role}: URDF joints to lock at 0, comma-separated (a shipped robot's own "
              "locks, e.g. Panda's fingers, always apply)"),
    )


ARM_SIM = (
    JOINTS,
    *_model_params("plant", "simulated arm"),
    *_urdf_params("simulated arm"),
    Param("payload.link", "", "URDF plant only: link carrying a point-mass payload the controller's nominal "
          "model does not know ('' = none)"),
    Param("payload.mass", 0.0, "URDF plant only: payload mass, kg (>= 0)"),
    Param("payload.com", [0.0, 0.0, 0.0], "URDF plant only: payload position in payload.link's frame, m"),
    Param("plant.mass_scale", 1.0, "URDF plant only: every body's mass and inertia times this (> 0; a "
          "parameter error the nominal model does not know)"),
    Param("plant.engine", "model", "the physics of the plant: model = eq. (1) of the plant model (the closed form, "
          "or Pinocchio for a URDF) by RK4; mujoco = MuJoCo (pip install mujoco) compiling the URDF (robot '' = "
          "urdf/two_link_paper.urdf with plant.r1..g), with the mujoco.* joint effects; the "
          "controller's model is unchanged", PLANT_ENGINES),
    Param("mujoco.integrator", "rk4", "plant.engine mujoco: MuJoCo's integrator, rk4_substeps steps per control "
          "period with τ and u held over each (rk4: the order of the model plant's RK4)", INTEGRATORS),
    Param("mujoco.armature", [], "plant.engine mujoco: rotor inertia added to M's diagonal, kg·m², one per joint "
          "(>= 0; [] = 0)", element=0.0),
    Param("mujoco.damping", [], "plant.engine mujoco: viscous joint damping, N·m·s/rad, one per joint (>= 0; "
          "[] = 0)", element=0.0),
    Param("mujoco.frictionloss", [], "plant.engine mujoco: Coulomb (dry) joint friction, N·m, one per joint "
          "(>= 0 and below the joint's effort_limit; [] = 0)", element=0.0),
    Param("mujoco.joint_limits", False, "plant.engine mujoco: enforce the URDF's <limit lower upper> (MuJoCo's "
          "soft limit constraint); false = no limits, as the model plant"),
    Param("initial_position", [0.6, 0.3], "q(0), rad (the paper's [q1 q2] = [0.6 0.3])"),
    Param("initial_velocity", [0.0, 0.0], "q̇(0), rad/s"),
    Param("disturbance.type", "paper", "disturbance model u", tuple(DISTURBANCE_TYPES)),
    Param("disturbance.constant", [1.0, 1.0], "paper/affine/constant: constant part c, N·m"),
    Param("disturbance.error_gain", 2.0, "paper/affine: k_e in u = c + k_e e + k_ė ė, N·m/rad"),
    Param("disturbance.velocity_error_gain", 5.0, "paper/affine: k_ė, N·m·s/rad"),
    Param("disturbance.amplitude", [1.0, 1.0], "sinusoidal/random: amplitude per joint, N·m"),
    Param("disturbance.omega", 2 * math.pi, "sinusoidal: angular frequency, rad/s"),
    Param("disturbance.hold", 0.0005, "random: hold time of each random draw, s"),
    Param("disturbance.seed", 0, "random: seed"),
    Param("sensor_noise.position_sigma", 0.0, "Gaussian noise σ on the measured q (published and seen by the "
          "controller; the plant integrates the true state), rad (0 = off)"),
    Param("sensor_noise.velocity_sigma", 0.0, "Gaussian noise σ on the measured q̇, rad/s (0 = off)"),
    Param("sensor_noise.seed", 0, "sensor noise: seed (the noise of state k depends only on seed and k)"),
    CONTROL_PERIOD,
    Param("rk4_substeps", 1, "RK4 sub-steps per control period (>= 1; 1 is within 4e-10 rad of 8 "
          "on the paper's run)"),
    EFFORT_LIMIT,
    Param("mode", "lockstep", "lockstep: step on each command (deterministic, sim time); "
          "realtime: step on a wall-clock timer", ("lockstep", "realtime")),
    Param("command_delay_periods", 0, f"apply the answer to state k at tick k + D, D = this (0..{MAX_DELAY_PERIODS} "
          "control periods; zero torque until the first answers are due): the commands in flight of a real "
          "interface. Commands are stamped with the tick they are for. Give the controller the same value"),
    Param("command_timeout", 0.01, "realtime: a command received this long ago (s), or answering a state "
          "this much older than the step, means zero torque"),
    Param("realtime.max_late_fraction", 0.001, "realtime: stop the run (exit 1) when more than this fraction "
          "of the steps in 0.5 s are slow — the controller's answer came after the tick it was for, or the step "
          "woke a whole period or more after its deadline (0 = off)"),
    Param("realtime.spin_wait", 0.0002, "realtime: wait out the last this-many seconds before each deadline "
          "spinning instead of sleeping, s"),
    Param("realtime.priority", 50, "realtime: SCHED_FIFO priority 1..99 of the node's threads, the stepping "
          "thread one above (0 = normal scheduling; a refusal by the OS is one warning saying what to set)"),
    Param("realtime.max_auto_delay", 8, "realtime with command_delay_periods 0: choose D at start-up from the "
          "warm-up round trips — the smallest D whose budget, D periods, covers p99.9 of the measured "
          "state→command latency (one more period is the margin) — at most this many periods (1.."
          f"{MAX_DELAY_PERIODS}); 0 = off (D = command_delay_periods). The controller follows the D arm_sim "
          "announces on joint_command/delay_periods"),
    Param("realtime.lock_memory", False, "realtime: mlockall the process's memory (a refusal is a warning)"),
    Param("duration", 0.0, "stop after this much sim time, s (0 = run until stopped)"),
    Param("max_tracking_error", 3.0, "safety envelope: stop the run (exit 1) when any joint's |q − q_d| "
          "exceeds this, rad (checked once /joint_trajectory has arrived; 0 = off)"),
    Param("max_velocity", 30.0, "safety envelope: stop the run when any joint's |q̇| exceeds this, rad/s "
          "(0 = off)"),
    Param("max_saturated_time", 0.25, "safety envelope: stop the run when a joint's applied torque stays "
          "at effort_limit this long, s (0 = off)"),
    Param("min_subscribers", 1, "node only: publish state 0 once /joint_states has this many "
          "subscribers (controller + recorder = 2)"),
    Param("subscriber_nodes", [], "node only: and once each of these nodes subscribes (names relative to "
          "this node's namespace, or /ns/name) and every subscription is matched — a viewer such as ros2 "
          "topic echo can make up the count while the recorder is not matched yet", element=""),
    Param("start_timeout", 30.0, "node only: give up (error, exit 1) when the start-up conditions "
          "are not met after this many s of wall time (0 = wait forever)"),
)

PARAMETERIZATIONS = ("barycentric", "base")

# The controller's output (nodes/command_output.py validates them): arm_sim's JointState, or the
# std_msgs/Float64MultiArray of ros2_control's effort_controllers/JointGroupEffortController.
# Value: whole periods between a state and the application of its command (laws.sampling_margin):
# arm_sim applies a command at once; ros2_control writes it at its next update at the earliest.
COMMAND_DELAY_PERIODS = {"joint_state": 0, "float64_multi_array": 1}
COMMAND_OUTPUT = (
    Param("command_type", "joint_state", "joint_state (sensor_msgs/JointState, effort per name: arm_sim) or "
          "float64_multi_array (std_msgs/Float64MultiArray in command_joints order: ros2_control's "
          "JointGroupEffortController, which applies it at its next update: the sampling check and the offline "
          "run count one period of delay)", tuple(COMMAND_DELAY_PERIODS)),
    Param("command_topic", "", "node only: topic of the commands ('' = joint_command for joint_state, "
          "effort_controller/commands for float64_multi_array)"),
    Param("command_joints", [], "node only: joint order of the command, e.g. the JointGroupEffortController's "
          "joints (a permutation of joint_names; [] = joint_names)", element=""),
    Param("state_timeout", 0.1, "node only, float64_multi_array: no valid /joint_states for this long, s of wall "
          "time → publish zero torques once and warn (the JointGroupEffortController holds the last command "
          "forever; 0 = off). Zeros are also published on shutdown"),
)

CONTROLLER = (
    Param("law", "robust_adaptive_pid_known", "control law (switchable at run time)", tuple(LAWS)),
    JOINTS,
    *(Param(key, setting.default, setting.description) for key, setting in SETTINGS.items()),
    *_model_params("nominal", "controller's nominal model"),
    *_urdf_params("controller's nominal model"),
    Param("parameterization", "barycentric", "URDF model only: the adaptive laws' P — barycentric: 10 per moving "
          "body (Pinocchio's order); base: the identifiable combinations of them (UR5 36 of 60, Panda 43 of 70; "
          "core/base_parameters.py). phi and p_hat0 then have one entry per base parameter", PARAMETERIZATIONS),
    CONTROL_PERIOD,
    EFFORT_LIMIT,
    Param("internals_decimation", 1, "publish the internals every N-th step (>= 1)"),
    Param("report_lyapunov", True, "publish the Lyapunov value (12)/(35), computed with the nominal "
          "model and sum(bound) as the truth"),
    Param("min_command_subscribers", 1, "node only: answer states once /joint_command has this many "
          "subscribers (arm_sim + recorder = 2)"),
    Param("command_subscriber_nodes", [], "node only: and once each of these nodes subscribes to it "
          "(relative names, or /ns/name) and every subscription is matched (see arm_sim's subscriber_nodes)",
          element=""),
    Param("realtime.priority", 50, "node only: SCHED_FIFO priority 1..99 of the node's threads in a real-time "
          "loop — from the moment a real-time arm_sim announces its command delay, or from the start with "
          "command_type float64_multi_array (0 = normal scheduling; a refusal by the OS is one warning saying what "
          "to set)"),
    *COMMAND_OUTPUT,
    Param("command_delay_periods", 0, f"control periods (0..{MAX_DELAY_PERIODS}) between a state and the "
          "application of its command, beyond the one period command_type float64_multi_array adds; the command "
          "is stamped with the tick it is for (state stamp + D·T)"),
    Param("delay_compensation", "predict", "with command delay D > 0 — predict: the law at the state the nominal "
          "model predicts for t + D·T over the commands in flight, corrected by the last prediction error "
          "(core/delay.py); none: at the measured state (the paper's gains diverge at D = 1)", COMPENSATIONS),
)

TRAJECTORY = (
    JOINTS,
    Param("reference.type", "cosine", "reference", tuple(REFERENCE_TYPES)),
    Param("cosine.amplitude", [1.0, 1.0], "cosine: amplitude, rad"),
    Param("cosine.omega", [math.pi, math.pi], "cosine: angular frequency, rad/s (paper: π)"),
    Param("cosine.offset", [0.0, 0.0], "cosine: offset, rad"),
    Param("cosine.phase", [0.0, 0.0], "cosine: phase, rad"),
    Param("multisine.offset", [0.0, 0.0], "multisine: offset per joint, rad"),
    Param("multisine.amplitudes", [0.5, 0.3, 0.2], "multisine: component amplitudes, rad"),
    Param("multisine.omegas", [1.0, 2.5, 4.0], "multisine: component angular frequencies, rad/s"),
    Param("multisine.phases", [0.0, 0.0, 0.0], "multisine: component phases, rad"),
    Param("multisine.joint_phase", math.pi / 2, "multisine: extra phase per joint index, rad"),
    Param("point_to_point.start", [0.6, 0.3], "point_to_point: start, rad"),
    Param("point_to_point.goal", [1.2, -0.4], "point_to_point: goal, rad"),
    Param("point_to_point.move_duration", 2.0, "point_to_point: duration of the move, s"),
    Param("point_to_point.start_time", 0.5, "point_to_point: start of the move, s"),
    Param("duration", 10.0, "length of the published reference, s (held at its end afterwards)"),
    Param("sample_period", 0.001, "spacing of the trajectory points, s"),
    Param("start", "zero", "node only: the reference's header.stamp: zero (sim time 0: arm_sim, or a simulator "
          "whose clock starts at 0) or now (this node's clock at publication + start_delay: hardware, whose "
          "states carry wall time; republished on a parameter change, the reference starts again)", ("zero", "now")),
    Param("start_delay", 1.0, "node only, start: now: seconds from publication to the reference's start (>= 0)"),
)

NODE_PARAMETERS = {"arm_sim": ARM_SIM, "controller": CONTROLLER, "trajectory": TRAJECTORY}


def _spec(specs, name):
    return next(p for p in specs if p.name == name)


# launch/experiment.launch.py's arguments (name:=value strings), checked by launch_arguments().
LAUNCH_ARGUMENTS = (
    Param("law", "robust_adaptive_pid_known", "control law (config/<law>.yaml)", tuple(LAWS)),
    Param("params_file", "", "extra --params-file YAML applied after config/ to every node"),
    Param("robot", "", f"a shipped robot ({', '.join(ROBOTS)}): its config/robots/<robot>/ files replace "
          "config/; or a URDF file path (arm_sim's and the controller's robot; its gains from params_file: "
          "gains_template --robot FILE writes one); '' = the paper's arm"),
    Param("mode", "lockstep", "arm_sim mode", _spec(ARM_SIM, "mode").choices),
    Param("plant", "", f"arm_sim's plant.engine ({', '.join(PLANT_ENGINES)}; '' = the parameter files' value)",
          ("", *PLANT_ENGINES)),
    Param("duration", 10.0, "sim time to run, s, and the reference's length (0 = run until stopped: the reference "
          "is one message and keeps the trajectory's duration, 10 s unless params_file sets it under trajectory:, then "
          "holds its last point; the unknown-bound laws' b̂ keeps growing at 2 kHz and runs away after some tens of s "
          "— the safety envelope then ends the run, exit 1 — unless epsilon_floor / bound_leakage are set)"),
    Param("command_delay", "", f"arm_sim's and the controller's command_delay_periods, 0..{MAX_DELAY_PERIODS} ('' = "
          "the parameter files' value)"),
    Param("start_timeout", _spec(ARM_SIM, "start_timeout").default,
          "arm_sim gives up, and the launch fails, when the loop has not started after this many s (0 = wait forever)"),
    Param("record", True, "record an MCAP bag"),
    Param("output_directory", "runs", "where the recorder creates its bag directory"),
    Param("bag_name", "", "bag directory name (empty: rosbag2_YYYY_MM_DD-HH_MM_SS, like ros2 bag record)"),
    Param("overwrite", False, "replace an existing bag of the same name"),
)
_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def _launch_value(spec, text):
    if isinstance(spec.default, bool):
        if text.lower() in _TRUE + _FALSE:
            return text.lower() in _TRUE
        raise ValueError("must be true or false")
    if isinstance(spec.default, float):
        try:
            return seconds_or_zero(spec.name, float(text), ZERO_MEANS[spec.name])
        except ValueError:
            raise ValueError(f"must be a number of seconds >= 0 (0 = {ZERO_MEANS[spec.name]})") from None
    if spec.choices and text not in spec.choices:
        raise ValueError(f"must be one of {', '.join(spec.choices)}")
    return text


def launch_arguments(texts):
    """The launch file's arguments {name: value} from their strings, checked against
    ``LAUNCH_ARGUMENTS``; ``ValueError`` 'name:=value: rule' for the first bad one. A
    ``params_file`` must exist and be a valid parameter file (``load_parameter_file``)."""
    values = {}
    for spec in LAUNCH_ARGUMENTS:
        text = texts.get(spec.name, str(spec.default))
        try:
            values[spec.name] = _launch_value(spec, text)
        except ValueError as error:
            raise ValueError(f"{spec.name}:={text}: {error}") from None
    if values["command_delay"]:
        try:
            values["command_delay"] = delay_periods_from("command_delay", int(values["command_delay"]))
        except ValueError:
            raise ValueError(f"command_delay:={values['command_delay']}: must be an integer from 0 to "
                             f"{MAX_DELAY_PERIODS} ('' = the parameter files' value)") from None
    robot = values["robot"]
    if robot and not is_shipped(robot) and not (looks_like_path(robot) and Path(robot).is_file()):
        what = "no such file" if looks_like_path(robot) else f"must be one of {', '.join(ROBOTS)} or a URDF file path"
        raise ValueError(f"robot:={robot}: {what} ('' = the paper's arm)")
    if values["params_file"]:
        try:
            load_parameter_file(values["params_file"])
        except ValueError as error:
            raise ValueError(f"params_file:={values['params_file']}: {' '.join(str(error).split())}") from None
    return values


def defaults(specs):
    """{name: default} for a node's parameter specs."""
    return {p.name: p.default for p in specs}


def check_choices(specs, parameters):
    for p in specs:
        if p.choices and parameters.get(p.name, p.default) not in p.choices:
            raise ValueError(f"{p.name} = {parameters[p.name]!r}: must be one of {', '.join(p.choices)}")


def _joint_vector(parameters, name, n, positive=False):
    value = [float(v) for v in parameters[name]]
    if len(value) != n:
        raise ValueError(f"{name} = {value}: must have {n} entries, one per joint in joint_names")
    if not all(math.isfinite(v) for v in value) or (positive and not all(v > 0 for v in value)):
        raise ValueError(f"{name} = {value}: entries must be finite{' and > 0' if positive else ''}")
    return value


def urdf_arm(parameters, plant=False):
    """The ``UrdfArm`` of the ``robot`` / ``robot_description`` parameters (with ``payload.*``
    and ``plant.mass_scale`` when ``plant``), or None when neither is set (``UrdfError``, a
    ValueError, names the problem)."""
    robot, description = parameters.get("robot", ""), parameters.get("robot_description", "")
    if not (robot or description):
        topic = parameters.get("robot_description_topic", "")
        if topic:
            raise ValueError(f"robot_description_topic = {topic!r}: only the nodes read the URDF from a topic; "
                             "give robot or robot_description here")
        return None
    locked = [name.strip() for name in str(parameters.get("locked_joints", "")).split(",") if name.strip()]
    payload, scale = None, 1.0
    if plant:
        mass, link = float(parameters["payload.mass"]), parameters["payload.link"]
        if mass != 0 and not link:
            raise ValueError(f"payload.mass = {mass!r} needs payload.link (the link that carries it)")
        payload = Payload(link, mass, tuple(float(v) for v in parameters["payload.com"])) if link else None
        scale = float(parameters["plant.mass_scale"])
    return load_arm(robot, description, tuple(locked), payload, scale)


def joint_names(parameters):
    """The joint names: a URDF model's (``joint_names`` at its default, or equal to them), else
    the ``joint_names`` parameter (2 for the paper's closed-form arm; any number for the
    trajectory node, which has no model)."""
    names = list(parameters["joint_names"])
    arm = urdf_arm(parameters)
    if arm is not None:
        if names not in (list(DEFAULT_JOINT_NAMES), arm.joint_names):
            raise ValueError(f"joint_names = {names}: the URDF from {arm.source} has the joints {arm.joint_names} "
                             "(leave joint_names at its default to take them)")
        return list(arm.joint_names)
    if not names or len(set(names)) != len(names) or not all(names):
        raise ValueError(f"joint_names = {names}: must be non-empty, unique, non-empty strings")
    if "robot" in parameters and len(names) != TwoLinkPlanarArm.n_joints:   # arm_sim, controller
        raise ValueError(f"joint_names = {names}: the model is a {TwoLinkPlanarArm.n_joints}-joint arm "
                         "(set robot or robot_description for another arm)")
    return names


def model_from(parameters, prefix):
    """The ``plant`` (arm_sim) or ``nominal`` (controller) model: the URDF's when ``robot`` /
    ``robot_description`` is set (the plant with its payload and mass scale), else eqs. (40)–(41)."""
    arm = urdf_arm(parameters, plant=prefix == "plant")
    if arm is not None:
        return arm
    try:
        return TwoLinkPlanarArm(**{k: float(parameters[f"{prefix}.{k}"]) for k in ("r1", "r2", "m1", "m2", "g")})
    except ValueError as error:
        raise ValueError(f"{prefix}.{error}") from None


def disturbance_from(parameters):
    kind = parameters["disturbance.type"]
    n = len(joint_names(parameters))
    if kind == "none":
        return DISTURBANCE_TYPES[kind](n)
    if kind in ("paper", "affine"):
        return DISTURBANCE_TYPES[kind](_joint_vector(parameters, "disturbance.constant", n),
                                      float(parameters["disturbance.error_gain"]),
                                      float(parameters["disturbance.velocity_error_gain"]))
    if kind == "constant":
        return DISTURBANCE_TYPES[kind](_joint_vector(parameters, "disturbance.constant", n))
    amplitude = _joint_vector(parameters, "disturbance.amplitude", n)
    if kind == "sinusoidal":
        return DISTURBANCE_TYPES[kind](amplitude, float(parameters["disturbance.omega"]))
    if kind == "random":
        hold = float(parameters["disturbance.hold"])
        if not hold > 0:
            raise ValueError(f"disturbance.hold = {hold!r}: must be > 0 s")
        return DISTURBANCE_TYPES[kind](amplitude, hold, int(parameters["disturbance.seed"]))
    raise ValueError(f"disturbance.type = {kind!r}: must be one of {', '.join(DISTURBANCE_TYPES)}")


def control_period_ns(parameters):
    return period_ns_from_seconds(float(parameters["control_period"]))


def effort_limit(parameters):
    """``effort_limit``; left at its 2-joint default with a URDF model, the URDF's <limit effort>."""
    arm = urdf_arm(parameters)
    if arm is not None and list(parameters["effort_limit"]) == EFFORT_LIMIT.default:
        if not (np.all(np.isfinite(arm.effort_limit)) and np.all(arm.effort_limit > 0)):
            raise ValueError(f"effort_limit: the URDF from {arm.source} gives {arm.effort_limit.tolist()} "
                             "(not all > 0): set effort_limit, one per joint")
        return arm.effort_limit.tolist()
    return _joint_vector(parameters, "effort_limit", len(joint_names(parameters)), positive=True)


@dataclass
class RealtimeSetup:
    max_late_fraction: float
    spin_wait_s: float
    priority: int
    lock_memory: bool


def realtime_setup(parameters, period_ns):
    """arm_sim's real-time mode settings, validated (spin_wait against the period only in real
    time: lockstep never waits, so the default 0.2 ms must not refuse a 10 kHz lockstep run)."""
    fraction, spin = float(parameters["realtime.max_late_fraction"]), float(parameters["realtime.spin_wait"])
    priority = int(parameters["realtime.priority"])
    if not 0 <= fraction <= 1:
        raise ValueError(f"realtime.max_late_fraction = {fraction!r}: must be in [0, 1] (0 = off)")
    if not spin >= 0 or (parameters["mode"] == "realtime" and not spin < period_ns * 1e-9):
        raise ValueError(f"realtime.spin_wait = {spin!r}: must be >= 0 s and shorter than control_period")
    if not 0 <= priority <= 99:
        raise ValueError(f"realtime.priority = {priority}: must be 0 (off) or a SCHED_FIFO priority 1..99")
    return RealtimeSetup(fraction, spin, priority, bool(parameters["realtime.lock_memory"]))


@dataclass
class ArmSetup:
    model: ManipulatorModel
    disturbance: object
    joint_names: list
    initial_position: list
    initial_velocity: list
    period_ns: int
    substeps: int
    effort_limit: list
    mode: str
    command_timeout_s: float
    duration_ns: int
    start_timeout_s: float
    envelope: SafetyEnvelope
    realtime: RealtimeSetup
    sensor_noise: SensorNoise
    command_delay_periods: int = 0
    engine: object = None       # plant.engine mujoco: the MujocoEngine that steps the plant


def _effects(parameters, names, limits, source):
    """``JointEffects`` of the mujoco.* parameters; ValueError naming the robot, joint and value."""
    values = {}
    for name in ("armature", "damping", "frictionloss"):
        key = f"mujoco.{name}"
        entries = [float(v) for v in parameters[key]] or [0.0] * len(names)
        if len(entries) != len(names):
            raise ValueError(f"{key} = {entries}: must have {len(names)} entries, one per joint ({', '.join(names)}), "
                             "or [] for none")
        for joint, value, limit in zip(names, entries, limits, strict=True):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{key} = {value!r} for joint {joint} of {source}: must be a finite number >= 0")
            if name == "frictionloss" and not value < limit:
                raise ValueError(f"{key} = {value!r} for joint {joint} of {source}: must be below its effort_limit "
                                 f"{limit} N·m (the joint could never move)")
        values[name] = tuple(entries)
    return JointEffects(**values, joint_limits=bool(parameters["mujoco.joint_limits"]))


def plant_engine(parameters, names, limits):
    """The ``MujocoEngine`` of plant.engine mujoco (None for model); ValueError naming the problem."""
    if parameters["plant.engine"] != "mujoco":
        return None
    arm, gravity = urdf_arm(parameters, plant=True), None
    if arm is None:     # the closed-form paper arm, eqs. (40)–(41): its URDF with the plant.* values
        model = model_from(parameters, "plant")
        xml, _, _ = resolve("two_link_paper")
        arm = load_urdf(paper_arm_urdf(xml, model.r1, model.r2, model.m1, model.m2),
                        "the closed-form paper arm (urdf/two_link_paper.urdf with plant.r1, r2, m1, m2)")
        gravity = model.g
    source = parameters.get("robot") or arm.source
    return MujocoEngine(arm, _effects(parameters, names, limits, source), parameters["mujoco.integrator"], gravity)


def arm_setup(parameters):
    """Validated arm_sim configuration from its parameters."""
    check_choices(ARM_SIM, parameters)
    names = joint_names(parameters)
    substeps = int(parameters["rk4_substeps"])
    if substeps < 1:
        raise ValueError(f"rk4_substeps = {substeps}: must be an integer >= 1")
    timeout = float(parameters["command_timeout"])
    if not timeout > 0:
        raise ValueError(f"command_timeout = {timeout!r}: must be > 0 s")
    duration = seconds_or_zero("duration", parameters["duration"], ZERO_MEANS["duration"])
    start_timeout = seconds_or_zero("start_timeout", parameters["start_timeout"], ZERO_MEANS["start_timeout"])
    limits = effort_limit(parameters)
    envelope = envelope_from(*(float(parameters[name]) for name in ("max_tracking_error", "max_velocity",
                                                                    "max_saturated_time")), limits, names)
    period_ns = control_period_ns(parameters)
    return ArmSetup(model_from(parameters, "plant"), disturbance_from(parameters), names,
                    _joint_vector(parameters, "initial_position", len(names)),
                    _joint_vector(parameters, "initial_velocity", len(names)),
                    period_ns, substeps, limits, parameters["mode"], timeout, round(duration * 1e9),
                    start_timeout, envelope, realtime_setup(parameters, period_ns), sensor_noise_from(parameters),
                    delay_periods_from("command_delay_periods", parameters["command_delay_periods"]),
                    plant_engine(parameters, names, limits))


def sensor_noise_from(parameters):
    """The measurement noise of arm_sim (inactive with the default σ = 0)."""
    return SensorNoise(float(parameters["sensor_noise.position_sigma"]),
                       float(parameters["sensor_noise.velocity_sigma"]), int(parameters["sensor_noise.seed"]),
                       len(joint_names(parameters)))


# What 0 s means for the times where 0 is a special value.
ZERO_MEANS = {"duration": "run until stopped", "start_timeout": "wait forever"}


def seconds_or_zero(name, value, zero_means):
    """``value`` (s) as a float that is finite and >= 0, where 0 means ``zero_means``."""
    seconds = float(value)
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ValueError(f"{name} = {value!r}: must be >= 0 s (0 = {zero_means})")
    return seconds


def law_settings(parameters):
    return {key: parameters[key] for key in DEFAULT_SETTINGS}


def nominal_model(parameters):
    """The controller's nominal model with its ``parameterization`` (the base parameters of a URDF
    model built once per model: 40–70 ms, and the nodes validate parameters often)."""
    nominal = model_from(parameters, "nominal")
    kind = parameters.get("parameterization", "barycentric")
    if kind not in PARAMETERIZATIONS:
        raise ValueError(f"parameterization = {kind!r}: must be one of {', '.join(PARAMETERIZATIONS)}")
    if kind == "barycentric":
        return nominal
    if isinstance(nominal, TwoLinkPlanarArm):
        raise ValueError("parameterization = 'base' needs a URDF model (robot or robot_description); the paper's "
                         "arm has its 3 parameters of eq. (44) already")
    return base_parameter_model(nominal)


def settings_problems(model, settings, names):
    """Every problem of the law ``settings`` for ``model``, each setting checked by its own rule
    whichever the law (a PD law's ki too: a later switch cannot be refused for a size set now)."""
    return law_setting_problems(SimpleNamespace(n=len(names), m=model.n_parameters, joint_names=list(names),
                                                model=model), settings)


def law_from(parameters, warn=None):
    """The controller's law from its parameters (``GainError``, a ValueError, on bad values: every
    bad setting in one message, sizes checked whichever the law)."""
    names = joint_names(parameters)
    nominal = nominal_model(parameters)
    truth = (nominal, float(sum(parameters["bound"]))) if parameters.get("report_lyapunov", True) else None
    cls = law_class(parameters["law"])
    problems = settings_problems(nominal, law_settings(parameters), names)
    if problems:
        raise GainError("; ".join(problems))
    return cls(nominal, law_settings(parameters), truth=truth, warn=warn, joint_names=names)


def controller_checks(parameters):
    """Validate the controller's non-law parameters; returns (period_ns, effort_limit, decimation)."""
    decimation = int(parameters["internals_decimation"])
    if decimation < 1:
        raise ValueError(f"internals_decimation = {decimation}: must be an integer >= 1")
    return control_period_ns(parameters), effort_limit(parameters), decimation


def reference_from(parameters):
    check_choices(TRAJECTORY, parameters)
    kind = parameters["reference.type"]
    n = len(joint_names(parameters))
    if kind == "cosine":
        return REFERENCE_TYPES[kind](*(_joint_vector(parameters, f"cosine.{k}", n)
                                       for k in ("amplitude", "omega", "offset", "phase")))
    if kind == "multisine":
        return REFERENCE_TYPES[kind](_joint_vector(parameters, "multisine.offset", n),
                                     *(list(parameters[f"multisine.{k}"]) for k in ("amplitudes", "omegas", "phases")),
                                     float(parameters["multisine.joint_phase"]))
    return REFERENCE_TYPES[kind](_joint_vector(parameters, "point_to_point.start", n),
                                 _joint_vector(parameters, "point_to_point.goal", n),
                                 float(parameters["point_to_point.move_duration"]),
                                 float(parameters["point_to_point.start_time"]))


def loop_parameters(parameters):
    """{node: parameters} of one closed loop (arm_sim, controller, trajectory), made consistent and
    checked as a whole, before any node starts: the trajectory's ``joint_names``, left at their
    default, become the controller's model's (a URDF's joints); then every node's problem and a
    mismatch of joint names in one ValueError. Returns ``parameters``."""
    problems = []
    try:
        model_joints = joint_names(parameters["controller"])
        if list(parameters["trajectory"]["joint_names"]) == JOINTS.default:
            parameters["trajectory"]["joint_names"] = list(model_joints)
    except ValueError as error:
        model_joints = None
        problems.append(f"controller: {error}")
    checks = (("arm_sim", arm_setup), ("controller", lambda values: (law_from(values, warn=lambda _m: None),
                                                                      controller_checks(values),
                                                                      controller_delay(values))),
              ("trajectory", trajectory_from))
    for node, build in checks:
        try:
            build(parameters[node])
        except ValueError as error:
            if f"controller: {error}" not in problems:
                problems.append(f"{node}: {error}")
    for node in ("arm_sim", "trajectory"):
        try:
            names = joint_names(parameters[node])
        except ValueError:
            continue                    # reported above
        if model_joints is not None and names != model_joints:
            problems.append(f"{node}: joint_names = {names}: must be the controller's model's joints {model_joints}")
    if problems:
        raise ValueError("; ".join(problems))
    return parameters


def trajectory_from(parameters):
    """The sampled reference the trajectory node publishes (and the offline run uses)."""
    duration, spacing = float(parameters["duration"]), float(parameters["sample_period"])
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration = {duration!r}: must be > 0 s")
    if not (math.isfinite(spacing) and 0 < spacing <= duration):
        raise ValueError(f"sample_period = {spacing!r}: must be > 0 s and <= duration")
    return SampledTrajectory.from_reference(reference_from(parameters), duration, spacing)


# -- parameter files ----------------------------------------------------------------------

def _flatten(tree, prefix=""):
    flat = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


class _RclYamlLoader(yaml.SafeLoader):
    """YAML as rcl reads parameter files: ``1.0e12`` (no exponent sign) is a double, as in YAML
    1.2, not the string PyYAML's YAML 1.1 makes of it (which the type check would then refuse)."""


_RclYamlLoader.add_implicit_resolver("tag:yaml.org,2002:float",
                                     re.compile(r"^[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+)[eE][-+]?[0-9]+$"),
                                     list("-+0123456789."))


def read_yaml(path, what, error=ValueError):
    """The YAML document of ``path``; ``error`` naming ``what`` and the path if it cannot be read
    or parsed."""
    try:
        return yaml.load(Path(path).read_text(), Loader=_RclYamlLoader)
    except OSError as failure:
        raise error(f"cannot read {what} {path}: {failure.strerror}") from None
    except yaml.YAMLError as failure:
        raise error(f"{what} {path} is not valid YAML: {' '.join(str(failure).split())}") from None


def command_delay_periods(values):
    """Periods of command delay of the controller's ``command_type``; ValueError naming the valid ones."""
    command_type = values["command_type"]
    if command_type not in COMMAND_DELAY_PERIODS:
        raise ValueError(f"command_type = {command_type!r}: must be one of {', '.join(COMMAND_DELAY_PERIODS)}")
    return COMMAND_DELAY_PERIODS[command_type]


def controller_delay(values):
    """(D, compensation) the controller predicts over: its ``command_delay_periods`` plus the period
    its ``command_type`` adds; ValueError naming the parameter."""
    extra = delay_periods_from("command_delay_periods", values["command_delay_periods"])
    compensation = values["delay_compensation"]
    if compensation not in COMPENSATIONS:
        raise ValueError(f"delay_compensation = {compensation!r}: must be one of {', '.join(COMPENSATIONS)}")
    return command_delay_periods(values) + extra, compensation


def nested_parameters(flat):
    """{"a.b": v} → {"a": {"b": v}}: the ``--params-file`` layout the nodes and rcl read."""
    tree = {}
    for name, value in flat.items():
        *parents, leaf = name.split(".")
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def load_parameter_file(path):
    """{node_name: {dotted.parameter: value}} from a ``--params-file`` YAML (``node: ros__parameters:``).

    ``/**`` (all nodes) sections apply to every node; ``/controller``, ``controller`` and
    ``/**/controller`` (the controller in any namespace, the form config/ uses) all mean ``controller``."""
    path = Path(path)
    document = read_yaml(path, "parameter file")
    if not isinstance(document, dict):
        raise ValueError(f"parameter file {path}: expected 'node_name: ros__parameters: ...' mappings")
    result = {}
    for node, body in document.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ValueError(f"parameter file {path}: section {node!r} has no 'ros__parameters' mapping")
        name = str(node).lstrip("/")
        result[name.removeprefix("**/") if name != "**" else name] = _flatten(body["ros__parameters"] or {})
    return result


# Parameters rclpy itself declares on every node, and the prefix of the QoS overrides
# (``qos_overrides./topic.publisher.depth``, ...); the nodes accept them from any source.
STANDARD_PARAMETERS = ("use_sim_time", "start_type_description_service")
STANDARD_PARAMETER_PREFIX = "qos_overrides."


def is_standard_parameter(name):
    return name in STANDARD_PARAMETERS or name.startswith(STANDARD_PARAMETER_PREFIX)


# The recorder's parameters (declared in nodes/recorder.py, which needs rclpy): named here so
# that a ``/**`` entry no node of the package has is caught by the CLIs too (test_config.py
# checks the two lists agree).
RECORDER_PARAMETER_NAMES = ("topics", "output_directory", "bag_name", "chunk_size", "compression", "overwrite",
                            "queue_depth", "log_time")


def package_parameter_names():
    """Every parameter name some node of this package declares."""
    return {spec.name for specs in NODE_PARAMETERS.values() for spec in specs} | set(RECORDER_PARAMETER_NAMES)


def foreign_parameter_message(file, name):
    """The line for a ``/**`` (all nodes) entry that no node of this package declares (``file``
    None: without the file's name, for a list of that file's problems)."""
    close = difflib.get_close_matches(name, sorted(package_parameter_names()), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else "; the nodes' parameters are in docs/parameters.md"
    where = f"parameter file {file}: " if file is not None else ""
    return f"{where}section /** sets {name!r}, which no node of robust_pid_control has{hint}"


def unknown_parameter_message(node, name, valid):
    """The one line every entry point (CLIs and nodes) uses for a parameter ``node`` lacks."""
    return f"{node} has no parameter {name!r}; valid: {', '.join(sorted(valid))}"


# The nodes a parameter file may have sections for: every node of the package, and /** (all).
FILE_SECTIONS = ("**", *NODE_PARAMETERS, "recorder")


def _section_problems(node, values):
    """The problems of one section's {name: value}: unknown names (a typo: the closest real one
    is named) and values of the wrong type (``parameter_types.coerce``)."""
    if node == "recorder":
        return [unknown_parameter_message(node, name, RECORDER_PARAMETER_NAMES) for name in values
                if name not in RECORDER_PARAMETER_NAMES and not is_standard_parameter(name)]
    nodes = list(NODE_PARAMETERS) if node == "**" else [node]
    specs = {spec.name: spec for n in nodes for spec in NODE_PARAMETERS[n]}
    problems = []
    for name, value in values.items():
        if name in specs:
            try:
                coerce(specs[name], value)
            except ValueError as error:
                problems.append(f"{'/**' if node == '**' else node}: {error}")
        elif is_standard_parameter(name) or (node == "**" and name in package_parameter_names()):
            continue
        elif node == "**":
            problems.append(foreign_parameter_message(None, name))
        else:
            problems.append(unknown_parameter_message(node, name, specs))
    return problems


def file_problems(path, sections):
    """Every problem of a parameter file's ``sections`` (``load_parameter_file``), for any node
    of the package: a section for no node of it (with the closest name), an unknown name, a value
    of the wrong type. One line for the file, problems separated by '; '; None when it is valid."""
    problems = []
    for node, values in sections.items():
        if node not in FILE_SECTIONS:
            close = difflib.get_close_matches(node, FILE_SECTIONS[1:], n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            problems.append(f"section {node!r} is for no node of robust_pid_control (valid: "
                            f"{', '.join(FILE_SECTIONS[1:])}, /**, each optionally /**/<node> or /<node>){hint}")
        else:
            problems += _section_problems(node, values)
    return f"parameter file {path}: {'; '.join(problems)}" if problems else None


def node_parameters(node, files=(), overrides=None):
    """Defaults of ``node`` updated by the files (in order) and ``overrides``. The files are checked
    whole first (``file_problems``): every problem of every file in one ValueError."""
    parameters = defaults(NODE_PARAMETERS[node])
    loaded = [(file, load_parameter_file(file)) for file in files]
    problems = [problem for problem in (file_problems(file, sections) for file, sections in loaded) if problem]
    if problems:
        raise ValueError("; ".join(problems))
    specs = {spec.name: spec for spec in NODE_PARAMETERS[node]}
    for _file, sections in loaded:
        for section in ("**", node):
            for name, value in sections.get(section, {}).items():
                if name in specs:
                    parameters[name] = coerce(specs[name], value)
    parameters.update(overrides or {})
    return parameters


__all__ = ["ARM_SIM", "CONTROLLER", "NODE_PARAMETERS", "TRAJECTORY", "GainError", "Param"]


def markdown_reference():
    """The parameter reference of every node as Markdown tables (docs/parameters.md)."""
    lines = ["# Parameters", "",
             "Generated from `robust_pid_control/core/config.py` (the nodes declare exactly these):",
             "`python -m robust_pid_control.core.config > docs/parameters.md`. "
             "The recorder's parameters are in its `--help`.", ""]
    tables = [*((f"## {node}", specs) for node, specs in NODE_PARAMETERS.items()),
              ("## launch/experiment.launch.py arguments (`name:=value`)", LAUNCH_ARGUMENTS)]
    for title, specs in tables:
        lines += [title, "", "| parameter | default | description |", "|---|---|---|"]
        for p in specs:
            choices = f" One of: {', '.join(p.choices)}." if p.choices else ""
            lines.append(f"| `{p.name}` | `{p.default!r}` | {p.description}.{choices} |".replace(".. |", ". |"))
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown_reference(), end="")
