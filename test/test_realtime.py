"""Real-time mode: deadlines on the wall clock, late steps counted by rule, and a run that cannot
hold its rate stops loudly. No verdict here depends on the machine's speed: the experiment tests
accept "holds" or "fails loudly" — never exit 0 with an arm that is not tracking."""

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from robust_pid_control.analysis.run import load_run, summarize_run
from robust_pid_control.core.offline import experiment_parameters, run_offline, summarize
from robust_pid_control.nodes.realtime import DeadlineStepper, TimingLog, apply_os_settings, choose_delay

BIN = Path(sys.executable).parent
PERIOD_NS = 500_000
LAW = "adaptive_pd_known"


def test_a_step_is_late_when_it_applies_an_old_command_and_a_late_wake_up_is_counted_apart():
    log = TimingLog(PERIOD_NS, max_late_fraction=0.0)
    for lateness, age in [(0, 0), (PERIOD_NS // 2, 0), (PERIOD_NS // 2 + 1, 0), (0, 1), (0, None), (10, 3)]:
        assert log.step(lateness, age) is None          # fraction 0: never stops
    assert (log.steps, log.late_steps, log.woke_late) == (6, 3, 1)
    assert "3 late steps of 6 (50.00 %)" in log.summary() and "1 wake-ups over half a period late" in log.summary()
    assert "3 for their tick, 2 older, 1 steps without a command" in log.summary()


def test_a_wake_up_within_its_period_is_jitter_one_a_period_late_is_a_slow_step():
    log = TimingLog(PERIOD_NS, max_late_fraction=0.001)    # at most 1 slow step in 1000
    assert [log.step(PERIOD_NS - 1, 0) for _ in range(50)] == [None] * 50
    assert log.step(PERIOD_NS, 0) is None and log.step(PERIOD_NS, 0).startswith("real-time mode cannot hold")
    skipping = TimingLog(PERIOD_NS, max_late_fraction=0.001)   # a step that overran skipped deadlines
    assert [skipping.step(0, 0, skipped) for skipped in (1, 0, 0, 2)][-1].startswith("real-time mode cannot hold")


@pytest.mark.parametrize(("latencies_us", "cap", "margin_us", "expected"), [
    ([100] * 1000, 8, 0, (2, 2)),               # p99.9 within one period: 2 with the one-period floor
    ([1000] * 1000, 8, 0, (3, 3)),              # exactly 2 periods + a period: 3
    ([100] * 998 + [2100] * 2, 8, 0, (6, 6)),   # 2.1 ms + 0.5 ms: 6 periods
    ([100] * 998 + [9000] * 2, 8, 0, (8, 19)),  # capped: says what it needed
    ([100] * 1000, 8, 2500, (6, 6)),            # 0.1 ms + a 2.5 ms margin: 6 periods
    ([100] * 998 + [1500] * 2, 8, 2500, (8, 8)),   # 1.5 ms + 2.5 ms: 8 periods
    ([100] * 998 + [1500] * 2, 20, 200, (4, 4)),   # a margin under a period: a period
])
def test_the_chosen_delay_covers_the_p999_latency_and_the_margin_in_whole_periods(latencies_us, cap, margin_us,
                                                                                   expected):
    margin_ns = margin_us * 1000
    delay, p999, needed = choose_delay([value * 1000 for value in latencies_us], PERIOD_NS, cap, margin_ns)
    assert (delay, needed) == expected
    assert delay * PERIOD_NS >= min(p999 + max(margin_ns, PERIOD_NS), cap * PERIOD_NS)


def slow_step(log, k):
    """Step k of a loop whose answer to the previous state arrives after the deadline."""
    log.published(k * PERIOD_NS, k)
    log.answered(k * PERIOD_NS, k + 1, (k + 1) * PERIOD_NS)      # the arm is one state further already
    return log.step(0, 1)


def test_slow_steps_beyond_the_fraction_of_half_a_second_stop_the_run():
    log = TimingLog(PERIOD_NS, max_late_fraction=0.01)     # window: 1000 steps, at most 10 slow ones
    assert log.window.maxlen == 1000
    results = [slow_step(log, k) if k % 100 == 0 else log.step(0, 0) for k in range(5000)]  # 1 %: the limit
    assert results == [None] * 5000 and log.late_answers == 50
    results = [slow_step(log, 5000 + k) for k in range(2)]
    assert results[0] is None and results[1].startswith("real-time mode cannot hold 2000 Hz: 11 of the last 1000")
    early = TimingLog(PERIOD_NS, max_late_fraction=0.01)   # no need to wait for a full window
    stopped = [early.step(PERIOD_NS, 0) for _ in range(11)]
    assert stopped[-2] is None and stopped[-1].startswith(results[1].split("; so far")[0])
    assert "so far 0 answers came after the tick they were for, 11 deadlines were passed" in stopped[-1]
    assert "so far 52 answers came after the tick they were for, 0 deadlines" in results[1]


def test_a_controller_that_stopped_answering_is_not_a_slow_loop():
    """Held and zero-torque steps are late steps, but only slow ones stop the run: a dead
    controller is handled by command_timeout (zero torque) and the safety envelope."""
    log = TimingLog(PERIOD_NS, max_late_fraction=0.01)
    assert [log.step(0, age) for age in [*range(1, 21), *[None] * 2000]] == [None] * 2020
    assert log.late_steps == 2020 and log.late_in_window == 0


def test_latency_is_publication_to_the_answer_of_the_same_state():
    log = TimingLog(PERIOD_NS, 0.0)
    log.published(0, 1_000)
    log.published(PERIOD_NS, 501_000)
    log.answered(PERIOD_NS, 601_000, PERIOD_NS)
    log.answered(0, 700_000, PERIOD_NS)
    log.answered(0, 900_000, PERIOD_NS)    # a repeated answer is not measured twice
    assert sorted(log.latency_ns) == [100_000, 699_000]
    assert log.late_answers == 1            # the answer to state 0 came when the arm was at state 1


def test_deadlines_are_absolute_and_missed_ones_are_skipped():
    calls = []

    def step(lateness_ns):
        calls.append((time.monotonic_ns(), lateness_ns, stepper.deadline))
        if len(calls) == 3:
            time.sleep(5 * PERIOD_NS * 1e-9)  # overrun: at least 4 deadlines pass meanwhile
        return len(calls) < 8

    stepper = DeadlineStepper(PERIOD_NS, 0.0001, step)
    start = time.monotonic_ns()
    stepper.start(start)
    stepper._thread.join(30)
    assert len(calls) == 8 and stepper.skipped >= 4
    deadlines = []
    for wall, lateness, deadline in calls:
        assert lateness >= 0 and wall >= deadline       # never called before its deadline ...
        assert deadline > start and (deadline - start) % PERIOD_NS == 0     # ... on the grid start + k·T
        deadlines.append((deadline - start) // PERIOD_NS)
    # Strictly increasing; a loaded machine may skip some anywhere, the overrun of call 3 always skips >= 4.
    assert deadlines == sorted(set(deadlines)) and deadlines[3] >= deadlines[2] + 5


def test_refused_os_settings_are_one_warning_each_never_an_exception():
    warnings, errors = [], []

    def in_a_thread():  # SCHED_FIFO, if granted, applies to this short-lived thread only
        try:
            apply_os_settings(1, False, warnings.append)
            fifo = os.sched_getscheduler(0) == os.SCHED_FIFO
            errors.append(fifo or (len(warnings) == 1 and "SCHED_FIFO refused by the OS" in warnings[0]))
        except Exception as error:  # the point: nothing may escape
            errors.append(error)

    thread = threading.Thread(target=in_a_thread)
    thread.start()
    thread.join(10)
    assert errors == [True], warnings


def _burners(count):
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]


def run_experiment(tmp_path, *options, burners=0, duration=2):
    hogs = _burners(burners)
    try:
        return subprocess.run([str(BIN / "experiment"), "--law", LAW, "--duration", str(duration), "--mode", "realtime",
                               "--output", str(tmp_path / "runs"), "--no-plots", *options],
                              capture_output=True, text=True, timeout=240)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def the_error(result):
    """The experiment's one error line (exit 1)."""
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("experiment: error:")]
    assert len(errors) == 1, result.stderr
    return errors[0]


FAILURES = ("real-time mode cannot hold 2000 Hz", "safety envelope broken", "did not track like lockstep",
            "real time did not hold")


@pytest.mark.parametrize("burners", [0, 2], ids=["idle", "two CPU burners"])
def test_realtime_experiment_holds_or_fails_loudly(tmp_path, burners):
    """Holding means what lockstep means: tracking within 25 % of the lockstep (= offline) run,
    with the command delay arm_sim chose and the controller followed."""
    lockstep = summarize(run_offline(experiment_parameters(law=LAW, duration_s=2)))
    result = run_experiment(tmp_path, burners=burners)
    if result.returncode == 0:
        assert "Traceback" not in result.stderr
        measured = json.loads((tmp_path / "runs" / "report.json").read_text())["runs"][LAW]["metrics"]
        for joint, (rms, reference) in enumerate(zip(measured["rms_error_after_transient"],
                                                     lockstep["metrics"]["rms_error_after_transient"], strict=True)):
            assert rms <= 1.25 * reference, f"exit 0 but joint {joint + 1} tracks at {rms} rad vs {reference}"
        # And it held its rate: the bag's late steps (an applied torque that is not the command for its
        # tick, exact from the message contents) within max_late_fraction = 0.1 %.
        timing = summarize_run(load_run(tmp_path / "runs" / LAW))["timing"]
        assert timing["late_steps"] <= 0.001 * timing["steps"] + 1, timing
        log = (tmp_path / "runs" / "logs" / LAW / "arm_sim.log").read_text()
        chosen = re.search(r"command delay (\d+) periods, chosen from 1000 warm-up round trips", log)
        assert chosen, log
        controller = (tmp_path / "runs" / "logs" / LAW / "controller.log").read_text()
        assert f"command_delay_periods 0 → {chosen.group(1)}" in controller, "the controller follows arm_sim's D"
    else:
        assert any(reason in the_error(result) for reason in FAILURES), result.stderr
        assert not (tmp_path / "runs" / "report.md").exists() or "did not track" in result.stderr \
            or "did not hold" in result.stderr
    # Either way the bag was closed, and it carries the run's timing (wall-clock receive times).
    timing = summarize_run(load_run(tmp_path / "runs" / LAW))["timing"]
    assert timing["states"] >= 2 and sum(timing["command_age"].values()) == timing["steps"]


def test_a_diverging_realtime_run_never_exits_0(tmp_path):
    """Two periods of delay without prediction lose the paper's gains within 20 ms (docs/results.md
    §7) on any machine: the run ends with exit 1 and one line, whichever rule sees it first."""
    result = run_experiment(tmp_path, "--command-delay", "2", "--delay-compensation", "none")
    assert any(reason in the_error(result) for reason in FAILURES), result.stderr


def test_a_realtime_run_that_ends_without_tracking_is_a_failure(tmp_path):
    """arm_sim's rules off (no envelope, no late-step rule): the uncompensated delayed loop rides the
    effort limit to the end and arm_sim exits 0 — the experiment's comparison with lockstep says so."""
    config = tmp_path / "rules_off.yaml"
    config.write_text("arm_sim:\n  ros__parameters:\n    max_tracking_error: 0.0\n    max_velocity: 0.0\n"
                      "    max_saturated_time: 0.0\n    realtime: {max_late_fraction: 0.0}\n")
    result = run_experiment(tmp_path, "--command-delay", "2", "--delay-compensation", "none", "--config",
                            str(config), duration=1.5)
    assert "the real-time run did not track like lockstep: RMS e after 1 s joint" in the_error(result), result.stderr


def test_whole_process_priority_reaches_every_thread_or_is_one_warning():
    """In a child process (SCHED_FIFO must not leak into the test run): a thread started before
    and one started after the call."""
    script = """
import os, threading, time
from robust_pid_control.nodes.realtime import apply_os_settings
stop = threading.Event()
before = threading.Thread(target=stop.wait); before.start()
warnings = []
apply_os_settings(1, False, warnings.append, whole_process=True)
after = threading.Thread(target=stop.wait); after.start()
time.sleep(0.1)
policies = {os.sched_getscheduler(int(tid)) for tid in os.listdir("/proc/self/task")}
stop.set()
refused = len(warnings) == 1 and "SCHED_FIFO refused by the OS" in warnings[0]
print("fifo" if policies == {os.SCHED_FIFO} and not warnings else "refused" if refused else f"bad {policies}")
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=30)
    assert result.stdout.strip() in ("fifo", "refused"), result.stdout + result.stderr


def test_experiment_runs_a_real_time_arm_sim_with_asynchronous_publication_unless_the_user_chose():
    from robust_pid_control.cli.experiment import node_environment

    env = {"ROS_DOMAIN_ID": "7"}
    assert node_environment("arm_sim", "realtime", env) == {**env, "RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"}
    assert node_environment("controller", "realtime", env) == env
    assert node_environment("arm_sim", "lockstep", env) == env      # lockstep's speed is measured synchronous
    chosen = {**env, "RMW_FASTRTPS_PUBLICATION_MODE": "SYNCHRONOUS"}
    assert node_environment("arm_sim", "realtime", chosen) == chosen


def test_the_bare_stepper_probe_runs_arm_sims_stepping_code_and_judges_it_by_the_same_rule():
    """bench/wake_latency.py (is it the host?) runs the stepper alone for the steps asked and prints
    one row per run: its verdict depends on the machine, its shape does not."""
    result = subprocess.run([sys.executable, str(Path(__file__).resolve().parents[1] / "bench" / "wake_latency.py"),
                             "--runs", "1", "--seconds", "0.2", "--priority", "0"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    row = result.stdout.strip().splitlines()[-1]
    assert re.fullmatch(r"\| 1 \| 400 \| \d+/\d+/\d+ \| \d+ \| (holds|at .* cannot hold 2000 Hz: .*) \|", row), row
