"""Command delay with and without prediction (issue 20): the paper's experiment at 2 kHz with D
periods between a state and the application of its command, every law, offline (the loop the
nodes run; core/delay.py). Prints the Markdown tables docs/results.md quotes:

    .venv/bin/python bench/delay_compensation.py [--duration 3]

1. RMS tracking error after 1 s per joint (rad), or the safety-envelope stop ("stopped at t s"),
   for D = 0, 1, 2, 4, 8 and delay_compensation none / predict;
2. the predictor's model wrong: the controller's nominal masses m1, m2 (inertia and gravity)
   × 0.5, 0.8, 1.25, 2 of the plant's, D = 2 (the adaptive laws use the nominal model only there);
3. the UR5 under its unknown 2 kg payload, D = 0, 1, 2.
"""

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robust_pid_control.core.offline import experiment_parameters, run_offline
from robust_pid_control.core.simulation import DivergenceError

LAWS = ("robust_adaptive_pid_known", "robust_adaptive_pid_unknown", "adaptive_pd_known", "adaptive_pd_unknown",
        "pd_gravity", "computed_torque")


def outcome(law, delay, compensation, duration_s, robot=None, mass_scale=None):
    parameters = experiment_parameters(law, duration_s=duration_s, control_rate_hz=None if robot else 2000.0,
                                       robot=robot, command_delay=delay, delay_compensation=compensation)
    if mass_scale is not None:
        for name in ("nominal.m1", "nominal.m2"):
            parameters["controller"][name] = parameters["controller"][name] * mass_scale
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            log = run_offline(parameters)
        except DivergenceError as error:
            return f"stopped at {error.t_s:.3f} s"
    error = (log.q - log.q_d)[log.t >= 1.0]
    rms = np.sqrt((error ** 2).mean(axis=0))
    return " / ".join(f"{value:.5f}" for value in rms) if rms.size <= 2 else f"{rms.max():.5f} (worst joint)"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0)
    args = parser.parse_args()
    delays = (0, 1, 2, 4, 8)
    print(f"RMS e after 1 s [rad] (joint1 / joint2), {args.duration:g} s at 2 kHz, the paper's gains\n")
    print("| law | compensation | " + " | ".join(f"D = {d}" for d in delays) + " |")
    print("|---|---|" + "---|" * len(delays))
    for law in LAWS:
        for compensation in ("none", "predict"):
            cells = [outcome(law, d, compensation, args.duration) if d or compensation == "none" else "as none"
                     for d in delays]
            print(f"| {law} | {compensation} | " + " | ".join(cells) + " |")
    scales = (0.5, 0.8, 1.0, 1.25, 2.0)
    print("\nD = 2, predict, the predictor's nominal m1, m2 × s of the plant's\n")
    print("| law | " + " | ".join(f"s = {s:g}" for s in scales) + " |")
    print("|---|" + "---|" * len(scales))
    for law in LAWS:
        cells = [outcome(law, 2, "predict", args.duration, mass_scale=s) for s in scales]
        print(f"| {law} | " + " | ".join(cells) + " |")
    print("\nUR5 (unknown 2 kg payload on tool0), predict, RMS e after 1 s, worst joint [rad]\n")
    print("| law | D = 0 | D = 1 | D = 2 |")
    print("|---|---|---|---|")
    for law in LAWS[:4]:
        print(f"| {law} | " + " | ".join(outcome(law, d, "predict", args.duration, robot="ur5") for d in (0, 1, 2))
              + " |")


if __name__ == "__main__":
    main()
