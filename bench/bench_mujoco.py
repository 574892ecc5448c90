"""MuJoCo plant (issue 23): cost of one plant step against the model (Pinocchio / closed form) plant,
measured in one run on the same states, and the parity numbers of docs/mujoco.md.

    .venv/bin/python bench/bench_mujoco.py [--steps 4000]
"""

import argparse
import math
import time

import numpy as np

from robust_pid_control.core.config import loop_parameters
from robust_pid_control.core.mujoco_plant import MujocoEngine
from robust_pid_control.core.offline import build_loop, experiment_parameters, run_offline
from robust_pid_control.core.robots import load_arm


def step_cost(robot, plant, steps, repeats=5):
    """Best-of-``repeats`` µs per ``ArmPlant.step`` (the shipped config, τ = G(q0) held)."""
    parameters = loop_parameters(experiment_parameters("pd_gravity", [], 1.0, None, robot, plant=plant))
    arm_plant, _, arm = build_loop(parameters, warn=False)
    q0, qd0 = np.array(arm.initial_position), np.zeros(len(arm.initial_position))
    tau = arm_plant.model.gravity_vector(q0)
    best = math.inf
    for _ in range(repeats):
        q, qd = q0, qd0
        start = time.perf_counter()
        for k in range(steps):
            q, qd = arm_plant.step(k * arm.period_ns, arm.period_ns, q, qd, tau)
        best = min(best, (time.perf_counter() - start) / steps * 1e6)
    return best


def parity(robot, count=100):
    arm = load_arm(robot)
    engine = MujocoEngine(arm)
    rng = np.random.default_rng(0)
    worst = np.zeros(3)
    for _ in range(count):
        q, qd = rng.uniform(-math.pi, math.pi, arm.n_joints), rng.uniform(-3, 3, arm.n_joints)
        worst = np.maximum(worst, [np.abs(engine.mass_matrix(q) - arm.mass_matrix(q)).max(),
                                   np.abs(engine.bias(q, qd) - arm.coriolis_matrix(q, qd) @ qd
                                          - arm.gravity_vector(q)).max(),
                                   np.abs(engine.gravity(q) - arm.gravity_vector(q)).max()])
    return worst


def loop_difference(robot, law, disturbance=None):
    runs = []
    for plant in ("model", "mujoco"):
        parameters = experiment_parameters(law, [], 2.0, None, robot, plant=plant)
        parameters["arm_sim"].update({"mujoco.armature": [], "mujoco.damping": [], "mujoco.frictionloss": []})
        if disturbance:
            parameters["arm_sim"]["disturbance.type"] = disturbance
        runs.append(run_offline(loop_parameters(parameters), warn=False))
    return np.abs(runs[0].q - runs[1].q).max()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000)
    args = parser.parse_args()
    print("plant step cost, µs (best of 5 x", args.steps, "steps; shipped configs: UR5 and Panda with their "
          "MuJoCo joint effects; two_link_paper is its URDF on Pinocchio)")
    for robot in ("ur5", "panda", "two_link_paper"):
        model, mujoco = step_cost(robot, "model", args.steps), step_cost(robot, "mujoco", args.steps)
        print(f"  {robot:15s} model {model:7.1f}  mujoco {mujoco:7.1f}  mujoco/model {mujoco / model:.2f}")
    print("parity, max |MuJoCo − Pinocchio| over 100 random states (M, C q̇ + G, G)")
    for robot in ("two_link_paper", "three_link_planar", "ur5", "panda"):
        print(f"  {robot:17s}", "  ".join(f"{v:.1e}" for v in parity(robot)))
    print("closed loop, max |q_mujoco − q_model| over 2 s, effects off (rad)")
    for robot in ("two_link_paper", "ur5", "panda"):
        for law in ("pd_gravity", "robust_adaptive_pid_known"):
            print(f"  {robot:15s} {law:27s} u = 0: {loop_difference(robot, law, 'none'):.1e}   "
                  f"the config's u: {loop_difference(robot, law):.1e}")


if __name__ == "__main__":
    main()
