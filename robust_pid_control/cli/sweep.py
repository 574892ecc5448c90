"""``sweep``: many offline closed loops over a design of factors, with a statistical report.

    sweep config/sweeps/quick.yaml --output runs/quick          # run (or resume) the sweep
    sweep --scenario 17 runs/quick > s17.yaml                   # one scenario as a --config file
    simulate --config s17.yaml --transient 1.0 --json           # reproduces row 17

Results: DIR/results.parquet (one row per scenario), DIR/report.md, DIR/report.json, DIR/figures/.
Interrupted (Ctrl-C, kill), the same command resumes; a changed spec is refused (exit 2).
"""

import argparse
import contextlib
import signal
import sys
import warnings
from pathlib import Path

from robust_pid_control.cli.common import EXIT_INTERRUPTED, CliError, run_cli, summary_line
from robust_pid_control.sweep.runner import ENGINES, run_sweep
from robust_pid_control.sweep.scenarios import scenario, scenario_yaml
from robust_pid_control.sweep.spec import SpecError, load_spec
from robust_pid_control.sweep.store import SweepStore, load_manifest, pyarrow_modules


def parser():
    p = argparse.ArgumentParser(prog="sweep", description=summary_line(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("target", metavar="SPEC.yaml | DIR", help="the sweep spec (with --output), or with "
                   "--scenario the output directory of a sweep")
    p.add_argument("--output", metavar="DIR", help="where results, report and figures go (resumes a run there)")
    p.add_argument("--scenario", type=int, metavar="ID", help="print scenario ID of the sweep in DIR as a "
                   "simulate --config YAML and exit")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per CPU)")
    p.add_argument("--engine", choices=ENGINES, default="auto",
                   help="auto: batched where possible; single: every scenario through simulate's code")
    p.add_argument("--ray", metavar="auto|ADDRESS", help="run the chunks as tasks of an existing Ray cluster")
    p.add_argument("--no-report", action="store_true", help="results.parquet only (no report, no figures)")
    return p


def print_scenario(args):
    spec = load_manifest(args.target)
    print(scenario_yaml(spec, scenario(spec, args.scenario), args.target), end="")
    return 0


def sweep(argv):
    args = parser().parse_args(argv)
    if args.scenario is not None:
        return print_scenario(args)
    if not args.output:
        raise CliError("--output DIR is required to run a sweep (or give --scenario ID DIR)")
    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers {args.workers}: must be >= 1")
    try:
        spec = load_spec(args.target)
        pyarrow_modules()
        if args.ray is not None:
            from robust_pid_control.sweep.ray_backend import connect

            connect(args.ray)
        store = SweepStore(args.output, spec)
        store.open()
    except (SpecError, ImportError, ConnectionError) as error:
        raise CliError(str(error)) from None
    try:
        with _stop_signals():
            store = run_sweep(spec, args.output, args.workers, args.engine, args.ray)
    except KeyboardInterrupt:
        done = len(store.done())
        raise CliError(f"interrupted: {done} of {store.chunks} chunks are saved in {args.output}; run the same "
                       "command again to resume", status=EXIT_INTERRUPTED) from None
    diverged = _count_diverged(store)
    print(f"sweep: {store.scenarios} scenarios in {store.results} ({diverged} diverged)")
    if not args.no_report:
        from robust_pid_control.sweep.output import write_report

        for path in write_report(store.results, Path(args.output)):
            print(f"sweep: wrote {path}")
    return 0


@contextlib.contextmanager
def _stop_signals():
    """SIGTERM (kill, a cluster scheduler) stops the sweep as Ctrl-C does: saved chunks stay and
    the same command resumes. A second signal while stopping is ignored (no traceback). SIGINT
    ignored at start-up (a background job of a non-interactive shell, nohup) stays ignored."""
    def stop(_signum, _frame):
        for sig in handled:
            signal.signal(sig, signal.SIG_IGN)
        raise KeyboardInterrupt

    handled = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        handled.append(signal.SIGINT)
    previous = {sig: signal.signal(sig, stop) for sig in handled}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _count_diverged(store):
    _, pq = pyarrow_modules()
    return sum(pq.read_table(store.results, columns=["diverged"]).column("diverged").to_pylist())


def main(argv=None):
    warnings.simplefilter("default")
    sys.exit(run_cli("sweep", sweep, argv))


if __name__ == "__main__":
    main()
