"""BagWriter, message definitions, CDR packing and recovery, checked against rosbags, mcap and rclpy."""

import json
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from robust_pid_control import interface
from robust_pid_control.bag import definitions, messages
from robust_pid_control.bag.recovery import recover_messages
from robust_pid_control.bag.writer import BagError, BagExistsError, BagWriter, offered_qos

JOINTS = ["joint1", "joint2"]
LOOP_TYPES = sorted(set(interface.TOPIC_TYPES.values()))
NS = 1_000_000_000


def write_loop_bag(directory, compression="none", chunk_size=2048, steps=200):
    """A bag with every loop topic; returns ``{topic: [expected values per message]}``."""
    expected = {topic: [] for topic in interface.TOPIC_TYPES}
    with BagWriter(directory, "loop", compression=compression, chunk_size=chunk_size) as bag:
        for topic, type_name in interface.TOPIC_TYPES.items():
            latched = topic in interface.LATCHED_TOPICS
            bag.add_topic(topic, type_name, [offered_qos(durability="transient_local" if latched
                                                         else "volatile", depth=1 if latched else 10)])
        config = json.dumps({"node": "controller", "stamp_ns": 0, "parameters": {"law": "pid"}})
        bag.write(interface.CONFIG_TOPIC, messages.string_cdr(config), 1, 1)
        expected[interface.CONFIG_TOPIC].append(config)
        times = [0, NS // 2, NS]
        points = [[0.0, 0.1], [0.5, 0.6], [1.0, 1.1]]
        bag.write(interface.TRAJECTORY_TOPIC,
                  messages.joint_trajectory_cdr(2, JOINTS, times, points, velocities=points), 2, 2)
        expected[interface.TRAJECTORY_TOPIC].append((times, points))
        for step in range(steps):
            stamp = 5 * NS + step * 500_000  # 2 kHz
            position = [np.sin(step * 1e-3), np.cos(step * 1e-3)]
            velocity = [step * 0.25, -step * 0.25]
            effort = [1.0 / (step + 1), 2.0]
            bag.write(interface.CLOCK_TOPIC, messages.clock_cdr(stamp), stamp, stamp)
            expected[interface.CLOCK_TOPIC].append(stamp)
            bag.write(interface.JOINT_STATES_TOPIC,
                      messages.joint_state_cdr(stamp, JOINTS, position, velocity), stamp, stamp)
            expected[interface.JOINT_STATES_TOPIC].append((stamp, position, velocity, []))
            bag.write(interface.JOINT_COMMAND_TOPIC,
                      messages.joint_state_cdr(stamp, JOINTS, [], [], effort), stamp + 1, stamp)
            expected[interface.JOINT_COMMAND_TOPIC].append((stamp, [], [], effort))
            labels = [f"e/{joint}" for joint in JOINTS] + ["p_hat/p1", "b_hat", "lyapunov"]
            values = list(np.arange(len(labels), dtype=float) + step)
            bag.write(interface.INTERNALS_TOPIC,
                      messages.joint_state_cdr(stamp, labels, values, frame_id="robust_pid"),
                      stamp + 2, stamp)
            expected[interface.INTERNALS_TOPIC].append((stamp, values, labels))
        bag.add_metadata("robust_pid_control", {"controller": config})
    return expected


def check_joint_state(msg, want, topic):
    stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
    if topic == interface.INTERNALS_TOPIC:
        assert (stamp, list(msg.position), list(msg.name)) == want
        assert msg.header.frame_id == "robust_pid"
    else:
        assert (stamp, list(msg.position), list(msg.velocity), list(msg.effort)) == tuple(want)
        assert list(msg.name) == JOINTS


def check_decoded(topic, msg, want):
    """One decoded message (rosbags or mcap_ros2 object) equals what was written."""
    if topic == interface.CONFIG_TOPIC:
        assert msg.data == want
    elif topic == interface.CLOCK_TOPIC:
        assert msg.clock.sec * NS + msg.clock.nanosec == want
    elif topic == interface.TRAJECTORY_TOPIC:
        times, points = want
        assert list(msg.joint_names) == JOINTS
        assert [p.time_from_start.sec * NS + p.time_from_start.nanosec for p in msg.points] == times
        assert [list(p.positions) for p in msg.points] == points
        assert [list(p.velocities) for p in msg.points] == points
        assert all(len(p.accelerations) == 0 and len(p.effort) == 0 for p in msg.points)
    else:
        check_joint_state(msg, want, topic)


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_loop_bag_reads_back_with_rosbags_and_mcap(tmp_path, compression):
    expected = write_loop_bag(tmp_path, compression)
    bag_dir = tmp_path / "loop"
    assert sorted(p.name for p in bag_dir.iterdir()) == ["loop_0.mcap", "metadata.yaml"]
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {topic: len(values) for topic, values in expected.items()}

    # rosbags: the bag directory, with metadata.yaml.
    seen = {topic: [] for topic in expected}
    with AnyReader([bag_dir]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == interface.TOPIC_TYPES
        for connection, _timestamp, raw in reader.messages():
            seen[connection.topic].append(reader.deserialize(raw, connection.msgtype))
    for topic, values in expected.items():
        assert len(seen[topic]) == len(values), topic
        for msg, want in zip(seen[topic], values, strict=True):
            check_decoded(topic, msg, want)

    # mcap + mcap_ros2: the .mcap file alone.
    seen = {topic: [] for topic in expected}
    with open(bag_dir / "loop_0.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == "ros2" and header.library.startswith("robust_pid_control.bag")
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
            assert schema.data.decode() == definitions.installed_definition(schema.name)
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
            profiles = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            latched = channel.topic in interface.LATCHED_TOPICS
            assert profiles[0]["durability"] == ("transient_local" if latched else "volatile")
            assert profiles[0]["reliability"] == "reliable"
        assert {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()} \
            == counts
        for _schema, channel, _message, msg in reader.iter_decoded_messages(log_time_order=False):
            seen[channel.topic].append(msg)
        records = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
    for topic, values in expected.items():
        for msg, want in zip(seen[topic], values, strict=True):
            check_decoded(topic, msg, want)
    assert json.loads(records["robust_pid_control"]["controller"])["parameters"] == {"law": "pid"}
    assert yaml.safe_load(records["rosbag2"]["serialized_metadata"]) == info


def test_metadata_yaml_has_rosbag2_version_9_fields(tmp_path):
    expected = write_loop_bag(tmp_path, steps=10)
    info = yaml.safe_load((tmp_path / "loop" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == ["loop_0.mcap"]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["custom_data"] is None
    total = sum(len(values) for values in expected.values())
    assert info["message_count"] == total
    last_log = 5 * NS + 9 * 500_000 + 2
    assert info["starting_time"] == {"nanoseconds_since_epoch": 1}
    assert info["duration"] == {"nanoseconds": last_log - 1}
    assert info["files"] == [{"path": "loop_0.mcap", "starting_time": {"nanoseconds_since_epoch": 1},
                              "duration": {"nanoseconds": last_log - 1}, "message_count": total}]
    for entry in info["topics_with_message_count"]:
        topic = entry["topic_metadata"]
        assert topic["type"] == interface.TOPIC_TYPES[topic["name"]]
        assert topic["serialization_format"] == "cdr"
        assert topic["type_description_hash"] == definitions.VENDORED_TYPE_HASHES[topic["type"]]
        [profile] = topic["offered_qos_profiles"]
        assert set(profile) == {"history", "depth", "reliability", "durability", "deadline", "lifespan",
                                "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"}


# -- definitions -------------------------------------------------------------------------------

@pytest.mark.parametrize("type_name", sorted(definitions.VENDORED_MSG_TEXTS))
def test_vendored_msg_texts_equal_the_installed_files(type_name):
    assert definitions.VENDORED_MSG_TEXTS[type_name] == definitions.installed_msg_text(type_name)


@pytest.mark.parametrize("type_name", LOOP_TYPES)
def test_vendored_definitions_and_hashes_equal_the_installed_ones(type_name):
    assert definitions.message_definition(type_name) == definitions.installed_definition(type_name)
    package, namespace, name = definitions.split_type_name(type_name)
    from ament_index_python.packages import get_package_share_directory

    rosidl = json.loads((Path(get_package_share_directory(package)) / namespace / f"{name}.json").read_text())
    assert definitions.VENDORED_TYPE_HASHES[type_name] == rosidl["type_hashes"][0]["hash_string"]


def test_definition_layout_is_rosbag2s():
    text = definitions.message_definition("trajectory_msgs/msg/JointTrajectory")
    sections = text.split("\n" + "=" * 80 + "\n")
    assert [s.splitlines()[0] for s in sections[1:]] == [
        "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time",
        "MSG: trajectory_msgs/JointTrajectoryPoint", "MSG: builtin_interfaces/Duration"]
    assert sections[0] == definitions.installed_msg_text("trajectory_msgs/msg/JointTrajectory")


def test_any_installed_type_gets_a_definition_mcap_ros2_can_decode(tmp_path):
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import serialize_message

    msg = PoseStamped()
    msg.header.frame_id = "world"
    msg.pose.position.x = 1.5
    msg.pose.orientation.w = 1.0
    with BagWriter(tmp_path, "pose") as bag:
        bag.add_topic("/pose", "geometry_msgs/msg/PoseStamped")
        bag.write("/pose", serialize_message(msg), 10, 10)
    text = definitions.message_definition("geometry_msgs/msg/PoseStamped")
    assert "MSG: geometry_msgs/Pose\n" in text and "MSG: geometry_msgs/Quaternion\n" in text
    [(_message, decoded)] = list(recover_messages(tmp_path / "pose" / "pose_0.mcap").decoded_messages())
    assert decoded.header.frame_id == "world"
    assert (decoded.pose.position.x, decoded.pose.orientation.w) == (1.5, 1.0)
    with pytest.raises(definitions.DefinitionNotFoundError):
        definitions.message_definition("no_such_pkg/msg/Nothing")


# -- CDR packing vs rclpy ----------------------------------------------------------------------

class _PaddingRecorder(messages._CdrWriter):
    """A CDR writer that remembers which bytes are alignment padding."""

    padding: ClassVar[list] = []

    def align(self, size):
        start = len(self.buffer)
        super().align(size)
        _PaddingRecorder.padding.extend(range(start, len(self.buffer)))


def assert_same_cdr(ours, msg, monkeypatch, build):
    """``ours`` is what rclpy means for ``msg``: same bytes except padding, same message back.

    rclpy's serialize_message leaves alignment padding uninitialized and sizes its buffer by an
    upper-bound estimate (trailing garbage), so its bytes are compared outside padding only.
    """
    from rclpy.serialization import deserialize_message, serialize_message

    monkeypatch.setattr(messages, "_CdrWriter", _PaddingRecorder)
    messages._joint_state_prefix.cache_clear()
    _PaddingRecorder.padding = []
    assert build() == ours
    theirs = serialize_message(msg)
    assert len(theirs) >= len(ours)
    mask = np.ones(len(ours), dtype=bool)
    mask[_PaddingRecorder.padding] = False
    ours_array, theirs_array = np.frombuffer(ours, np.uint8), np.frombuffer(theirs[:len(ours)], np.uint8)
    assert np.array_equal(ours_array[mask], theirs_array[mask])
    assert not ours_array[~mask].any()  # our padding is zero, deterministic
    assert deserialize_message(ours, type(msg)) == msg
    messages._joint_state_prefix.cache_clear()


def rosbags_round_trip(cdr, type_name):
    """``cdr`` decoded and re-encoded by rosbags (an independent CDR implementation, zero padding)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    return bytes(store.serialize_cdr(store.deserialize_cdr(cdr, type_name), type_name))


JOINT_STATE_CASES = [
    (0, [], [], [], [], ""),
    (123_456_789_012, JOINTS, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0], ""),
    (5, ["a"], [1.5], [], [2.5], "pid"),
    (7, ["abc", "de", "f"], [], [1.0, 2.0, 3.0], [], "robust_pid"),
    (-1, ["j" * 7], [np.nan], [np.inf], [-0.0], "xy"),
]


@pytest.mark.parametrize("case", JOINT_STATE_CASES)
def test_joint_state_cdr_matches_rclpy(case, monkeypatch):
    from sensor_msgs.msg import JointState

    stamp, names, position, velocity, effort, frame_id = case
    msg = JointState(name=names, position=position, velocity=velocity, effort=effort)
    msg.header.stamp.sec, msg.header.stamp.nanosec = messages.split_stamp(stamp)
    msg.header.frame_id = frame_id

    def build():
        return messages.joint_state_cdr(stamp, names, position, velocity, effort, frame_id)

    ours = build()
    if not np.isnan(position).any():  # NaN != NaN defeats the message equality check
        assert_same_cdr(ours, msg, monkeypatch, build)
    assert ours == rosbags_round_trip(ours, "sensor_msgs/msg/JointState")
    assert messages.header_stamp_ns(ours) == stamp


def test_trajectory_clock_and_string_cdr_match_rclpy(monkeypatch):
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    names = ["j1", "j2", "j3"]
    times = [k * NS + 10 for k in range(3)]
    positions = [[k, k + 1.0, k + 2.0] for k in range(3)]
    velocities = [[0.5 * k] * 3 if k != 1 else [] for k in range(3)]
    msg = JointTrajectory(joint_names=names)
    msg.header.stamp.sec = 1
    for k in range(3):
        point = JointTrajectoryPoint(positions=positions[k], velocities=velocities[k])
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(times[k], NS)
        msg.points.append(point)

    def trajectory():
        return messages.joint_trajectory_cdr(NS, names, times, positions, velocities)

    assert_same_cdr(trajectory(), msg, monkeypatch, trajectory)
    assert trajectory() == rosbags_round_trip(trajectory(), "trajectory_msgs/msg/JointTrajectory")
    clock = Clock(clock=Time(sec=3, nanosec=7))
    stamp = 3 * NS + 7
    assert_same_cdr(messages.clock_cdr(stamp), clock, monkeypatch, lambda: messages.clock_cdr(stamp))
    for text in ["", "x", "héllo", "abcd", json.dumps({"node": "controller"})]:
        ours = messages.string_cdr(text)
        assert_same_cdr(ours, String(data=text), monkeypatch, lambda text=text: messages.string_cdr(text))
        assert messages.string_from_cdr(ours) == text


# -- errors and crash safety -------------------------------------------------------------------

def test_existing_bag_is_not_overwritten_unless_asked(tmp_path):
    BagWriter(tmp_path, "bag").close()
    with pytest.raises(BagExistsError, match=str(tmp_path / "bag")):
        BagWriter(tmp_path, "bag")
    with BagWriter(tmp_path, "bag", overwrite=True) as bag:
        bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        bag.write("/clock", messages.clock_cdr(1), 1, 1)
    assert recover_messages(tmp_path / "bag" / "bag_0.mcap").closed
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("keep me")
    with pytest.raises(BagError, match="not a bag directory"):
        BagWriter(tmp_path, "notes", overwrite=True)
    assert (tmp_path / "notes" / "todo.txt").read_text() == "keep me"


def test_unwritable_directory_is_an_error_naming_the_path(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(BagError, match=str(blocker / "sub" / "bag")):
        BagWriter(blocker / "sub", "bag")


def test_disk_full_raises_and_never_pretends_the_bag_is_complete(tmp_path):
    bag = BagWriter(tmp_path, "bag", chunk_size=1024)
    bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    bag._file._file.close()
    bag._file._file = open("/dev/full", "wb")  # every flush fails with ENOSPC, like a full disk
    with pytest.raises(BagError, match=str(tmp_path / "bag" / "bag_0.mcap")):
        for step in range(1000):
            bag.write("/joint_states", messages.joint_state_cdr(step, JOINTS, [1.0, 2.0]), step, step)
    with pytest.raises(BagError):
        bag.write("/joint_states", messages.joint_state_cdr(0, JOINTS, [1.0, 2.0]), 0, 0)
    with pytest.raises(BagError, match="without summary"):
        bag.close()
    bag.close()  # idempotent
    assert not (tmp_path / "bag" / "metadata.yaml").exists()


def test_each_complete_chunk_reaches_the_os_before_close(tmp_path):
    bag = BagWriter(tmp_path, "bag", chunk_size=2048)
    bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    path = tmp_path / "bag" / "bag_0.mcap"
    written = 0
    while written < 200:
        bag.write("/joint_states", messages.joint_state_cdr(written, JOINTS, [1.0, 2.0]), written, written)
        written += 1
    # Read through a separate file descriptor while the writer is still open: only flushed
    # (OS-visible) bytes count, as after a SIGKILL.
    recovered = recover_messages(path)
    assert not recovered.closed and "was not closed" in recovered.problem
    stamps = [m.publish_time_ns for m in recovered.messages]
    per_chunk = 2048 // len(messages.joint_state_cdr(0, JOINTS, [1.0, 2.0]))
    assert stamps == list(range(len(stamps)))
    assert written - len(stamps) <= per_chunk + 1  # only the chunk in progress is missing
    bag.close()
    assert len(recover_messages(path).messages) == written


def test_truncated_file_recovers_the_complete_chunks(tmp_path):
    with BagWriter(tmp_path, "bag", chunk_size=1024) as bag:
        bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for step in range(500):
            bag.write("/clock", messages.clock_cdr(step), step, step)
    path = tmp_path / "bag" / "bag_0.mcap"
    data = path.read_bytes()
    torn = tmp_path / "torn.mcap"
    torn.write_bytes(data[: len(data) // 2])
    recovered = recover_messages(torn)
    assert not recovered.closed and recovered.error
    stamps = [m.publish_time_ns for m in recovered.messages]
    assert 0 < len(stamps) < 500 and stamps == list(range(len(stamps)))


def test_write_to_unknown_topic_or_after_close_fails(tmp_path):
    bag = BagWriter(tmp_path, "bag")
    with pytest.raises(BagError, match="/nope"):
        bag.write("/nope", b"", 0, 0)
    bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    assert bag.add_topic("/clock", "rosgraph_msgs/msg/Clock") == 1
    with pytest.raises(BagError, match="already"):
        bag.add_topic("/clock", "std_msgs/msg/String")
    bag.close()
    with pytest.raises(BagError, match="closed"):
        bag.write("/clock", messages.clock_cdr(0), 0, 0)
