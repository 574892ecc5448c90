"""``controller`` node: one /joint_command per /joint_states message, from the configured law.

The command goes out as arm_sim's JointState (default) or, with ``command_type:
float64_multi_array``, as the std_msgs/Float64MultiArray of ros2_control's
JointGroupEffortController, with a state watchdog and zeros on shutdown (``command_output``).
/joint_states may come from joint_state_broadcaster: any order, extra joints ignored, effort
not needed (velocity is).

Per state (stamp t): t_ns = t − the trajectory's header.stamp; τ = ``ControllerStep.command(
t_ns, q, q̇)`` — the same call the offline run makes — published as a JointState (effort per
joint name) stamped t, followed every ``internals_decimation`` steps by the law's snapshot on
``/controller/internals`` (name = ``law.labels``, frame_id = the law).

Rules:
* A state whose stamp was already answered (arm_sim republishes while it waits) gets the
  cached command again; the law does not advance.
* No answer before a valid reference has arrived on /joint_trajectory ("waiting for
  /joint_trajectory") or before /joint_command has ``min_command_subscribers`` subscribers:
  arm_sim republishes state 0 meanwhile, so the experiment starts at t = 0 with everything there.
* A state with NaN/Inf values or wrong/missing joint names is answered with the last valid
  command (zero before the first) without advancing the law — never a NaN command; throttled log.
* A stamp earlier than the last answered one (a restarted simulator) resets the law.
* Command delay (``command_delay_periods`` D, + 1 with float64_multi_array): the answer to state
  t is stamped t + D·T, the tick it is for, and computed by ``core.delay.DelayCompensator``
  (``delay_compensation: predict``) — the law at the state the nominal model predicts for
  t + D·T over the commands in flight. Its first state's effort (the torque the plant holds)
  stands for the commands in flight of a controller started into a running loop.
* Real time: a real-time arm_sim announces the D it applies on ``joint_command/delay_periods``
  (std_msgs/UInt32, latched); the controller sets its ``command_delay_periods`` to it (a change
  restarts the law at the next state, its commands in flight taken from that state's effort) and
  runs its threads at ``realtime.priority`` from then on (from the start with float64_multi_array).
* No new state for 2 s after the first (arm_sim stopped or killed): one warning saying so, and
  an info line when states come again; the controller keeps running and answers them.
* Trajectories are validated like joint_trajectory_controller (see ``conversions``); a rejected
  one is logged with the reason and the previous reference stays; a valid one replaces it and
  the ControllerStep keeps its timing (dt stays the true time between states).
* Run-time parameter changes (law, gains, nominal model, effort_limit, internals_decimation)
  are validated by building the new law with ``config.law_from``; a failure is rejected with
  the validation message as the reason and the running law stays. On success the new law
  takes over between two steps: ``new.carry_over_from(old)`` keeps P̂ when both laws adapt
  it (the estimate is the plant's, not the law's); ∫e, b̂ and ε restart because they belong
  to one law's Lyapunov argument and carrying them would jolt the new law. ``joint_names``
  and ``control_period`` are read-only.
"""

import sys
import time
from dataclasses import dataclass

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt32
from trajectory_msgs.msg import JointTrajectory

from robust_pid_control import interface
from robust_pid_control.bag.messages import FixedJointState
from robust_pid_control.core import config
from robust_pid_control.core.delay import DelayCompensator
from robust_pid_control.core.offline import delay_warnings
from robust_pid_control.core.simulation import ControllerStep, DivergenceError
from robust_pid_control.nodes import command_output, subscribers
from robust_pid_control.nodes import parameters as params
from robust_pid_control.nodes.config_publisher import ConfigPublisher
from robust_pid_control.nodes.conversions import (
    LATCHED_SUBSCRIPTION_QOS,
    LOOP_PUBLISHER_QOS,
    LOOP_SUBSCRIPTION_QOS,
    InvalidMessage,
    JointStateInput,
    trajectory_from_message,
)
from robust_pid_control.nodes.realtime import COMMAND_DELAY_TOPIC, apply_os_settings
from robust_pid_control.nodes.robot_description import with_robot_description
from robust_pid_control.nodes.runtime import ParameterError, flush, run_node

NODE_NAME = "controller"
# robot, robot_description, locked_joints fix the joints (and their number): read-only too.
READ_ONLY = ("joint_names", "control_period", "realtime.priority", "robot", "robot_description",
             "robot_description_topic", "locked_joints", "command_type", "command_topic", "command_joints")
# Changing only these keeps the running law object.
NOT_LAW = frozenset({"effort_limit", "internals_decimation", "min_command_subscribers", "command_subscriber_nodes",
                     "realtime.priority", "state_timeout", "command_delay_periods", "delay_compensation"})
LOG_THROTTLE_S = 2.0
STATE_WATCH_PERIOD_S = 0.5
STATES_STOPPED_AFTER_S = 2.0


@dataclass
class ControllerConfig:
    law: object
    period_ns: int
    effort_limit: list
    decimation: int
    min_command_subscribers: int
    command_subscriber_nodes: list
    command: command_output.CommandSettings
    delay_periods: int = 0          # D the compensator predicts over (command_type's period included)
    compensation: str = "predict"


class ControllerNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        self.values = params.declare(self, config.CONTROLLER, READ_ONLY)
        self.values = with_robot_description(self, self.values)
        built = params.build_or_fail(self._build, self.values)
        self.joint_names = config.joint_names(self.values)
        n = len(self.joint_names)
        # Raw CDR on the loop topics: states in (q, q̇, applied τ, as arm_sim sends), commands out.
        self._states = JointStateInput(self.joint_names, (n, n, n), ("position", "velocity"),
                                       extra_joints_ignored=True)
        self._efforts = JointStateInput(self.joint_names, (n, n, n), ("effort",), extra_joints_ignored=True)
        self._config = built
        self.law = built.law
        self._step = None           # a ControllerStep (or its DelayCompensator) once a reference exists
        self._last_t_ns = None      # trajectory time of the last state answered
        self._anchor_ns = 0         # the trajectory's header.stamp
        self._answered_ns = None    # stamp of the last state answered
        self._last_state_ns = 0
        self._last_state_wall = None   # monotonic time of the last state answered (None: none yet)
        self._states_stopped = False
        self._steps = 0
        self._subscribers_ready = False
        self._internals_codec = self._internals_layout(self.law)
        # Topic names as resolved (under a namespace: /arm1/joint_states), for the log lines.
        self._states_topic, self._command_topic, self._trajectory_topic = (
            self.resolve_topic_name(name)
            for name in (interface.JOINT_STATES, interface.JOINT_COMMAND, interface.TRAJECTORY))

        self._output = command_output.CommandOutput(self, built.command, self.joint_names, LOOP_PUBLISHER_QOS)
        self._internals_publisher = self.create_publisher(JointState, interface.INTERNALS,
                                                          LOOP_PUBLISHER_QOS)
        self._config_publisher = ConfigPublisher(self)
        self.create_subscription(JointTrajectory, interface.TRAJECTORY, self._on_trajectory,
                                 LATCHED_SUBSCRIPTION_QOS)
        self.create_subscription(JointState, interface.JOINT_STATES, self._on_state, LOOP_SUBSCRIPTION_QOS,
                                 raw=True)
        params.ParameterGuard(self, config.CONTROLLER, self.values, self._build, self._apply)
        self.create_timer(STATE_WATCH_PERIOD_S, self._watch_states, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._log_sampling()
        self._priority = int(self.values["realtime.priority"])
        if not 0 <= self._priority <= 99:
            raise ParameterError(f"realtime.priority = {self._priority}: must be 0 (off) or a SCHED_FIFO priority "
                                 "1..99")
        self._real_time = False
        if built.command.command_type == command_output.FLOAT64_MULTI_ARRAY:
            self._enter_real_time("ros2_control's loop")     # the hardware's clock: a real-time loop
        else:   # a real-time arm_sim says so, with the delay it applies
            self.create_subscription(UInt32, COMMAND_DELAY_TOPIC, self._on_plant_delay, LATCHED_SUBSCRIPTION_QOS)
        self._config_publisher.publish(self.values)
        # The resolved name: /arm1/joint_trajectory under a namespace.
        self.get_logger().info(f"law {self.law.name}; waiting for {self._trajectory_topic}")

    # -- configuration --------------------------------------------------------------------
    def _build(self, values):
        law = config.law_from(values, warn=self.get_logger().warning)
        period_ns, effort_limit, decimation = config.controller_checks(values)
        minimum = int(values["min_command_subscribers"])
        if minimum < 0:
            raise ValueError(f"min_command_subscribers = {minimum}: must be an integer >= 0")
        command = command_output.command_settings(values, config.joint_names(values))
        delay, compensation = config.controller_delay(values)
        return ControllerConfig(law, period_ns, effort_limit, decimation, minimum,
                                subscribers.node_names(values, "command_subscriber_nodes"), command, delay,
                                compensation)

    def _apply(self, built, values, changed):
        if any(name not in NOT_LAW for name in changed):
            built.law.carry_over_from(self.law)
            self.law = built.law
            if self._step is not None:
                self._step.law = built.law
            self._internals_codec = self._internals_layout(built.law)
            self.get_logger().info(f"now running law {built.law.name} (changed: {', '.join(changed)})")
            self._log_sampling()
        else:
            built.law = self.law
        if self._step is not None:
            self._step_of(self._step).effort_limit = np.asarray(built.effort_limit, dtype=float)
        self._output.state_timeout_s = built.command.state_timeout_s
        delay_changed = (built.delay_periods, built.compensation) != (self._config.delay_periods,
                                                                     self._config.compensation)
        self._config = built
        if delay_changed and self._step is not None:
            self._step = self._compensated(self._step_of(self._step))
            self.get_logger().info(f"command delay {built.delay_periods} periods, compensation {built.compensation}")
        self._config_publisher.publish(values, self._last_state_ns)

    @staticmethod
    def _internals_layout(law):
        """/controller/internals: name = the law's labels, position = its snapshot, frame_id = the law."""
        return FixedJointState(law.labels, (len(law.labels), 0, 0), frame_id=law.name)

    def _log_sampling(self):
        for message in delay_warnings(self.law, self._config.period_ns, self._config.delay_periods,
                                      self._config.compensation):
            self.get_logger().warning(message)

    @staticmethod
    def _step_of(step):
        """The ControllerStep inside a DelayCompensator (or the step itself)."""
        return getattr(step, "controller", step)

    def _compensated(self, step):
        """``step`` wrapped for the configured command delay (itself without delay)."""
        built = self._config
        if not built.delay_periods:
            return step
        return DelayCompensator(step, built.delay_periods, built.compensation, built.period_ns)

    def _enter_real_time(self, why):
        if not self._real_time:
            self._real_time = True
            if self._priority and apply_os_settings(self._priority, False, self.get_logger().warning,
                                                    whole_process=True):
                self.get_logger().info(f"SCHED_FIFO priority {self._priority} for this node's threads ({why}; "
                                       "realtime.priority: 0 turns it off)")

    def _on_plant_delay(self, msg):
        """A real-time arm_sim announces D, the periods between a state and the application of its
        answer: run at real-time priority, and predict over D (the plant knows; the parameter follows,
        so ``ros2 param get`` and the bag's config show it). A change restarts the law: its pipeline
        starts again from the next state's effort."""
        self._enter_real_time("a real-time arm_sim")
        delay, was = int(msg.data), int(self.values["command_delay_periods"])
        if delay == was:
            self.get_logger().info(f"arm_sim applies each command {delay} periods after its state "
                                   f"({self.resolve_topic_name(COMMAND_DELAY_TOPIC)}): as configured")
            return
        result = self.set_parameters([Parameter("command_delay_periods", value=delay)])[0]
        if not result.successful:
            self.get_logger().error(f"arm_sim announces {delay} periods of command delay, refused: {result.reason}")
            return
        if self._step is not None:
            self._step.reset()
        self._last_t_ns = self._answered_ns = None
        self.get_logger().info(f"arm_sim applies each command {delay} periods after its state "
                               f"({self.resolve_topic_name(COMMAND_DELAY_TOPIC)}): command_delay_periods {was} → "
                               f"{delay}; the law starts again at the next state")

    # -- reference ------------------------------------------------------------------------
    def _on_trajectory(self, msg):
        try:
            trajectory, anchor_ns = trajectory_from_message(msg, self.joint_names)
        except InvalidMessage as error:
            kept = "keeping the previous reference" if self._step is not None else "no reference yet"
            self.get_logger().error(f"rejected trajectory on {self._trajectory_topic}: {error}; {kept}")
            return
        if self._step is None:
            self._step = self._compensated(ControllerStep(self.law, trajectory, self._config.effort_limit,
                                                          self._config.period_ns))
        else:
            step = self._step_of(self._step)
            step.trajectory = trajectory
            if step.last_t_ns is not None:  # keep dt the true time between states
                step.last_t_ns += self._anchor_ns - anchor_ns
            if self._last_t_ns is not None:
                self._last_t_ns += self._anchor_ns - anchor_ns
        self._anchor_ns = anchor_ns
        self.get_logger().info(f"reference: {trajectory.times_ns.size} points over "
                               f"{trajectory.duration_ns * 1e-9:g} s, anchored at {anchor_ns * 1e-9:g} s")

    # -- the loop -------------------------------------------------------------------------
    def _on_state(self, cdr):
        state_ns, values, problem = self._states.read(cdr)
        if state_ns is None:
            self.get_logger().warning(f"ignored message on {self._states_topic}: {problem}",
                                      throttle_duration_sec=LOG_THROTTLE_S)
            return
        if state_ns == self._answered_ns:
            self._output.republish()
            return
        if self._step is None:  # "waiting for" the reference was logged once at start-up
            return
        if not self._subscribers_ready and not self._check_subscribers():
            return
        self._answered_ns = self._last_state_ns = state_ns
        self._last_state_wall = time.monotonic()
        if values is None:
            self.get_logger().warning(f"invalid state at {state_ns * 1e-9:.4f} s: {problem}; answering with "
                                      "the last valid command", throttle_duration_sec=LOG_THROTTLE_S)
            self._output.publish(state_ns + self._config.delay_periods * self._config.period_ns)
            return
        q, qd = values
        t_ns = state_ns - self._anchor_ns
        step = self._step
        if self._last_t_ns is not None and t_ns <= self._last_t_ns:
            self.get_logger().warning(f"state time went back to {state_ns * 1e-9:.4f} s: "
                                      f"restarting law {self.law.name}")
            step.reset()
        self._last_t_ns = t_ns
        if step is not self._step_of(step) and step.last_t_ns is None:
            _, efforts, _ = self._efforts.read(cdr)     # joining a loop: what the plant holds
            applied = efforts[0] if efforts else [0.0] * len(q)
            step.observe_applied(applied)
            self.get_logger().info(f"first state at sim time {state_ns * 1e-9:.4f} s: the {step.delay_periods} "
                                   f"commands in flight are taken as the applied torque {list(applied)} N·m "
                                   f"({'its effort' if efforts else 'no effort in it: zero'})")
        try:
            tau = step.command(t_ns, q, qd)
        except DivergenceError as error:
            # Never a non-finite command: stop, and run_node prints the reason.
            self.failure, self.finished = str(error), True
            return
        self._output.publish(state_ns + self._config.delay_periods * self._config.period_ns, tau.tolist())
        # Skipped while nobody subscribes (as /clock in arm_sim): the snapshot and the publish cost
        # ~25 µs of a ~250 µs loop step.
        if self._steps % self._config.decimation == 0 and self._internals_publisher.get_subscription_count():
            self._internals_publisher.publish(self._internals_codec.encode(state_ns, self.law.snapshot().tolist()))
        self._steps += 1

    def _watch_states(self):
        """Say so when the states stop (arm_sim stopped or killed) and when they come back."""
        if self._last_state_wall is None:
            return
        silent = time.monotonic() - self._last_state_wall >= STATES_STOPPED_AFTER_S
        if silent and not self._states_stopped:
            self.get_logger().warning(f"no new state on {self._states_topic} for "
                                      f"{STATES_STOPPED_AFTER_S:g} s after sim time {self._last_state_ns * 1e-9:.4f} s "
                                      "(arm_sim stopped?): not answering until states come again")
        elif not silent and self._states_stopped:
            self.get_logger().info(f"states again on {self._states_topic} "
                                   f"(sim time {self._last_state_ns * 1e-9:.4f} s)")
        self._states_stopped = silent

    def close(self):
        """Zero torques if a ros2_control controller holds ours; give reliable subscribers a moment
        to receive (or repair) the last answers."""
        self._output.close()
        flush((self._output.publisher, self._internals_publisher))

    def _check_subscribers(self):
        blocker = subscribers.waiting_for(self, self._output.publisher, self._config.min_command_subscribers,
                                          self._config.command_subscriber_nodes)
        if blocker:
            self.get_logger().info(blocker, throttle_duration_sec=LOG_THROTTLE_S)
            return False
        self._subscribers_ready = True
        return True


HELP = params.help_text(NODE_NAME, "Answers every /joint_states message with one /joint_command from the "
                        "configured law (switchable at run time).", config.CONTROLLER)


def main(args=None):
    return run_node(NODE_NAME, ControllerNode, args=args, help_text=HELP, fast_executor=True)


if __name__ == "__main__":
    sys.exit(main())
