"""The experiment on a real ROS 2 install: arm_sim, trajectory, controller (and the recorder).

    ros2 launch robust_pid_control experiment.launch.py law:=adaptive_pd_known duration:=10.0
    ros2 launch robust_pid_control experiment.launch.py params_file:=/path/my_gains.yaml record:=false

A thin mirror of the ``experiment`` command, sharing its parameter files in ``config/``:
sim.yaml (arm_sim), trajectory.yaml (trajectory), <law>.yaml (controller). ``params_file``
(optional) is applied after them to every node, so one YAML with ``arm_sim:``,
``controller:``, ``trajectory:`` sections can retune anything. trajectory and recorder run on
sim time from arm_sim's /clock; the controller needs none (it times its law by the state
stamps). With ``duration`` > 0 arm_sim stops after that much sim time and the launch ends (the
recorder finalizes its bag on the shutdown signal).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "robust_pid_control"
LAW_FILES = ("robust_adaptive_pid_known", "robust_adaptive_pid_unknown", "adaptive_pd_known",
             "adaptive_pd_unknown", "pd_gravity", "computed_torque")
NODE_FILES = ("sim.yaml", "trajectory.yaml")


def _nodes(context):
    share = get_package_share_directory(PACKAGE)
    law = LaunchConfiguration("law").perform(context)
    if law not in LAW_FILES:
        raise ValueError(f"law:={law}: must be one of {', '.join(LAW_FILES)}")
    duration = float(LaunchConfiguration("duration").perform(context))
    mode = LaunchConfiguration("mode").perform(context)
    extra = LaunchConfiguration("params_file").perform(context)
    extra_files = [extra] if extra else []
    sim_file, trajectory_file = (os.path.join(share, "config", name) for name in NODE_FILES)
    law_file = os.path.join(share, "config", f"{law}.yaml")
    record = LaunchConfiguration("record").perform(context).lower() in ("true", "1", "yes")
    # With the recorder on, the loop starts only once it listens too (nothing of t = 0 is lost).
    listeners = 2 if record else 1
    arm_sim = Node(package=PACKAGE, executable="arm_sim", name="arm_sim", output="screen",
                   parameters=[sim_file, *extra_files,
                               {"mode": mode, "duration": duration, "min_subscribers": listeners}])
    nodes = [
        arm_sim,
        Node(package=PACKAGE, executable="trajectory", name="trajectory", output="screen",
             parameters=[trajectory_file, *extra_files,
                         {"duration": duration} if duration > 0 else {}]),
        # No use_sim_time for trajectory and controller: the sim clock would only slow them (see experiment).
        Node(package=PACKAGE, executable="controller", name="controller", output="screen",
             parameters=[law_file, *extra_files, {"min_command_subscribers": listeners}]),
    ]
    if record:
        nodes.append(Node(package=PACKAGE, executable="recorder", name="recorder", output="screen",
                          parameters=[{"use_sim_time": True, "bag_name": law,
                                       "output_directory": LaunchConfiguration("output_directory")}]))
    if duration > 0:
        nodes.append(RegisterEventHandler(OnProcessExit(target_action=arm_sim,
                                                        on_exit=[EmitEvent(event=Shutdown())])))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("law", default_value="robust_adaptive_pid_known",
                              description=f"control law: {', '.join(LAW_FILES)}"),
        DeclareLaunchArgument("params_file", default_value="",
                              description="extra --params-file YAML applied after config/"),
        DeclareLaunchArgument("mode", default_value="lockstep", description="lockstep or realtime"),
        DeclareLaunchArgument("duration", default_value="10.0", description="sim time to run, s (0 = forever)"),
        DeclareLaunchArgument("record", default_value="true", description="record an MCAP bag"),
        DeclareLaunchArgument("output_directory", default_value="runs",
                              description="where the recorder writes its bag"),
        OpaqueFunction(function=_nodes),
    ])
