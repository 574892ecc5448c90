"""Bag size and writer CPU per step for each MCAP chunk compression (none, zstd, lz4).

One offline run per robot (``--duration`` s at 2 kHz, as ``simulate``), written ``--repeat``
times per compression by ``write_simulation_bag`` — the BagWriter the recorder uses, with the
loop's messages (/clock, /joint_states, /joint_command, /controller/internals per step) — into
a temporary directory. Prints the .mcap size, the median CPU time (process time: steadier
than wall time on a shared machine) of the whole write per control step, and — the steady
number — the CPU of compressing the uncompressed bag's chunks alone, as the mcap writer does
(``zstandard.compress``, ``lz4.frame.compress``): what the compression adds to the recorder's
hot path per step. The whole-write difference to ``none`` is that plus noise (and minus the
bytes not written).

    .venv/bin/python bench/bench_bag_compression.py [--duration 10] [--robots paper ur5] [--repeat 3]
"""

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import lz4.frame
import zstandard
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from robust_pid_control.bag.export import write_simulation_bag
from robust_pid_control.bag.writer import COMPRESSIONS
from robust_pid_control.core.offline import experiment_parameters, run_offline

LAW = "robust_adaptive_pid_known"
COMPRESS = {"none": lambda data: data, "zstd": zstandard.compress, "lz4": lz4.frame.compress}


def compression_cpu(mcap_path, compression, repeat):
    """Median CPU s of compressing every chunk of an uncompressed .mcap file with ``compression``."""
    with open(mcap_path, "rb") as stream:
        chunks = [r.data for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]
    times = []
    for _ in range(repeat):
        start = time.process_time()
        for data in chunks:
            COMPRESS[compression](data)
        times.append(time.process_time() - start)
    return statistics.median(times)


def measure(robot, duration_s, repeat, directory):
    """{compression: (bytes of the .mcap, median CPU s of one write, CPU s of compressing the
    chunks)} and the step count."""
    parameters = experiment_parameters(LAW, (), duration_s, robot=None if robot == "paper" else robot)
    log = run_offline(parameters, warn=lambda message: None)
    results = {}
    for compression in ("none", *(c for c in COMPRESSIONS if c != "none")):
        times = []
        for index in range(repeat):
            name = f"{robot}_{compression}_{index}"
            start = time.process_time()
            bag = write_simulation_bag(log, parameters, directory, name=name, compression=compression)
            times.append(time.process_time() - start)
        mcap = Path(bag) / f"{name}_0.mcap"
        if compression == "none":
            uncompressed = mcap
        results[compression] = (mcap.stat().st_size, statistics.median(times),
                                compression_cpu(uncompressed, compression, repeat))
    return results, log.t_ns.size


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=10.0, help="simulated time, s (default 10)")
    p.add_argument("--robots", nargs="+", default=["paper", "ur5"], help="paper (closed-form arm) or shipped robots")
    p.add_argument("--repeat", type=int, default=3, help="writes per compression; the median CPU is shown")
    args = p.parse_args(argv)
    print("| robot | compression | .mcap size | vs none | write CPU µs/step | vs none µs/step | "
          "compressing alone µs/step |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as directory:
        for robot in args.robots:
            results, steps = measure(robot, args.duration, args.repeat, directory)
            size_none, cpu_none, _ = results["none"]
            for compression, (size, cpu, compressing) in results.items():
                print(f"| {robot} ({args.duration:g} s, {steps} steps) | {compression} | {size / 1e6:.1f} MB | "
                      f"{size / size_none:.2f} | {cpu / steps * 1e6:.1f} | {(cpu - cpu_none) / steps * 1e6:+.1f} | "
                      f"{compressing / steps * 1e6:.1f} |", flush=True)


if __name__ == "__main__":
    main()
