"""Offline cost per control step on URDF robots ÷ the paper arm's, measured in the same run.

For each paper law the closed loop (``core.offline.run_offline``) runs ``--duration`` s at 2 kHz on
the paper's built-in arm (the 2-DOF float fast path), on ``two_link_paper`` (the same arm from its
URDF through Pinocchio and the n-DOF array path), and on the UR5 (and Panda); CPU time per step,
median of ``--repeat``, is printed with its ratio to the built-in arm's. Goal (issue 13): UR5 ≤ 4×.
Also printed: the cost of one model call of each kind on the UR5, to show where a step's time goes,
and each URDF robot's step against the Pinocchio calls it needs — 4 ABA (one per RK4 stage) and the
regressor's two evaluations — timed in the same run (goal, issue 21: ≤ 2× that floor), and a bare
Python loop of nothing but a UR5 step's kernel and Pinocchio calls: the least any Python-driven
step can cost. A URDF run is one compiled loop with the Pinocchio shim (``core.pinocchio_shim``),
else the Python model loop: the first line says which ran.
Run: ``.venv/bin/python bench/bench_urdf.py [--duration S] [--repeat N] [--laws ...]``.
"""

import argparse
import statistics
import time
import timeit

import numpy as np
import pinocchio as pin

from robust_pid_control.core import pinocchio_shim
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


def bare_python_step(robot="ur5", steps=2000):
    """CPU s of a step reduced to its calls: the law's two kernels around the regressor's two
    evaluations and CRBA (V), the torque check, four RK4 stage kernels around ABA, the combination
    and the state check — with the arguments ``core.model_loop`` passes, and no other Python."""
    from robust_pid_control.core.batch import as_row
    from robust_pid_control.core.kernels import law_terms, loop, rk4
    from robust_pid_control.core.offline import build_loop

    plant, controller, arm = build_loop(experiment_parameters("robust_adaptive_pid_known", (), 0.01, 2000.0, robot))
    law = controller.law.batch()
    n, model, data = law.n, plant.model.model, plant.model.data
    q, qd, tau = as_row(np.array(arm.initial_position, dtype=float)), np.zeros((1, n)), np.zeros((1, n))
    reference, errors, internals = np.zeros((3, 1, n)), np.empty((1, 5, n)), np.empty((1, law.width))
    psi, mass, no_limit = np.empty((1, n, law.m)), np.empty((1, n, n)), np.zeros((0, n))
    diverged_step, diverged_kind, zero = np.full(1, -1), np.zeros(1, dtype=np.int64), np.zeros(n)
    kernel = plant.kernel(arm.period_ns)
    arguments = kernel.stage_arguments(1, n, True)
    u_kind, constant, error_gain, velocity_error_gain = (arguments.u_kind, arguments.constant, arguments.error_gain,
                                                         arguments.velocity_error_gain)
    velocities, slopes, point, velocity, net = (arguments.velocities, arguments.slopes, arguments.point,
                                                arguments.velocity, arguments.net_torque)
    stage_reference, table = kernel.period_inputs(plant.trajectory, 0)
    q_out, qd_out = np.empty((1, n)), np.empty((1, n))
    start = time.process_time()
    for _ in range(steps):
        law_terms.tracking_errors(q, qd, *reference, law.gains, law.state, True, errors)
        psi[0] = pin.computeJointTorqueRegressor(model, data, q[0], qd[0], errors[0, 4])
        pin.computeJointTorqueRegressor(model, data, q[0], qd[0], zero)
        mass[0] = pin.crba(model, data, q[0])
        law_terms.adaptive_update(errors, psi, law.gains, law.state, law.truth, mass, law.kind, True, True, 5e-4,
                                  internals)
        loop.take_torque(0, internals, no_limit, no_limit, tau, diverged_step, diverged_kind)
        for stage in range(4):
            rk4.stage_point(stage, 0, 5e-4, 2.5e-4, q, qd, velocities, slopes, tau, u_kind, constant, error_gain,
                            velocity_error_gain, stage_reference, table, point, velocity, net)
            slopes[stage, 0] = pin.aba(model, data, point[0], velocity[0], net[0])
        rk4.combine(5e-4 / 6, q, qd, velocities, slopes, q_out, qd_out)
        loop.mark_state(0, q_out, qd_out, 1e6, diverged_step, diverged_kind)
    return (time.process_time() - start) / steps


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=2.0, help="simulated time per run, s (default 2)")
    p.add_argument("--repeat", type=int, default=3, help="runs per robot and law; the median (default 3)")
    p.add_argument("--laws", nargs="+", default=list(PAPER_LAWS), help="laws (default: the paper's four)")
    args = p.parse_args(argv)
    reason = pinocchio_shim.unavailable()
    print("URDF runs: " + ("one compiled loop (core.pinocchio_shim)" if reason is None else
                           f"the Python model loop (no Pinocchio shim: {reason})"))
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
    bare = statistics.median(bare_python_step() for _ in range(args.repeat))
    print(f"UR5 bare Python step (its kernel and Pinocchio calls alone): {bare * 1e6:.1f} µs, "
          f"{bare / floors['ur5']:.2f}× its floor")
    print("UR5 model calls, µs: " + ", ".join(f"{name} {us:.1f}" for name, us in model_calls().items()))


if __name__ == "__main__":
    main()
