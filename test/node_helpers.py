"""Helpers for tests that run nodes as real processes, plus an in-test ROS session to talk to them.

* ``node_command(module, parameters, params_file)``: the command line for ``python -m module``
  with ``--ros-args -p name:=value`` for each parameter.
* ``NodeProcess``: start a command with the current environment (so the ``ros_domain``
  fixture's ROS_DOMAIN_ID applies), wait for a line on stdout/stderr, stop it with a signal and
  collect its output; a context manager that kills the process if the test fails.
* ``RosSession``: an rclpy context + node spun in a background thread on this process's
  ROS_DOMAIN_ID, with ``collect()`` (messages of a topic into a list), publishers and
  parameter calls.
"""

import ctypes
import os
import re
import signal
import subprocess
import sys
import threading
import time

STOP_TIMEOUT_S = 15.0
# Every wait for an event lasts at least this long before it fails: deadlines guard against
# hangs only. Under load, starting a node (imports, DDS discovery) has taken over 30 s.
HANG_GUARD_S = 120.0
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent():
    """preexec_fn: SIGKILL this child when the process that started it ends."""
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


def format_value(value):
    """A parameter value in ``-p name:=value`` syntax (YAML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def node_command(module, parameters=None, params_file=None, args=()):
    """``python -m module [args] --ros-args -p k:=v ... [--params-file f]``."""
    command = [sys.executable, "-m", module, *args]
    ros_args = [arg for name, value in (parameters or {}).items() for arg in ("-p", f"{name}:={format_value(value)}")]
    if params_file is not None:
        ros_args += ["--params-file", str(params_file)]
    return command + (["--ros-args", *ros_args] if ros_args else [])


class NodeProcess:
    """A child process whose stdout and stderr lines are collected as they arrive."""

    def __init__(self, command, env=None, name=None):
        self.name = name or os.path.basename(command[2] if command[1:2] == ["-m"] else command[0])
        environment = dict(os.environ if env is None else env)
        environment.setdefault("PYTHONUNBUFFERED", "1")
        environment.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
        # Its own process group, killed as a whole (``ros2 launch`` leaves its nodes behind when
        # only it is killed), and killed with this process if the test run dies.
        self.process = subprocess.Popen(command, env=environment, stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True, bufsize=1,
                                        start_new_session=True, preexec_fn=die_with_parent)
        self.lines = {"stdout": [], "stderr": []}
        self._changed = threading.Condition()
        self._readers = [threading.Thread(target=self._read, args=(stream, key), daemon=True)
                         for key, stream in (("stdout", self.process.stdout), ("stderr", self.process.stderr))]
        for reader in self._readers:
            reader.start()

    def _read(self, stream, key):
        for line in stream:
            with self._changed:
                self.lines[key].append(line.rstrip("\n"))
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    @property
    def stdout(self):
        with self._changed:
            return "\n".join(self.lines["stdout"])

    @property
    def stderr(self):
        with self._changed:
            return "\n".join(self.lines["stderr"])

    def output(self):
        return f"--- {self.name} stdout ---\n{self.stdout}\n--- {self.name} stderr ---\n{self.stderr}"

    def mark(self):
        """A position in the output, for ``wait_for_line(after=...)``."""
        with self._changed:
            return {key: len(lines) for key, lines in self.lines.items()}

    def wait_for_line(self, pattern, timeout=30.0, after=None):
        """The first line (stdout or stderr, after the ``mark()`` ``after``) matching regex
        ``pattern``; AssertionError with the output if none appears within ``timeout`` s or the
        process ends."""
        start = after or {"stdout": 0, "stderr": 0}
        regex = re.compile(pattern)
        timeout = max(timeout, HANG_GUARD_S)
        deadline = time.monotonic() + timeout
        with self._changed:
            while True:
                for key in ("stdout", "stderr"):
                    for line in self.lines[key][start[key]:]:
                        if regex.search(line):
                            return line
                remaining = deadline - time.monotonic()
                ended = self.process.poll() is not None and not any(r.is_alive() for r in self._readers)
                if remaining <= 0 or ended:
                    raise AssertionError(f"{self.name}: no line matching {pattern!r} within {timeout} s\n"
                                         f"{self.output()}")
                self._changed.wait(min(remaining, 0.1))

    def running(self):
        return self.process.poll() is None

    def wait(self, timeout=STOP_TIMEOUT_S):
        """Exit status once the process ends and its output is read; AssertionError with the
        output so far if it is still running after ``timeout`` s (at least ``HANG_GUARD_S``)."""
        timeout = max(timeout, HANG_GUARD_S)
        try:
            status = self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.name} still running after {timeout} s\n{self.output()}") from None
        for reader in self._readers:
            reader.join(timeout=5)
        return status

    def stop(self, signals=(signal.SIGINT,), timeout=STOP_TIMEOUT_S, interval=0.05):
        """Send each signal of ``signals`` (``interval`` s apart); the exit status."""
        for sig in signals:
            if self.process.poll() is None:
                self.process.send_signal(sig)
                time.sleep(interval)
        return self.wait(timeout)

    def kill(self):
        """SIGKILL to the process and everything it started (its process group)."""
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.wait()

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        self.kill()


def start_node(module, parameters=None, params_file=None, args=(), env=None):
    if module.endswith(".arm_sim") and params_file is None:
        # arm_sim gives up after start_timeout (30 s) of waiting for its peers; on a loaded machine
        # start-up has taken longer. The tests' own hang guard decides instead.
        parameters = {"start_timeout": HANG_GUARD_S, **(parameters or {})}
    return NodeProcess(node_command(module, parameters, params_file, args), env=env,
                       name=module.rsplit(".", 1)[-1])


# A controller whose commands go to the test instead of arm_sim: the test relays them (plus
# whatever it adds), so a free-running lockstep loop runs at the pace at which the test takes its
# messages and the test sees every message on any machine. (A Fast DDS reader holds at most 5000
# samples whatever its depth: a loop that outruns a Python subscriber makes it lose some.)
RELAYED_COMMAND_TOPIC = "/test/genuine_command"


def start_relayed_controller(parameters=None):
    """The controller node, publishing its commands on ``RELAYED_COMMAND_TOPIC``."""
    from robust_pid_control import interface

    command = node_command("robust_pid_control.nodes.controller", parameters)
    if "--ros-args" not in command:
        command.append("--ros-args")
    command += ["-r", f"{interface.JOINT_COMMAND_TOPIC}:={RELAYED_COMMAND_TOPIC}"]
    return NodeProcess(command, name="controller")


def call_service(client, request, timeout=30.0, resend_after=None):
    """The response of ``client`` to ``request`` (the caller's RosSession spins the node), or an
    AssertionError naming the service. ``resend_after`` (s), for idempotent requests only: send
    again when unanswered, as a request sent the moment the service is discovered can go
    unanswered (seen once: describe_parameters, no response in 30 s)."""
    name = client.srv_name
    assert client.wait_for_service(timeout_sec=timeout), f"{name} not available"
    deadline = time.monotonic() + timeout
    while True:
        future = client.call_async(request)
        resend_at = time.monotonic() + (resend_after or timeout)
        while not future.done():
            assert time.monotonic() < deadline, f"{name} timed out"
            if time.monotonic() >= resend_at:
                break
            time.sleep(0.01)
        if future.done():
            return future.result()


class RosSession:
    """An rclpy node spun in a background thread, on ROS_DOMAIN_ID of ``os.environ``."""

    def __init__(self, name="test_session"):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def collect(self, msg_type, topic, qos, convert=lambda msg: msg):
        """A list that receives ``convert(msg)`` for every message on ``topic``."""
        received = []

        def on_message(msg):
            with self.lock:
                received.append(convert(msg))

        self.node.create_subscription(msg_type, topic, on_message, qos)
        return received

    def relay_commands(self, qos, before_forwarding=None):
        """Forward every command of a ``start_relayed_controller`` to arm_sim, after calling
        ``before_forwarding(msg)`` (with the session's lock not held)."""
        from sensor_msgs.msg import JointState

        from robust_pid_control import interface

        publisher = self.node.create_publisher(JointState, interface.JOINT_COMMAND_TOPIC, qos)

        def forward(msg):
            if before_forwarding is not None:
                before_forwarding(msg)
            publisher.publish(msg)

        self.node.create_subscription(JointState, RELAYED_COMMAND_TOPIC, forward, qos)
        return publisher

    def wait_until(self, predicate, timeout=30.0, what="condition", details=None):
        """Return once ``predicate()`` holds (checked under the session's lock), else fail naming
        ``what`` and, if given, ``details()``: what was there instead."""
        timeout = max(timeout, HANG_GUARD_S)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return
            time.sleep(0.02)
        with self.lock:
            found = f"; {details()}" if details is not None else ""
        raise AssertionError(f"timed out after {timeout} s waiting for {what}{found}")

    def set_parameters(self, node_name, values, timeout=10.0, atomically=False):
        """Set parameters of ``node_name`` ({name: value}) one by one, or all at once with
        ``atomically``; a list of SetParametersResult (one for the atomic call)."""
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self.node, node_name)
        if not client.wait_for_services(timeout_sec=timeout):
            raise AssertionError(f"parameter services of {node_name} not available")
        parameters = [Parameter(name, value=value) for name, value in values.items()]
        future = (client.set_parameters_atomically if atomically else client.set_parameters)(parameters)
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise AssertionError(f"set_parameters on {node_name} timed out")
            time.sleep(0.01)
        result = future.result()
        return [result.result] if atomically else list(result.results)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=10)
        if self._thread.is_alive():
            raise AssertionError("the session's spin thread did not stop; not destroying its node under it")
        # Detach the node from the executor before destroying it: destroying entities an
        # executor still holds has crashed rclpy (a segfault in destroy_node, seen once in CI).
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        self.close()


# The loop's nodes and what tests collect of it (test_nodes_loop, test_nodes_delay).
ARM_SIM = "robust_pid_control.nodes.arm_sim"
CONTROLLER = "robust_pid_control.nodes.controller"
TRAJECTORY = "robust_pid_control.nodes.trajectory"
PERIOD_NS = 500_000


# SCHED_FIFO, the nodes' real-time default, leaves a test's session (normal priority) so little
# CPU in a loaded suite that it took 684 of arm_sim's states in 113 s; a test that watches the
# 2 kHz stream and does not check the scheduling runs the nodes at normal priority.
NORMAL_PRIORITY = {"realtime.priority": 0}


def kill_controller_in_real_time(controller_parameters, arm_parameters, qos, count=20):
    """The controller killed while a real-time arm_sim runs: wait for states carrying its torque,
    kill it, wait for arm_sim's zero-torque warning and its exit 1, then for the last ``count``
    states it published (``qos``: the collecting subscription's) to be stepped with zero torque —
    waited for, as this process may still be behind the stream. Returns arm_sim's NodeProcess."""
    from sensor_msgs.msg import JointState

    from robust_pid_control import interface

    with RosSession() as session:
        efforts = session.collect(JointState, interface.JOINT_STATES_TOPIC, qos, lambda msg: list(msg.effort))
        with start_node(TRAJECTORY, {"duration": 60.0}), \
                start_node(CONTROLLER, {**controller_parameters, **NORMAL_PRIORITY}) as controller, \
                start_node(ARM_SIM, {"mode": "realtime", "min_subscribers": 2, **arm_parameters,
                                     **NORMAL_PRIORITY}) as arm:
            session.wait_until(lambda: any(effort != [0.0, 0.0] for effort in list(efforts)), 60,
                               "states carrying the controller's torque (the real-time clock running)",
                               lambda: f"{len(efforts)} states received; {arm.output()}")
            assert arm.running(), arm.output()
            controller.kill()
            # (Throttled to one line in 2 s: on a loaded machine a late answer may have said it already.)
            arm.wait_for_line(r"no command newer than 0\.01 s on /joint_command: applying zero torque", 60)
            assert arm.wait(timeout=HANG_GUARD_S) == 1, arm.output()   # (its last states wait 10 s for acks)
            session.wait_until(lambda: len(efforts) >= count and all(e == [0.0, 0.0] for e in efforts[-count:]),
                               HANG_GUARD_S, f"the last {count} states stepped with zero torque",
                               lambda: f"{len(efforts)} states received, the last efforts {efforts[-3:]}; "
                                       f"{arm.output()}")
    return arm


def collect_qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)


def state_tuple(msg):
    """(stamp ns, position, velocity, effort) of a JointState."""
    from robust_pid_control.nodes.conversions import stamp_ns
    return stamp_ns(msg.header.stamp), list(msg.position), list(msg.velocity), list(msg.effort)


def first_per_stamp(messages):
    """arm_sim republishes a state while it waits: keep the first message of every stamp."""
    unique = {}
    for message in messages:
        unique.setdefault(message[0], message)
    return [unique[stamp] for stamp in sorted(unique)]
