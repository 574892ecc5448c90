"""Scenario-steps per second of a batched sweep against single ``simulate`` runs, in one run.

Single: ``core.offline.run_offline`` (what ``simulate`` runs) of the paper's experiment, one
process, ``--repeat`` times (median). Sweep: ``run_sweep`` of ``--scenarios`` scenarios of the same
law (random payload), batched, on ``--workers`` local processes, and with ``--ray`` also as Ray
tasks of a local Ray instance started here (127.0.0.1, ``--workers`` CPUs). Each measurement is
interleaved with the others ``--repeat`` times; the ratios are of medians. Goal (issue 14): the
batched sweep >= 20x the scenario-steps/s of single runs.

    .venv/bin/python bench/bench_sweep.py [--scenarios 512] [--duration 2] [--workers 2] [--ray]
    .venv/bin/python bench/bench_sweep.py --crossover [--duration 0.5]

``--crossover``: CPU time per scenario of one chunk of B scenarios by each engine (single: one
``simulate`` loop after the other; batched), B = 1 ... 64, in one process: where batching starts
to pay (since the kernels, at B = 1: every group with a batched form runs batched).
"""

import argparse
import os
import shutil
import statistics
import tempfile
import time

from robust_pid_control.core.offline import experiment_parameters, run_offline
from robust_pid_control.sweep.runner import run_chunk, run_sweep
from robust_pid_control.sweep.spec import normalize

LAW = "robust_adaptive_pid_known"


def single_rate(duration_s, rate_hz):
    parameters = experiment_parameters(LAW, (), duration_s, rate_hz)
    start = time.perf_counter()
    run_offline(parameters, warn=lambda message: None)
    return duration_s * rate_hz / (time.perf_counter() - start)


def sweep_rate(spec, workers, ray_address=None):
    directory = tempfile.mkdtemp(prefix="bench_sweep_")
    try:
        start = time.perf_counter()
        run_sweep(spec, directory, workers=workers, ray_address=ray_address, stream=open(os.devnull, "w"))
        elapsed = time.perf_counter() - start
    finally:
        shutil.rmtree(directory)
    steps = spec["duration"] * spec["control_rate_hz"]
    return spec["samples"] * steps / elapsed


def crossover(duration_s, rate_hz):
    spec = normalize({"laws": [LAW], "duration": duration_s, "control_rate_hz": rate_hz, "samples": 64,
                      "chunk_size": 64, "factors": {"payload": {"uniform": [0.0, 0.5]}}})
    for engine in ("single", "batched"):    # warm-up: imports, caches
        run_chunk(spec, range(2), engine)
    print(f"CPU ms per scenario of {duration_s * rate_hz:.0f} steps ({LAW}), one chunk of B scenarios")
    for size in (1, 2, 4, 8, 16, 32, 64):
        cost = {}
        for engine in ("single", "batched"):
            start = time.process_time()
            run_chunk(spec, range(size), engine)
            cost[engine] = (time.process_time() - start) / size
        print(f"B = {size:2d}: single {cost['single'] * 1e3:6.1f}, batched {cost['batched'] * 1e3:6.1f}, "
              f"batched / single {cost['batched'] / cost['single']:.2f}")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--scenarios", type=int, default=512)
    p.add_argument("--duration", type=float, default=2.0)
    p.add_argument("--rate", type=float, default=2000.0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--chunk-size", type=int, default=256)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--ray", action="store_true", help="also measure Ray tasks on a local Ray instance")
    p.add_argument("--crossover", action="store_true", help="only the per-scenario cost of each engine by chunk size")
    args = p.parse_args()
    if args.crossover:
        crossover(args.duration, args.rate)
        return
    spec = normalize({"laws": [LAW], "duration": args.duration, "control_rate_hz": args.rate,
                      "samples": args.scenarios, "chunk_size": args.chunk_size,
                      "factors": {"payload": {"uniform": [0.0, 0.5]}}})
    if args.ray:
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"      # Ray binds 127.0.0.1 only
        import ray

        ray.init(num_cpus=args.workers, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False)
    rates = {"single simulate (1 process)": [], "batched sweep, 1 worker": [],
             f"batched sweep, {args.workers} workers": []}
    if args.ray:
        rates[f"batched sweep, Ray ({args.workers} CPUs)"] = []
    for _ in range(args.repeat):
        rates["single simulate (1 process)"].append(single_rate(args.duration, args.rate))
        rates["batched sweep, 1 worker"].append(sweep_rate(spec, 1))
        rates[f"batched sweep, {args.workers} workers"].append(sweep_rate(spec, args.workers))
        if args.ray:
            rates[f"batched sweep, Ray ({args.workers} CPUs)"].append(sweep_rate(spec, args.workers, "auto"))
    base = statistics.median(rates["single simulate (1 process)"])
    print(f"{args.scenarios} scenarios x {args.duration * args.rate:.0f} steps of {LAW}, median of {args.repeat}")
    print(f"{'':40s} {'scenario-steps/s':>18s} {'x single':>9s}")
    for name, values in rates.items():
        print(f"{name:40s} {statistics.median(values):18.0f} {statistics.median(values) / base:9.1f}")
    if args.ray:
        ray.shutdown()


if __name__ == "__main__":
    main()
