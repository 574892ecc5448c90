"""Wall time of the paper's experiment offline: 10 s of simulated time at 2 kHz per paper law.

For each of the four paper laws the closed loop (``core.offline.run_offline``: the shared
``ArmPlant.step`` / ``ControllerStep.command`` / ``law.update`` the nodes also use) is run
``--repeat`` times; the median wall time and the real-time multiple (simulated s / wall s) are
printed. Goal (issue 3): >= 20x real time, i.e. < 0.5 s for one 10 s run.
Run: ``.venv/bin/python bench/bench_simulate.py [--duration S] [--rate HZ] [--repeat N] [--profile]``.
"""

import argparse
import cProfile
import pstats
import statistics
import time

from robust_pid_control.core.laws import PAPER_LAWS
from robust_pid_control.core.offline import experiment_parameters, run_offline

TARGET_MULTIPLE = 20.0


def time_run(law, duration_s, rate_hz):
    """(wall s, CPU s) of one offline run (parameter building excluded, loop building included).

    CPU time is printed too: on a shared machine it is the steadier of the two."""
    parameters = experiment_parameters(law, (), duration_s, rate_hz)
    start, start_cpu = time.perf_counter(), time.process_time()
    run_offline(parameters, warn=lambda message: None)
    return time.perf_counter() - start, time.process_time() - start_cpu


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=10.0, help="simulated time per run, s (default 10)")
    p.add_argument("--rate", type=float, default=2000.0, help="control rate, Hz (default 2000)")
    p.add_argument("--repeat", type=int, default=3, help="runs per law; the median is reported (default 3)")
    p.add_argument("--laws", nargs="+", default=list(PAPER_LAWS), help="laws to time (default: the paper's four)")
    p.add_argument("--profile", action="store_true", help="also print the cProfile top of one run per law")
    p.add_argument("--top", type=int, default=15, help="profile lines to print (default 15)")
    args = p.parse_args(argv)
    print(f"{'law':30s} {'median wall s':>13s} {'x real time':>11s} {'median CPU s':>12s}  (duration "
          f"{args.duration:g} s, {args.rate:g} Hz, median of {args.repeat})")
    for law in args.laws:
        runs = [time_run(law, args.duration, args.rate) for _ in range(args.repeat)]
        wall, cpu = statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)
        multiple = args.duration / wall
        verdict = "ok" if multiple >= TARGET_MULTIPLE else f"below {TARGET_MULTIPLE:g}x"
        print(f"{law:30s} {wall:13.3f} {multiple:11.1f} {cpu:12.3f}  {verdict}")
        if args.profile:
            profiler = cProfile.Profile()
            profiler.runcall(time_run, law, args.duration, args.rate)
            pstats.Stats(profiler).sort_stats("tottime").print_stats(args.top)


if __name__ == "__main__":
    main()
