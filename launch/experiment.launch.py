"""The experiment on a real ROS 2 install: arm_sim, trajectory, controller (and the recorder).

    ros2 launch robust_pid_control experiment.launch.py law:=adaptive_pd_known duration:=10.0
    ros2 launch robust_pid_control experiment.launch.py params_file:=/path/my_gains.yaml record:=false
    ros2 launch robust_pid_control experiment.launch.py robot:=ur5 law:=adaptive_pd_unknown
    ros2 launch robust_pid_control experiment.launch.py robot:=panda plant:=mujoco
    ros2 launch robust_pid_control experiment.launch.py --show-args

A thin mirror of the ``experiment`` command, sharing its parameter files in ``config/``:
sim.yaml (arm_sim), trajectory.yaml (trajectory), <law>.yaml (controller); with ``robot``
config/robots/<robot>/sim.yaml (arm_sim, trajectory, controller) and <law>.yaml. ``params_file``
(optional) is applied after them to every node, so one YAML with ``arm_sim:``,
``controller:``, ``trajectory:`` sections can retune anything. The recorder records as
``experiment`` does (``cli.experiment.recorder_parameters``): the loop's topics without /clock,
log times = the messages' stamps in lockstep, wall receive times in real time; no node needs
sim time (trajectory publishes one reference anchored at sim time 0, the controller times its law
by the state stamps).

Arguments are checked before any node starts (``core.config.launch_arguments``: one line
naming the argument and what is valid; a ``params_file`` that is missing or not a parameter
file is refused), and so are the parameters: the files are merged here by ``core.config`` (as
``experiment`` merges them) and each node gets one file of its own, so a wrong type, a misspelt
name or section and every size problem are one line before any node starts, and ``p_hat0: []``
in ``params_file`` overrides config/ (rcl alone keeps the earlier value in both cases).
``robot`` takes a shipped robot's name or a URDF file path (arm_sim's and the controller's robot).
Each run records a new bag, ``<output_directory>/rosbag2_YYYY_MM_DD-HH_MM_SS``
as ``ros2 bag record`` names it, unless ``bag_name`` is given; an existing bag of that name is
replaced only with ``overwrite:=true`` (otherwise the recorder refuses and the launch fails).

Ending: with ``duration`` > 0 arm_sim stops after that much sim time and the launch ends (the
recorder finalizes its bag on the shutdown signal). Any node that exits ends the launch; one
that exits with an error (a bad parameter, a refused bag, arm_sim's ``start_timeout``) stops
every node and ``ros2 launch`` exits 1 (launch's return code is 0 or 1: the node's own status
is in the ``process has died`` line and in this file's one-line error).
"""

import os
import signal
import tempfile

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from robust_pid_control.cli.experiment import node_environment, params_file_text, recorder_parameters, startup_wiring
from robust_pid_control.core import config
from robust_pid_control.core.config import LAUNCH_ARGUMENTS, launch_arguments, node_parameters
from robust_pid_control.core.robots import is_shipped

PACKAGE = "robust_pid_control"
NODE_FILES = ("sim.yaml", "trajectory.yaml")
ROBOT_SIM_FILE = "sim.yaml"
# Deaths by launch's own stop signals (a node signalled before its handlers existed): no failure.
STOPPED_BY_LAUNCH = (-signal.SIGINT, -signal.SIGTERM)
# The status asyncio reports when it lost the real one ("Unknown child process pid N, will report
# returncode 255"): on Ctrl-C the node exits on the terminal's SIGINT, and launch's own SIGINT
# (subprocess.Popen.send_signal polls first) reaps it before asyncio's waitpid thread does. Seen
# under load. The nodes never exit 255 themselves (0, 1 or 2), so during shutdown it is no failure.
STATUS_LOST_BY_ASYNCIO = 255


class NodeFailed(RuntimeError):
    """A node exited with an error. Raised from the exit handler: launch logs it as one line,
    shuts every node down and makes ``ros2 launch`` exit 1."""


def _on_node_exit(event, context):
    """Any node ending ends the experiment; a failed one makes the whole launch fail."""
    status = event.returncode
    if status == 0 or (context.is_shutdown and status in (*STOPPED_BY_LAUNCH, STATUS_LOST_BY_ASYNCIO)):
        if context.is_shutdown:
            return None
        return [EmitEvent(event=Shutdown(reason=f"{event.process_name} finished"))]
    raise NodeFailed(f"{event.process_name} exited with status {status} (its error is above): "
                     "stopped every node, the experiment failed")


def _files(args, share):
    """{node: its parameter files, in order}: config/ (or config/robots/<robot>/), then params_file."""
    extra_files = [args["params_file"]] if args["params_file"] else []
    sim_file, trajectory_file = (os.path.join(share, "config", name) for name in NODE_FILES)
    law_file = os.path.join(share, "config", f"{args['law']}.yaml")
    controller_files = [law_file]
    if is_shipped(args["robot"]):   # config/robots/<robot>/: sim.yaml (arm_sim, trajectory, controller) and <law>.yaml
        sim_file = trajectory_file = os.path.join(share, "config", "robots", args["robot"], ROBOT_SIM_FILE)
        law_file = os.path.join(share, "config", "robots", args["robot"], f"{args['law']}.yaml")
        controller_files = [sim_file, law_file]
    return {"arm_sim": [sim_file, *extra_files], "trajectory": [trajectory_file, *extra_files],
            "controller": [*controller_files, *extra_files]}


def _standard_parameters(node, files):
    """rclpy's own parameters (use_sim_time, qos_overrides.*) the files set for ``node``: passed on."""
    return {name: value for file in files for section, values in config.load_parameter_file(file).items()
            if section in ("**", node) for name, value in values.items() if config.is_standard_parameter(name)}


def _parameters(args, share):
    """{node: its whole parameter set}, merged and checked here, before any node starts.

    rcl merging the files itself would keep an earlier file's value where a later one has another
    type (gamma: "five": silently 5.0), and take a later ``p_hat0: []`` for "not set"; merged by
    ``core.config`` (as experiment does) every problem is this launch's one-line error instead."""
    files = _files(args, share)
    urdf = {"robot": os.path.abspath(args["robot"])} if args["robot"] and not is_shipped(args["robot"]) else None
    parameters = {node: node_parameters(node, node_files, urdf if node != "trajectory" else None)
                  for node, node_files in files.items()}
    duration = args["duration"]
    parameters["arm_sim"].update({"mode": args["mode"], "duration": duration, "start_timeout": args["start_timeout"]})
    if duration > 0:
        parameters["trajectory"]["duration"] = duration
    if args["plant"]:                   # '' keeps the files' plant.engine
        parameters["arm_sim"]["plant.engine"] = args["plant"]
    if args["command_delay"] != "":     # one D for both nodes; '' keeps the files' values
        for node in ("arm_sim", "controller"):
            parameters[node]["command_delay_periods"] = args["command_delay"]
    config.loop_parameters(parameters)
    # With the recorder on, the loop starts only once it listens too (nothing of t = 0 is lost),
    # by name: a viewer started early must not make up the count; viewers params_file names are
    # waited for as well (as experiment does).
    for node, wiring in startup_wiring(parameters["arm_sim"], parameters["controller"], args["record"]).items():
        parameters[node].update(wiring)
    return {node: {**_standard_parameters(node, files[node]), **values} for node, values in parameters.items()}


def _added_environment(node, mode):
    """What ``experiment`` adds to ``node``'s environment in ``mode`` (arm_sim in real time: Fast DDS's
    asynchronous publication, unless the user set RMW_FASTRTPS_PUBLICATION_MODE), for additional_env."""
    environment = dict(os.environ)
    return {name: value for name, value in node_environment(node, mode, environment).items()
            if environment.get(name) != value}


def _params_file(node, values):
    """One node's parameters as a --params-file of its own (a temporary file, as launch_ros writes)."""
    handle, path = tempfile.mkstemp(prefix=f"{PACKAGE}_{node}_", suffix=".yaml")
    with os.fdopen(handle, "w") as file:
        file.write(params_file_text({"/**": values}))
    return path


def _nodes(context):
    args = launch_arguments({spec.name: LaunchConfiguration(spec.name).perform(context)
                             for spec in LAUNCH_ARGUMENTS})
    parameters = _parameters(args, get_package_share_directory(PACKAGE))
    # No use_sim_time for trajectory and controller: the sim clock would only slow them (see experiment).
    nodes = [Node(package=PACKAGE, executable=node, name=node, output="screen",
                  parameters=[_params_file(node, parameters[node])],
                  additional_env=_added_environment(node, args["mode"]))
             for node in ("arm_sim", "trajectory", "controller")]
    if args["record"]:
        nodes.append(Node(package=PACKAGE, executable="recorder", name="recorder", output="screen",
                          parameters=[{**recorder_parameters(args["mode"]), "bag_name": args["bag_name"],
                                       "output_directory": args["output_directory"],
                                       "overwrite": args["overwrite"]}]))
    handlers = [RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_on_node_exit)) for node in nodes]
    notes = [] if args["duration"] > 0 else [LogInfo(msg=(
        f"duration:=0: runs until stopped; the reference ends at {parameters['trajectory']['duration']:g} s (the "
        "trajectory's duration) and holds its last point (docs/parameters.md, launch arguments: duration)"))]
    return [*notes, *handlers, *nodes]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(spec.name, default_value=str(spec.default).lower()
                                if isinstance(spec.default, bool) else str(spec.default),
                                description=spec.description + (f"; one of {', '.join(spec.choices)}"
                                                                if spec.choices else ""))
          for spec in LAUNCH_ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
