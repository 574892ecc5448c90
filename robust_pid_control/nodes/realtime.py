"""arm_sim's real-time mode: a stepping thread driven by the wall clock, not an rclpy timer.

Step k is due at the absolute deadline start + k·T on CLOCK_MONOTONIC (``time.sleep`` is
clock_nanosleep on it; the last ``spin_wait`` seconds are waited out yielding the GIL, so the
wake-up does not depend on the sleep's granularity). At each deadline the plant steps once with
the command held at that moment. A deadline missed by a whole period is skipped (sim time then
falls behind the wall clock: the real-time factor shows it).

Why every period matters: with the paper's gains at 2 kHz, applying each command one period late
makes all four laws diverge within 0.43 s (issue 11; NOTES.md "Sampling matters"). Each command
says which tick it is for (the answered state's stamp + D·T, ``command_delay_periods``); a step is
**late** when the command it applies is not the one for its tick (age ≥ 1 period: the answer came
too late and an older one is held, or none came). When no step is late, the run is the lockstep
run with the same D, bit for bit — whenever within its period each step woke. More than
``max_late_fraction`` slow steps in a window of ``LATE_WINDOW_S`` of sim time stop the run with
one line (exit 1); a step is slow when an answer arrived after the tick it was for, or when the
step woke a whole period or more after its deadline or deadlines were skipped before it (sim time
falls behind the wall clock) — a slow loop. Waking up later than half a period but within it is
jitter: counted and reported, harmless to the result (the command for the tick is applied either
way; what it delays, the answers, the first rule judges). A controller that stopped answering is another fault: its last
command is held until ``command_timeout``, then the torque is zero (the safety envelope stops the
run if the arm leaves it), and a restarted controller resumes.

Measured per run and reported at the end: late steps, wake-up lateness (period jitter)
p50/p99/max, state→command latency p50/p99/p99.9/max (a state's publication to the arrival of the
command answering it) and the age of the commands applied.

Start-up: 200 round trips of state 0 warm the path up, 1000 more are measured, and with
``command_delay_periods`` 0 they choose D (``choose_delay``: the smallest D whose D periods cover
the p99.9 latency plus ``realtime.delay_margin``, at least one period); arm_sim announces the D it applies on
``COMMAND_DELAY_TOPIC`` (latched) and the controller follows it, so both agree without being told.

SCHED_FIFO priority (``realtime.priority``, 50 by default; 0 = off) for all threads of arm_sim and
the controller — DDS's receive threads too — and one above for the stepping thread; optional
mlockall. When the OS refuses either, one warning line saying what to set, and the run goes on
without it.
"""

import collections
import ctypes
import math
import os
import sys
import threading
import time

import numpy as np

LATE_WINDOW_S = 0.5
# A real-time arm_sim announces the command delay it applies here (std_msgs/UInt32, reliable +
# transient local, relative: a namespace moves it with the loop); the controller follows it.
COMMAND_DELAY_TOPIC = "joint_command/delay_periods"
MCL_CURRENT, MCL_FUTURE = 1, 2          # <sys/mman.h> on Linux
SWITCH_INTERVAL_S = 0.0001              # the stepping thread gets the GIL within ~0.1 ms
PUBLISH_HISTORY = 64                    # states whose publication times are kept for the latency


def _thread_ids():
    """Every thread of this process (Linux: /proc/self/task), DDS's receive threads included."""
    try:
        return [int(name) for name in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def apply_os_settings(priority, lock_memory, warn, whole_process=False):
    """SCHED_FIFO ``priority`` (0 = leave the scheduling alone) for the calling thread — or every
    thread of the process; threads started later inherit it — and mlockall; a refusal is one
    ``warn`` line, never an exception. True when the priority was granted."""
    granted = False
    if priority:
        try:
            for thread in _thread_ids() if whole_process else [0]:
                os.sched_setscheduler(thread, os.SCHED_FIFO, os.sched_param(priority))
            granted = True
        except (OSError, AttributeError) as error:
            reason = getattr(error, "strerror", None) or str(error)
            warn(f"realtime.priority = {priority}: SCHED_FIFO refused by the OS ({reason}); running with normal "
                 "scheduling. To grant it: an rtprio limit for the user (a line '<user> - rtprio 99' in "
                 "/etc/security/limits.conf, then log in again) or CAP_SYS_NICE for the process; "
                 "realtime.priority: 0 turns the request off")
    if lock_memory:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            failed = libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0
            reason = os.strerror(ctypes.get_errno()) if failed else ""
        except (OSError, AttributeError) as error:
            failed, reason = True, str(error)
        if failed:
            warn(f"realtime.lock_memory: mlockall refused by the OS ({reason}; raise RLIMIT_MEMLOCK or run "
                 "with CAP_IPC_LOCK); memory stays pageable")
    return granted


def choose_delay(latencies_ns, period_ns, cap, margin_ns=0):
    """(D, p99.9 ns, needed D) for the measured state→command latencies: the smallest D whose
    budget of D periods — from a state to the tick its answer is for — covers their p99.9 plus
    ``margin_ns``, and at least one period of margin (the warm-up's round trips run without the
    stepping thread and the loop's load: they understate the loop's tail), at least 1 and at most
    ``cap``."""
    p999 = float(np.percentile(np.asarray(latencies_ns, dtype=float), 99.9))
    needed = max(1, math.ceil((p999 + max(margin_ns, period_ns)) / period_ns))
    return min(needed, cap), p999, needed


def percentiles_us(values_ns):
    """(p50, p99, p99.9, max) of nanosecond samples, in µs (NaN when there are none)."""
    if not values_ns:
        return (float("nan"),) * 4
    array = np.asarray(values_ns, dtype=float) * 1e-3
    p50, p99, p999 = np.percentile(array, [50, 99, 99.9])
    return float(p50), float(p99), float(p999), float(array.max())


class TimingLog:
    """What the stepping loop measured: per step the wake-up lateness and the applied command's
    age, per answered state the latency; the window of late steps for the stop rule."""

    def __init__(self, period_ns, max_late_fraction):
        self.period_ns = period_ns
        self.max_late_fraction = max_late_fraction
        self.window = collections.deque(maxlen=max(1, round(LATE_WINDOW_S * 1e9 / period_ns)))
        self.late_in_window = 0
        self.lateness_ns, self.latency_ns = [], []
        self.ages = collections.Counter()      # periods -> steps (None: no command at all)
        self.steps = self.late_steps = self.late_answers = self.skipped_deadlines = self.woke_late = 0
        self.passed_deadlines = 0          # deadlines passed by a whole period: skipped, or woken that late
        self._late_answer = False          # an answer came after its state was stepped past
        self._published = collections.OrderedDict()   # state stamp -> wall ns of its publication
        self._lock = threading.Lock()      # published: stepping thread; answered: executor thread

    def published(self, stamp_ns, wall_ns):
        with self._lock:
            self._published[stamp_ns] = wall_ns
            if len(self._published) > PUBLISH_HISTORY:
                self._published.popitem(last=False)

    def answered(self, stamp_ns, wall_ns, current_ns):
        """A valid command for state ``stamp_ns`` arrived at ``wall_ns``; the arm is at state
        ``current_ns`` (later: the answer missed its deadline)."""
        with self._lock:
            sent = self._published.pop(stamp_ns, None)
        if sent is not None:
            self.latency_ns.append(wall_ns - sent)
            if stamp_ns < current_ns:
                self.late_answers += 1
                self._late_answer = True

    def step(self, lateness_ns, age_periods, skipped=0):
        """Record one step (``age_periods``: of the applied command, None without one; ``skipped``:
        deadlines skipped since the last step, the previous one having overrun); returns the stop
        reason when the slow steps exceed the limit."""
        self.steps += 1
        self.woke_late += lateness_ns > self.period_ns // 2
        self.late_steps += age_periods is None or age_periods >= 1
        self.lateness_ns.append(lateness_ns)
        self.ages[age_periods] += 1
        self.passed_deadlines += skipped + (lateness_ns >= self.period_ns)
        slow, self._late_answer = lateness_ns >= self.period_ns or skipped > 0 or self._late_answer, False
        if len(self.window) == self.window.maxlen:
            self.late_in_window -= self.window[0]
        self.window.append(slow)
        self.late_in_window += slow
        # Judged on a full window's size from the first step: the count in a filling window only grows.
        if self.max_late_fraction and self.late_in_window > self.max_late_fraction * self.window.maxlen:
            return (f"real-time mode cannot hold {1e9 / self.period_ns:g} Hz: {self.late_in_window} of the last "
                    f"{self.window.maxlen} steps were slow (> max_late_fraction = {self.max_late_fraction:g}; so far "
                    f"{self.late_answers} answers came after the tick they were for, {self.passed_deadlines} deadlines "
                    "were passed by a whole period) — stopping the run")
        return None

    def summary(self):
        """One line: late steps, jitter, latency, command ages."""
        fresh = self.ages.get(0, 0)
        stale = sum(count for age, count in self.ages.items() if age)
        missing = self.ages.get(None, 0)
        jitter, latency = percentiles_us(self.lateness_ns), percentiles_us(self.latency_ns)
        share = 100.0 * self.late_steps / self.steps if self.steps else 0.0
        return (f"timing: {self.late_steps} late steps of {self.steps} ({share:.2f} %), {self.late_answers} "
                f"answers after their deadline, {self.skipped_deadlines} deadlines skipped, {self.woke_late} "
                "wake-ups over half a period late; wake-up lateness p50/p99/max "
                f"{jitter[0]:.0f}/{jitter[1]:.0f}/{jitter[3]:.0f} µs; state→command latency p50/p99/p99.9/max "
                f"{latency[0]:.0f}/{latency[1]:.0f}/{latency[2]:.0f}/{latency[3]:.0f} µs; commands applied: {fresh} "
                f"for their tick, {stale} older, {missing} steps without a command")


class DeadlineStepper:
    """Calls ``step(lateness_ns)`` at every deadline start + k·T (``deadline`` while it runs) from
    a thread of its own until ``step`` returns False or ``stop()``; ``setup()`` runs first in that
    thread (priority).

    ``prepare()`` creates the thread ahead of time, waiting: creating one (its stack faulted in
    under mlockall's MCL_FUTURE, its first GIL hand-over) took milliseconds, which made the first
    steps of every run late when it happened at ``start``."""

    def __init__(self, period_ns, spin_wait_s, step, setup=lambda: None):
        self.period_ns = period_ns
        self.spin_wait_ns = round(spin_wait_s * 1e9)
        self._step, self._setup = step, setup
        self._stop = threading.Event()
        self._go = threading.Event()
        self._thread = threading.Thread(target=self._run, name="realtime-stepper", daemon=True)
        self._start_ns = None
        self.skipped = 0
        self.deadline = None        # the deadline of the step being run (ns)

    def prepare(self):
        if not self._thread.is_alive():
            self._thread.start()

    def start(self, start_ns):
        self._start_ns = start_ns
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self.prepare()
        self._go.set()

    def stop(self, timeout_s=5.0):
        self._stop.set()
        self._go.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)

    def _run(self):
        self._setup()
        self._go.wait()
        if self._start_ns is None:                        # stopped before it started
            return
        period, spin = self.period_ns, self.spin_wait_ns
        deadline = self._start_ns + period
        monotonic_ns, sleep = time.monotonic_ns, time.sleep
        while not self._stop.is_set():
            remaining = deadline - monotonic_ns()
            if remaining > spin:
                sleep((remaining - spin) * 1e-9)
            while monotonic_ns() < deadline:
                sleep(0)                                  # yield the GIL to the executor thread
            self.deadline = deadline
            lateness = monotonic_ns() - deadline
            if not self._step(lateness):
                return
            deadline += period
            behind = monotonic_ns() - deadline
            if behind >= period:                          # skip the deadlines already missed
                missed = behind // period
                self.skipped += missed
                deadline += missed * period
