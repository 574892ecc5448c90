"""``arm_sim`` node: the simulated two-link arm, eq. (1), publishing /joint_states and /clock.

Sim time starts at 0; state k is at t_k = k · control_period (integer ns) and carries
``header.stamp = t_k``, ``position`` q(t_k), ``velocity`` q̇(t_k) and ``effort`` = the torque
actually applied (after saturation) over [t_{k-1}, t_k] — zero for k = 0. Each state is
preceded by /clock = t_k. Stepping is ``ArmPlant.step`` — the offline run's code — so a
lockstep run reproduces ``run_offline`` bit for bit.

Start-up: state 0 is published only when (a) the reference has arrived on /joint_trajectory,
if the disturbance depends on the tracking error (paper/affine/constant types evaluate u(e, ė)
with the sampled reference), and (b) /joint_states has >= ``min_subscribers`` matched
subscribers (controller + recorder: 2). Until then it logs what it waits for every few seconds;
after ``start_timeout`` s of wall time (0 = forever) it gives up: error naming what it waited
for, exit 1.

Modes:
* ``lockstep`` (default): publish state k, wait for the command stamped t_k, step once with
  it, publish state k+1. Commands with another stamp are ignored (never two steps on one
  command). While waiting, state k is republished every 0.1 s wall (so a controller that joins
  late, or a lost sample, cannot deadlock the loop; consumers dedupe by stamp) and "waiting for
  controller on /joint_command" is logged every few seconds.
* ``realtime``: state 0 is published (and republished) until the controller answers it, then at
  once again on each answer for ``WARMUP_ROUND_TRIPS`` + ``LATENCY_ROUND_TRIPS`` answers: the
  first warm the path up, the rest are measured and, with ``command_delay_periods`` 0, choose D
  (``realtime.choose_delay``; ``realtime.max_auto_delay`` caps it, 0 = off). The D applied is
  announced on ``joint_command/delay_periods`` (latched; the controller follows it) and the clock
  starts with the first answer to state 0 stamped D·T. From then a stepping thread steps at
  absolute wall-clock deadlines (``nodes/realtime.py``) with the command stamped for each tick;
  a command older than ``command_timeout`` (received that long ago, or for a tick that much older)
  means zero torque and a throttled warning. Late steps, jitter, state→command latency and
  command ages are measured and reported; more than ``realtime.max_late_fraction`` slow steps in
  0.5 s stop the run (exit 1).
* lockstep with delay: pipelined, up to D round trips in flight; a controller (re)joining the
  loop answers the current state, and the ticks before its first command hold the applied torque.

The safety envelope (``max_tracking_error``, ``max_velocity``, ``max_saturated_time``; 0 = off)
is checked on every state in both modes; a broken one stops the run with one line and exit 1.
The loop topics travel as raw CDR (``FixedJointState``, the bags' codec); commands of any other
layout go through the general parser (``conversions.JointStateInput``).

Invalid commands (NaN/Inf, wrong number of joints, unknown or missing names) are ignored with a
throttled log: lockstep keeps waiting for a valid command for the current state (republishing
it); realtime holds the last valid command (zero before the first). Names are matched in any
order; an empty name list with exactly n efforts is taken in model order.

Divergence (``DivergenceError`` from the plant) ends the node with a clear error and exit 1
before anything non-finite is published. ``duration`` > 0 stops after that much sim time (the
state at t = duration is published last), exit 0. The real-time factor (sim s per wall s) is
logged every 5 s and at the end. All parameters are read-only at run time.

Service ``~/reset`` (std_srvs/Trigger) moves the ARM back, nothing else: the state after the next
step is the initial (q, q̇) again, while sim time, the reference and the controller's state (∫e,
P̂, b̂, ε) carry on — a state jump the law must recover from, in one continuous run (monotonic
stamps, one bag). It is not an experiment restart, by choice: restarting would need sim time to
go back (the controller restarts its law on that, but the recorder's bag and every use_sim_time
node would see time jump backwards). To repeat an experiment, start the nodes again.
"""

import sys
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt32
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from robust_pid_control import interface
from robust_pid_control.bag.messages import FixedJointState, clock_cdr
from robust_pid_control.core import config
from robust_pid_control.core.delay import MAX_DELAY_PERIODS, delay_periods_from
from robust_pid_control.core.disturbance import AffineDisturbance
from robust_pid_control.core.simulation import ArmPlant, DivergenceError
from robust_pid_control.nodes import parameters as params
from robust_pid_control.nodes import subscribers
from robust_pid_control.nodes.config_publisher import ConfigPublisher
from robust_pid_control.nodes.conversions import (
    LATCHED_QOS,
    LATCHED_SUBSCRIPTION_QOS,
    LOOP_PUBLISHER_QOS,
    LOOP_SUBSCRIPTION_QOS,
    InvalidMessage,
    JointStateInput,
    ShiftedTrajectory,
    trajectory_from_message,
)
from robust_pid_control.nodes.realtime import (
    COMMAND_DELAY_TOPIC,
    DeadlineStepper,
    TimingLog,
    apply_os_settings,
    choose_delay,
    percentiles_us,
)
from robust_pid_control.nodes.robot_description import with_robot_description
from robust_pid_control.nodes.runtime import ParameterError, flush, run_node

NODE_NAME = "arm_sim"
HOUSEKEEPING_PERIOD_S = 0.1   # republish / start-up checks / reports
REPUBLISH_AFTER_S = 0.1
WAIT_LOG_PERIOD_S = 3.0
RTF_LOG_PERIOD_S = 5.0
LOG_THROTTLE_S = 2.0
WARMUP_ROUND_TRIPS = 200    # realtime: state 0 answered this many times before the clock starts ...
LATENCY_ROUND_TRIPS = 1000  # ... and then this many, whose latencies choose the command delay
FOLLOW_TIMEOUT_S = 2.0      # a controller whose answers keep another delay this long sets it


class ArmSimNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        self.values = params.declare(self, config.ARM_SIM, read_only=True)
        self.values = with_robot_description(self, self.values, float(self.values["start_timeout"]))
        setup = self.setup = params.build_or_fail(config.arm_setup, self.values)
        self.min_subscribers = int(self.values["min_subscribers"])
        if self.min_subscribers < 0:
            raise ParameterError(f"min_subscribers = {self.min_subscribers}: must be an integer >= 0")
        self.subscriber_nodes = subscribers.node_names(self.values, "subscriber_nodes")
        self.finished = False
        self.exit_code = 0
        self.plant = ArmPlant(setup.model, setup.disturbance, None, setup.substeps, setup.effort_limit,
                           sensor_noise=setup.sensor_noise, engine=setup.engine)
        self._needs_reference = isinstance(setup.disturbance, AffineDisturbance)
        self._envelope = setup.envelope
        self._reference = None      # the reference the envelope's tracking error is measured against
        self._lockstep = setup.mode == "lockstep"
        self._period_ns = setup.period_ns
        # Command delay D (issue 20): the answer to state s is stamped s + D·T, the tick it is for,
        # and waits in _due until then; ticks before D·T apply zero torque.
        self._delay_ns = setup.command_delay_periods * setup.period_ns
        self._due = {}
        self._answered = False          # D > 0: the controller has answered state 0
        self.dropped_commands = 0       # stamped for a tick already past (never applied late)
        self._last_command = None       # realtime, D > 0: (τ, wall ns of its receipt), held when one is late
        n = len(setup.joint_names)
        # Raw CDR on the loop topics: states out, commands in (effort only, as the controller sends).
        self._state_codec = FixedJointState(setup.joint_names, (n, n, n))
        self._commands = JointStateInput(setup.joint_names, (0, 0, n), ("effort",))
        self._initial = (np.array(setup.initial_position, dtype=float), np.array(setup.initial_velocity, dtype=float))
        self.q, self.qd = self._initial[0].copy(), self._initial[1].copy()
        self.t_ns = 0
        self.steps = 0
        self.started = False
        self._reset_pending = False
        # realtime: the newest valid command (τ, stamp ns, wall arrival ns); the clock starts when
        # the controller has answered state 0 (state 0 is republished until then, as in lockstep)
        self._held = None
        self._awaiting_first = not self._lockstep
        self._warmup_left = WARMUP_ROUND_TRIPS + LATENCY_ROUND_TRIPS
        self._warmup_latency_ns = []
        self._state0_sent_ns = 0
        self._delay_settled = False     # realtime: D chosen (or given) and announced
        try:
            self._max_auto_delay = delay_periods_from("realtime.max_auto_delay",
                                                      self.values["realtime.max_auto_delay"])
        except ValueError as error:
            raise ParameterError(str(error)) from None
        # realtime with command_delay_periods 0: D is chosen from the warm-up's latencies
        self._auto_delay = not self._lockstep and not self._delay_ns and self._max_auto_delay > 0
        self._command_timeout_ns = setup.command_timeout_s * 1e9   # compared with ns each real-time step
        self._timing = TimingLog(self._period_ns, setup.realtime.max_late_fraction)
        self.timeout_steps = 0
        self._zero = np.zeros(n)
        self._applied = self._zero.tolist()  # the torque applied over the last period
        self._state_bytes = b""
        now = time.monotonic()
        self._start_wall = self._last_publish_wall = self._last_step_wall = now
        self._last_wait_log = self._last_rtf_log = now
        # Topic names as resolved (under a namespace: /arm1/joint_states), for the log lines.
        self._states_topic, self._command_topic, self._trajectory_topic = (
            self.resolve_topic_name(name)
            for name in (interface.JOINT_STATES, interface.JOINT_COMMAND, interface.TRAJECTORY))

        self._state_publisher = self.create_publisher(JointState, interface.JOINT_STATES, LOOP_PUBLISHER_QOS)
        self._clock_publisher = self.create_publisher(ClockMessage, interface.CLOCK, LOOP_PUBLISHER_QOS)
        self.create_subscription(JointState, interface.JOINT_COMMAND, self._on_command, LOOP_SUBSCRIPTION_QOS,
                                 raw=True)
        if self._needs_reference or self._envelope.max_tracking_error:
            self.create_subscription(JointTrajectory, interface.TRAJECTORY, self._on_trajectory,
                                     LATCHED_SUBSCRIPTION_QOS)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(HOUSEKEEPING_PERIOD_S, self._housekeeping, clock=self._steady)
        self._stepper = None
        self._skipped_seen = 0          # the stepper's skipped deadlines the timing log has counted
        self._delay_publisher = None
        if not self._lockstep:
            self._delay_publisher = self.create_publisher(UInt32, COMMAND_DELAY_TOPIC, LATCHED_QOS)
            # Before t = 0, the stepping thread too: mlockall faults every page in and a new thread
            # takes its time (milliseconds), which at the clock's start made the first steps late.
            # DDS's threads exist already; later ones inherit the priority.
            if apply_os_settings(setup.realtime.priority, setup.realtime.lock_memory, self.get_logger().warning,
                                 whole_process=True):
                self.get_logger().info(f"SCHED_FIFO priority {setup.realtime.priority} for this node's threads, "
                                       f"{min(setup.realtime.priority + 1, 99)} for the stepping thread "
                                       "(realtime.priority: 0 turns it off)")
            # The stepping thread one priority above the rest (DDS's threads, the executor): under
            # SCHED_FIFO a thread of equal priority keeps its CPU, and the deadline must not wait for it.
            priority = setup.realtime.priority and min(setup.realtime.priority + 1, 99)
            self._stepper = DeadlineStepper(self._period_ns, setup.realtime.spin_wait_s, self._realtime_step,
                                            setup=lambda: apply_os_settings(priority, False, lambda _: None))
            self._stepper.prepare()
        ConfigPublisher(self).publish(self.values)
        self.get_logger().info(f"{setup.mode} mode, control period {setup.period_ns * 1e-9:g} s, "
                               f"disturbance {self.values['disturbance.type']}")

    # -- start-up -------------------------------------------------------------------------
    def _startup_blocker(self):
        if self._needs_reference and self.plant.trajectory is None:
            return (f"waiting for {self._trajectory_topic} (the "
                    f"{self.values['disturbance.type']} disturbance depends on the tracking error)")
        return subscribers.waiting_for(self, self._state_publisher, self.min_subscribers, self.subscriber_nodes)

    def _waited_too_long(self, now, blocker):
        """After ``start_timeout`` s (wall, since construction; 0 = never) of ``blocker``, end the
        node with a failure naming what it waited for; True then."""
        timeout = self.setup.start_timeout_s
        if not timeout or now - self._start_wall < timeout:
            return False
        self.failure = (f"not started after start_timeout = {timeout:g} s: still {blocker} "
                        "(are the other nodes running? start_timeout = 0 waits forever)")
        self.finished = True
        return True

    def _start(self):
        self.started = True
        self._start_wall = self._last_step_wall = self._last_rtf_log = time.monotonic()
        self.get_logger().info(f"starting at sim time 0: publishing {self._states_topic}")
        self._publish_state()

    def _start_clock(self):
        """Realtime: step 1 is due one period after the controller's answer to state 0."""
        self._awaiting_first = False
        self._start_wall = self._last_rtf_log = time.monotonic()
        self._stepper.start(time.monotonic_ns())

    def _on_trajectory(self, msg):
        try:
            trajectory, anchor_ns = trajectory_from_message(msg, self.setup.joint_names)
        except InvalidMessage as error:
            self.get_logger().error(f"rejected trajectory on {self._trajectory_topic}: {error}")
            return
        self._reference = trajectory if anchor_ns == 0 else ShiftedTrajectory(trajectory, anchor_ns)
        if self._needs_reference:
            self.plant.trajectory = self._reference
        uses = [use for use, on in (("the disturbance", self._needs_reference),
                                    ("the safety envelope", self._envelope.max_tracking_error)) if on]
        self.get_logger().info(f"reference for {' and '.join(uses)}: {trajectory.times_ns.size} points")

    # -- the loop -------------------------------------------------------------------------
    def _on_command(self, cdr):
        if not self.started:
            return
        stamp_ns, values, problem = self._commands.read(cdr)
        if self._awaiting_first:
            self._warm_up(stamp_ns, values, problem)
            return
        if stamp_ns is None or (self._delay_ns and not self._lockstep):
            pass    # unreadable (said below); realtime with delay: checked by _queue
        elif self._delay_ns:
            if stamp_ns < max(self.t_ns, self._delay_ns) or stamp_ns in self._due:
                return  # answers an earlier (republished) state, or a tick already stepped: never twice
        elif self._lockstep and stamp_ns != self.t_ns:
            return  # answers an earlier (republished) state: never step twice
        if problem is not None:
            rule = "still waiting for a valid command" if self._lockstep else "holding the last valid command"
            self.get_logger().warning(f"ignored command on {self._command_topic}: {problem}; {rule}",
                                      throttle_duration_sec=LOG_THROTTLE_S)
            return
        tau = np.array(values[0])
        if self._lockstep and self._delay_ns:
            self._due[stamp_ns] = tau
            self._answered = True
            self._pump()
        elif self._lockstep:
            self._advance(tau)
        elif self._delay_ns:
            self._queue(stamp_ns, tau)
        else:
            held, now = self._held, time.monotonic_ns()
            if held is not None and stamp_ns < held[1]:
                return  # overtaken by a newer answer
            self._held = (tau, stamp_ns, now)
            self._timing.answered(stamp_ns, now, self.t_ns)

    # -- real-time start-up -----------------------------------------------------------------
    def _warm_up(self, stamp_ns, values, problem):
        """Realtime, before the clock: answers to state 0, whatever delay the controller assumes
        yet. The first ``WARMUP_ROUND_TRIPS`` warm the path up (the first messages on a path take
        milliseconds: measured 0.7-1.7 ms late even under SCHED_FIFO), the next ``LATENCY_ROUND_TRIPS``
        are measured and settle D; the clock starts with the first answer stamped D·T after it."""
        offset = -1 if stamp_ns is None else stamp_ns - self.t_ns        # D·T of the controller's D
        if problem is not None or not 0 <= offset <= MAX_DELAY_PERIODS * self._period_ns or offset % self._period_ns:
            if problem is not None:
                self.get_logger().warning(f"ignored command on {self._command_topic}: {problem}",
                                          throttle_duration_sec=LOG_THROTTLE_S)
            return
        now = time.monotonic_ns()
        if self._warmup_left:
            self._warmup_left -= 1
            if self._warmup_left < LATENCY_ROUND_TRIPS:
                self._warmup_latency_ns.append(now - self._state0_sent_ns)
            if not self._warmup_left:
                self._settle_delay()
            self._republish_state_0()
            return
        if offset != self._delay_ns:
            if time.monotonic() - self._settled_wall < FOLLOW_TIMEOUT_S:
                self._republish_state_0()    # the controller has not taken the announced D yet
                return
            # Not ours, or not listening to the announcement: its stamps say when it wants each command.
            self.get_logger().warning(
                f"the controller on {self._command_topic} does not follow the announced "
                f"{self._delay_ns // self._period_ns} periods of command delay within {FOLLOW_TIMEOUT_S:g} s: its "
                f"answers to state 0 are stamped for tick {offset * 1e-9:g} s; running with its "
                f"{offset // self._period_ns} periods")
            self._delay_ns = offset
            self._delay_publisher.publish(UInt32(data=offset // self._period_ns))
        tau = np.array(values[0])
        if self._delay_ns:
            self._queue(stamp_ns, tau)
        else:
            self._held = (tau, stamp_ns, now)
            self._timing.answered(stamp_ns, now, self.t_ns)
        self._start_clock()

    def _republish_state_0(self):
        self._state_publisher.publish(self._state_bytes)
        self._state0_sent_ns = time.monotonic_ns()
        self._timing.published(self.t_ns, self._state0_sent_ns)   # state 0's latency: from its last publication
        self._last_publish_wall = time.monotonic()

    def _settle_delay(self):
        """Choose D from the warm-up's latencies (unless given), say which and why, announce it."""
        period_ns, latencies = self._period_ns, self._warmup_latency_ns
        margin_ns = round(self.setup.realtime.delay_margin_s * 1e9)
        chosen, p999, needed = choose_delay(latencies, period_ns, self._max_auto_delay or MAX_DELAY_PERIODS, margin_ns)
        p50 = percentiles_us(latencies)[0]
        measured = (f"{len(latencies)} warm-up round trips: state→command latency p50 {p50:.0f} µs, p99.9 "
                    f"{p999 * 1e-3:.0f} µs")
        if self._auto_delay:
            self._delay_ns = chosen * period_ns
            why = (f"the smallest D whose {chosen} periods ({chosen * period_ns * 1e-6:g} ms) cover the p99.9 plus "
                   f"{max(margin_ns, period_ns) * 1e-6:g} ms of margin (realtime.delay_margin)" if chosen == needed else
                   f"capped at realtime.max_auto_delay = {self._max_auto_delay}: the p99.9 needs {needed}, expect "
                   "late steps")
            self.get_logger().info(f"command delay {chosen} periods, chosen from {measured}: {why}")
        else:
            given = self._delay_ns // period_ns
            source = "command_delay_periods" if given else "command_delay_periods, realtime.max_auto_delay 0"
            short = f"; the p99.9 needs D >= {needed}: expect late steps" if needed > given else ""
            self.get_logger().info(f"command delay {given} periods ({source}); {measured}{short}")
        self._delay_publisher.publish(UInt32(data=self._delay_ns // period_ns))
        self._delay_settled = True
        self._settled_wall = time.monotonic()

    def _pump(self):
        """Lockstep with delay: step while the command due at the current tick is there (zero
        torque before D·T, once the controller has answered state 0).

        A command for a later tick while the current tick's is missing means a controller that
        (re)joined the loop: one writer delivers in order, so the answers for the ticks before it
        were lost with the controller that sent them. Those ticks hold the torque applied now — what
        the joining controller took for its commands in flight (the effort of the state it answered)."""
        while not self.finished and self._answered:
            if self.t_ns < self._delay_ns:
                tau = self._zero
            else:
                tau = self._due.pop(self.t_ns, None)
                if tau is None:
                    if not self._due:
                        return
                    first = min(self._due)
                    held = np.array(self._applied)
                    self.get_logger().info(
                        f"controller joined the loop at sim time {self.t_ns * 1e-9:.4f} s: its first command is "
                        f"for {first * 1e-9:.4f} s; the {(first - self.t_ns) // self._period_ns} ticks before hold the "
                        f"applied torque {self._applied} N·m (their answers were lost)")
                    while self.t_ns < first and not self.finished:
                        self._advance(held)
                    continue
            self._advance(tau)

    def _queue(self, stamp_ns, tau):
        """Realtime with delay: a command for the tick ``stamp_ns``; one for a tick already past is
        dropped and counted, never applied late."""
        now = time.monotonic_ns()
        self._timing.answered(stamp_ns - self._delay_ns, now, self.t_ns - self._delay_ns)
        if stamp_ns < self.t_ns or (stamp_ns - self.t_ns) % self._period_ns:
            self.dropped_commands += 1
            return
        self._due[stamp_ns] = (tau, now)

    def _due_command(self):
        """Realtime with delay: (τ, age) for the current tick — the command stamped for it, else the
        last one held (age 1: late); (None, None) once the last is older than command_timeout."""
        entry = self._due.pop(self.t_ns, None)
        for stamp in [stamp for stamp in list(self._due) if stamp < self.t_ns]:   # raced past the check
            self._due.pop(stamp, None)
            self.dropped_commands += 1
        if entry is not None:
            self._last_command = entry
            return entry[0], 0
        if self.t_ns < self._delay_ns:
            return self._zero, 0
        last = self._last_command
        if last is None or time.monotonic_ns() - last[1] > self._command_timeout_ns:
            return None, None
        return last[0], 1

    def _realtime_step(self, lateness_ns):
        """One deadline of the real-time clock (stepping thread); False ends the clock."""
        if self.finished:
            return False
        held, timeout_ns = self._held, self._command_timeout_ns
        if self._delay_ns:          # held: (τ, the tick it was for, now) or None
            tau, age = self._due_command()
            held = None if tau is None else (tau, self.t_ns - age * self._period_ns, time.monotonic_ns())
        # Too old by receipt (the controller went quiet) or by stamp (it answers a state of long ago:
        # a command delivered late, e.g. repaired after a DDS heartbeat, is no answer to this state).
        if held is None or time.monotonic_ns() - held[2] > timeout_ns or self.t_ns - held[1] > timeout_ns:
            tau, age = self._zero, None
            self.timeout_steps += 1
            self.get_logger().warning(f"no command newer than {self.setup.command_timeout_s:g} s on "
                                      f"{self._command_topic}: applying zero torque "
                                      f"(sim time {self.t_ns * 1e-9:.4f} s)", throttle_duration_sec=LOG_THROTTLE_S)
        else:
            tau, age = held[0], (self.t_ns - held[1]) // self._period_ns
        self._advance(tau)
        skipped, self._skipped_seen = self._stepper.skipped - self._skipped_seen, self._stepper.skipped
        late = self._timing.step(lateness_ns, age, skipped)
        if late and not self.finished:
            self.failure, self.finished = late, True
        return not self.finished

    def _advance(self, tau):
        """One control period with command τ, then publish the new state."""
        applied = self.plant.applied_torque(tau)
        try:
            q, qd = self.plant.step(self.t_ns, self._period_ns, self.q, self.qd, applied)
        except DivergenceError as error:
            # Stop before anything non-finite is published; run_node prints the reason.
            self.failure, self.finished = str(error), True
            return
        if self._reset_pending:
            self._reset_pending = False
            q, qd = self._initial[0].copy(), self._initial[1].copy()
            reset_s = (self.t_ns + self._period_ns) * 1e-9
            self.get_logger().info(f"reset to the initial state at sim time {reset_s:.4f} s")
        self.q, self.qd = q, qd
        self.t_ns += self._period_ns
        self.steps += 1
        self._applied = applied.tolist()
        self._publish_state()
        reference = self._reference
        q_d = None if reference is None else reference.sample_floats_ns(self.t_ns)[0]
        broken = self._envelope.check(self.t_ns, self._period_ns, q.tolist(), qd.tolist(), self._applied, q_d)
        if broken:
            self.failure, self.finished = broken, True
            return
        duration_ns = self.setup.duration_ns
        if duration_ns and self.t_ns >= duration_ns:
            self.finished = True

    def _publish_state(self):
        t_ns = self.t_ns
        q, qd = self.plant.measure(t_ns // self._period_ns, self.q, self.qd)    # as simulate_loop
        self._state_bytes = self._state_codec.encode(t_ns, q.tolist(), qd.tolist(), self._applied)
        # A publish costs ~15 µs even to no one (Fast DDS, this machine); nobody listens to /clock
        # in an experiment. A subscriber counts from its match on, when it would receive anyway.
        if self._clock_publisher.get_subscription_count():
            self._clock_publisher.publish(clock_cdr(t_ns))
        self._state_publisher.publish(self._state_bytes)
        if not self._lockstep:
            self._timing.published(t_ns, time.monotonic_ns())
        self._last_publish_wall = self._last_step_wall = time.monotonic()

    # -- housekeeping ---------------------------------------------------------------------
    def _housekeeping(self):
        now = time.monotonic()
        if not self.started:
            blocker = self._startup_blocker()
            if blocker is None:
                self._start()
            elif self._waited_too_long(now, blocker):
                return
            elif now - self._last_wait_log >= WAIT_LOG_PERIOD_S:
                self._last_wait_log = now
                self.get_logger().info(blocker)
            return
        waiting = self._lockstep or self._awaiting_first
        if waiting and not self.finished and now - self._last_publish_wall >= REPUBLISH_AFTER_S:
            if self._awaiting_first:
                self._republish_state_0()
            else:
                self._state_publisher.publish(self._state_bytes)
                self._last_publish_wall = now
            if now - self._last_step_wall >= WAIT_LOG_PERIOD_S and now - self._last_wait_log >= WAIT_LOG_PERIOD_S:
                self._last_wait_log = now
                expected = (f": an answer to state 0 stamped {self._delay_ns * 1e-9:g} s, the announced "
                            f"{self._delay_ns // self._period_ns} periods of delay"
                            if self._awaiting_first and self._delay_settled else "")
                self.get_logger().info(f"waiting for controller on {self._command_topic} "
                                       f"(sim time {self.t_ns * 1e-9:.4f} s){expected}")
        if now - self._last_rtf_log >= RTF_LOG_PERIOD_S:
            self._last_rtf_log = now
            self.get_logger().info(self.report())

    def report(self):
        """Sim time, wall time, steps and the achieved real-time factor so far."""
        wall = max(time.monotonic() - self._start_wall, 1e-9) if self.started else 0.0
        sim = self.t_ns * 1e-9
        text = (f"sim time {sim:.3f} s in {wall:.3f} s wall: real-time factor {sim / wall if wall else 0.0:.3f} "
                f"({self.steps / wall if wall else 0.0:.0f} steps/s, {self.steps} steps)")
        if self._delay_ns:
            text += (f", command delay {self._delay_ns // self._period_ns} periods"
                     f" ({self.dropped_commands} commands dropped: stamped for a tick already past)")
        if not self._lockstep:
            self._timing.skipped_deadlines = self._stepper.skipped if self._stepper else 0
            text += f", {self.timeout_steps} zero-torque steps; {self._timing.summary()}"
        return text

    def _on_reset(self, _request, response):
        self._reset_pending = True
        response.success = True
        response.message = ("the arm is back at its initial state after the next step; sim time, the reference "
                            "and the controller's state carry on (not an experiment restart)")
        return response

    def close(self):
        """Final report; give reliable subscribers a moment to receive the last state."""
        if self._stepper is not None:
            self._stepper.stop()
        done = self.finished and not getattr(self, "failure", None)
        self.get_logger().info(("finished: " if done else "stopped: ") + self.report())
        flush((self._state_publisher, self._clock_publisher))


HELP = params.help_text(NODE_NAME, "Simulates the two-link arm of eq. (1) and publishes /joint_states and "
                        "/clock (lockstep with the controller by default).", config.ARM_SIM)


def main(args=None):
    return run_node(NODE_NAME, ArmSimNode, args=args, help_text=HELP, fast_executor=True)


if __name__ == "__main__":
    sys.exit(main())
