"""The parameter tables: every node's parameters (name, default, description, choices) and the
launch file's arguments, the one place each is declared (docs/parameters.md is generated from
them: ``python -m robust_pid_control.core.config``). The defaults are the paper's experiment
(NOTES.md). The rules that check the values are the builders' (builders.py)."""

import math
from dataclasses import dataclass

from robust_pid_control.core.delay import COMPENSATIONS, MAX_DELAY_PERIODS
from robust_pid_control.core.disturbance import DISTURBANCE_TYPES
from robust_pid_control.core.law_settings import SETTINGS
from robust_pid_control.core.laws import LAWS
from robust_pid_control.core.mujoco_plant import INTEGRATORS
from robust_pid_control.core.reference import REFERENCE_TYPES
from robust_pid_control.core.robots import ROBOTS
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
          "state→command latency plus realtime.delay_margin — at most this many periods (1.."
          f"{MAX_DELAY_PERIODS}); 0 = off (D = command_delay_periods). The controller follows the D arm_sim "
          "announces on joint_command/delay_periods"),
    Param("realtime.delay_margin", 0.0, "realtime, D chosen at start-up: the margin, s, added to the warm-up's "
          "p99.9 latency (>= 0; at least one period). The warm-up understates the loop's tail (idle here: loop "
          "maxima 3.2-4.7 ms against a warm-up p99.9 of 1.3-1.5 ms), but every period of D costs the controller "
          "one more predicted step (a URDF arm: 4 Pinocchio ABA each); docs/results.md §6 has both"),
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


def defaults(specs):
    """{name: default} for a node's parameter specs."""
    return {p.name: p.default for p in specs}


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
