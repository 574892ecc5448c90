"""Console entry points of the nodes: a stop signal during start-up ends them quietly.

Importing a node module (rclpy, numpy, the message packages) takes seconds on a loaded machine.
When ``ros2 launch`` shuts down early (a node failed, Ctrl-C) it signals every node, and a
SIGINT landing in those imports used to print Python's ``KeyboardInterrupt`` traceback, ~15
lines per node. The handlers here are installed before the node module is imported and stay
until ``nodes.runtime.run_node`` installs its own (from then on a signal is a clean stop): a
SIGINT/SIGTERM before that ends the process at once (``os._exit``), silently, with status 0 —
a requested stop, as for a running node. Kept free of rclpy and everything heavy, so that the window
before these handlers exist is the interpreter's own start-up only (``site`` and the ``.pth``
files, ~0.1-0.2 s here): a signal there is Python's, before any code of this package runs —
killed by SIGINT (status -2, silent) or a ``Fatal Python error: init_import_site`` traceback.
"""

import importlib
import os
import signal

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
EXIT_STOPPED = 0


def _exit_now(_signum, _frame):
    """Nothing exists yet that needs closing (no rclpy context, node or file): leave at once.
    Raising instead is not enough — a signal landing in a C extension's initialisation (rclpy's
    ``_rclpy_pybind11``) comes back as an ``ImportError`` with its own traceback."""
    os._exit(EXIT_STOPPED)


def run(module_name):
    """Import ``module_name`` and return its ``main()``'s status (0 if stopped before it ran)."""
    for signum in STOP_SIGNALS:
        signal.signal(signum, _exit_now)
    return importlib.import_module(module_name).main()


def arm_sim():
    return run("robust_pid_control.nodes.arm_sim")


def controller():
    return run("robust_pid_control.nodes.controller")


def trajectory():
    return run("robust_pid_control.nodes.trajectory")


def recorder():
    return run("robust_pid_control.nodes.recorder")
