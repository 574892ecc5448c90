"""The controller's command output: arm_sim's JointState or ros2_control's Float64MultiArray,
in the requested joint order, with the watchdog that zeroes a held command.

``command_type``:

* ``joint_state`` (default): sensor_msgs/JointState on ``joint_command``, effort per joint name,
  stamped with the state it answers — arm_sim's lockstep loop (raw CDR, one struct call).
* ``float64_multi_array``: std_msgs/Float64MultiArray on ``effort_controller/commands`` (or
  ``command_topic``), one value per joint of ``command_joints`` — the ``joints`` order of an
  ``effort_controllers/JointGroupEffortController``. That controller writes the last command it
  received at every update of the controller_manager and holds it forever, so this mode adds:

  - a watchdog: no valid state for ``state_timeout`` s while a non-zero command is held → zero
    torques published once, a warning, and zeros answer invalid states from then on (0 = off);
  - zeros on shutdown (SIGINT/SIGTERM, a second SIGINT included, a divergence stop).

  Through topics a command reaches the hardware at the next update at the earliest: one
  period of delay, which the sampling check accounts for (``delay_periods``).

In ``joint_state`` mode neither watchdog nor shutdown zeros are published: every command there
answers one state stamp, and its receiver already handles silence (arm_sim's realtime mode
applies zero torque after its ``command_timeout``; lockstep waits). A zero command stamped with
a state the law did not answer would step the simulated arm with a torque no law computed, and
the bag would record it as the controller's.
"""

import time
from dataclasses import dataclass

from rclpy.exceptions import InvalidTopicNameException
from rclpy.expand_topic_name import expand_topic_name
from rclpy.validate_full_topic_name import validate_full_topic_name
from rclpy.validate_topic_name import validate_topic_name
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from robust_pid_control import interface
from robust_pid_control.bag.messages import FixedJointState
from robust_pid_control.core import config

JOINT_STATE, FLOAT64_MULTI_ARRAY = config.COMMAND_DELAY_PERIODS
DEFAULT_TOPICS = {JOINT_STATE: interface.JOINT_COMMAND, FLOAT64_MULTI_ARRAY: "effort_controller/commands"}
WATCH_CHECKS_PER_TIMEOUT = 4     # the watchdog looks this often per state_timeout
MAX_WATCH_PERIOD_S = 0.5


@dataclass(frozen=True)
class CommandSettings:
    """The validated output parameters. ``order``: index into the law's τ (joint_names order)
    of each value of the command, or None when the command is in joint_names order."""

    command_type: str
    topic: str
    joints: tuple
    order: tuple
    state_timeout_s: float

    @property
    def delay_periods(self):
        return config.COMMAND_DELAY_PERIODS[self.command_type]


def command_settings(values, joint_names):
    """``CommandSettings`` from the controller's parameters; ValueError naming the parameter."""
    config.command_delay_periods(values)     # validates command_type
    command_type = values["command_type"]
    topic = values["command_topic"] or DEFAULT_TOPICS[command_type]
    try:
        validate_topic_name(topic)
        validate_full_topic_name(expand_topic_name(topic, "controller", "/"))
    except (InvalidTopicNameException, ValueError) as error:
        # rclpy's first line, without its prefix or rcl's source location
        reason = str(error).splitlines()[0].removeprefix("Invalid topic name: ").split(", at /")[0].rstrip(":")
        raise ValueError(f"command_topic = {topic!r}: not a valid ROS topic name ({reason})") from None
    joints = tuple(values["command_joints"]) or tuple(joint_names)
    if sorted(joints) != sorted(joint_names) or len(set(joints)) != len(joints):
        raise ValueError(f"command_joints = {list(joints)}: must name each of joint_names {list(joint_names)} "
                         "exactly once, in the order the command carries them ([] = joint_names)")
    order = None if joints == tuple(joint_names) else tuple(joint_names.index(name) for name in joints)
    timeout = config.seconds_or_zero("state_timeout", values["state_timeout"], "off")
    return CommandSettings(command_type, topic, joints, order, timeout)


class StateWatchdog:
    """Trips once when no valid state came for ``timeout_s`` while a non-zero command is held.

    Pure bookkeeping on explicit monotonic times (s): ``fed(now, holding)`` after each command,
    ``expired(now)`` True exactly once per silence (then not until the next ``fed`` with a
    non-zero command)."""

    def __init__(self, timeout_s):
        self.timeout_s = timeout_s
        self._fed_at = None        # time of the last valid state while holding (None: nothing held)

    def fed(self, now, holding):
        self._fed_at = now if holding else None

    def expired(self, now):
        if self._fed_at is None or self.timeout_s <= 0 or now - self._fed_at < self.timeout_s:
            return False
        self._fed_at = None
        return True


class CommandOutput:
    """Publishes the controller's commands on the configured topic, type and joint order."""

    def __init__(self, node, settings, joint_names, qos):
        self.node, self.settings = node, settings
        n = len(joint_names)
        self._effort = [0.0] * n        # the last valid command, joint_names order (zero before the first)
        self._zeros = [0.0] * n
        self._held = False              # the receiver holds a non-zero command of ours
        self._watchdog = StateWatchdog(settings.state_timeout_s)
        if settings.command_type == JOINT_STATE:
            self._codec = FixedJointState(settings.joints, (0, 0, n))
            self.publisher = node.create_publisher(JointState, settings.topic, qos)
            self._message = b""        # the answer to the last state: raw CDR
        else:
            self.publisher = node.create_publisher(Float64MultiArray, settings.topic, qos)
            self._message = Float64MultiArray()
        self.topic = node.resolve_topic_name(settings.topic)
        self._timer = None
        self.state_timeout_s = settings.state_timeout_s
        if settings.command_type == FLOAT64_MULTI_ARRAY:
            watchdog = f"{settings.state_timeout_s:g} s" if settings.state_timeout_s > 0 else "off"
            node.get_logger().info(f"commands: std_msgs/Float64MultiArray on {self.topic} in the order "
                                   f"{list(settings.joints)}; state_timeout {watchdog}; zeros on shutdown")

    @property
    def state_timeout_s(self):
        return self._watchdog.timeout_s

    @state_timeout_s.setter
    def state_timeout_s(self, seconds):
        """Change the watchdog's timeout (0 = off), its check timer following; a held command's
        silence counts from now."""
        self._watchdog.timeout_s = seconds
        self._watchdog.fed(time.monotonic(), self._held)
        if self.settings.command_type != FLOAT64_MULTI_ARRAY or seconds <= 0:
            if self._timer is not None:
                self._timer.cancel()
            return
        period_ns = int(min(seconds / WATCH_CHECKS_PER_TIMEOUT, MAX_WATCH_PERIOD_S) * 1e9)
        if self._timer is None:
            from rclpy.clock import Clock, ClockType

            self._timer = self.node.create_timer(period_ns * 1e-9, self._check,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._timer.timer_period_ns = period_ns
            self._timer.reset()

    def publish(self, state_ns, effort=None):
        """The command answering state ``state_ns``: ``effort`` (N·m, joint_names order) from the
        law, or None for the last valid command (zeros after the watchdog tripped)."""
        if effort is not None:
            self._effort = effort
        values = self._effort
        if self.settings.order is not None:
            values = [values[i] for i in self.settings.order]
        if self.settings.command_type == JOINT_STATE:
            self._message = self._codec.encode(state_ns, (), (), values)
        else:
            self._message.data = values
            self._held = any(values)
            if effort is not None and self._watchdog.timeout_s > 0:
                self._watchdog.fed(time.monotonic(), self._held)
        self.publisher.publish(self._message)

    def republish(self):
        """The last command again (a state that was already answered)."""
        self.publisher.publish(self._message)

    def _check(self):
        if self._watchdog.expired(time.monotonic()):
            self._zero()
            states = self.node.resolve_topic_name(interface.JOINT_STATES)
            self.node.get_logger().warning(
                f"no valid state on {states} for {self._watchdog.timeout_s:g} s (state_timeout): "
                f"published zero torques on {self.topic} (a JointGroupEffortController holds the last command); "
                "invalid states are answered with zeros until a valid one comes")

    def _zero(self):
        self._effort = list(self._zeros)
        self._message = Float64MultiArray(data=self._zeros)
        self._held = False
        self.publisher.publish(self._message)

    def close(self):
        """float64_multi_array: zero torques if a non-zero command is held (the caller then
        flushes ``publisher``: acknowledged within runtime.FLUSH_TIMEOUT_S)."""
        if self._held:
            self._zero()
            self.node.get_logger().info(f"shutting down: published zero torques on {self.topic}")
