"""Every node's parameters in one place: names, defaults, descriptions, and the builders that
turn a parameter dict into core objects (raising ``ValueError`` that names the parameter).

The nodes declare exactly these parameters (with these defaults and descriptions) and build
their core objects with these functions; the offline simulator reads the same ``--params-file``
YAML files into the same dicts. The defaults are the paper's experiment (NOTES.md).

parameters  the tables: each node's ``Param`` entries, the launch file's arguments, the names
            of the recorder's and rclpy's own parameters
builders    a node's parameters into core objects (arm_sim's set-up, the controller's law and
            model, the trajectory), each value checked
files       ``--params-file`` YAML into node parameters, every problem of a file at once
launch      launch/experiment.launch.py's ``name:=value`` arguments, checked
markdown    docs/parameters.md (``python -m robust_pid_control.core.config``)

Callers import the names from here (``from robust_pid_control.core import config``).
"""

from robust_pid_control.core.config.builders import (
    ZERO_MEANS,
    ArmSetup,
    RealtimeSetup,
    arm_setup,
    check_choices,
    command_delay_periods,
    control_period_ns,
    controller_checks,
    controller_delay,
    disturbance_from,
    effort_limit,
    joint_names,
    law_from,
    law_settings,
    loop_parameters,
    model_from,
    nominal_model,
    plant_engine,
    realtime_setup,
    reference_from,
    seconds_or_zero,
    sensor_noise_from,
    settings_problems,
    trajectory_from,
    urdf_arm,
)
from robust_pid_control.core.config.files import (
    FILE_SECTIONS,
    file_problems,
    foreign_parameter_message,
    load_parameter_file,
    nested_parameters,
    node_parameters,
    read_yaml,
    unknown_parameter_message,
)
from robust_pid_control.core.config.launch import launch_arguments
from robust_pid_control.core.config.markdown import markdown_reference
from robust_pid_control.core.config.parameters import (
    ARM_SIM,
    COMMAND_DELAY_PERIODS,
    COMMAND_OUTPUT,
    CONTROL_PERIOD,
    CONTROLLER,
    EFFORT_LIMIT,
    JOINTS,
    LAUNCH_ARGUMENTS,
    NODE_PARAMETERS,
    PARAMETERIZATIONS,
    PLANT_ENGINES,
    RECORDER_PARAMETER_NAMES,
    STANDARD_PARAMETER_PREFIX,
    STANDARD_PARAMETERS,
    TRAJECTORY,
    Param,
    defaults,
    is_standard_parameter,
    package_parameter_names,
)

# The law parameter's choices, and the error law_from raises on bad gains.
from robust_pid_control.core.law_settings import GainError
from robust_pid_control.core.laws import LAWS

__all__ = [
    "ARM_SIM", "COMMAND_DELAY_PERIODS", "COMMAND_OUTPUT", "CONTROLLER", "CONTROL_PERIOD",
    "EFFORT_LIMIT", "FILE_SECTIONS", "JOINTS", "LAUNCH_ARGUMENTS", "LAWS",
    "NODE_PARAMETERS", "PARAMETERIZATIONS", "PLANT_ENGINES", "RECORDER_PARAMETER_NAMES", "STANDARD_PARAMETERS",
    "STANDARD_PARAMETER_PREFIX", "TRAJECTORY", "ZERO_MEANS", "ArmSetup", "GainError", "Param", "RealtimeSetup",
    "arm_setup", "check_choices", "command_delay_periods", "control_period_ns", "controller_checks",
    "controller_delay", "defaults", "disturbance_from", "effort_limit", "file_problems",
    "foreign_parameter_message", "is_standard_parameter", "joint_names", "launch_arguments", "law_from",
    "law_settings", "load_parameter_file", "loop_parameters", "markdown_reference", "model_from",
    "nested_parameters", "node_parameters", "nominal_model", "package_parameter_names", "plant_engine",
    "read_yaml", "realtime_setup", "reference_from", "seconds_or_zero", "sensor_noise_from", "settings_problems",
    "trajectory_from", "unknown_parameter_message", "urdf_arm",
]
