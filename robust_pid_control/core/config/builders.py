"""The builders: a node's parameter dict into core objects (the arm_sim set-up, the controller's
law and model, the trajectory), each raising ``ValueError`` that names the parameter. The nodes
and the offline simulator build their core objects with these functions."""

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from robust_pid_control.core.base_parameters import base_parameter_model
from robust_pid_control.core.config.parameters import (
    ARM_SIM,
    COMMAND_DELAY_PERIODS,
    EFFORT_LIMIT,
    JOINTS,
    PARAMETERIZATIONS,
    TRAJECTORY,
)
from robust_pid_control.core.delay import COMPENSATIONS, delay_periods_from
from robust_pid_control.core.disturbance import DISTURBANCE_TYPES
from robust_pid_control.core.envelope import SafetyEnvelope, envelope_from
from robust_pid_control.core.law_settings import DEFAULT_SETTINGS, GainError
from robust_pid_control.core.law_settings import problems as law_setting_problems
from robust_pid_control.core.laws import LAWS, law_class
from robust_pid_control.core.model import ManipulatorModel, TwoLinkPlanarArm
from robust_pid_control.core.mujoco_plant import JointEffects, MujocoEngine, paper_arm_urdf
from robust_pid_control.core.noise import SensorNoise
from robust_pid_control.core.reference import REFERENCE_TYPES, SampledTrajectory
from robust_pid_control.core.robots import Payload, load_arm, load_urdf, resolve
from robust_pid_control.core.simulation import period_ns_from_seconds
from robust_pid_control.interface import DEFAULT_JOINT_NAMES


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
    delay_margin_s: float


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
    margin = float(parameters["realtime.delay_margin"])
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"realtime.delay_margin = {parameters['realtime.delay_margin']!r}: must be a finite number "
                         ">= 0 s")
    return RealtimeSetup(fraction, spin, priority, bool(parameters["realtime.lock_memory"]), margin)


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


# Reads every setting an adaptive law has a rule between (adaptation and the model, a consistent p_hat0).
CHECKING_LAW = "robust_adaptive_pid_known"


def settings_problems(model, settings, names):
    """Every problem of the law ``settings`` for ``model`` whichever the law in force (a PD law's ki
    too, a reference law's adaptation: a later switch cannot be refused for a value set now): each
    setting by its own rule, then, when those hold, the rules between them."""
    found = law_setting_problems(SimpleNamespace(n=len(names), m=model.n_parameters, joint_names=list(names),
                                                 model=model), settings)
    if not found:
        try:
            LAWS[CHECKING_LAW](model, {**settings, "allow_kd_ne_ki": True}, warn=lambda _message: None,
                               joint_names=names)
        except GainError as error:
            found.append(str(error))
    return found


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
