"""The recorder node as a real process: lossless recording, latched config, clean shutdown, errors."""

import ctypes
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from node_helpers import HANG_GUARD_S
from rosbags.highlevel import AnyReader
from test_bag_compression import chunk_compressions

from robust_pid_control.bag.recovery import recover_messages

RECORDER = [sys.executable, "-m", "robust_pid_control.nodes.recorder"]
READY = "recording "

# A test publisher: latches a config JSON on /robust_pid_control/config (before the recorder
# exists), waits for a /joint_states subscriber, publishes COUNT JointStates at RATE Hz with
# header.stamp = step index (ns) and position = [i, -i], waits until all are acknowledged,
# prints "done <count>" and stays alive (keeping the latched sample) until SIGINT.
PUBLISHER = r"""
import json, signal, sys, time
import rclpy
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

count, rate = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("test_publisher")
latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
config = node.create_publisher(String, "/robust_pid_control/config", latched)
config.publish(String(data=json.dumps({"node": "test_publisher", "stamp_ns": 0,
                                       "parameters": {"count": count}})))
print("config published", flush=True)
# Keep every sample until acknowledged: a fast burst must not overwrite the writer history.
states = node.create_publisher(JointState, "/joint_states",
                               QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                          reliability=ReliabilityPolicy.RELIABLE))
while states.get_subscription_count() == 0:
    rclpy.spin_once(node, timeout_sec=0.01)
time.sleep(0.3)  # let the reliable match complete on both sides
period = 1.0 / rate if rate > 0 else 0.0
start = time.perf_counter()
for i in range(count):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(i, 1_000_000_000)
    msg.name = ["joint1", "joint2"]
    msg.position = [float(i), -float(i)]
    msg.velocity = [0.5 * i, 0.0]
    msg.effort = []
    states.publish(msg)
    if period:
        delay = start + (i + 1) * period - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
elapsed = time.perf_counter() - start
acked = states.wait_for_all_acked(Duration(seconds=30))
print(f"done {count} {elapsed:.6f} {acked}", flush=True)
signal.signal(signal.SIGINT, lambda *_: sys.exit(0))
while True:
    time.sleep(0.1)
"""


class LineReader:
    """Collects a process's output lines on a thread so the test can wait for one."""

    def __init__(self, stream):
        self.lines = []
        self._condition = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream):
        for line in stream:
            with self._condition:
                self.lines.append(line.rstrip("\n"))
                self._condition.notify_all()

    def wait_for(self, text, timeout_s):
        """The first line containing ``text``; fails the test after ``timeout_s`` (at least
        ``HANG_GUARD_S``: a deadline only guards against a hang)."""
        timeout_s = max(timeout_s, HANG_GUARD_S)
        deadline = time.monotonic() + timeout_s
        with self._condition:
            while True:
                for line in self.lines:
                    if text in line:
                        return line
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise AssertionError(f"no line with {text!r} within {timeout_s} s; got {self.lines}")
                self._condition.wait(remaining)

    def text(self):
        self._thread.join(timeout=5)
        return "\n".join(self.lines)


def start(command, *extra, env=None):
    """Start a process with the test's environment (its ROS_DOMAIN_ID) plus ``env``; stdout and
    stderr piped."""
    process = subprocess.Popen([*command, *extra], env={**os.environ, **(env or {})}, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    process.out = LineReader(process.stdout)
    process.err = LineReader(process.stderr)
    return process


def start_recorder(directory, *parameters):
    args = ["--ros-args", "-p", f"output_directory:={directory}", "-p", "bag_name:=bag"]
    for parameter in parameters:
        args += ["-p", parameter]
    return start(RECORDER, *args)


def start_publisher(count, rate_hz):
    return start([sys.executable, "-c", PUBLISHER], str(count), str(rate_hz))


def stop(process, timeout_s=HANG_GUARD_S):
    """SIGINT, then wait; returns the exit status (kills and fails if it hangs)."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        raise AssertionError("process did not exit after SIGINT") from None


def read_bag(bag_dir):
    """``{topic: [(log_time, publish_time, decoded), ...]}`` from the bag's MCAP file (summary required)."""
    topics = {}
    with open(bag_dir / "bag_0.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None, "bag has no summary: it was not finalized"
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            topics.setdefault(channel.topic, []).append((message.log_time, message.publish_time, decoded))
        metadata = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
    return topics, metadata


@pytest.mark.parametrize("count, rate_hz", [(3000, 2000.0)])
def test_records_every_message_and_the_latched_config(tmp_path, ros_domain, count, rate_hz):
    publisher = start_publisher(count, rate_hz)
    recorder = None
    try:
        publisher.out.wait_for("config published", 30)
        recorder = start_recorder(tmp_path, "topics:=[/joint_states,/robust_pid_control/config]")
        ready = recorder.err.wait_for(READY, 30)
        assert f"recording 2 topics to {tmp_path / 'bag'}" in ready
        done = publisher.out.wait_for("done", 60).split()
        assert done[3] == "True", "publisher's messages were not all acknowledged"
        assert stop(recorder) == 0, recorder.err.text()
    finally:
        stop(publisher)
        if recorder is not None and recorder.poll() is None:
            recorder.kill()

    bag_dir = tmp_path / "bag"
    topics, metadata = read_bag(bag_dir)
    states = topics["/joint_states"]
    assert len(states) == count
    assert [publish for _log, publish, _msg in states] == list(range(count))
    for index, (_log, _publish, msg) in enumerate(states):
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == index
        assert list(msg.name) == ["joint1", "joint2"]
        assert list(msg.position) == [float(index), -float(index)]
        assert list(msg.velocity) == [0.5 * index, 0.0]
    logs = [log for log, _publish, _msg in states]
    assert logs == sorted(logs) and logs[0] > 0  # node clock (wall time here)

    [(_log, _publish, config)] = topics["/robust_pid_control/config"]
    assert json.loads(config.data)["node"] == "test_publisher"
    assert json.loads(metadata["robust_pid_control"]["test_publisher"])["parameters"] == {"count": count}

    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {"/joint_states": count, "/robust_pid_control/config": 1}
    # zstd chunks by default (rosbag2's fields stay empty for chunk compression); rosbags reads them.
    assert set(chunk_compressions(bag_dir / "bag_0.mcap")) == {"zstd"}
    assert (info["compression_format"], info["compression_mode"]) == ("", "")
    with AnyReader([bag_dir]) as reader:
        assert sum(1 for _message in reader.messages()) == count + 1
    offered = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
               for t in info["topics_with_message_count"]}
    assert offered["/robust_pid_control/config"][0]["durability"] == "transient_local"
    # DDS discovery does not carry history; rosbag2 records it as "unknown" as well.
    assert offered["/joint_states"][0]["reliability"] == "reliable"
    assert offered["/joint_states"][0]["history"] == "unknown"


def test_stamp_log_times_are_each_messages_stamp_or_the_latest_before_it(tmp_path, ros_domain):
    """log_time:=stamp (experiment's lockstep recording): no /clock needed; a message without a
    header (the config String) gets the latest stamp written before it (0 before any)."""
    count = 500
    publisher = start_publisher(count, 2000.0)
    recorder = None
    try:
        publisher.out.wait_for("config published", 30)
        recorder = start_recorder(tmp_path, "topics:=[/joint_states,/robust_pid_control/config]", "log_time:=stamp",
                                  "use_sim_time:=true")   # ignored for the log times: no /clock is published here
        recorder.err.wait_for(READY, 30)
        assert publisher.out.wait_for("done", 60).split()[3] == "True"
        assert stop(recorder) == 0, recorder.err.text()
    finally:
        stop(publisher)
        if recorder is not None and recorder.poll() is None:
            recorder.kill()
    with open(tmp_path / "bag" / "bag_0.mcap", "rb") as stream:     # in the order written (= received)
        written = [(channel.topic, message.log_time, message.publish_time, decoded) for _schema, channel, message,
                   decoded in make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                       log_time_order=False)]
    states = [(log, publish, msg) for topic, log, publish, msg in written if topic == "/joint_states"]
    assert [(log, publish) for log, publish, _msg in states] == [(i, i) for i in range(count)]
    [config_at] = [index for index, (topic, *_rest) in enumerate(written) if topic == "/robust_pid_control/config"]
    before = [stamp for topic, stamp, _publish, _msg in written[:config_at] if topic == "/joint_states"]
    assert written[config_at][1] == max(before, default=0)


def test_sigkill_leaves_a_bag_readable_up_to_the_last_chunk(tmp_path, ros_domain):
    count, chunk_size = 4000, 4096
    # A recorded JointState here takes ~120 bytes: one chunk holds ~34; allow two chunks' worth.
    at_most_lost = 2 * chunk_size // 120
    publisher = start_publisher(count, 0)
    recorder = None
    mcap_path = tmp_path / "bag" / "bag_0.mcap"
    try:
        publisher.out.wait_for("config published", 30)
        # Small chunks: many complete chunks are on disk when the recorder dies.
        recorder = start_recorder(tmp_path, "topics:=[/joint_states]", f"chunk_size:={chunk_size}")
        recorder.err.wait_for(READY, 30)
        assert publisher.out.wait_for("done", 60).split()[3] == "True", "publisher's messages not all acknowledged"
        # Acknowledged = in the recorder's reader; wait until its complete chunks are on disk.
        deadline = time.monotonic() + 60
        while len(recover_messages(mcap_path).messages) < count - at_most_lost:
            assert time.monotonic() < deadline, "the recorder did not write its chunks within 60 s"
            time.sleep(0.1)
        on_disk = len(recover_messages(mcap_path).messages)
        recorder.kill()
        recorder.wait(timeout=HANG_GUARD_S)
    finally:
        stop(publisher)
        if recorder is not None and recorder.poll() is None:
            recorder.kill()
    assert not (tmp_path / "bag" / "metadata.yaml").exists()
    recovered = recover_messages(mcap_path)
    assert not recovered.closed
    assert "was not closed" in recovered.problem
    stamps = [message.publish_time_ns for message in recovered.messages]
    # Every complete chunk is there, in order and without gaps; at most the open chunk is lost.
    assert len(stamps) >= on_disk >= count - at_most_lost
    assert stamps == list(range(len(stamps)))
    for message, decoded in recovered.decoded_messages():
        assert list(decoded.position) == [float(message.publish_time_ns), -float(message.publish_time_ns)]


def test_existing_bag_is_an_error_naming_the_path(tmp_path, ros_domain):
    (tmp_path / "bag").mkdir()
    recorder = start_recorder(tmp_path)
    assert recorder.wait(timeout=HANG_GUARD_S) == 2
    error = recorder.err.text()
    assert error.count("\n") == 0, error  # one line, no traceback
    assert "recorder: error: bag_name=" in error and str(tmp_path / "bag") in error


def without_dac_override():
    """preexec_fn: drop the capabilities that let root ignore file permissions (from the
    bounding set, so the exec'd program lacks them), so a read-only directory is read-only."""
    libc = ctypes.CDLL(None, use_errno=True)
    for capability in (CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH):
        if libc.prctl(PR_CAPBSET_DROP, capability, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP) failed")


PR_CAPBSET_DROP, CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH = 24, 1, 2  # <linux/prctl.h>, <linux/capability.h>


def unusable_directory(tmp_path, kind):
    """An output directory the recorder cannot create its bag in."""
    if kind == "read-only":
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        return locked
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    return blocker / "runs"  # its parent is a regular file


@pytest.mark.parametrize("kind", ["read-only", "under-a-file"])
def test_unwritable_output_directory_is_an_error_naming_the_path(tmp_path, ros_domain, kind):
    directory = unusable_directory(tmp_path, kind)
    command = [*RECORDER, "--ros-args", "-p", f"output_directory:={directory}", "-p", "bag_name:=bag"]
    # As root (CI), the recorder runs without the capability to override permissions.
    result = subprocess.run(command, capture_output=True, text=True, timeout=HANG_GUARD_S,
                            preexec_fn=without_dac_override if os.geteuid() == 0 else None)
    assert result.returncode == 2, result.stderr
    error = result.stderr.strip()
    assert error.count("\n") == 0, error  # one line, no traceback
    assert error.startswith("recorder: error: output_directory=") and str(directory / "bag") in error


def test_bad_parameter_names_parameter_value_and_rule(tmp_path, ros_domain):
    recorder = start_recorder(tmp_path, "compression:=brotli")
    assert recorder.wait(timeout=HANG_GUARD_S) == 2
    error = recorder.err.text()
    assert "compression='brotli': must be one of zstd, lz4, none" in error
    assert not (tmp_path / "bag").exists()


def test_second_sigint_during_shutdown_is_harmless(tmp_path, ros_domain):
    recorder = start_recorder(tmp_path)
    recorder.err.wait_for(READY, 30)
    # Keep signalling while it shuts down (close, rclpy shutdown), as ros2 launch + a terminal do.
    for signum in [signal.SIGINT] * 20 + [signal.SIGTERM] * 5:
        if recorder.poll() is not None:
            break
        recorder.send_signal(signum)
        time.sleep(0.002)
    assert recorder.wait(timeout=HANG_GUARD_S) == 0
    error = recorder.err.text()
    assert "Traceback" not in error and "KeyboardInterrupt" not in error, error
    assert (Path(tmp_path) / "bag" / "metadata.yaml").is_file()


LATE_PUBLISHER = r"""
import signal, sys, time
import rclpy
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

rclpy.init()
node = rclpy.create_node("late_publisher")
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
publisher = node.create_publisher(String, "/late/topic", qos)
publisher.publish(String(data="arrived late"))
print("published", flush=True)
# The recorder subscribes once it learns the type: the latched sample then goes to it.
while publisher.get_subscription_count() == 0:
    time.sleep(0.01)
print("acknowledged", publisher.wait_for_all_acked(Duration(seconds=60)), flush=True)
signal.signal(signal.SIGINT, lambda *_: sys.exit(0))
while True:
    time.sleep(0.1)
"""


def test_topic_of_unknown_type_is_recorded_once_it_appears(tmp_path, ros_domain):
    recorder = start_recorder(tmp_path, "topics:=[/joint_states,/late/topic]")
    publisher = None
    try:
        # Only /joint_states has a known type before any publisher exists.
        assert "recording 1 topics to" in recorder.err.wait_for(READY, 30)
        publisher = start([sys.executable, "-c", LATE_PUBLISHER])
        publisher.out.wait_for("published", 30)
        recorder.err.wait_for("recording /late/topic (std_msgs/msg/String)", 30)
        # Acknowledged = in the recorder's reader, which the recorder drains before closing.
        assert publisher.out.wait_for("acknowledged", 90) == "acknowledged True"
        assert stop(recorder) == 0
    finally:
        if publisher is not None:
            stop(publisher)
        if recorder.poll() is None:
            recorder.kill()
    topics, _metadata = read_bag(tmp_path / "bag")
    assert [msg.data for _log, _publish, msg in topics["/late/topic"]] == ["arrived late"]
    assert "/joint_states" not in topics  # subscribed, but nothing was published


# A test clock: /clock = i ms, then /joint_states stamped i ms, for i = 1..COUNT, each
# acknowledged by the recorder before the next is published. A Fast DDS writer asks for
# acknowledgements every heartbeat period (3 s by default): FAST_HEARTBEAT makes it 1 ms.
FAST_HEARTBEAT = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="fast_heartbeat" is_default_profile="true">
    <times><heartbeatPeriod><sec>0</sec><nanosec>1000000</nanosec></heartbeatPeriod></times>
  </data_writer>
</profiles>
"""
SIM_CLOCK = r"""
import sys, time
import rclpy
from rclpy.duration import Duration
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

count = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node("test_sim_clock")
qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
clock, states = node.create_publisher(Clock, "/clock", qos), node.create_publisher(JointState, "/joint_states", qos)
while clock.get_subscription_count() == 0 or states.get_subscription_count() == 0:
    time.sleep(0.01)
time.sleep(0.3)
for i in range(1, count + 1):
    tick = Clock()
    tick.clock.nanosec = i * 1_000_000
    clock.publish(tick)
    # Acknowledged before the next message: the recorder receives tick, state, tick, ... in this
    # order on any machine (DDS orders one writer's samples, not two writers').
    acked = clock.wait_for_all_acked(Duration(seconds=30))
    state = JointState(name=["joint1"], position=[float(i)])
    state.header.stamp.nanosec = i * 1_000_000
    states.publish(state)
    acked = states.wait_for_all_acked(Duration(seconds=30)) and acked
    if not acked:
        break
print("done", acked, flush=True)
time.sleep(0.5)
"""


def test_sim_time_log_times_are_the_clock_received_before_each_message(tmp_path, ros_domain):
    from node_helpers import RosSession

    count = 500
    recorder = start_recorder(tmp_path, "topics:=[/joint_states]", "use_sim_time:=true")
    sim_clock = None
    try:
        recorder.err.wait_for(READY, 30)
        with RosSession() as session:
            def clock_readers():
                return {info.node_name for info in session.node.get_subscriptions_info_by_topic("/clock")}

            # Node names arrive after the endpoints (ros_discovery_info).
            session.wait_until(lambda: clock_readers() and "_NODE_NAME_UNKNOWN_" not in clock_readers(), 10,
                               "the /clock reader and its node name")
            readers = clock_readers()
            # Only the hidden reader takes /clock: rclpy's own subscription (one executor wake-up
            # per tick) is detached.
            assert readers == {"_recorder_reader"}, readers
            [result] = session.set_parameters("recorder", {"use_sim_time": False})
            assert not result.successful and "use_sim_time is fixed" in result.reason
        profile = tmp_path / "fast_heartbeat.xml"
        profile.write_text(FAST_HEARTBEAT)
        sim_clock = start([sys.executable, "-c", SIM_CLOCK], str(count),
                          env={"FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)})
        assert sim_clock.out.wait_for("done", 120) == "done True"
        assert stop(recorder) == 0, recorder.err.text()
    finally:
        for process in (sim_clock, recorder):
            if process is not None and process.poll() is None:
                process.kill()
    topics, _metadata = read_bag(tmp_path / "bag")
    assert set(topics) == {"/joint_states"}, "/clock is read for the log times, not recorded"
    states = topics["/joint_states"]
    assert [publish for _log, publish, _msg in states] == [i * 1_000_000 for i in range(1, count + 1)]
    # Each state was received after its own tick and before the next: its log time is that tick.
    assert [log for log, _publish, _msg in states] == [i * 1_000_000 for i in range(1, count + 1)]
