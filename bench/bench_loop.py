"""Lockstep loop speed: steps per wall second of arm_sim + trajectory + controller, measured in
the same run as a naive two-process rclpy ping-pong of JointState (SingleThreadedExecutor,
spin_once per message) — the floor any rclpy request/answer loop pays for DDS and the executor —
and as the same loop recorded by the ``recorder`` (the recording overhead, goal <= 10 %).

    .venv/bin/python bench/bench_loop.py [--sim-seconds 5] [--pingpong-seconds 3] [--repeats 5] [--law NAME]
        [--baseline DIR] [--nice -10]

The ping-pong, the plain and the recorded loop run in turn ``--repeats`` times each (so drifts of
a shared machine hit all three alike); prints the medians, the ratios of the medians — recorded
loop / ping-pong (goal >= 2) and the recording overhead (goal <= 10 %) — and each process's CPU
time per step. Uses ROS_DOMAIN_ID from the environment (default 47) and
loopback-only discovery.
"""

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robust_pid_control.cli.experiment import recorder_parameters
from robust_pid_control.ros_env import apply_ros_defaults

PING_PONG = textwrap.dedent('''
    import sys, time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    role, seconds = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node(f"bench_{role}")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    out_topic, in_topic = ("/bench_ping", "/bench_pong") if role == "ping" else ("/bench_pong", "/bench_ping")
    publisher = node.create_publisher(JointState, out_topic, qos)
    reply = JointState(name=["joint1", "joint2"], position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0])
    count = [0]

    def on_message(msg):
        count[0] += 1
        reply.header.stamp = msg.header.stamp
        reply.position = [float(count[0]), 0.0]
        publisher.publish(reply)

    node.create_subscription(JointState, in_topic, on_message, qos)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    if role == "pong":
        deadline = time.monotonic() + seconds + 30
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        sys.exit(0)
    while publisher.get_subscription_count() == 0 or node.count_publishers(in_topic) == 0:
        executor.spin_once(timeout_sec=0.05)
    time.sleep(0.5)
    publisher.publish(reply)
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        executor.spin_once(timeout_sec=0.1)
    print(f"round trips/s {count[0] / (time.monotonic() - start):.1f}", flush=True)
''')


# The same ping-pong on the transport the loop uses: serialized bytes out, raw subscriptions in,
# rclpy's EventsExecutor — the ceiling of a lockstep loop, which needs one such round trip a step.
RAW_PING_PONG = (PING_PONG
                 .replace("from rclpy.executors import SingleThreadedExecutor",
                          "from rclpy.experimental import EventsExecutor as SingleThreadedExecutor\n"
                          "from rclpy.serialization import serialize_message")
                 .replace("reply.header.stamp = msg.header.stamp\n    ", "")
                 .replace("publisher.publish(reply)", "publisher.publish(serialize_message(reply))")
                 .replace("on_message, qos)", "on_message, qos, raw=True)"))

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "config" / "robots"


def code_directory(env):
    """Where a node of ``env``'s code runs: ``python -m`` puts the working directory first on
    sys.path, ahead of PYTHONPATH, so a baseline (PYTHONPATH=DIR) must also run in DIR — run from
    this checkout, it would import this checkout's code."""
    return env.get("PYTHONPATH") or str(ROOT)


def node_command(module, *parameters, files=()):
    command = [sys.executable, "-m", f"robust_pid_control.nodes.{module}"]
    if parameters or files:
        command += ["--ros-args", *[arg for p in parameters for arg in ("-p", p)],
                    *[arg for f in files for arg in ("--params-file", str(f))]]
    return command


def ping_pong(seconds, env, code=PING_PONG):
    pong = subprocess.Popen([sys.executable, "-c", code, "pong", str(seconds)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        result = subprocess.run([sys.executable, "-c", code, "ping", str(seconds)], env=env,
                                capture_output=True, text=True, timeout=seconds + 60)
    finally:
        pong.kill()
        pong.wait()
    match = re.search(r"round trips/s ([\d.]+)", result.stdout)
    if not match:
        raise SystemExit(f"ping-pong failed:\n{result.stdout}\n{result.stderr}")
    return float(match.group(1))


def recorder_arguments(parameters):
    """``-p`` values from a parameter dict (lists as YAML flow sequences)."""
    def value(v):
        return "[" + ",".join(v) + "]" if isinstance(v, list | tuple) else str(v).lower() if isinstance(v, bool) \
            else str(v)
    return [f"{name}:={value(v)}" for name, v in parameters.items()]


def start_recorder(directory, name, env, parameters):
    """A recorder of the loop's topics into ``directory`` with ``parameters`` (``-p`` values:
    as ``experiment`` runs it), once it says it is recording."""
    recorder = subprocess.Popen(node_command("recorder", f"output_directory:={directory}", f"bag_name:={name}",
                                             *parameters),
                                env=env, cwd=code_directory(env), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True)
    for line in recorder.stderr:
        if "recording" in line:
            return recorder
    raise SystemExit("recorder did not start")


def cpu_seconds(process):
    """Wait for ``process`` and return its user + system CPU time in seconds (Linux wait4)."""
    _pid, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_utime + usage.ru_stime


def lockstep_loop(sim_seconds, law, env, record_directory=None, name="bench", recorder=(), controller=(), robot=None,
                  delay=0):
    """One run of the loop (recorded with ``recorder`` parameters when ``record_directory``;
    ``controller``: more controller parameters; ``robot``: a shipped robot's config/robots files;
    ``delay``: both nodes' command_delay_periods): (steps/s, {process: CPU s})."""
    duration = f"duration:={float(sim_seconds)}"
    delayed = (f"command_delay_periods:={delay}",) if delay else ()
    controller = (*controller, *delayed)
    listeners = 2 if record_directory else 1
    sim = [ROBOTS / robot / "sim.yaml"] if robot else []
    laws = [*sim, ROBOTS / robot / f"{law}.yaml"] if robot else []
    helpers = {"recorder": start_recorder(record_directory, name, env, recorder)} if record_directory else {}
    cwd = code_directory(env)
    helpers["trajectory"] = subprocess.Popen(node_command("trajectory", duration, files=sim), env=env, cwd=cwd,
                                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    helpers["controller"] = subprocess.Popen(
        node_command("controller", f"min_command_subscribers:={listeners}", *controller, files=laws)
        if robot else node_command("controller", f"law:={law}", f"min_command_subscribers:={listeners}", *controller),
        env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cpu = {}
    try:
        arm = subprocess.Popen(node_command("arm_sim", duration, f"min_subscribers:={listeners}", *delayed, files=sim),
                               env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        output = arm.stderr.read()
        cpu["arm_sim"] = cpu_seconds(arm)
    finally:
        for process in helpers.values():
            process.send_signal(2)
        for helper, process in helpers.items():
            cpu[helper] = cpu_seconds(process)
    match = re.search(r"finished: .*\((\d+) steps/s", output)
    if arm.returncode != 0 or not match:
        raise SystemExit(f"arm_sim failed ({arm.returncode}):\n{output}")
    return float(match.group(1)), cpu


def _summary(values):
    return f"{statistics.median(values):.0f} (range {min(values):.0f}-{max(values):.0f})"


def _report(label, plain, recorded, plain_cpu, recorded_cpu, ping, options, code):
    steps_total = options.sim_seconds * 2000
    print(f"{label}: lockstep loop ({options.law}, arm_sim + controller + trajectory), {options.repeats} runs: "
          f"median {_summary(plain)} steps/s (real-time factor {statistics.median(plain) * 0.0005:.2f} at 2 kHz)")
    print(f"{label}: same loop recorded by the recorder ({' '.join(options.recorders[code])}): "
          f"{_summary(recorded)} steps/s")
    ratios = [1 - r / p for p, r in zip(plain, recorded, strict=True)]
    print(f"{label}: recording overhead: median "
          f"{100 * (1 - statistics.median(recorded) / statistics.median(plain)):+.1f} % "
          f"(pairwise {min(ratios) * 100:+.1f} to {max(ratios) * 100:+.1f} %; goal <= 10 %)")
    print(f"{label}: ratio loop / ping-pong: {statistics.median(plain) / ping:.2f}")
    print(f"{label}: ratio recorded loop / ping-pong: {statistics.median(recorded) / ping:.2f} (goal >= 2)")
    # CPU time includes each process's start-up; the difference between the loops does not.
    print(f"{label}: CPU seconds per run, median (user + system, {steps_total:.0f} steps):")
    for name in ("arm_sim", "controller", "trajectory", "recorder"):
        without = statistics.median([cpu.get(name, 0.0) for cpu in plain_cpu])
        recorded_s = statistics.median([cpu.get(name, 0.0) for cpu in recorded_cpu])
        print(f"  {name:<11} {without:6.2f} -> recorded {recorded_s:6.2f}  "
              f"({1e6 * (recorded_s - without) / steps_total:+.0f} µs per step)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-seconds", type=float, default=5.0)
    parser.add_argument("--pingpong-seconds", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=5, help="interleaved runs of each loop (default 5)")
    parser.add_argument("--law", default="robust_adaptive_pid_known")
    parser.add_argument("--baseline", metavar="DIR", help="also run the nodes of another checkout of this package "
                        "(PYTHONPATH=DIR, e.g. `git worktree add DIR <commit>`), interleaved: before/after")
    parser.add_argument("--baseline-recorder", nargs="*", default=["use_sim_time:=true"], metavar="NAME:=VALUE",
                        help="the baseline recorder's parameters, as its experiment ran it (default: "
                        "use_sim_time:=true, before log_time existed)")
    parser.add_argument("--robot", metavar="NAME", help="also run the loop with this shipped robot "
                        "(config/robots/NAME: sim.yaml and the law's file), interleaved: issue 13's UR5 ratio")
    parser.add_argument("--variant", nargs="+", metavar="NAME:=VALUE", help="also run this code with these "
                        "controller parameters, interleaved (e.g. internals_decimation:=10)")
    parser.add_argument("--delay", type=int, default=0, metavar="D", help="also run the loop with D periods of "
                        "command delay on both nodes (the pipelined lockstep loop), interleaved: issue 20's D = 2 / "
                        "D = 0 steps/s ratio (goal >= 1.5) and the controller's CPU per step with prediction")
    parser.add_argument("--nice", type=int, default=0, help="run the bench and every process it starts at this "
                        "niceness (e.g. -10, needs CAP_SYS_NICE): on a machine loaded by others the loops then get "
                        "the CPU share they ask for, and the numbers measure the code more than the load")
    options = parser.parse_args()
    if options.nice:
        try:
            os.nice(options.nice)
        except PermissionError as error:
            print(f"--nice {options.nice} refused ({error.strerror}); measuring at the normal niceness")
    ours = recorder_arguments(recorder_parameters("lockstep"))
    options.recorders = {"this code": ours, "baseline": options.baseline_recorder, "variant": ours, "robot": ours}
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", "47")
    apply_ros_defaults(env)
    codes = {"this code": (env, (), None)}
    if options.baseline:
        codes["baseline"] = (dict(env, PYTHONPATH=str(Path(options.baseline).resolve())), (), None)
    if options.variant:
        codes["variant"] = (env, tuple(options.variant), None)
    if options.robot:
        codes["robot"] = (env, (), options.robot)
    if options.delay:
        codes["delay"] = (env, (), None)
    options.recorders["delay"] = ours
    start = time.monotonic()
    pings, raw_pings = [], []
    results = {label: ([], [], [], []) for label in codes}   # plain, recorded and their CPU times
    with tempfile.TemporaryDirectory() as directory:
        # Interleaved, so that drifts of a shared machine hit every measurement alike.
        for run in range(options.repeats):
            pings.append(ping_pong(options.pingpong_seconds, env))
            raw_pings.append(ping_pong(options.pingpong_seconds, env, RAW_PING_PONG))
            for index, (label, (code_env, controller, robot)) in enumerate(codes.items()):
                plain, recorded, plain_cpu, recorded_cpu = results[label]
                delay = options.delay if label == "delay" else 0
                steps, cpu = lockstep_loop(options.sim_seconds, options.law, code_env, controller=controller,
                                           robot=robot, delay=delay)
                plain.append(steps)
                plain_cpu.append(cpu)
                steps, cpu = lockstep_loop(options.sim_seconds, options.law, code_env, directory, f"run{run}_{index}",
                                           options.recorders[label], controller, robot, delay)
                recorded.append(steps)
                recorded_cpu.append(cpu)
    print(f"naive rclpy JointState ping-pong (2 processes): {_summary(pings)} round trips/s")
    print(f"raw-CDR ping-pong (bytes, raw subscriptions, EventsExecutor: the loop's transport): "
          f"{_summary(raw_pings)} round trips/s = {statistics.median(raw_pings) / statistics.median(pings):.2f}x "
          "naive, the ceiling of a lockstep loop's ratio")
    for label, measured in results.items():
        shown = {"variant": f"variant ({' '.join(options.variant or ())})", "robot": f"robot {options.robot}",
                 "delay": f"D = {options.delay}"}.get(label, label)
        _report(shown, *measured, statistics.median(pings), options, label)
    if options.robot:
        ours, robot = results["this code"], results["robot"]
        plain, recorded = (statistics.median(robot[i]) / statistics.median(ours[i]) for i in (0, 1))
        print(f"robot {options.robot} / paper arm, steps/s: loop {plain:.2f}, recorded {recorded:.2f} "
              "(issue 13 goal >= 0.5)")
    if options.delay:
        ours, delayed = results["this code"], results["delay"]
        plain, recorded = (statistics.median(delayed[i]) / statistics.median(ours[i]) for i in (0, 1))
        cpu = [statistics.median(cpu["controller"] for cpu in runs[2]) for runs in (ours, delayed)]
        print(f"D = {options.delay} / D = 0, steps/s: loop {plain:.2f}, recorded {recorded:.2f} (issue 20 goal "
              f">= 1.5); controller CPU per run {cpu[0]:.2f} -> {cpu[1]:.2f} s ({cpu[1] / cpu[0]:.2f}x: the "
              "prediction, and the faster loop's share of start-up)")
    print(f"(bench took {time.monotonic() - start:.0f} s)")


if __name__ == "__main__":
    main()
