"""Cost of encoding one JointState to CDR: the project's codec against rclpy's serializer.

    python bench/bench_codec.py [--count N]

Prints µs per message for each and their ratio, measured in the same run (the ratio, not the
absolute time, is comparable between machines).
"""

import argparse
import time

import numpy as np

from robust_pid_control.bag.messages import joint_state_cdr


def per_message_us(encode, count):
    start = time.perf_counter()
    for step in range(count):
        encode(step)
    return (time.perf_counter() - start) / count * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20_000, help="messages per measurement")
    args = parser.parse_args()
    names, position = ("joint1", "joint2"), np.array([0.1, 0.2])
    ours = per_message_us(lambda step: joint_state_cdr(step, names, position, position, position), args.count)
    print(f"robust_pid_control joint_state_cdr: {ours:.2f} µs/message")
    try:
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState
    except ImportError:
        print("rclpy not importable: no comparison")
        return
    values = position.tolist()

    def with_rclpy(step):
        msg = JointState(name=list(names), position=values, velocity=values, effort=values)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(step, 1_000_000_000)
        return serialize_message(msg)

    theirs = per_message_us(with_rclpy, args.count)
    print(f"rclpy JointState + serialize_message: {theirs:.2f} µs/message ({theirs / ours:.1f}x ours)")


if __name__ == "__main__":
    main()
