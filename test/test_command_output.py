"""The controller as ros2_control sees it: /joint_states as joint_state_broadcaster publishes them
(whole robot, any order, NaN or no effort) in, a JointGroupEffortController's Float64MultiArray
out; the state watchdog, zeros on shutdown and the output parameters' validation.

The node tests play both ros2_control sides in the test process: a fake joint_state_broadcaster
publishes states and a fake JointGroupEffortController collects the commands. Each state is
published once its predecessor's command has arrived, so the commands answer the states in
order (a Float64MultiArray has no stamp)."""

import math
import signal
import subprocess

import numpy as np
import pytest
from node_helpers import RosSession, node_command, start_node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from robust_pid_control import interface
from robust_pid_control.bag import messages
from robust_pid_control.core import config
from robust_pid_control.core.laws import delay_advice, make_law
from robust_pid_control.core.model import TwoLinkPlanarArm
from robust_pid_control.core.simulation import ControllerStep
from robust_pid_control.nodes.command_output import StateWatchdog, command_settings
from robust_pid_control.nodes.conversions import LATCHED_QOS, JointStateInput, set_stamp, trajectory_message

CONTROLLER = "robust_pid_control.nodes.controller"
JOINTS = ["joint1", "joint2"]
EFFORT_TOPIC = "/effort_controller/commands"
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
PERIOD_NS = 500_000
NAN = math.nan
FLOAT_MODE = {"command_type": "float64_multi_array"}


# -- /joint_states as joint_state_broadcaster publishes them -------------------------------

def broadcaster_cdr(stamp_ns, names, position, velocity, effort=(), frame_id="base_link"):
    return messages.joint_state_cdr(stamp_ns, names, position, velocity, effort, frame_id)


def test_states_of_the_whole_robot_in_any_order_give_the_model_joints():
    """Extra joints ignored, even NaN there (the broadcaster's value for a missing interface);
    effort empty or NaN: not read. Velocity is required: a state without it is invalid."""
    states = JointStateInput(JOINTS, (2, 2, 2), ("position", "velocity"), extra_joints_ignored=True)
    names = ("gripper", "joint2", "wrist", "joint1")
    stamp, values, problem = states.read(broadcaster_cdr(9, names, [NAN, 0.2, 7.0, 0.1], [0.0, 0.4, NAN, 0.3],
                                                         [NAN] * 4))
    assert (stamp, [list(v) for v in values], problem) == (9, [[0.1, 0.2], [0.3, 0.4]], None)
    read = states.read(broadcaster_cdr(10, names, [NAN, 0.2, 7.0, 0.1], [0.0, 0.4, NAN, 0.3]))   # no effort
    assert [list(v) for v in read[1]] == [[0.1, 0.2], [0.3, 0.4]]
    bad = {
        broadcaster_cdr(11, names, [NAN, 0.2, 7.0, 0.1], []): "velocity has 0 values; expected 4 (one per name",
        broadcaster_cdr(11, names, [NAN, 0.2, 7.0, 0.1], [0.0, 0.4, 0.0, NAN]): "velocity contains NaN or Inf",
        broadcaster_cdr(11, names, [0.0, 0.2, 0.0], [0.0, 0.4, 0.0, 0.3]): "position has 3 values; expected 4",
        broadcaster_cdr(11, ("gripper", "joint2"), [0.0, 0.2], [0.0, 0.4]): "must name each of ['joint1', 'joint2']",
        broadcaster_cdr(11, ("joint1", "joint2", "joint1"), [0.1, 0.2, 0.1], [0.3, 0.4, 0.3]): "exactly once",
    }
    for cdr, reason in bad.items():
        stamp, values, problem = states.read(cdr)
        assert (stamp, values) == (11, None) and reason in problem, problem


def test_arm_sims_command_input_still_refuses_unknown_joints():
    commands = JointStateInput(JOINTS, (0, 0, 2), ("effort",))
    _, values, problem = commands.read(broadcaster_cdr(3, ("joint1", "joint2", "x"), [], [], [1.0, 2.0, 3.0]))
    assert values is None and "unknown joint names ['x']" in problem


# -- output parameters ---------------------------------------------------------------------

def output_values(**overrides):
    return {**config.defaults(config.COMMAND_OUTPUT), **overrides}


def test_command_settings_defaults_and_the_effort_controllers_order():
    default = command_settings(output_values(), JOINTS)
    assert (default.command_type, default.topic, default.joints, default.order) == \
        ("joint_state", "joint_command", ("joint1", "joint2"), None)
    assert default.delay_periods == 0
    ros2_control = command_settings(output_values(command_type="float64_multi_array",
                                                  command_joints=["joint2", "joint1"]), JOINTS)
    assert (ros2_control.topic, ros2_control.order) == ("effort_controller/commands", (1, 0))
    assert ros2_control.delay_periods == 1
    assert ros2_control.state_timeout_s == 0.1


@pytest.mark.parametrize(("overrides", "message"), [
    ({"command_type": "float64"}, "command_type = 'float64': must be one of joint_state, float64_multi_array"),
    ({"command_topic": "a b"}, "command_topic = 'a b': not a valid ROS topic name (topic name must not contain"),
    ({"command_topic": "x//commands"}, "command_topic = 'x//commands': not a valid ROS topic name"),
    ({"command_joints": ["joint1", "joint3"]}, "command_joints = ['joint1', 'joint3']: must name each of joint_names"),
    ({"command_joints": ["joint1"]}, "command_joints = ['joint1']: must name each of"),
    ({"command_joints": ["joint1", "joint1", "joint2"]}, "command_joints = ['joint1', 'joint1', 'joint2']: must"),
    ({"state_timeout": -1.0}, "state_timeout = -1.0: must be >= 0 s (0 = off)"),
    ({"state_timeout": math.inf}, "state_timeout = inf: must be >= 0 s (0 = off)"),
])
def test_bad_output_parameters_name_the_parameter_and_the_rule(overrides, message):
    with pytest.raises(ValueError) as error:
        command_settings(output_values(**overrides), JOINTS)
    assert str(error.value).startswith(message), str(error.value)


@pytest.mark.parametrize(("law", "settings", "delay", "warns"), [
    ("robust_adaptive_pid_unknown", {}, 1, True),
    ("adaptive_pd_unknown", {"epsilon_floor": 0.1}, 1, True),              # the floor alone: not enough
    ("adaptive_pd_unknown", {"epsilon_floor": 0.1, "bound_leakage": 0.5}, 1, False),
    ("robust_adaptive_pid_unknown", {}, 0, False),                          # arm_sim's loop: no delay
    ("robust_adaptive_pid_known", {}, 1, False),                            # the linear margin covers it
])
def test_delay_advice_for_the_unknown_bound_laws(law, settings, delay, warns):
    message = delay_advice(make_law(law, TwoLinkPlanarArm(), settings), delay)
    assert (message is not None) == warns
    if warns:
        assert message.startswith(f"law {law} with 1 period(s) of command delay: without epsilon_floor and ")


def test_watchdog_trips_once_per_silence_and_only_while_holding():
    watchdog = StateWatchdog(0.1)
    assert not watchdog.expired(100.0)                   # nothing held yet
    watchdog.fed(1.0, holding=True)
    assert not watchdog.expired(1.0999)
    assert watchdog.expired(1.1) and not watchdog.expired(1.2) and not watchdog.expired(50.0)
    watchdog.fed(60.0, holding=True)
    assert watchdog.expired(60.5)
    watchdog.fed(70.0, holding=False)                    # a zero command: nothing to zero
    assert not watchdog.expired(80.0)
    watchdog.fed(90.0, holding=True)
    watchdog.timeout_s = 0.0                             # off
    assert not watchdog.expired(1000.0)


# -- the node --------------------------------------------------------------------------------

class FakeRos2Control:
    """A joint_state_broadcaster (publishes states) and a JointGroupEffortController (collects
    Float64MultiArray commands) in the test's session; the controller gets its reference from a
    latched /joint_trajectory published here."""

    def __init__(self, session, duration_s=2.0, command_type="float64_multi_array"):
        self.session = session
        if command_type == "joint_state":    # arm_sim's side instead
            self.commands = session.collect(JointState, interface.JOINT_COMMAND_TOPIC, QOS,
                                            lambda msg: list(msg.effort))
        else:
            self.commands = session.collect(Float64MultiArray, EFFORT_TOPIC, QOS, lambda msg: list(msg.data))
        self.states = session.node.create_publisher(JointState, interface.JOINT_STATES_TOPIC, QOS)
        trajectory_parameters = {**config.defaults(config.TRAJECTORY), "duration": duration_s}
        self.trajectory = config.trajectory_from(trajectory_parameters)
        self._latched = session.node.create_publisher(JointTrajectory, interface.TRAJECTORY_TOPIC, LATCHED_QOS)
        self._latched.publish(trajectory_message(self.trajectory, JOINTS))

    def publish_state(self, t_ns, names, position, velocity, effort=()):
        msg = JointState(name=list(names), position=list(position), velocity=list(velocity), effort=list(effort))
        msg.header.frame_id = "base_link"
        set_stamp(msg.header.stamp, t_ns)
        self.states.publish(msg)

    def start(self, t_ns, names, position, velocity, effort=()):
        """The first state, republished until answered: until its publisher has discovered our
        subscription the controller drops states (min_command_subscribers), and a repeat of an
        answered stamp gets the same command again. ``next_command`` skips those copies."""
        def answered():
            self.publish_state(t_ns, names, position, velocity, effort)
            return bool(self.commands)

        self.session.wait_until(answered, 30, f"the answer to the first state ({t_ns} ns)")
        with self.session.lock:
            self._first, self._next, self._skip_copies = self.commands[0], 1, True
        return self._first

    def next_command(self, what):
        """The next command after those already taken; one writer delivers in order."""
        def arrived():
            while self._skip_copies and self._next < len(self.commands) and self.commands[self._next] == self._first:
                self._next += 1
            return self._next < len(self.commands)

        self.session.wait_until(arrived, 30, what)
        with self.session.lock:
            self._skip_copies = False
            self._next += 1
            return self.commands[self._next - 1]

    def exchange(self, t_ns, names, position, velocity, effort=()):
        """Publish a state (after ``start``); the command that answers it."""
        self.publish_state(t_ns, names, position, velocity, effort)
        return self.next_command(f"the command answering the state at {t_ns} ns")

    def taken(self):
        """The commands taken so far, copies of the first answer left out."""
        with self.session.lock:
            return [self._first] + [c for c in self.commands[1:self._next] if c != self._first]


def whole_robot_state(q, qd):
    """(names, position, velocity, effort) as a broadcaster publishes a robot with a gripper and
    a passive wrist before, between and after the arm's joints (shuffled), effort unavailable."""
    names = ["wrist", "joint2", "gripper", "joint1"]
    return names, [NAN, q[1], 0.02, q[0]], [0.0, qd[1], NAN, qd[0]], [NAN] * 4


def start_controller(parameters):
    controller = start_node(CONTROLLER, {**FLOAT_MODE, **parameters})
    controller.wait_for_line(r"reference: 2001 points", 30)
    return controller


def test_float64_commands_are_the_offline_laws_torques_in_the_effort_controllers_order(ros_domain):
    """20 states of the whole robot, shuffled, with extra joints and no effort, plus two the law
    must not see (no velocity; NaN velocity): every command equals what ControllerStep computes
    offline for the valid states, in command_joints order; the invalid ones repeat the last."""
    law_parameters = config.defaults(config.CONTROLLER)
    offline = ControllerStep(config.law_from(law_parameters), config.trajectory_from(
        {**config.defaults(config.TRAJECTORY), "duration": 2.0}), law_parameters["effort_limit"], PERIOD_NS)
    rng = np.random.default_rng(13)
    with RosSession() as session:
        robot = FakeRos2Control(session)
        # Uncompensated (the law at the measured state): the commands are ControllerStep's own.
        with start_controller({"command_joints": ["joint2", "joint1"], "state_timeout": 0.0,
                               "delay_compensation": "none"}) as controller:
            controller.wait_for_line(r"commands: std_msgs/Float64MultiArray on /effort_controller/commands in the "
                                     r"order \['joint2', 'joint1'\]; state_timeout off; zeros on shutdown", 30)
            warning = controller.wait_for_line("too low for law", 30)
            assert "1 period(s) of command delay: the sampled loop is predicted to diverge (margin 0.88" in warning
            session.wait_until(lambda: robot.states.get_subscription_count() > 0, 30, "the controller's subscription")
            last = None
            for k in range(20):
                q, qd = np.array([0.6, 0.3]) + rng.normal(0, 0.05, 2), rng.normal(0, 0.5, 2)
                t_ns = k * PERIOD_NS
                if k in (7, 12):         # no velocity, then NaN velocity of an arm joint: not for the law
                    names, position, velocity, effort = whole_robot_state(q, qd)
                    velocity = [] if k == 7 else [0.0, NAN, 0.0, 1.0]
                    assert robot.exchange(t_ns, names, position, velocity, effort) == last
                    continue
                expected = offline.command(t_ns, q, qd).tolist()
                last = (robot.start if k == 0 else robot.exchange)(t_ns, *whole_robot_state(q, qd))
                assert last == [expected[1], expected[0]], f"step {k}: not the offline law's torque"
                assert all(math.isfinite(v) for v in last) and any(last)
            controller.wait_for_line("invalid state at 0.0035 s: velocity has 0 values; expected 4", 30)
            assert controller.running()


@pytest.mark.parametrize(("command_type", "signals"), [
    ("float64_multi_array", (signal.SIGINT,)),
    ("float64_multi_array", (signal.SIGTERM,)),
    ("float64_multi_array", (signal.SIGINT, signal.SIGINT)),
    ("joint_state", (signal.SIGINT,)),
], ids=["SIGINT", "SIGTERM", "SIGINT-twice", "joint_state-SIGINT"])
def test_shutdown_zeroes_a_held_effort_command(ros_domain, command_type, signals):
    """float64_multi_array: the last message before the node exits is zeros (a
    JointGroupEffortController would hold the last torque forever). joint_state: no extra
    command (every command answers one state; arm_sim zeroes a stale one by itself)."""
    with RosSession() as session:
        robot = FakeRos2Control(session, command_type=command_type)
        with start_controller({"command_type": command_type}) as controller:
            session.wait_until(lambda: robot.states.get_subscription_count() > 0, 30, "the controller's subscription")
            torque = robot.start(0, JOINTS, [0.6, 0.3], [0.0, 0.0])
            assert any(torque)
            assert controller.stop(signals) == 0, controller.output()
            assert "Traceback" not in controller.stderr
            # The controller exits once the reader acknowledged what it sent: it is in the reader.
            if command_type == "joint_state":
                assert "zero torques" not in controller.stderr
                with session.lock:
                    assert all(command == torque for command in robot.commands), "a command after the last answer"
            else:
                assert robot.next_command("the shutdown zeros") == [0.0, 0.0]
                assert "shutting down: published zero torques on /effort_controller/commands" in controller.stderr
                assert robot.taken() == [torque, [0.0, 0.0]]


def test_watchdog_zeroes_the_command_once_when_states_stop(ros_domain):
    """state_timeout is off at start and set at run time (a bad value and a read-only parameter
    rejected first). After the first torque the states stop: zeros, once, and a warning; a state
    without velocity is then answered with zeros (not the old torque); a valid state resumes."""
    with RosSession() as session:
        robot = FakeRos2Control(session)
        with start_controller({"state_timeout": 0.0, "command_topic": EFFORT_TOPIC}) as controller:
            rejected = session.set_parameters("/controller", {"state_timeout": -0.5, "command_type": "joint_state"})
            assert not rejected[0].successful and "state_timeout = -0.5: must be >= 0 s (0 = off)" in rejected[0].reason
            assert not rejected[1].successful and "read-only" in rejected[1].reason
            assert session.set_parameters("/controller", {"state_timeout": 0.2})[0].successful
            session.wait_until(lambda: robot.states.get_subscription_count() > 0, 30, "the controller's subscription")
            first = robot.start(0, JOINTS, [0.6, 0.3], [0.0, 0.0])
            assert any(first)
            # The silence: the watchdog's zeros arrive without any state.
            assert robot.next_command("the watchdog's zeros") == [0.0, 0.0]
            controller.wait_for_line(r"no valid state on /joint_states for 0.2 s \(state_timeout\): published zero "
                                     "torques on /effort_controller/commands", 30)
            names, position, _, effort = whole_robot_state([0.6, 0.3], [0.0, 0.0])
            assert robot.exchange(PERIOD_NS, names, position, [], effort) == [0.0, 0.0]
            resumed = robot.exchange(2 * PERIOD_NS, *whole_robot_state([0.61, 0.29], [0.1, -0.1]))
            assert any(resumed) and all(math.isfinite(v) for v in resumed)
            assert controller.stderr.count("published zero torques") == 1, controller.output()
            assert robot.taken() == [first, [0.0, 0.0], [0.0, 0.0], resumed]


@pytest.mark.parametrize(("parameters", "named"), [
    ({"command_type": "array"}, "command_type = 'array': must be one of joint_state, float64_multi_array"),
    ({**FLOAT_MODE, "command_topic": "effort controller"}, "command_topic = 'effort controller': not a valid ROS"),
    ({**FLOAT_MODE, "command_joints": ["joint2", "elbow"]}, "command_joints = ['joint2', 'elbow']: must name each"),
    ({**FLOAT_MODE, "state_timeout": -0.1}, "state_timeout = -0.1: must be >= 0 s (0 = off)"),
    ({"command_joints": [1.0, 2.0]}, "command_joints = "),
])
def test_bad_output_parameters_stop_the_controller_with_one_line_and_exit_2(ros_domain, parameters, named):
    result = subprocess.run(node_command(CONTROLLER, parameters), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"controller: error: {named}"), result.stderr
    if "command_joints" in parameters and not isinstance(parameters["command_joints"][0], str):
        assert lines[0].endswith("must be of type string[]")
