"""Prediction cost per step against the controller's own step (issue 20: ≤ 0.5× at D = 2).

    .venv/bin/python bench/bench_prediction.py [--delay 2] [--steps 4000] [--repeats 5] [--robots paper ur5]

For each arm, the states of an offline run with D periods of command delay are fed, in turn, to
``ControllerStep.command`` (the law with its reference: what the controller computes per state
without delay) and to ``DelayCompensator.command`` (the same plus the nominal model's RK4 over the
D commands in flight and the correction): CPU time per step (``time.process_time_ns``), the
median of ``--repeats`` interleaved passes, and the prediction's share = (compensated − plain) /
plain. The controller node spends more per step than ``ControllerStep`` (decoding, publishing,
the executor: bench_loop.py's CPU table), so against the node the share is smaller still.
"""

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robust_pid_control.core.delay import DelayCompensator
from robust_pid_control.core.offline import build_loop, experiment_parameters, run_offline

LAW = "adaptive_pd_known"


def loop_parts(robot, delay):
    """(fresh ControllerStep factory, states (t_ns, q, q̇) of the delayed offline run, period ns)."""
    parameters = experiment_parameters(law=LAW, robot=None if robot == "paper" else robot, duration_s=2.0,
                                       command_delay=delay)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_offline(parameters)

        def fresh():
            _, controller, _ = build_loop(parameters, warn=False)
            return controller.controller if isinstance(controller, DelayCompensator) else controller
    return fresh, list(zip(log.t_ns.tolist(), log.q, log.qd, strict=True)), parameters


def per_step_ns(step, states):
    command = step.command
    start = time.process_time_ns()
    for t_ns, q, qd in states:
        command(t_ns, q, qd)
    return (time.process_time_ns() - start) / len(states)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--delay", type=int, default=2)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--robots", nargs="+", default=["paper", "ur5"])
    options = parser.parse_args()
    print(f"{LAW}, D = {options.delay}, {options.steps} states per pass, median of {options.repeats} passes")
    print("| arm | ControllerStep µs/step | DelayCompensator µs/step | prediction µs/step | prediction / step |")
    print("|---|---|---|---|---|")
    for robot in options.robots:
        fresh, states, _parameters = loop_parts(robot, options.delay)
        states = states[:options.steps]
        period_ns = states[1][0] - states[0][0]
        plain, compensated = [], []
        for _ in range(options.repeats):
            plain.append(per_step_ns(fresh(), states))
            compensated.append(per_step_ns(DelayCompensator(fresh(), options.delay, "predict", period_ns), states))
        base, total = statistics.median(plain), statistics.median(compensated)
        print(f"| {robot} | {base / 1e3:.1f} | {total / 1e3:.1f} | {(total - base) / 1e3:.1f} | "
              f"{(total - base) / base:.2f}× |", flush=True)


if __name__ == "__main__":
    main()
