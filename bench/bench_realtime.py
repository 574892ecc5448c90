"""Real-time mode, N runs: the table docs/results.md §6 shows.

    .venv/bin/python bench/bench_realtime.py [--runs 3] [--law adaptive_pd_known] [--duration 10]
                                             [--config YAML ...] [--burners 0] [--robot ur5] [--control-rate 2000]

Runs ``experiment --law LAW --duration S --mode realtime`` (recorded, as a user runs it) N times
and prints one Markdown row per run: the command delay arm_sim chose at start-up (or was given),
arm_sim's state→command latency p50/p99/p99.9 (its ``timing:`` line, at the source), the late
fraction (steps whose command was not the one for their tick, from that line), RMS e after 1 s
against the undelayed lockstep run (= offline, bit for bit) as a ratio per joint, the exit status
and, for a failure, its one line. ``--burners N`` runs N CPU burners meanwhile ("under load").
Uses ROS_DOMAIN_ID from the environment (default 48); loopback-only discovery. Speed is reported,
never asserted: the machine, its load and the date belong next to the table.
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robust_pid_control.core.offline import experiment_parameters, run_offline, summarize
from robust_pid_control.ros_env import apply_ros_defaults

EXPERIMENT = str(Path(sys.executable).parent / "experiment")
CHOSEN = re.compile(r"command delay (\d+) periods(?:, chosen from| \()")
TIMING = re.compile(r"(finished|stopped): sim time ([0-9.]+) s .*timing: (\d+) late steps of (\d+) .*"
                    r"state→command latency p50/p99/p99\.9/max (\d+)/(\d+)/(\d+)/(\d+) µs")


def run(law, duration, config, output, env, robot=None, rate_hz=2000.0):
    """One real-time experiment: a dict of what it measured."""
    command = [EXPERIMENT, "--law", law, "--duration", str(duration), "--mode", "realtime", "--output", str(output),
               "--no-plots", *(arg for path in config for arg in ("--config", path)),
               *(("--robot", robot) if robot else ()), "--control-rate", f"{rate_hz:g}"]
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=900)
    log_path = output / "logs" / law / "arm_sim.log"
    log = log_path.read_text() if log_path.exists() else ""
    errors = [line.split("error: ", 1)[1] for line in result.stderr.splitlines()
              if line.startswith("experiment: error:")]
    reason = re.sub(r"^node arm_sim exited with status 1 during the \S+ run: ", "", errors[0]) if errors else ""
    measured = {"exit": result.returncode, "reason": reason.split("(> max_late_fraction = 0.001; ")[-1][:200]}
    chosen = CHOSEN.findall(log)
    measured["delay"] = chosen[-1] if chosen else "?"
    timing = TIMING.findall(log)
    if timing:
        _end, sim, late, steps, p50, p99, p999, _max = timing[-1]
        measured.update(sim_s=float(sim), late=int(late), steps=int(steps), latency=(p50, p99, p999))
    report = output / "report.json"
    if report.exists():
        measured["rms"] = json.loads(report.read_text())["runs"][law]["metrics"]["rms_error_after_transient"]
    return measured


def row(index, measured, reference):
    latency = "/".join(measured.get("latency", ("–",) * 3))
    late = (f"{measured['late']} of {measured['steps']} ({100 * measured['late'] / measured['steps']:.3f} %)"
            if measured.get("steps") else "–")
    rms = measured.get("rms")
    ratio = " / ".join(f"{m:.5f} ({m / r:.2f}×)" for m, r in zip(rms, reference, strict=True)) if rms else "–"
    ended = f"{measured.get('sim_s', 0):.3f} s"
    return (f"| {index} | {measured['delay']} | {latency} | {late} | {ratio} | {measured['exit']} | {ended} | "
            f"{measured['reason'] or '–'} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--law", default="adaptive_pd_known")
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--config", nargs="*", default=[], help="--params-file YAML files for every run")
    parser.add_argument("--burners", type=int, default=0, help="CPU burners running meanwhile")
    parser.add_argument("--robot", help="a shipped robot (its config/robots/NAME scenario) instead of the paper arm")
    parser.add_argument("--control-rate", type=float, default=2000.0, help="control rate, Hz (default 2000)")
    options = parser.parse_args()
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", "48")
    apply_ros_defaults(env)
    lockstep = summarize(run_offline(experiment_parameters(law=options.law, duration_s=options.duration,
                                                           control_rate_hz=options.control_rate, robot=options.robot)))
    reference = lockstep["metrics"]["rms_error_after_transient"]
    print(f"{options.robot or 'paper arm'}, {options.law}, {options.duration:g} s at {options.control_rate:g} Hz, "
          f"{options.runs} runs, "
          f"{options.burners} CPU burners, "
          f"load average before: {os.getloadavg()[0]:.1f}; lockstep D = 0 RMS e after 1 s "
          + " / ".join(f"{value:.5f}" for value in reference) + " rad")
    print("| run | D | latency p50/p99/p99.9 µs | late steps | RMS e after 1 s [rad] (× lockstep D = 0) | exit | "
          "ended at (sim) | what happened |")
    print("|---|---|---|---|---|---|---|---|")
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(options.burners)]
    try:
        with tempfile.TemporaryDirectory() as directory:
            for index in range(1, options.runs + 1):
                measured = run(options.law, options.duration, options.config, Path(directory) / f"run{index}", env,
                               options.robot, options.control_rate)
                print(row(index, measured, reference), flush=True)
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()


if __name__ == "__main__":
    main()
