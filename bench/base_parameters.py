"""Barycentric against base parameters on the URDF robots: the four paper laws under each
robot's config (its unknown payload), 10 s at 2 kHz, offline.

Per robot, law and ``parameterization``: the number of adapted parameters, the late (t ≥ 1 s) RMS
error of the worst joint, the torque variation, and ‖P̂ − P‖ / ‖P‖ at the end, both measured in
base coordinates (a barycentric P̂ is projected onto the base parameters: only those are
identifiable, so only there is the comparison fair), and the CPU time per step.
Run: ``.venv/bin/python bench/base_parameters.py [--robots ur5 panda] [--duration 10]``.
"""

import argparse
import time

import numpy as np

from robust_pid_control.core import config
from robust_pid_control.core.base_parameters import base_parameter_model
from robust_pid_control.core.laws import PAPER_LAWS
from robust_pid_control.core.offline import experiment_parameters, run_offline


def measure(robot, law, parameterization, duration_s):
    parameters = experiment_parameters(law, duration_s=duration_s, robot=robot)
    parameters["controller"]["parameterization"] = parameterization
    start = time.process_time()
    log = run_offline(parameters, warn=lambda message: None)
    cpu = (time.process_time() - start) / log.t.size
    late = log.t >= 1.0
    rms = np.sqrt(np.mean((log.q - log.q_d)[late] ** 2, axis=0)).max()
    variation = np.abs(np.diff(log.tau[late], axis=0)).sum(axis=0).max() / (log.t[-1] - 1.0)
    p_hat = log.internals[-1, [i for i, label in enumerate(log.labels) if label.startswith("p_hat/")]]
    base = base_parameter_model(config.model_from(parameters["controller"], "nominal"))
    plant = config.model_from(parameters["arm_sim"], "plant")
    true = base.project(plant.parameters())
    estimate = p_hat if parameterization == "base" else base.project(p_hat)
    error = np.linalg.norm(estimate - true) / np.linalg.norm(true)
    return p_hat.size, rms, variation, error, cpu


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    p.add_argument("--duration", type=float, default=10.0, help="simulated s per run (default 10)")
    args = p.parse_args(argv)
    print("| robot | law | P | parameters | late RMS e, worst joint [rad] | τ variation, worst joint [N·m/s] "
          "| ‖P̂_b − P_b‖ / ‖P_b‖ at the end | CPU µs / step |")
    print("|---|---|---|---|---|---|---|---|")
    for robot in args.robots:
        for law in PAPER_LAWS:
            for kind in ("barycentric", "base"):
                count, rms, variation, error, cpu = measure(robot, law, kind, args.duration)
                print(f"| {robot} | {law} | {kind} | {count} | {rms:.4f} | {variation:.0f} | {error:.3f} "
                      f"| {cpu * 1e6:.0f} |", flush=True)


if __name__ == "__main__":
    main()
