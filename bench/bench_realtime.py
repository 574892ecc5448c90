"""Real-time mode against lockstep, per law: ``experiment --mode realtime`` runs, each compared
with the lockstep run of the same law (= the offline run, bit for bit).

    .venv/bin/python bench/bench_realtime.py [--laws L ...] [--duration 10] [--config YAML ...]

For each law and each configuration (``--config`` files in the --params-file layout, e.g.
SCHED_FIFO priorities or ``realtime.max_late_fraction: 0`` to measure a run the default rule
would stop; ``default`` is the defaults), prints the exit status and reason, arm_sim's timing
line (late steps, state→command latency p50/p99/max, wake-up lateness) and, for a run that
finished, RMS e after the transient against the lockstep run's (the issue's bar: within 25 %).
Uses ROS_DOMAIN_ID from the environment (default 48); loopback-only discovery. Speed is
reported, never asserted.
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

from robust_pid_control.core.laws import PAPER_LAWS
from robust_pid_control.core.offline import experiment_parameters, run_offline, summarize
from robust_pid_control.ros_env import apply_ros_defaults

EXPERIMENT = str(Path(sys.executable).parent / "experiment")
TIMING = re.compile(r"(finished|stopped): sim time ([0-9.]+) s .*timing: (\d+) late steps of (\d+) \(([0-9.]+) %\).*"
                    r"wake-up lateness p50/p99/max (\S+) µs; state→command latency p50/p99/max (\S+) µs")


def run(law, config, duration, output, env):
    """One real-time experiment: a dict of what it measured."""
    command = [EXPERIMENT, "--law", law, "--duration", str(duration), "--mode", "realtime", "--output", str(output),
               "--no-plots"] + (["--config", config] if config != "default" else [])
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)
    log = (output / "logs" / law / "arm_sim.log").read_text()
    timing = TIMING.findall(log)
    reasons = [line.split("error: ", 1)[1] for line in result.stderr.splitlines() if "arm_sim: error:" in line]
    measured = {"exit": result.returncode, "reason": reasons[0][:90] if reasons else ""}
    if timing:
        _end, sim, late, steps, share, wake, latency = timing[-1]
        measured.update(sim_s=float(sim), late=f"{late}/{steps} ({share} %)", wake_us=wake, latency_us=latency)
    report = output / "report.json"
    if result.returncode == 0 and report.exists():
        measured["rms"] = json.loads(report.read_text())["runs"][law]["metrics"]["rms_error_after_transient"]
    return measured


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laws", nargs="+", default=list(PAPER_LAWS))
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--config", nargs="+", default=["default"], help="configurations to run ('default' or "
                        "--params-file YAML files)")
    options = parser.parse_args()
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", "48")
    apply_ros_defaults(env)
    with tempfile.TemporaryDirectory() as directory:
        for law in options.laws:
            lockstep = summarize(run_offline(experiment_parameters(law=law, duration_s=options.duration)))
            reference = lockstep["metrics"]["rms_error_after_transient"]
            print(f"{law}: lockstep RMS e after transient {reference[0]:.5f} / {reference[1]:.5f} rad", flush=True)
            for index, config in enumerate(options.config):
                measured = run(law, config, options.duration, Path(directory) / f"{law}_{index}", env)
                rms = measured.get("rms")
                ratio = f", RMS e {rms[0]:.5f} / {rms[1]:.5f} rad = {rms[0] / reference[0]:.2f}x / " \
                        f"{rms[1] / reference[1]:.2f}x lockstep" if rms else ""
                print(f"  {Path(config).stem}: exit {measured['exit']} after {measured.get('sim_s', 0):.3f} s sim; "
                      f"late steps {measured.get('late')}; latency p50/p99/max {measured.get('latency_us')} µs; "
                      f"wake-up lateness {measured.get('wake_us')} µs{ratio}"
                      + (f"; {measured['reason']}" if measured["reason"] else ""), flush=True)


if __name__ == "__main__":
    main()
