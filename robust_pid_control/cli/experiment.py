"""``experiment``: the closed loop on real ROS 2 processes, recorded, analyzed, reported.

    experiment --law robust_adaptive_pid_known --duration 10
    experiment --law all --output runs            # the paper's comparison (make demo)
    experiment --law adaptive_pd_known --config my_gains.yaml --mode realtime
    experiment --law all --robot ur5               # a shipped robot (config/robots/ur5/), or FILE.urdf

For each law it starts recorder, trajectory, controller and arm_sim as separate processes on
your ROS_DOMAIN_ID when it is set (so ``ros2 topic echo`` in your shell sees the run), else on
a free one no other run of this project holds (loopback discovery unless you chose otherwise;
the first line says which), shows progress,
stops every process cleanly at the end (or on Ctrl-C: the bag is finalized either way), then
analyzes the bags. Under --output DIR: one rosbag2 bag per law named after the law, figures/,
report.md, report.json, params/ (the exact parameter files each run used) and logs/.

Exit status: 0 success; 1 a node failed (the others are stopped; which one and why is printed);
2 bad arguments; 130 interrupted (SIGINT/SIGTERM; bags are finalized and analyzed as far as run).
"""

import argparse
import math
import os
import signal
import sys
import time
from pathlib import Path

import yaml

from robust_pid_control import interface
from robust_pid_control.cli.common import EXIT_INTERRUPTED, CliError, require_plotting, run_cli
from robust_pid_control.cli.processes import NodeProcess
from robust_pid_control.core.config import PLANT_ENGINES, control_period_ns, loop_parameters, nested_parameters
from robust_pid_control.core.delay import COMPENSATIONS
from robust_pid_control.core.laws import LAWS, PAPER_LAWS
from robust_pid_control.core.offline import build_loop, experiment_parameters, run_offline, summarize
from robust_pid_control.core.robots import ROBOTS
from robust_pid_control.ros_env import apply_ros_defaults, experiment_domain_id

ALL_LAWS = (*PAPER_LAWS, "pd_gravity", "computed_torque")
PROGRESS = r"sim time ([0-9.]+) s in ([0-9.]+) s wall: real-time factor ([0-9.]+)"
RECORDER_READY = r"recording \d+ topics"
# An rclpy ERROR line of a node: a refusal (a rejected trajectory, ...) that is the run's failure,
# said at once, rather than a wait elsewhere for what the refusing node never does.
NODE_ERROR = r"\[ERROR\] \[[0-9.]+\] \[[^\]]+\]: (.*)"
START_TIMEOUT_S = 60.0
# What the recorder records: the loop's topics but /clock. In lockstep the log times are the
# messages' stamps (the sim time each was made at, exactly), so nothing in the bag needs /clock
# (``ros2 bag play --clock`` makes one from the log times), and arm_sim's 2,000 ticks a second go
# to no reader at all: the recorder takes a quarter fewer messages and arm_sim delivers one
# reliable stream less (docs/benchmarks.md).
RECORDED_TOPICS = tuple(interface.relative_name(name) for name in interface.LOOP_NAMES if name != interface.CLOCK)


def recorder_parameters(mode):
    """The recorder's parameters in an experiment of ``mode`` (lockstep or realtime): stamp log
    times in lockstep; in real time wall-clock receive times, which analyze's timing block reads."""
    return {"log_time": "stamp" if mode == "lockstep" else "receive", "topics": list(RECORDED_TOPICS)}


# Real time: Fast DDS publishes synchronously by default (rmw_fastrtps, Jazzy), in the calling
# thread, and a publish of arm_sim's state now and then took 1.3-3.7 ms there (the writer waits
# on the transport): the stepping thread then missed whole deadlines (19 skipped in 6000 steps,
# under load). Asynchronously the stepping thread only queues the sample for Fast DDS's own
# thread: publish at most 0.45 ms and 1 deadline skipped in the same run (docs/results.md §6).
REALTIME_PUBLICATION_MODE = {"arm_sim": "ASYNCHRONOUS"}


def node_environment(name, mode, env):
    """The environment of node ``name`` in a run of ``mode`` (the user's RMW_FASTRTPS_PUBLICATION_MODE wins)."""
    publication = REALTIME_PUBLICATION_MODE.get(name) if mode == "realtime" else None
    if publication is None or "RMW_FASTRTPS_PUBLICATION_MODE" in env:
        return env
    return {**env, "RMW_FASTRTPS_PUBLICATION_MODE": publication}


class Interrupted(Exception):
    """SIGINT/SIGTERM reached the experiment."""


class NodeFailed(Exception):
    """A node exited unexpectedly; the message says which and why."""


def parser():
    p = argparse.ArgumentParser(prog="experiment", description="Run the closed loop on ROS 2 nodes, "
                                "record, analyze and report.", epilog=__doc__.split("Exit status:")[1].join(
                                    ["Exit status:", ""]), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--law", help=f"a law ({', '.join(LAWS)}) or 'all' for the paper's comparison (default, as "
                   "simulate: the config's, else robust_adaptive_pid_known)")
    p.add_argument("--config", action="append", default=[], metavar="YAML",
                   help="parameter file(s) (--params-file layout) applied after the defaults")
    p.add_argument("--robot", metavar="NAME|FILE.urdf",
                   help=f"a shipped robot ({', '.join(ROBOTS)}; its config/robots/<name>/ files) or a URDF "
                   "file (gains from --config); default: the paper's closed-form arm")
    p.add_argument("--duration", type=float, default=10.0, help="sim time per law, s (default 10)")
    p.add_argument("--control-rate", type=float, help="control rate, Hz (default 2000)")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--command-delay", type=int, metavar="D", help="arm_sim applies each command D periods after "
                   "the state it answers and the controller predicts over them (both nodes' command_delay_periods)")
    p.add_argument("--delay-compensation", choices=COMPENSATIONS, help="the controller's delay_compensation")
    p.add_argument("--plant", choices=PLANT_ENGINES, help="arm_sim's plant.engine: model (eq. (1) of the plant "
                   "model by RK4) or mujoco (MuJoCo with the mujoco.* joint effects; default: the config's, model)")
    p.add_argument("--output", default="runs", metavar="DIR", help="output directory (default runs)")
    p.add_argument("--overwrite", action="store_true", help="replace bags of the same law in DIR")
    p.add_argument("--transient", type=float, default=1.0, help="transient excluded by late metrics, s")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    return p




def startup_wiring(arm_sim, controller, recorded):
    """{node: parameters} of the start-up rule for arm_sim and the controller, given their values.

    Nothing of t = 0 is lost: the loop starts once the controller (and the recorder, when
    ``recorded``) listen, by name — a user's viewer on the run's domain must not make up the count.
    Nodes the user's values name as well (a viewer that must see the whole run) are waited for too."""
    recorder = ("recorder",) if recorded else ()
    wiring = {}
    for node, values, count, names, wired in (
            ("arm_sim", arm_sim, "min_subscribers", "subscriber_nodes", ("controller", *recorder)),
            ("controller", controller, "min_command_subscribers", "command_subscriber_nodes", ("arm_sim", *recorder))):
        wiring[node] = {count: max(int(values.get(count, 1)), len(wired)),
                        names: [*wired, *(name for name in values.get(names, []) if name not in wired)]}
    return wiring


class _NoAliasDumper(yaml.SafeDumper):
    """rcl's parameter-file parser rejects YAML anchors/aliases: write every value out."""

    def ignore_aliases(self, data):
        return True


def write_params_file(path, parameters, law, output):
    """The run's --params-file: every node's full parameter set, plus the experiment's wiring."""
    sections = {node: dict(values) for node, values in parameters.items()}
    for node, values in startup_wiring(sections["arm_sim"], sections["controller"], recorded=True).items():
        sections[node].update(values)
    # No use_sim_time for the controller and the trajectory: the controller times its law by the
    # state stamps and the trajectory is anchored at t = 0 by its stamp, so the sim clock would
    # only cost each of them rclpy's /clock subscription (2,000 Python callbacks a second, ~15 %
    # of the loop rate each). Their log lines carry wall time.
    mode = parameters["arm_sim"].get("mode", "lockstep")
    sections["recorder"] = {**recorder_parameters(mode), "output_directory": str(output), "bag_name": law}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(params_file_text(sections))
    return path


def params_file_text(sections):
    """{section: {dotted.name: value}} as ``--params-file`` YAML rcl reads (no aliases, nested names)."""
    document = {node: {"ros__parameters": nested_parameters(values)} for node, values in sections.items()}
    return yaml.dump(document, Dumper=_NoAliasDumper, sort_keys=False)


class Progress:
    """One status line: law, sim time, real-time factor, ETA (rewritten in place on a terminal)."""

    def __init__(self, law, duration_s, stream=sys.stdout):
        self.law, self.duration_s, self.stream = law, duration_s, stream
        self.tty = stream.isatty()
        self._last_print = 0.0

    def update(self, match):
        sim, _wall, factor = (float(v) for v in match.groups())
        now = time.monotonic()
        if not self.tty and now - self._last_print < 2.0:
            return
        self._last_print = now
        eta = (self.duration_s - sim) / factor if factor > 0 else math.inf
        line = (f"{self.law}: sim time {sim:6.2f} / {self.duration_s:g} s, real-time factor {factor:5.2f}, "
                f"ETA {eta:5.1f} s")
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        self.stream.flush()

    def done(self):
        if self.tty and self._last_print:
            self.stream.write("\n")
            self._last_print = 0.0


def run_law(law, parameters, output, env, interrupted, overwrite=False):
    """Run one law's experiment; returns the bag path. Raises NodeFailed or Interrupted."""
    bag = output / law
    if bag.exists() and not overwrite:
        raise CliError(f"bag {bag} exists; pass --overwrite to replace it or choose another --output")
    params_file = write_params_file(output / "params" / f"{law}.yaml", parameters, law, output)
    logs = output / "logs" / law
    duration_s = parameters["arm_sim"]["duration"]
    nodes = {}

    def start(name, extra=()):
        nodes[name] = NodeProcess(name, name, ["--params-file", str(params_file), *extra],
                                  node_environment(name, parameters["arm_sim"].get("mode"), env), logs / f"{name}.log")
        return nodes[name]

    def check_alive(names):
        for name in names:
            code = nodes[name].returncode
            if code is not None:
                tail = nodes[name].last_lines(6)
                # The node's own one-line reason (run_node prints "<node>: error: ...") goes first.
                reasons = [line.split(": error: ", 1)[1] for line in tail if line.startswith(f"{name}: error: ")]
                cause = f": {reasons[-1]}" if reasons else ""
                lines = "\n    ".join(tail) or "(no output)"
                raise NodeFailed(f"node {name} exited with status {code} during the {law} run{cause}\n"
                                 f"  its last output (full log {nodes[name].log_path}):\n    {lines}")

    progress = Progress(law, duration_s)
    refusals = []

    def check_refusals():
        if refusals:
            name, reason = refusals[0]
            raise NodeFailed(f"node {name} refused during the {law} run: {reason} (full log {nodes[name].log_path})")

    try:
        recorder = start("recorder", ["-p", "overwrite:=true"] if overwrite else [])
        if not recorder.wait_for_line(RECORDER_READY, START_TIMEOUT_S, alive=lambda: not interrupted()):
            if interrupted():
                raise Interrupted()
            check_alive(["recorder"])
            raise NodeFailed(f"node recorder did not become ready within {START_TIMEOUT_S:g} s")
        for name in ("trajectory", "controller", "arm_sim"):
            start(name).watch(NODE_ERROR, lambda match, name=name: refusals.append((name, match.group(1))))
        nodes["arm_sim"].watch(PROGRESS, progress.update)
        while nodes["arm_sim"].returncode is None and not interrupted():
            check_alive(["recorder", "trajectory", "controller"])
            check_refusals()
            time.sleep(0.05)
        if interrupted():
            raise Interrupted()
        if nodes["arm_sim"].returncode != 0:
            check_alive(["arm_sim"])
    finally:
        progress.done()
        # Stop along the data flow, the recorder last so that it finalizes a complete bag.
        codes = {name: nodes[name].stop() for name in ("arm_sim", "controller", "trajectory", "recorder")
                 if name in nodes}
    failed = {name: code for name, code in codes.items() if code != 0}
    if failed:
        name, code = next(iter(failed.items()))
        lines = "\n    ".join(nodes[name].last_lines(6))
        raise NodeFailed(f"node {name} exited with status {code} at shutdown of the {law} run:\n    {lines}")
    return bag


def experiment(argv):
    args = parser().parse_args(argv)
    if args.law is None:        # as simulate: the law the config files select, else the controller's default
        args.law = experiment_parameters(None, args.config, robot=args.robot)["controller"]["law"]
    laws = ALL_LAWS if args.law == "all" else (args.law,)
    if args.law != "all" and args.law not in LAWS:
        raise CliError(f"--law {args.law!r}: unknown; valid: all, {', '.join(LAWS)}")
    if not args.duration > 0:
        raise CliError(f"--duration {args.duration}: must be > 0 s")
    if not args.no_plots:
        require_plotting("pass --no-plots")
    output = Path(args.output).resolve()
    output.mkdir(parents=True, exist_ok=True)
    if not os.access(output, os.W_OK):
        raise CliError(f"--output {output}: directory is not writable")
    runs = {}
    for law in laws:
        parameters = experiment_parameters(law, args.config, args.duration, args.control_rate, args.robot,
                                           args.command_delay, args.delay_compensation, args.plant)
        parameters["arm_sim"]["mode"] = args.mode
        loop_parameters(parameters)         # every problem at once; the trajectory's joints follow the model
        if parameters["controller"]["command_type"] != "joint_state":
            raise CliError(f"controller.command_type = {parameters['controller']['command_type']!r}: experiment runs "
                           "arm_sim's loop, which takes joint_state commands (float64_multi_array feeds ros2_control; "
                           "docs/architecture.md)")
        # The nodes validate the same way; checking here fails fast, before any process starts.
        build_loop(parameters, warn=lambda message, law=law: print(f"experiment: warning: {law}: {message}",
                                                                   file=sys.stderr, flush=True))
        runs[law] = parameters

    env = dict(apply_ros_defaults(dict(os.environ)))
    domain_id, domain_lock, how = experiment_domain_id(env)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    print(f"experiment: ROS_DOMAIN_ID={domain_id} ({how}), discovery "
          f"{env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'as set')}, output {output}", flush=True)

    stop = {"requested": False}

    def on_signal(signum, _frame):
        stop["requested"] = True

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    bags, status = {}, 0
    try:
        for law, parameters in runs.items():
            try:
                bags[law] = run_law(law, parameters, output, env, lambda: stop["requested"], args.overwrite)
            except Interrupted:
                bags[law] = output / law
                status = EXIT_INTERRUPTED
                print(f"\nexperiment: interrupted during {law}; nodes stopped, bag finalized", file=sys.stderr)
                break
            except NodeFailed as failure:
                print(f"experiment: error: {failure}", file=sys.stderr)
                return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if domain_lock is not None:
            domain_lock.close()
    from robust_pid_control.analysis.report import write_report

    existing = {law: bag for law, bag in bags.items() if (bag / "metadata.yaml").exists()}
    if existing:
        report = write_report(existing, output, transient_s=args.transient, plots=not args.no_plots)
        print(report.table)
        print(f"\nreport: {report.markdown_path}")
        if status == 0:
            status = _check_complete(report.summaries)
        if status == 0 and args.mode == "realtime":
            status = _check_realtime(report.summaries, runs, args.transient)
    return status


# A real-time run that held its rate is the lockstep run with the same command delay, which with
# prediction tracks like the undelayed one (docs/results.md §7: within 2 %); the bar is 25 %.
REALTIME_TRACKING_TOLERANCE = 1.25


def _check_realtime(summaries, runs, transient_s):
    """1 (and one line per law) when a real-time run that ended normally did not hold: more late
    steps than ``realtime.max_late_fraction`` over the run (the bag's command ages, exact), or RMS
    e after the transient beyond ``REALTIME_TRACKING_TOLERANCE`` × the undelayed lockstep run's (=
    offline). arm_sim's own rules stop a run in a window of 0.5 s; these judge the whole run."""
    status = 0
    for law, summary in summaries.items():
        timing, arm = summary.get("timing"), runs[law]["arm_sim"]
        allowed = float(arm["realtime.max_late_fraction"])
        if timing and timing["steps"] and allowed and timing["late_steps"] > allowed * timing["steps"] + 1:
            status = 1
            print(f"experiment: error: {law}: {timing['late_steps']} of {timing['steps']} steps applied a command "
                  f"not meant for their tick (> realtime.max_late_fraction = {allowed:g}): real time did not hold "
                  f"{1e9 / control_period_ns(arm):g} Hz", file=sys.stderr)
            continue
        undelayed = {node: dict(values) for node, values in runs[law].items()}
        for node in ("arm_sim", "controller"):
            undelayed[node]["command_delay_periods"] = 0
        undelayed["arm_sim"]["mode"] = "lockstep"
        reference = summarize(run_offline(undelayed, warn=False), transient_s)["metrics"]["rms_error_after_transient"]
        measured = summary["metrics"]["rms_error_after_transient"]
        worse = [j for j, (m, r) in enumerate(zip(measured, reference, strict=True))
                 if not m <= REALTIME_TRACKING_TOLERANCE * r]
        if worse:
            status = 1
            shown = ", ".join(f"joint {j + 1} {measured[j]:.4g} vs {reference[j]:.4g} rad" for j in worse)
            print(f"experiment: error: {law}: the real-time run did not track like lockstep: RMS e after "
                  f"{transient_s:g} s {shown} (> {REALTIME_TRACKING_TOLERANCE:g}× the undelayed lockstep run)",
                  file=sys.stderr)
    return status


def _check_complete(summaries):
    """1 (and one line per law) when a finished run's bag lacks steps: lost messages are a failure."""
    status = 0
    for law, summary in summaries.items():
        lost = summary.get("lost")
        if lost:
            status = 1
            print(f"experiment: error: {law}: the bag lacks {lost['states'] + lost['tail']} of {lost['expected']} "
                  f"states and {lost.get('commands', 0)} commands of the run (messages lost; see the report's "
                  "warnings)", file=sys.stderr)
    return status


def main(argv=None):
    sys.exit(run_cli("experiment", experiment, argv))


if __name__ == "__main__":
    main()
