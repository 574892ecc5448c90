"""The loop's ROS interface as plain data: topic names, types and the labels of the internals.

Shared by the nodes (which publish), the offline simulator (which writes the same topics to a
bag) and the analysis (which reads them). Free of rclpy.

Internals: the controller publishes its law's snapshot every step (or decimated) on
``INTERNALS_TOPIC`` as a ``sensor_msgs/JointState`` whose ``name`` holds one label per value
and ``position`` the values, so PlotJuggler and Foxglove show every number under its label.
``header.stamp`` is the stamp of the state it answers and ``header.frame_id`` the active law.
Labels (``ControlLaw.labels``): ``e/<joint>`` (rad), ``de/<joint>`` (rad/s), ``ie/<joint>``
(rad·s), ``x/<joint>`` (rad/s), ``tau/<joint>`` (N·m), then for the adaptive laws
``p_hat/p<i>`` (i = 1..m), for the unknown-bound laws ``b_hat`` and ``epsilon``, and
``lyapunov`` where the law has a Lyapunov function (values a law lacks are left out, never NaN).

Configuration: every node publishes its parameters as JSON on ``CONFIG_TOPIC``
(``std_msgs/String``, transient-local, reliable) at start and after every parameter change:
``{"node": "<name>", "stamp_ns": <sim time>, "parameters": {...}}``. A bag that records this
topic is enough to analyze and reproduce the run.
"""

JOINT_STATES_TOPIC = "/joint_states"
JOINT_COMMAND_TOPIC = "/joint_command"
TRAJECTORY_TOPIC = "/joint_trajectory"
CLOCK_TOPIC = "/clock"
INTERNALS_TOPIC = "/controller/internals"
CONFIG_TOPIC = "/robust_pid_control/config"

TOPIC_TYPES = {
    JOINT_STATES_TOPIC: "sensor_msgs/msg/JointState",
    JOINT_COMMAND_TOPIC: "sensor_msgs/msg/JointState",
    TRAJECTORY_TOPIC: "trajectory_msgs/msg/JointTrajectory",
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
    INTERNALS_TOPIC: "sensor_msgs/msg/JointState",
    CONFIG_TOPIC: "std_msgs/msg/String",
}

# Topics whose publishers are transient-local (a late joiner gets the last message).
LATCHED_TOPICS = (TRAJECTORY_TOPIC, CONFIG_TOPIC)

DEFAULT_JOINT_NAMES = ("joint1", "joint2")
