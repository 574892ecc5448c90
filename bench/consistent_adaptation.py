"""The physically-consistent-adaptation study table (issue 24, docs/results.md §8) from a sweep of
config/sweeps/consistent_adaptation_<robot>.yaml: per law and adaptation, over the scenarios
(payloads × initial estimates), the median and bootstrap 95 % interval of the worst joint's RMS
error after the transient, the summed torque variation, the share of steps whose P̂ is a real
body, and the final distance to the true P (Euclidean relative, affine-invariant); the share of
runs that stay a body on every step; diverged runs.

    sweep config/sweeps/consistent_adaptation_ur5.yaml --output runs/consistent_ur5
    python bench/consistent_adaptation.py runs/consistent_ur5 [runs/consistent_panda ...]
"""

import argparse
import glob
import os

import numpy as np
import pyarrow.parquet as pq

from robust_pid_control.sweep.report import bootstrap_median

ADAPTATIONS = ("gradient", "projected", "bregman")


def load(directory):
    paths = sorted(glob.glob(os.path.join(directory, "parts", "*.parquet")))
    tables = [pq.read_table(path).to_pydict() for path in paths]
    if not tables:
        raise SystemExit(f"consistent_adaptation: no results in {directory}/parts (run the sweep first)")
    return {name: np.concatenate([np.asarray(t[name]) for t in tables]) for name in tables[0]}


def _interval(values, rng, digits=3):
    values = values[np.isfinite(values)]
    if values.size == 0:
        return "–"
    median, low, high = bootstrap_median(values, rng)
    return f"{median:.{digits}g} [{low:.{digits}g}, {high:.{digits}g}]"


def table(rows, rng):
    joints = sorted({name.split("/", 1)[1] for name in rows if name.startswith("rms_error_after_transient/")})
    worst = np.max([rows[f"rms_error_after_transient/{j}"] for j in joints], axis=0)
    variation = np.sum([rows[f"torque_variation_per_s/{j}"] for j in joints], axis=0)
    lines = ["| law | adaptation | runs (diverged) | RMS e after 1 s, worst joint [rad] | Σ τ variation [N·m/s] | "
             "steps with P̂ a body | runs a body throughout | ‖P̂−P‖/‖P‖ at the end | affine-invariant distance |",
             "|---|---|---|---|---|---|---|---|---|"]
    for law in dict.fromkeys(rows["law"]):
        for adaptation in ADAPTATIONS:
            chosen = (rows["law"] == law) & (rows["adaptation"] == adaptation)
            if not chosen.any():
                continue
            kept = chosen & ~rows["diverged"].astype(bool)
            fraction = rows["consistent_fraction"][kept]
            distance = rows["affine_invariant_distance_final"][kept]
            defined = np.isfinite(distance)
            lines.append(
                f"| {law} | {adaptation} | {int(chosen.sum())} ({int(rows['diverged'][chosen].astype(bool).sum())}) | "
                f"{_interval(worst[kept], rng)} | {_interval(variation[kept], rng)} | "
                f"{_interval(fraction, rng)} | {np.mean(fraction == 1.0):.0%} | "
                f"{_interval(rows['relative_error_final'][kept], rng)} | "
                f"{_interval(distance[defined], rng) if defined.all() else f'∞ in {np.mean(~defined):.0%} of runs'} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", help="sweep output directories")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    args = parser.parse_args(argv)
    for directory in args.results:
        rows = load(directory)
        print(f"\n### {os.path.basename(os.path.normpath(directory))}: {rows['law'].size} runs, "
              f"{rows['duration_s'][0]:g} s at {rows['control_rate_hz'][0]:g} Hz\n")
        print(table(rows, np.random.default_rng(args.seed)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
