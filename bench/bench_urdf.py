"""Offline cost per control step on URDF robots ÷ the paper arm's, measured in the same run.

For each paper law the closed loop (``core.offline.run_offline``) runs ``--duration`` s at 2 kHz on
the paper's built-in arm (the 2-DOF float fast path), on ``two_link_paper`` (the same arm from its
URDF through Pinocchio and the n-DOF array path), and on the UR5 (and Panda); CPU time per step,
median of ``--repeat``, is printed with its ratio to the built-in arm's. Goal (issue 13): UR5 ≤ 4×.
Also printed: the cost of one model call of each kind on the UR5, to show where a step's time goes,
and each URDF robot's step against the Pinocchio calls it needs — 4 ABA (one per RK4 stage) and the
regressor's two evaluations — timed in the same run (goal, issue 21: ≤ 2× that floor).
Run: ``.venv/bin/python bench/bench_urdf.py [--duration S] [--repeat N] [--laws ...]``.
"""

import argparse
import statistics
import time
import timeit

import numpy as np
import pinocchio as pin

from robust_pid_control.core.laws import PAPER_LAWS
from robust_pid_control.core.offline import experiment_parameters, run_offline
from robust_pid_control.core.robots import load_arm

GOAL_RATIO = 4.0
ROBOTS = (None, "two_link_paper", "ur5", "panda")


def cpu_per_step(law, robot, duration_s):
    """CPU s per control step of one offline run (loop building included, parameters excluded)."""
    parameters = experiment_parameters(law, (), duration_s, 2000.0, robot)
    start = time.process_time()
    log = run_offline(parameters, warn=lambda message: None)
    return (time.process_time() - start) / log.t.size


def model_calls(robot="ur5", number=2000):
    """µs per call of the UR5 model's M, C, G, Ψ and forward dynamics (ABA)."""
    arm = load_arm(robot)
    rng = np.random.default_rng(0)
    q, qd, a, b = (rng.uniform(-1, 1, arm.n_joints) for _ in range(4))
    calls = {"mass_matrix": lambda: arm.mass_matrix(q), "coriolis_matrix": lambda: arm.coriolis_matrix(q, qd),
             "gravity_vector": lambda: arm.gravity_vector(q), "regressor": lambda: arm.regressor(q, qd, a, b),
             "forward_dynamics": lambda: arm.forward_dynamics(q, qd, a)}
    return {name: timeit.timeit(call, number=number) / number * 1e6 for name, call in calls.items()}


def pinocchio_floor(robot, steps=2000):
    """CPU s of the Pinocchio calls one control step needs: 4 ABA and 2 joint-torque regressors."""
    arm = load_arm(robot)
    model, data = arm.model, arm.data
    rng = np.random.default_rng(0)
    q, qd, a = (rng.uniform(-1, 1, arm.n_joints) for _ in range(3))
    zero = np.zeros(arm.n_joints)
    start = time.process_time()
    for _ in range(steps):
        configuration = arm.configuration(q)
        for _ in range(4):
            pin.aba(model, data, configuration, qd, a)
        pin.computeJointTorqueRegressor(model, data, configuration, qd, a)
        pin.computeJointTorqueRegressor(model, data, configuration, qd, zero)
    return (time.process_time() - start) / steps


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=2.0, help="simulated time per run, s (default 2)")
    p.add_argument("--repeat", type=int, default=3, help="runs per robot and law; the median (default 3)")
    p.add_argument("--laws", nargs="+", default=list(PAPER_LAWS), help="laws (default: the paper's four)")
    args = p.parse_args(argv)
    names = ["paper (built-in)" if robot is None else robot for robot in ROBOTS]
    print(f"CPU µs per control step at 2 kHz, median of {args.repeat} runs of {args.duration:g} s; "
          "(×) = ratio to the built-in paper arm in this run")
    print(f"{'law':30s}" + "".join(f"{name:>24s}" for name in names))
    worst = 0.0
    floors = {robot: statistics.median(pinocchio_floor(robot) for _ in range(args.repeat)) for robot in ROBOTS[1:]}
    for law in args.laws:
        costs = [statistics.median(cpu_per_step(law, robot, args.duration) for _ in range(args.repeat))
                 for robot in ROBOTS]
        cells = [f"{cost * 1e6:10.1f} ({cost / costs[0]:5.2f}×)" for cost in costs]
        worst = max(worst, costs[ROBOTS.index("ur5")] / costs[0])
        print(f"{law:30s}" + "".join(f"{cell:>24s}" for cell in cells))
        print(f"{'  × its Pinocchio floor':30s}{'':>24s}" + "".join(
            f"{cost / floors[robot]:>23.2f}×" for cost, robot in zip(costs[1:], ROBOTS[1:], strict=True)))
    verdict = "meets" if worst <= GOAL_RATIO else "misses"
    print(f"UR5 worst ratio {worst:.2f}× — {verdict} the goal of {GOAL_RATIO:g}×")
    print("Pinocchio floor per step (4 ABA + 2 regressors), µs: "
          + ", ".join(f"{robot} {floor * 1e6:.1f}" for robot, floor in floors.items()))
    print("UR5 model calls, µs: " + ", ".join(f"{name} {us:.1f}" for name, us in model_calls().items()))


if __name__ == "__main__":
    main()
