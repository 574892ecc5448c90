"""The recorder writes each control tick once: on the loop's per-tick topics a repeat of the last
recorded message (same header stamp, same bytes: arm_sim republishing a state while it waits, the
controller answering a repeat with its cached command) is left out and counted, in the log and in
metadata.yaml; anything else is recorded as received."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml
from test_recorder import FAST_HEARTBEAT, READY, start, start_recorder, stop
from test_recorder import read_bag as read_mcap

from robust_pid_control.bag.reader import read_bag
from robust_pid_control.nodes.recorder import REPEATS_KEY

LAW = "pd_gravity"

# Per topic: (stamp ns, position) in publishing order. arm_sim's start-up is the first state three
# times; a same-stamp message with other content is not a repeat; /imu_states is no loop topic.
SENT = {
    "/joint_states": [(0, 0.0), (0, 0.0), (0, 0.0), (1, 1.0), (1, 1.0), (2, 2.0), (2, 2.5), (2, 2.5), (3, 3.0)],
    "/joint_command": [(0, 5.0), (0, 5.0), (1, 6.0)],
    "/imu_states": [(0, 0.0), (0, 0.0)],
}
RECORDED = {
    "/joint_states": [(0, 0.0), (1, 1.0), (2, 2.0), (2, 2.5), (3, 3.0)],
    "/joint_command": [(0, 5.0), (1, 6.0)],
    "/imu_states": [(0, 0.0), (0, 0.0)],
}
REPEATS = {"/joint_states": 4, "/joint_command": 1}

# Publishes SENT (argv[1], JSON) once every topic has a subscriber, each message acknowledged
# before the next, so the recorder receives them in this order on any machine.
REPEATER = r"""
import json, sys, time
import rclpy
from rclpy.duration import Duration
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

sent = json.loads(sys.argv[1])
rclpy.init()
node = rclpy.create_node("test_repeater")
qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
publishers = {topic: node.create_publisher(JointState, topic, qos) for topic in sent}
while any(p.get_subscription_count() == 0 for p in publishers.values()):
    time.sleep(0.01)
time.sleep(0.3)
acked = True
for topic, messages in sent.items():
    for stamp, position in messages:
        message = JointState(name=["joint1"], position=[position])
        message.header.stamp.nanosec = stamp
        publishers[topic].publish(message)
        acked = publishers[topic].wait_for_all_acked(Duration(seconds=30)) and acked
print("done", acked, flush=True)
time.sleep(60)
"""


def test_a_repeated_tick_is_recorded_once_and_the_repeats_are_counted(tmp_path, ros_domain):
    recorder = start_recorder(tmp_path, f"topics:=[{','.join(SENT)}]")
    publisher = None
    try:
        recorder.err.wait_for(READY, 30)
        profile = tmp_path / "fast_heartbeat.xml"    # acknowledgements within 1 ms, not 3 s
        profile.write_text(FAST_HEARTBEAT)
        publisher = start([sys.executable, "-c", REPEATER, json.dumps(SENT)],
                          env={"FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)})
        recorder.err.wait_for("recording /imu_states", 30)   # its type is known once it is published
        assert publisher.out.wait_for("done", 90) == "done True"
        assert stop(recorder) == 0, recorder.err.text()
    finally:
        if publisher is not None:
            stop(publisher)
        if recorder.poll() is None:
            recorder.kill()
    topics, _metadata = read_mcap(tmp_path / "bag")
    recorded = {topic: [(publish, msg.position[0]) for _log, publish, msg in messages]
                for topic, messages in topics.items()}
    assert recorded == RECORDED
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert json.loads(info["custom_data"][REPEATS_KEY]) == REPEATS
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {topic: len(messages) for topic, messages in RECORDED.items()}
    assert "repeats of a tick not recorded: /joint_states 4, /joint_command 1" in recorder.err.text()


def test_an_experiment_bag_holds_each_tick_once_and_its_analysis_is_unchanged(tmp_path):
    """The user's count: a 0.5 s run at 2 kHz is states 0..1000 and the command answering each,
    each once, however often arm_sim republished state 0 while the loop started."""
    bin_dir = Path(sys.executable).parent
    output = tmp_path / "runs"
    result = subprocess.run([str(bin_dir / "experiment"), "--law", LAW, "--duration", "0.5", "--transient", "0.2",
                             "--output", str(output), "--no-plots"], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    contents = read_bag(output / LAW)
    expected = np.arange(1001, dtype=np.int64) * 500_000
    for topic in ("/joint_states", "/joint_command", "/controller/internals"):
        assert np.array_equal(contents.joint_states(topic).stamp_ns, expected), topic
    info = yaml.safe_load((output / LAW / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert set(json.loads(info["custom_data"][REPEATS_KEY])) == {"/joint_states", "/joint_command",
                                                                  "/controller/internals"}
    report = json.loads((output / "report.json").read_text())["runs"][LAW]
    offline = json.loads(subprocess.run([str(bin_dir / "simulate"), "--law", LAW, "--duration", "0.5", "--transient",
                                         "0.2", "--json"],
                                        capture_output=True, text=True, timeout=240, check=True).stdout)
    assert "lost" not in report and report["metrics"] == offline["metrics"]   # the offline run, to the bit
