"""ros2msg message definitions (with dependencies) for MCAP schemas, built the way rosbag2 does.

rosbag2 (Jazzy, ``LocalMessageDefinitionSource``) stores a type's schema as the text of its
``.msg`` file followed, for each dependency not yet seen (depth first, dependencies of one file
in sorted order), by a line of 80 ``=``, a line ``MSG: <pkg>/<Type>`` (the name as written in
the field) and that dependency's text. The loop's types are vendored below so that writing a
bag needs no ROS install; any other type is read from the ``.msg`` files the ament index finds.
"""

import json
import re
from pathlib import Path

SCHEMA_ENCODING = "ros2msg"
DELIMITER = "=" * 80

# A field's type at the start of a line ("foo_msgs/Bar" in "foo_msgs/Bar[] bar"): rosbag2's regex.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVE_TYPES = frozenset((
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string",
))
# rosbag2 gives up past this depth (ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH).
_MAX_DEPTH = 50


class DefinitionNotFoundError(LookupError):
    """No ``.msg`` file for a type: neither vendored nor installed."""


# Type description hashes (REP 2011) of the loop's types, as rosidl writes them to <Type>.json.
VENDORED_TYPE_HASHES = {
    "sensor_msgs/msg/JointState":
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "trajectory_msgs/msg/JointTrajectory":
        "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e",
    "rosgraph_msgs/msg/Clock":
        "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
    "std_msgs/msg/String":
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
}

# The .msg files of the loop's types and their dependencies, verbatim (Jazzy).
VENDORED_MSG_TEXTS = {
    "sensor_msgs/msg/JointState": """\
# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# Each joint is uniquely identified by its name
# The header specifies the time at which the joint states were recorded. All the joint states
# in one message have to be recorded at the same time.
#
# This message consists of a multiple arrays, one for each part of the joint state.
# The goal is to make each of the fields optional. When e.g. your joints have no
# effort associated with them, you can leave the effort array empty.
#
# All arrays in this message should have the same size, or be empty.
# This is the only way to uniquely associate the joint name with the correct
# states.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
""",
    "std_msgs/msg/Header": """\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
""",
    "builtin_interfaces/msg/Time": """\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.\x20
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
""",
    "builtin_interfaces/msg/Duration": """\
# Duration defines a period between two time points.
# Messages of this datatype are of ROS Time following this design:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.\x20
# e.g.
# The duration -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The duration 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
""",
    "trajectory_msgs/msg/JointTrajectory": """\
# The header is used to specify the coordinate frame and the reference time for
# the trajectory durations
std_msgs/Header header

# The names of the active joints in each trajectory point. These names are
# ordered and must correspond to the values in each trajectory point.
string[] joint_names

# Array of trajectory points, which describe the positions, velocities,
# accelerations and/or efforts of the joints at each time point.
JointTrajectoryPoint[] points
""",
    "trajectory_msgs/msg/JointTrajectoryPoint": """\
# Each trajectory point specifies either positions[, velocities[, accelerations]]
# or positions[, effort] for the trajectory to be executed.
# All specified values are in the same order as the joint names in JointTrajectory.msg.

# Single DOF joint positions for each joint relative to their "0" position.
# The units depend on the specific joint type: radians for revolute or
# continuous joints, and meters for prismatic joints.
float64[] positions

# The rate of change in position of each joint. Units are joint type dependent.
# Radians/second for revolute or continuous joints, and meters/second for
# prismatic joints.
float64[] velocities

# Rate of change in velocity of each joint. Units are joint type dependent.
# Radians/second^2 for revolute or continuous joints, and meters/second^2 for
# prismatic joints.
float64[] accelerations

# The torque or the force to be applied at each joint. For revolute/continuous
# joints effort denotes a torque in newton-meters. For prismatic joints, effort
# denotes a force in newtons.
float64[] effort

# Desired time from the trajectory start to arrive at this trajectory point.
builtin_interfaces/Duration time_from_start
""",
    "rosgraph_msgs/msg/Clock": """\
# This message communicates the current time.
#
# For more information, see https://design.ros2.org/articles/clock_and_time.html.
builtin_interfaces/Time clock
""",
    "std_msgs/msg/String": """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string data
""",
}


def split_type_name(type_name):
    """``"pkg/msg/Type"`` or ``"pkg/Type"`` -> ``(pkg, "msg", Type)``."""
    parts = type_name.split("/")
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    if len(parts) == 3 and all(parts):
        return parts[0], parts[1], parts[2]
    raise DefinitionNotFoundError(f"type name {type_name!r} is not of the form pkg/msg/Type")


def canonical_type_name(type_name):
    """``"pkg/Type"`` -> ``"pkg/msg/Type"`` (the key used by the vendored tables)."""
    return "/".join(split_type_name(type_name))


def installed_msg_text(type_name):
    """Text of the installed ``.msg`` file of ``type_name``, found through the ament index."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    package, namespace, name = split_type_name(type_name)
    try:
        share = Path(get_package_share_directory(package))
    except (PackageNotFoundError, LookupError, ValueError) as error:
        raise DefinitionNotFoundError(f"package {package!r} of {type_name} not found: {error}") from None
    path = share / namespace / f"{name}.msg"
    if not path.is_file():
        raise DefinitionNotFoundError(f"no .msg file for {type_name} at {path}")
    return path.read_text(encoding="utf-8")


def vendored_msg_text(type_name):
    """Text of a vendored ``.msg`` file (the loop's types and their dependencies)."""
    try:
        return VENDORED_MSG_TEXTS[canonical_type_name(type_name)]
    except KeyError:
        raise DefinitionNotFoundError(f"{type_name} is not vendored") from None


def _dependencies(text, package):
    """Non-primitive field types of one .msg text, sorted (rosbag2 keeps them in a std::set)."""
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(found)


def full_definition(type_name, load_text):
    """The complete ros2msg schema text of ``type_name``; ``load_text(type) -> .msg text``."""
    seen = set()

    def append_recursive(current, depth):
        if depth <= 0:
            raise DefinitionNotFoundError(f"reached max recursion depth resolving {type_name}")
        text = load_text(current)
        result = text
        for dependency in _dependencies(text, split_type_name(current)[0]):
            if dependency not in seen:
                seen.add(dependency)
                result += f"\n{DELIMITER}\nMSG: {dependency}\n" + append_recursive(dependency, depth - 1)
        return result

    return append_recursive(type_name, _MAX_DEPTH)


def installed_definition(type_name):
    """Complete ros2msg definition of any type from the installed .msg files."""
    return full_definition(type_name, installed_msg_text)


def message_definition(type_name):
    """Complete ros2msg definition: vendored for the loop's types, else from the install."""
    try:
        return full_definition(type_name, vendored_msg_text)
    except DefinitionNotFoundError:
        return installed_definition(type_name)


def type_description_hash(type_name):
    """RIHS01 hash of ``type_name`` from rosidl's ``<Type>.json`` (vendored first); "" if unknown."""
    canonical = canonical_type_name(type_name)
    if canonical in VENDORED_TYPE_HASHES:
        return VENDORED_TYPE_HASHES[canonical]
    try:
        from ament_index_python.packages import get_package_share_directory

        package, namespace, name = split_type_name(type_name)
        path = Path(get_package_share_directory(package)) / namespace / f"{name}.json"
        for entry in json.loads(path.read_text(encoding="utf-8"))["type_hashes"]:
            if entry["type_name"] == canonical:
                return entry["hash_string"]
    except (LookupError, OSError, ValueError, KeyError):
        pass
    return ""
