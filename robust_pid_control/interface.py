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
``{"node": "<fully qualified name>", "stamp_ns": <sim time>, "parameters": {...}}``. A bag that
records this topic is enough to analyze and reproduce the run.

Names: the nodes use the relative names below, so a namespace (``-r __ns:=/arm1``, launch's
``PushRosNamespace``) moves the whole loop — ``/arm1/joint_states``, ``/arm1/controller/internals``,
``/arm1/robust_pid_control/config`` — and two loops run side by side on one domain. ``/clock``
stays global (one ROS time per graph: ``use_sim_time`` nodes read ``/clock``). The config topic
is relative too, so each loop's recorder keeps its own loop's configuration. The ``*_TOPIC``
constants are the names at the root namespace, as the bags of an un-namespaced run hold them;
``in_namespace`` gives them for another namespace.
"""

JOINT_STATES = "joint_states"
JOINT_COMMAND = "joint_command"
TRAJECTORY = "joint_trajectory"
CLOCK = "/clock"
INTERNALS = "~/internals"             # private to the controller node
CONFIG = "robust_pid_control/config"
CONTROLLER_NODE = "controller"
LOOP_NAMES = (JOINT_STATES, JOINT_COMMAND, TRAJECTORY, INTERNALS, CONFIG, CLOCK)


def in_namespace(name, namespace="/", node=CONTROLLER_NODE):
    """The fully qualified topic of one of the names above in ``namespace`` (``~`` = ``node``'s)."""
    if name.startswith("/"):
        return name
    if name.startswith("~/"):
        name = f"{node}/{name[2:]}"
    return f"{namespace.rstrip('/')}/{name}"


def relative_name(name, node=CONTROLLER_NODE):
    """``name`` as another node of the loop's namespace writes it (``~/internals`` ->
    ``controller/internals``; relative and global names unchanged)."""
    return f"{node}/{name[2:]}" if name.startswith("~/") else name


def namespace_of(topic, name):
    """The namespace in which ``name`` (one of the names above) resolves to ``topic``, or None."""
    if name.startswith("/"):  # global: the same in every namespace
        return "/" if topic == name else None
    suffix = in_namespace(name)
    if topic == suffix:
        return "/"
    return topic[: -len(suffix)] if topic.endswith(suffix) and topic[: -len(suffix)].startswith("/") else None


def loop_name(topic):
    """Which of ``LOOP_NAMES`` ``topic`` is (in whatever namespace), or None."""
    return next((name for name in LOOP_NAMES if namespace_of(topic, name) is not None), None)


JOINT_STATES_TOPIC = in_namespace(JOINT_STATES)     # /joint_states
JOINT_COMMAND_TOPIC = in_namespace(JOINT_COMMAND)   # /joint_command
TRAJECTORY_TOPIC = in_namespace(TRAJECTORY)         # /joint_trajectory
CLOCK_TOPIC = CLOCK                                 # /clock
INTERNALS_TOPIC = in_namespace(INTERNALS)           # /controller/internals
CONFIG_TOPIC = in_namespace(CONFIG)                 # /robust_pid_control/config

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


def topic_type(topic):
    """The type of a loop topic in any namespace (``/arm1/joint_states``), or None."""
    name = loop_name(topic)
    return None if name is None else TOPIC_TYPES[in_namespace(name)]


def is_latched(topic):
    """True for the transient-local loop topics, in any namespace."""
    return loop_name(topic) in (TRAJECTORY, CONFIG)

DEFAULT_JOINT_NAMES = ("joint1", "joint2")
