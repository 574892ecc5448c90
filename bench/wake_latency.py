"""Can this host hold a real-time loop's deadlines at all? arm_sim's own stepping code, alone.

    .venv/bin/python bench/wake_latency.py [--runs 5] [--seconds 10] [--rate 2000] [--priority 51]

Runs arm_sim's ``DeadlineStepper`` (absolute deadlines on CLOCK_MONOTONIC, ``realtime.spin_wait``
before each) at the given SCHED_FIFO priority (arm_sim's stepping thread: 51) in a process that
does nothing else — no ROS, no plant, no controller — and judges its wake-ups with arm_sim's own
``TimingLog`` rule (``realtime.max_late_fraction``: a step woken a whole period or more late is
slow). A run whose bare stepper already breaks the rule tells that the host, not the package,
is what a real-time experiment cannot hold there (docs/results.md §6): on a VM, a descheduled
vCPU wakes a sleeping thread late whatever the program. Prints one Markdown row per run.
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robust_pid_control.core.config import ARM_SIM, defaults
from robust_pid_control.nodes.realtime import DeadlineStepper, TimingLog, apply_os_settings, percentiles_us


def run(seconds, period_ns, spin_wait_s, priority, max_late_fraction):
    """(steps, lateness µs p50/p99.9/max, wake-ups ≥ 1 period late, the rule's stop line or None)."""
    log, stop = TimingLog(period_ns, max_late_fraction), []
    steps = round(seconds * 1e9 / period_ns)
    skipped_seen = [0]

    def step(lateness_ns):
        skipped, skipped_seen[0] = stepper.skipped - skipped_seen[0], stepper.skipped
        verdict = log.step(lateness_ns, 0, skipped)
        if verdict and not stop:
            stop.append(f"at {log.steps * period_ns * 1e-9:.3f} s: {verdict.split(' (')[0]}")
        return log.steps < steps

    def setup():
        apply_os_settings(priority, False, lambda line: print(f"warning: {line}", file=sys.stderr))

    stepper = DeadlineStepper(period_ns, spin_wait_s, step, setup)
    stepper.prepare()
    stepper.start(time.monotonic_ns())
    stepper._thread.join(seconds * 3 + 10)
    p50, _, p999, worst = percentiles_us(log.lateness_ns)
    return log.steps, (p50, p999, worst), log.passed_deadlines, stop[0] if stop else None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=2000.0, help="Hz")
    parser.add_argument("--priority", type=int, default=51, help="SCHED_FIFO priority (0: normal scheduling)")
    args = parser.parse_args()
    arm = defaults(ARM_SIM)
    period_ns = round(1e9 / args.rate)
    spin = min(float(arm["realtime.spin_wait"]), period_ns * 0.5e-9)
    fraction = float(arm["realtime.max_late_fraction"])
    print(f"arm_sim's stepper alone, {args.rate:g} Hz, SCHED_FIFO {args.priority}, {args.seconds:g} s per run; "
          f"rule: more than {fraction:g} of a 0.5 s window woken a period late stops a run")
    print("| run | steps | wake-up lateness p50/p99.9/max µs | woken ≥ 1 period late | the rule alone |")
    print("|---|---|---|---|---|")
    for index in range(args.runs):
        steps, (p50, p999, worst), passed, stop = run(args.seconds, period_ns, spin, args.priority, fraction)
        print(f"| {index + 1} | {steps} | {p50:.0f}/{p999:.0f}/{worst:.0f} | {passed} | "
              f"{stop or 'holds'} |", flush=True)


if __name__ == "__main__":
    main()
