"""Largest JointState rate the recorder sustains without loss.

For each target rate a fresh recorder records /joint_states while a publisher process sends
JointStates for a few seconds (reliable, keep-all, so the publisher never overwrites its own
history: any loss is the recorder's). The publisher stamps each message with its wall-clock send
time and its index (position[0]); from the bag we get the recorded count, gaps, and the lag
between send and log time. The recorder logs the DDS receive time, so the lag is DDS delivery
(it grows when reliable flow control holds the sender back); a recorder that falls behind
lives off its subscription queue (``queue_depth``) and shows as loss once that overflows.
``measure(rate_hz, duration_s, workdir)`` is reusable by other benches.
Run: ``.venv/bin/python bench/bench_recorder.py [--duration S] [--rates ...]``.
"""

import argparse
import os
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robust_pid_control.bag.messages import header_stamp_ns, joint_state_cdr
from robust_pid_control.bag.recovery import recover_messages
from robust_pid_control.ros_env import apply_ros_defaults

DEFAULT_RATES_HZ = (1000, 2000, 5000, 10000, 20000, 30000, 50000)
# A recorder that keeps up writes 99 % of the messages within this time of their sending (a
# single stall of the machine may delay a few; the subscription queue absorbs that without loss).
MAX_SUSTAINED_LAG_MS = 100.0
RECORDER = [sys.executable, "-c", "from robust_pid_control.nodes.recorder import main; main()"]

BLASTER = r"""
import struct, sys, time
import rclpy
from rclpy.duration import Duration
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

rate, duration = float(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("bench_blaster")
pub = node.create_publisher(JointState, "/joint_states",
                            QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
while pub.get_subscription_count() == 0:
    rclpy.spin_once(node, timeout_sec=0.01)
time.sleep(0.5)
msg = JointState(name=["joint1", "joint2"], velocity=[0.0, 0.0], effort=[0.0, 0.0])
count = int(rate * duration)
start = time.perf_counter()
sent = 0
for i in range(count):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
    msg.position = [float(sent), 0.0]
    try:
        pub.publish(msg)  # with a full keep-all history the DDS writer refuses after blocking
    except Exception:
        continue
    sent += 1
    delay = start + (i + 1) / rate - time.perf_counter()
    if delay > 0:
        time.sleep(delay)
elapsed = time.perf_counter() - start
acked = pub.wait_for_all_acked(Duration(seconds=30))
print(f"{sent} {elapsed:.6f} {acked} {count - sent}", flush=True)
"""


@dataclass
class Measurement:
    """One rate's result."""

    target_hz: float
    published: int
    publish_rate_hz: float
    recorded: int
    missing: int
    p99_lag_ms: float
    max_lag_ms: float
    closed: bool
    refused: int = 0  # publishes the sender's own DDS writer refused (its history was full)

    @property
    def lossless(self):
        return self.closed and self.missing == 0 and self.recorded == self.published

    @property
    def kept_up(self):
        """No loss, the sender was not throttled, and no backlog built up."""
        return (self.lossless and self.publish_rate_hz >= 0.95 * self.target_hz
                and self.p99_lag_ms <= MAX_SUSTAINED_LAG_MS)

    @property
    def verdict(self):
        if not self.lossless:
            return "LOSS"
        return "ok" if self.kept_up else "behind"


# Where position[0] sits in the blaster's messages: the layout up to position's data does not
# depend on the values; in this probe the data (8 bytes) is followed by two empty sequence counts.
_POSITION_OFFSET = len(joint_state_cdr(0, ["joint1", "joint2"], [0.0])) - 8 - 2 * 4


def _position0(cdr):
    """position[0] (the blaster's message index) of a JointState named ["joint1", "joint2"]."""
    return np.frombuffer(cdr, "<f8", count=1, offset=_POSITION_OFFSET)[0]


def measure(rate_hz, duration_s, workdir, chunk_size=None):
    """Record ``rate_hz`` JointStates for ``duration_s`` in ``workdir``; returns a Measurement."""
    env = apply_ros_defaults(os.environ.copy())
    bag_name = f"bench_{int(rate_hz)}"
    args = ["--ros-args", "-p", f"output_directory:={workdir}", "-p", f"bag_name:={bag_name}",
            "-p", "topics:=[/joint_states]", "-p", "overwrite:=true"]
    if chunk_size:
        args += ["-p", f"chunk_size:={chunk_size}"]
    recorder = subprocess.Popen([*RECORDER, *args], env=env, stderr=subprocess.PIPE, text=True)
    try:
        for line in recorder.stderr:
            if "recording " in line:
                break
        blaster = subprocess.run([sys.executable, "-c", BLASTER, str(rate_hz), str(duration_s)], env=env,
                                 capture_output=True, text=True, timeout=duration_s * 10 + 60, check=True)
        published, elapsed, _acked, refused = blaster.stdout.split()
    finally:
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=60)
    bag = recover_messages(Path(workdir) / bag_name / f"{bag_name}_0.mcap")
    indices = {int(_position0(m.data)) for m in bag.messages}
    lags = [(m.log_time_ns - header_stamp_ns(m.data)) * 1e-6 for m in bag.messages]
    return Measurement(rate_hz, int(published), int(published) / float(elapsed), len(bag.messages),
                       int(published) - len(indices & set(range(int(published)))),
                       float(np.percentile(lags, 99)) if lags else 0.0, max(lags, default=0.0), bag.closed,
                       int(refused))


def print_header():
    print(f"{'target Hz':>10} {'sent Hz':>10} {'published':>10} {'recorded':>10} {'missing':>8} "
          f"{'p99 lag ms':>11} {'max lag ms':>11} {'refused':>8} {'result':>8}")


def print_row(m):
    print(f"{m.target_hz:>10.0f} {m.publish_rate_hz:>10.0f} {m.published:>10d} {m.recorded:>10d} "
          f"{m.missing:>8d} {m.p99_lag_ms:>11.1f} {m.max_lag_ms:>11.1f} {m.refused:>8d} {m.verdict:>8}", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="seconds per rate (default 3)")
    parser.add_argument("--rates", type=float, nargs="+", default=DEFAULT_RATES_HZ)
    options = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "71")
    measurements = []
    print_header()
    with tempfile.TemporaryDirectory(prefix="bench_recorder_") as workdir:
        for rate in options.rates:
            measurements.append(measure(rate, options.duration, workdir))
            print_row(measurements[-1])
    lossless = [m.publish_rate_hz for m in measurements if m.lossless]
    sustained = [m.target_hz for m in measurements if m.kept_up]
    print(f"largest rate recorded without loss: {max(lossless, default=0):.0f} Hz; largest sustained "
          f"(no loss, p99 lag <= {MAX_SUSTAINED_LAG_MS:.0f} ms): {max(sustained, default=0):.0f} Hz")
    print("'behind': nothing lost, but the recorder built a backlog (or reliable flow control slowed "
          "the sender)")
    return 0 if lossless else 1


if __name__ == "__main__":
    sys.exit(main())
