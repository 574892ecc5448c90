"""Run the lockstep loop (arm_sim + trajectory + controller processes) for the paper's scenario
and compare /joint_states with ``run_offline`` of the same parameters.

    .venv/bin/python bench/check_determinism.py [LAW] [--duration 10]

Prints max |Δq| and max |Δq̇| over every state (expected: exactly 0) and exits 1 if either
exceeds 1e-9. Uses ROS_DOMAIN_ID from the environment (default 48), loopback-only discovery.
"""

import argparse
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robust_pid_control.ros_env import apply_ros_defaults

TOLERANCE = 1e-9


def node(module, *parameters):
    return [sys.executable, "-m", f"robust_pid_control.nodes.{module}", "--ros-args",
            *[arg for p in parameters for arg in ("-p", p)]]


def collect_loop(law, duration, env):
    """{stamp_ns: (q, q̇)} of /joint_states from a lockstep run (first message per stamp)."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    rclpy.init(domain_id=int(env["ROS_DOMAIN_ID"]))
    listener = rclpy.create_node("determinism_check")
    states = {}

    def on_state(msg):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        states.setdefault(stamp, (list(msg.position), list(msg.velocity)))

    listener.create_subscription(JointState, "/joint_states", on_state,
                                 QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
    helpers = [subprocess.Popen(node("trajectory", f"duration:={duration}"), env=env, stderr=subprocess.DEVNULL),
               subprocess.Popen(node("controller", f"law:={law}"), env=env, stderr=subprocess.DEVNULL)]
    arm = subprocess.Popen(node("arm_sim", f"duration:={duration}", "min_subscribers:=2"), env=env,
                           stderr=subprocess.PIPE, text=True)
    try:
        while arm.poll() is None:
            rclpy.spin_once(listener, timeout_sec=0.05)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            rclpy.spin_once(listener, timeout_sec=0.05)
            if states and max(states) >= round(duration * 1e9):
                break
    finally:
        for process in helpers:
            process.send_signal(2)
            process.wait(timeout=15)
        listener.destroy_node()
        rclpy.try_shutdown()
    report = arm.stderr.read()
    if arm.returncode != 0:
        raise SystemExit(f"arm_sim failed ({arm.returncode}):\n{report}")
    print(next((line for line in report.splitlines() if "finished:" in line), report.strip()))
    return states


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("law", nargs="?", default="robust_adaptive_pid_known")
    parser.add_argument("--duration", type=float, default=10.0)
    options = parser.parse_args()
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", "48")
    apply_ros_defaults(env)
    os.environ.update(env)
    from robust_pid_control.core.offline import experiment_parameters, run_offline

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_offline(experiment_parameters(law=options.law, duration_s=options.duration))
    states = collect_loop(options.law, options.duration, env)
    expected_q, expected_qd = np.vstack([log.q, log.final_q]), np.vstack([log.qd, log.final_qd])
    stamps = [*log.t_ns.tolist(), int(log.t_ns[-1]) + int(log.t_ns[1] - log.t_ns[0])]
    missing = [t for t in stamps if t not in states]
    if missing:
        raise SystemExit(f"{len(missing)} of {len(stamps)} states not received (first at {missing[0]} ns)")
    q = np.array([states[t][0] for t in stamps])
    qd = np.array([states[t][1] for t in stamps])
    dq, dqd = np.max(np.abs(q - expected_q)), np.max(np.abs(qd - expected_qd))
    print(f"{options.law}, {options.duration:g} s, {len(stamps)} states: max |dq| = {dq:.3g} rad, "
          f"max |dqd| = {dqd:.3g} rad/s")
    sys.exit(0 if dq <= TOLERANCE and dqd <= TOLERANCE else 1)


if __name__ == "__main__":
    main()
