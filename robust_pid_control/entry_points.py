"""Console entry points of the nodes: a stop signal during start-up ends them quietly.

Importing a node module (rclpy, numpy, the message packages) takes seconds on a loaded machine.
When ``ros2 launch`` shuts down early (a node failed, Ctrl-C) it signals every node, and a
SIGINT landing in those imports used to print Python's ``KeyboardInterrupt`` traceback, ~15
lines per node. The handlers here are installed before the node module is imported and stay
until ``nodes.runtime.run_node`` installs its own (from then on a signal is a clean stop): a
SIGINT/SIGTERM before that ends the process at once, silently, with status 0 — a requested
stop, as for a running node. Kept free of rclpy and everything heavy, so that the window
before these handlers exist is the interpreter's own start-up only.
"""

import importlib
import signal

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
EXIT_STOPPED = 0


class StopDuringStartup(BaseException):
    """Raised by the start-up handler; a BaseException, so a library's ``except Exception``
    around an import cannot swallow it."""


def _raise_stop(signum, _frame):
    raise StopDuringStartup(signal.Signals(signum).name)


def run(module_name):
    """Import ``module_name`` and return its ``main()``'s status; 0 if stopped before it ran."""
    for signum in STOP_SIGNALS:
        signal.signal(signum, _raise_stop)
    try:
        return importlib.import_module(module_name).main()
    except StopDuringStartup:
        for signum in STOP_SIGNALS:  # the process is ending: a second signal changes nothing
            signal.signal(signum, signal.SIG_IGN)
        return EXIT_STOPPED


def arm_sim():
    return run("robust_pid_control.nodes.arm_sim")


def controller():
    return run("robust_pid_control.nodes.controller")


def trajectory():
    return run("robust_pid_control.nodes.trajectory")


def recorder():
    return run("robust_pid_control.nodes.recorder")
