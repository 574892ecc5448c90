"""Process life cycle shared by every node: init, spin, clean stop on SIGINT/SIGTERM.

A node under ``ros2 launch`` (or Ctrl-C in a terminal) may get SIGINT twice: once from the
terminal's process group and once from launch. The first signal stops the spin loop; any later
signal is ignored, so shutdown never raises. Startup parameter errors, and arguments that are
not ROS arguments (``controller --params-file X``), become one readable line and exit status 2.
"""

import gc
import signal
import sys

from robust_pid_control.ros_env import apply_ros_defaults

EXIT_OK = 0
EXIT_RUNTIME_ERROR = 1
EXIT_PARAMETER_ERROR = 2


# A reliable sample lost at the end is repaired only after the writer's next heartbeat (Fast DDS:
# every 3 s): waiting 1 s lost the last ~16-70 steps of bags under load.
FLUSH_TIMEOUT_S = 10.0


def flush(publishers, timeout_s=FLUSH_TIMEOUT_S):
    """Wait until every reliable subscriber acknowledged the last samples of ``publishers`` (at
    most ``timeout_s`` in all: a subscriber that vanished must not hold up the stop)."""
    import time

    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    for publisher in publishers:
        publisher.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))


class ParameterError(ValueError):
    """A parameter value is invalid; the message names the parameter, the value and the rule."""


class _StopRequest:
    """Signal handler target: the first SIGINT/SIGTERM requests a stop, later ones are ignored."""

    def __init__(self):
        self.requested = False
        self.signal_name = None

    def __call__(self, signum, _frame):
        if not self.requested:
            self.requested = True
            self.signal_name = signal.Signals(signum).name


def wants_help(argv):
    """True when ``-h``/``--help`` appears before ``--ros-args`` (ROS arguments are not ours)."""
    ours = argv[1: argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    return "-h" in ours or "--help" in ours


# rcl's argument flags: given before (without) ``--ros-args`` they are not ROS arguments.
ROS_FLAGS = ("--params-file", "-p", "--param", "-r", "--remap", "--log-level", "-e", "--enclave")


def unknown_arguments_error(argv):
    """The one-line complaint about arguments that are not ROS arguments, or None.

    The nodes take only ROS arguments; anything else (``controller --params-file X`` with the
    ``--ros-args`` forgotten) would be ignored by rclpy and the node would run with defaults."""
    from rclpy.utilities import remove_ros_args

    try:
        stray = remove_ros_args(argv)[1:]
    except Exception:  # malformed ROS arguments: rclpy.init reports them
        return None
    if not stray:
        return None
    given = " ".join(stray)
    if stray[0] in ROS_FLAGS:
        return f"unknown argument {stray[0]!r}: did you mean --ros-args {given}?"
    return (f"unknown argument {stray[0]!r}: this node takes only ROS arguments "
            "(--ros-args -p NAME:=VALUE --params-file FILE); --help lists its parameters")


def _ignore_late_signals():
    """SIGINT/SIGTERM ignored from now on: the process is about to exit.

    While the interpreter finalizes after ``run_node`` it restores the default handlers, so a
    second signal landing then (launch's, after the terminal's) would kill the process with
    -SIGINT instead of a clean exit; an ignored signal stays ignored through finalization."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def run_node(name, node_factory, args=None, spin_timeout_s=0.1, help_text="", fast_executor=False):
    """Create the node with ``node_factory()`` and spin it until stopped.

    The node may define ``finished`` (bool attribute; True ends the spin loop with status 0),
    ``failure`` (a message: the node cannot go on; printed as one line, exit status 1 — set it
    with ``finished`` from a callback rather than raising, which the executor would log with a
    stack trace), ``exit_code`` (int, default 0) and ``close()`` (called once, always, before the node is
    destroyed — the recorder finalizes its bag there). Returns the process exit status; from then
    on SIGINT/SIGTERM are ignored, so a late second signal cannot turn a clean exit into -2.

    ``fast_executor``: spin with rclpy's C++ ``EventsExecutor`` (rclpy.experimental) instead of
    the SingleThreadedExecutor — about 1.5x the message round trips per second, which the
    lockstep loop nodes need to run faster than real time at 2 kHz.
    """
    argv = sys.argv if args is None else args
    if wants_help(argv):
        print(help_text or f"usage: {name} [--ros-args -p NAME:=VALUE ... --params-file FILE]")
        return EXIT_OK
    apply_ros_defaults()
    complaint = unknown_arguments_error(argv)
    if complaint:
        print(f"{name}: error: {complaint}", file=sys.stderr)
        return EXIT_PARAMETER_ERROR
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    stop = _StopRequest()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # rcl rejects the arguments (bad --params-file, bad remap, ...)
        _ignore_late_signals()
        print(f"{name}: error: {str(error).splitlines()[0]}", file=sys.stderr)
        return EXIT_PARAMETER_ERROR
    node = None
    status = EXIT_OK
    try:
        try:
            node = node_factory()
        except ParameterError as error:
            print(f"{name}: error: {error}", file=sys.stderr)
            return EXIT_PARAMETER_ERROR
        if fast_executor:
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
            # Everything built so far (rclpy, numpy, the node) lives as long as the process: out of
            # the cyclic collector's sight, a full collection no longer walks it in the middle of a
            # 2 kHz loop (a real-time step's answer has 0.5 ms).
            gc.freeze()
        else:
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.requested and not getattr(node, "finished", False):
            executor.spin_once(timeout_sec=spin_timeout_s)
        status = getattr(node, "exit_code", EXIT_OK)
        failure = getattr(node, "failure", None)
        if failure:
            print(f"{name}: error: {failure}", file=sys.stderr)
            status = EXIT_RUNTIME_ERROR
    except (ExternalShutdownException, KeyboardInterrupt):
        status = EXIT_OK
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
        _ignore_late_signals()
    return status
