"""Run a command while CPU burners occupy the machine, so it behaves like a slower one.

    python test/with_cpu_load.py [--burners N] -- COMMAND...

Starts N busy-looping processes (default: one per CPU) at normal priority, runs COMMAND, stops
the burners and exits with COMMAND's status. ``make test-stressed`` runs the suite this way: a
test whose verdict depends on the machine's speed fails here rather than on a user's laptop.
"""

import argparse
import multiprocessing
import os
import signal
import subprocess
import sys


def burn():
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is for the command; the parent stops us
    while True:
        pass


def main(argv=None):
    parser = argparse.ArgumentParser(prog="with_cpu_load", description=__doc__.splitlines()[0])
    parser.add_argument("--burners", type=int, default=os.cpu_count() or 1,
                        help="busy processes to start (default: one per CPU, %(default)s here)")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="the command to run, after --")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("no command given (put it after --)")
    if args.burners < 0:
        parser.error(f"--burners={args.burners}: must be >= 0")
    burners = [multiprocessing.Process(target=burn, daemon=True) for _ in range(args.burners)]
    for burner in burners:
        burner.start()
    print(f"with_cpu_load: {args.burners} CPU burners running", file=sys.stderr, flush=True)
    try:
        return subprocess.call(command)
    except KeyboardInterrupt:
        return 130
    finally:
        for burner in burners:
            burner.terminate()
        for burner in burners:
            burner.join()


if __name__ == "__main__":
    sys.exit(main())
