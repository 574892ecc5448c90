"""Controller cost per step of the three adaptations (issue 24: bregman ≤ 1.5× gradient on the UR5),
pair by pair in one run: closed-loop runs of the robot's shipped experiment with adaptation
gradient, projected and bregman, the CPU time of ``ControllerStep.command`` alone per step (the
plant excluded), median of ``--repeat`` interleaved rounds, each one's ratio to gradient (the
pairwise median: robust to the machine's speed drifting between rounds). The load average before
and after is printed: above the core count, absolute µs are inflated, the ratios much less.

Run: ``.venv/bin/python bench/bench_adaptation.py [--robot ur5] [--law adaptive_pd_known] [--steps N]``.
"""

import argparse
import os
import statistics
import time

import numpy as np

from robust_pid_control.core.consistency import ADAPTATIONS
from robust_pid_control.core.offline import build_loop, experiment_parameters
from robust_pid_control.core.simulation import simulate_loop

GOAL_RATIO = 1.5


def controller_cpu_per_step(robot, law, adaptation, duration_s):
    """CPU s per ``ControllerStep.command`` over a closed-loop run (the plant's time excluded)."""
    parameters = experiment_parameters(law, robot=robot, duration_s=duration_s)
    parameters["controller"]["adaptation"] = adaptation
    plant, step, arm = build_loop(parameters, warn=lambda message: None)
    spent, calls, command = [0.0], [0], step.command

    def timed(*args):
        start = time.process_time()
        try:
            return command(*args)
        finally:
            spent[0] += time.process_time() - start
            calls[0] += 1

    step.command = timed
    simulate_loop(plant, step, np.array(arm.initial_position), np.array(arm.initial_velocity), arm.period_ns,
                  arm.duration_ns, arm.joint_names)
    return spent[0] / calls[0]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="ur5")
    parser.add_argument("--law", default="adaptive_pd_known")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    duration_s = args.steps * 0.0005
    load_before = os.getloadavg()[0]
    for adaptation in ADAPTATIONS:                     # warm-up (JIT, caches)
        controller_cpu_per_step(args.robot, args.law, adaptation, 0.01)
    rounds = {adaptation: [] for adaptation in ADAPTATIONS}
    for _ in range(args.repeat):                       # interleaved: each round measures all three
        for adaptation in ADAPTATIONS:
            rounds[adaptation].append(controller_cpu_per_step(args.robot, args.law, adaptation, duration_s))
    print(f"{args.robot}, {args.law}, {args.steps} closed-loop steps × {args.repeat} rounds: controller CPU per step "
          f"(load average {load_before:.2f} → {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs)")
    ratios = {adaptation: statistics.median(a / b for a, b in zip(rounds[adaptation], rounds["gradient"], strict=True))
              for adaptation in ADAPTATIONS}
    for adaptation in ADAPTATIONS:
        cost = statistics.median(rounds[adaptation])
        print(f"  {adaptation:9s} {cost * 1e6:8.1f} µs  ×{ratios[adaptation]:.2f} of gradient (pairwise median)")
    print(f"projected / gradient = {ratios['projected']:.2f}, bregman / gradient = {ratios['bregman']:.2f} "
          f"(goal: bregman <= {GOAL_RATIO})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
