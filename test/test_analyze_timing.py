"""analyze's timing block of a real-time run, on a bag whose receive times are set by hand: one
answer after its deadline, one missing, one state 200 µs late, an old command held, zero torque."""

import json

import numpy as np
import pytest

from robust_pid_control import interface
from robust_pid_control.analysis.figures import run_figures
from robust_pid_control.analysis.run import load_run, summarize_run
from robust_pid_control.analysis.tables import format_summary
from robust_pid_control.bag import messages
from robust_pid_control.bag.writer import BagWriter, offered_qos

JOINTS = ["joint1", "joint2"]
T = 1_000_000                      # 1 kHz
WALL = 1_800_000_000_000_000_000   # receive times: wall-clock ns
US = 1_000
STEPS = 10


def tau(k):
    return [7.0, 0.3] if k == 2 else [0.1 * (k + 1), -0.2 * (k + 1)]  # 7 N·m: above the 5 N·m limit


def write_bag(directory, mode="realtime", wall=True):
    state_wall = [WALL + k * T + (200 * US if k == 5 else 0) for k in range(STEPS + 1)]
    latency = {k: (1500 * US if k == 3 else 100 * US) for k in range(STEPS) if k != 7}   # no answer to 7
    held = {3: tau(2), 7: tau(6), 8: [0.0, 0.0]}         # what arm_sim applied instead of the answer
    applied = [held.get(k, tau(k)) for k in range(STEPS)]
    applied = [np.clip(a, -5.0, 5.0).tolist() for a in applied]
    with BagWriter(directory, mode) as bag:
        for topic, type_name in interface.TOPIC_TYPES.items():
            bag.add_topic(topic, type_name, [offered_qos()])
        for node, parameters in (("arm_sim", {"mode": mode, "control_period": T * 1e-9, "joint_names": JOINTS,
                                              "effort_limit": [5.0, 5.0]}),
                                 ("controller", {"law": "pd_gravity", "joint_names": JOINTS})):
            text = json.dumps({"node": node, "stamp_ns": 0, "parameters": parameters})
            bag.write(interface.CONFIG_TOPIC, messages.string_cdr(text), WALL - T, 0)
        zeros = np.zeros((2, 2))
        bag.write(interface.TRAJECTORY_TOPIC, messages.joint_trajectory_cdr(0, JOINTS, [0, 10**9], zeros, zeros,
                                                                            zeros), WALL - T, 0)
        records = []
        for k in range(STEPS + 1):
            effort = applied[k - 1] if k else [0.0, 0.0]
            records.append((state_wall[k], interface.JOINT_STATES_TOPIC,
                            messages.joint_state_cdr(k * T, JOINTS, [0.0, 0.0], [0.0, 0.0], effort), k * T))
            if k in latency:
                records.append((state_wall[k] + latency[k], interface.JOINT_COMMAND_TOPIC,
                                messages.joint_state_cdr(k * T, JOINTS, (), (), tau(k)), k * T))
        for log_time, topic, cdr, stamp in sorted(records, key=lambda r: r[0]):
            bag.write(topic, cdr, log_time if wall else stamp, stamp)
    return bag.path


def test_timing_block_counts_late_answers_jitter_latency_and_command_ages(tmp_path):
    run = load_run(write_bag(tmp_path))
    timing = summarize_run(run)["timing"]
    assert (timing["states"], timing["steps"]) == (STEPS + 1, STEPS)
    # Applied over step k: the answer to k (k = 2 after the effort limit), the answer to k−1 held for
    # steps 3 and 7, zero torque for step 8: three late steps.
    assert timing["command_age"] == {"0": 7, "1": 2, "none": 1}
    assert timing["late_steps"] == 3 and timing["late_fraction"] == pytest.approx(0.3)
    received = timing["receive_times"]
    assert received["answers_after_next_state"] == 2                  # the answer to 3 (late), to 7 (none)
    # 8 answers after 100 µs, one after 1500 µs; p99 by linear interpolation: 100 + 0.92 · 1400
    assert received["latency_us"] == {"p50": pytest.approx(100.0), "p99": pytest.approx(1388.0), "max": 1500.0}
    assert received["period_jitter_us"]["p50"] == 0.0 and received["period_jitter_us"]["max"] == 200.0
    table = format_summary(summarize_run(run))
    assert "timing: 3 of 10 steps late (30 %); command age at use (periods: steps): 0: 7, 1: 2, none: 1" in table
    assert "as received by the recorder: 2 answers after the next state" in table
    assert "timing" in run_figures(run)


def test_no_timing_for_lockstep_runs_and_a_warning_for_sim_time_receive_times(tmp_path):
    lockstep = load_run(write_bag(tmp_path / "a", mode="lockstep"))
    assert "timing" not in summarize_run(lockstep) and "timing" not in run_figures(lockstep)
    sim_time = load_run(write_bag(tmp_path / "b", wall=False))
    assert "timing" not in summarize_run(sim_time)
    assert any("sim-time log times: no timing" in warning for warning in sim_time.warnings)
