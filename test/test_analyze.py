"""analyze: metrics of bags with known signals equal their closed forms; a ``simulate --output`` bag
reproduces ``simulate --json``; a bag from an independent writer (rosbags) is analyzed."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from robust_pid_control import interface
from robust_pid_control.analysis.compare import comparable_summaries, compare, verdict_lines
from robust_pid_control.analysis.run import load_run, summarize_run
from robust_pid_control.bag import messages
from robust_pid_control.bag.writer import BagWriter, offered_qos
from robust_pid_control.cli.analyze import analyze
from robust_pid_control.core.metrics import DEFAULT_TRANSIENT_S as DEFAULT_TRANSIENT
from robust_pid_control.core.model import TwoLinkPlanarArm

JOINTS = ["joint1", "joint2"]
PERIOD_NS = 1_000_000  # 1 kHz
DURATION_S = 2.0  # two periods of f = 1 Hz
OMEGA = 2 * math.pi
A = np.array([0.02, 0.05])  # e = A sin ωt, rad
B = np.array([0.3, 0.1])  # ė = B cos ωt, rad/s
C = np.array([40.0, 15.0])  # τ = C sin ωt, N·m
PLANT = {"plant.r1": 1.0, "plant.r2": 0.8, "plant.m1": 0.5, "plant.m2": 0.5, "plant.g": 9.81}
LABELS = [*(f"e/{j}" for j in JOINTS), "p_hat/p1", "p_hat/p2", "p_hat/p3", "b_hat", "epsilon"]
LAW = "robust_adaptive_pid_unknown"


def write_synthetic_bag(directory, name="synthetic", internal_error_offset=0.0, reference=True,
                        states_type=None, commands=True, config=True, law=LAW, namespace="", duration_s=DURATION_S,
                        scale=1.0, arm_parameters=None, skip_states=(), skip_commands=(), switch=None):
    """A bag with q_d ≡ 0 (so e = q), e = s A sin ωt, ė = s B cos ωt, τ = s C sin ωt at 1 kHz for
    2 s (s = ``scale``, so every metric of ``closed_form_metrics`` scales by s).

    Like arm_sim: states k = 0..N (the last, at t = 2 s, is never answered) whose effort is the
    torque applied over the period before them; commands and internals for k = 0..N−1, except
    the states ``skip_states`` and the commands ``skip_commands`` (sets of k: lost messages).
    ``switch`` = (k, law): the controller runs ``law`` from step k on (its internals say so)."""
    steps = round(duration_s * 1e9 / PERIOD_NS)
    with BagWriter(directory, name, chunk_size=16384) as bag:
        for topic, type_name in interface.TOPIC_TYPES.items():
            if topic == interface.JOINT_STATES_TOPIC and states_type:
                type_name = states_type
            bag.add_topic(topic, type_name, [offered_qos()])
        if config:
            for node, parameters in (("arm_sim", {**PLANT, "joint_names": JOINTS, **(arm_parameters or {})}),
                                     ("controller", {"law": law, "joint_names": JOINTS})):
                text = json.dumps({"node": f"{namespace}/{node}", "stamp_ns": 0, "parameters": parameters})
                bag.write(interface.CONFIG_TOPIC, messages.string_cdr(text), 0, 0)
        if reference:
            zeros = np.zeros((3, 2))
            bag.write(interface.TRAJECTORY_TOPIC, messages.joint_trajectory_cdr(
                0, JOINTS, [0, 10**9, 3 * 10**9], zeros, zeros, zeros), 0, 0)
        previous_tau = np.zeros(2)
        for k in range(steps + 1):
            t_ns = k * PERIOD_NS
            phase = OMEGA * t_ns * 1e-9
            e, de, tau = scale * A * math.sin(phase), scale * B * math.cos(phase), scale * C * math.sin(phase)
            if states_type:
                bag.write(interface.JOINT_STATES_TOPIC, messages.string_cdr("not a state"), t_ns, t_ns)
            elif k not in skip_states:
                state = messages.joint_state_cdr(t_ns, JOINTS, e, de, () if commands else previous_tau)
                bag.write(interface.JOINT_STATES_TOPIC, state, t_ns, t_ns)
            previous_tau = tau
            if k == steps:
                break
            if commands and k not in skip_commands:
                bag.write(interface.JOINT_COMMAND_TOPIC, messages.joint_state_cdr(t_ns, JOINTS, (), (), tau),
                          t_ns, t_ns)
            internals = [*(e + internal_error_offset), 1.0 + k, 2.0, 3.0, 0.1 * k, 1.0 / (k + 1)]
            in_force = switch[1] if switch and k >= switch[0] else law
            bag.write(interface.INTERNALS_TOPIC, messages.joint_state_cdr(t_ns, LABELS, internals, frame_id=in_force),
                      t_ns, t_ns)
    return bag.path


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    return write_synthetic_bag(tmp_path_factory.mktemp("synthetic"))


def closed_form_metrics(scale=1.0):
    """{metric: per-joint array} of the synthetic signals, derived by hand (transient 1 s)."""
    span = DURATION_S - PERIOD_NS * 1e-9  # t_{N-1} − t_0
    closed = {
        "rms_error": A / math.sqrt(2),  # whole periods, uniform samples: exact
        "rms_error_after_transient": A / math.sqrt(2),
        "max_error_after_transient": A,  # a sample sits on each peak
        "iae": A * 2 / math.pi * DURATION_S,  # rectangle rule of |sin|: O(Δt²)
        "rms_velocity_error": B / math.sqrt(2),
        "rms_torque": C / math.sqrt(2),
        "max_torque": C,
        # 4C per period, less the last step back to 0 the samples never take
        "torque_variation_per_s": C * (8 - math.sin(OMEGA * PERIOD_NS * 1e-9)) / span,
    }
    return {name: scale * value for name, value in closed.items()}


def test_metrics_of_known_signals_equal_their_closed_forms(synthetic):
    summary = summarize_run(load_run(synthetic), transient_s=1.0)
    metrics = summary["metrics"]
    closed = closed_form_metrics()
    tolerance = {"iae": 1e-5}
    for name, expected in closed.items():
        np.testing.assert_allclose(metrics[name], expected, rtol=tolerance.get(name, 1e-12), err_msg=name)
    assert summary["duration_s"] == pytest.approx(DURATION_S, abs=1e-12)
    assert summary["law"] == LAW and summary["joints"] == JOINTS
    assert metrics["parameter_estimate_final"] == [2000.0, 2.0, 3.0]
    np.testing.assert_allclose(metrics["parameter_true"], TwoLinkPlanarArm(1.0, 0.8, 0.5, 0.5, 9.81).parameters())
    assert summary["final_estimates"] == {"b_hat": pytest.approx(199.9), "epsilon": 1 / 2000}
    assert "internals_disagreement" not in summary and "warnings" not in summary


def test_a_controller_error_that_disagrees_with_the_recomputed_one_is_flagged(tmp_path):
    summary = summarize_run(load_run(write_synthetic_bag(tmp_path, internal_error_offset=1e-6)))
    assert summary["internals_disagreement"]["max_abs_error_difference"] == pytest.approx(1e-6)
    assert any("disagree" in warning for warning in summary["warnings"])


def test_without_commands_the_state_effort_is_the_torque(tmp_path):
    path = write_synthetic_bag(tmp_path, commands=False)
    summary = summarize_run(load_run(path))
    np.testing.assert_allclose(summary["metrics"]["max_torque"], C, rtol=1e-12)
    expected = "torque taken from the effort of the following /joint_states"
    assert any(expected in warning for warning in summary["warnings"])


def _run(*command):
    return subprocess.run([sys.executable, "-m", *command], capture_output=True, text=True, check=False,
                          timeout=120)


@pytest.mark.parametrize("law", ["robust_adaptive_pid_unknown", "adaptive_pd_known"])
def test_analyze_json_of_a_simulate_output_bag_equals_simulate_json(tmp_path, law):
    simulated = _run("robust_pid_control.cli.simulate", "--law", law, "--duration", "1.5", "--json",
                     "--output", str(tmp_path))
    assert simulated.returncode == 0, simulated.stderr
    expected = json.loads(simulated.stdout)
    analyzed = _run("robust_pid_control.cli.analyze", expected["bag"], "--json")
    assert analyzed.returncode == 0, analyzed.stderr
    assert json.loads(analyzed.stdout) == expected


def _strict_json(text):
    """JSON as a strict reader (jq, JSON.parse) takes it: NaN and Infinity are refused."""
    def refuse(constant):
        raise ValueError(f"{constant} is not JSON")
    return json.loads(text, parse_constant=refuse)


def test_json_of_a_run_shorter_than_the_transient_is_strict_with_null_for_the_empty_window(tmp_path):
    simulated = _run("robust_pid_control.cli.simulate", "--duration", "0.5", "--json", "--output", str(tmp_path))
    assert simulated.returncode == 0, simulated.stderr
    expected = _strict_json(simulated.stdout)
    assert expected["metrics"]["rms_error_after_transient"] == [None, None]
    assert all(value is not None for value in expected["metrics"]["rms_error"])
    analyzed = _run("robust_pid_control.cli.analyze", expected["bag"], "--json")
    assert analyzed.returncode == 0, analyzed.stderr
    assert _strict_json(analyzed.stdout) == expected


def _rosbags_bag(path):
    """The synthetic signals written by rosbags (its own CDR serializer and MCAP storage)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    JointState, Header, Time, Duration = (store.types[name] for name in (
        "sensor_msgs/msg/JointState", "std_msgs/msg/Header", "builtin_interfaces/msg/Time",
        "builtin_interfaces/msg/Duration"))
    Trajectory, Point, String = (store.types[name] for name in (
        "trajectory_msgs/msg/JointTrajectory", "trajectory_msgs/msg/JointTrajectoryPoint", "std_msgs/msg/String"))

    def stamp(t_ns):
        return Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)

    def state(t_ns, names, position=(), velocity=(), effort=(), frame_id=""):
        return JointState(header=Header(stamp=stamp(t_ns), frame_id=frame_id), name=list(names),
                          position=np.array(position, float), velocity=np.array(velocity, float),
                          effort=np.array(effort, float))

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {topic: writer.add_connection(topic, type_name, typestore=store)
                       for topic, type_name in interface.TOPIC_TYPES.items() if topic != interface.CLOCK_TOPIC}

        def write(topic, message, t_ns):
            writer.write(connections[topic], t_ns, store.serialize_cdr(message, interface.TOPIC_TYPES[topic]))

        text = json.dumps({"node": "arm_sim", "stamp_ns": 0, "parameters": PLANT})
        write(interface.CONFIG_TOPIC, String(data=text), 0)
        points = [Point(positions=np.zeros(2), velocities=np.zeros(2), accelerations=np.zeros(2),
                        effort=np.zeros(0), time_from_start=Duration(sec=s, nanosec=0)) for s in (0, 1, 3)]
        write(interface.TRAJECTORY_TOPIC, Trajectory(header=Header(stamp=stamp(0), frame_id=""),
                                                     joint_names=JOINTS, points=points), 0)
        steps = round(DURATION_S * 1e9 / PERIOD_NS)
        for k in range(steps + 1):  # with arm_sim's final, unanswered state at t = 2 s
            t_ns = k * PERIOD_NS
            phase = OMEGA * t_ns * 1e-9
            e, de, tau = A * math.sin(phase), B * math.cos(phase), C * math.sin(phase)
            # joints listed in reverse order: the analysis matches them by name
            write(interface.JOINT_STATES_TOPIC, state(t_ns, JOINTS[::-1], e[::-1], de[::-1]), t_ns)
            if k == steps:
                break
            write(interface.JOINT_COMMAND_TOPIC, state(t_ns, JOINTS, effort=tau), t_ns)
            write(interface.INTERNALS_TOPIC, state(t_ns, LABELS, [*e, 1.0, 2.0, 3.0, 0.5, 0.25], frame_id=LAW), t_ns)
    return path


def test_a_bag_written_by_rosbags_is_analyzed(tmp_path, synthetic):
    path = _rosbags_bag(tmp_path / "rosbags_bag")
    summary = summarize_run(load_run(path))
    reference = summarize_run(load_run(synthetic))
    for name in ("rms_error", "iae", "rms_velocity_error", "rms_torque", "torque_variation_per_s"):
        np.testing.assert_allclose(summary["metrics"][name], reference["metrics"][name], rtol=1e-12, err_msg=name)
    assert summary["law"] == LAW
    assert summary["metrics"]["parameter_estimate_final"] == [1.0, 2.0, 3.0]
    assert summary["final_estimates"] == {"b_hat": 0.5, "epsilon": 0.25}
    assert "internals_disagreement" not in summary


def test_several_bags_are_compared_with_ratios_to_the_first(tmp_path, synthetic, capsys):
    other = write_synthetic_bag(tmp_path, name="other", law="adaptive_pd_unknown")
    assert analyze([str(synthetic), str(other)]) == 0
    out = capsys.readouterr().out
    assert "adaptive_pd_unknown (ratio)" in out and "(1x)" in out
    summaries = [summarize_run(load_run(p)) for p in (synthetic, other)]
    comparison = compare(summaries)
    assert comparison.mean_ratio("rms_error", 1) == pytest.approx(1.0)
    assert "tracks about as well as" in verdict_lines(comparison)[0]
    assert analyze([str(synthetic), str(other), "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)) == 2


def test_configuration_of_namespaced_nodes_is_found_by_node_name(tmp_path, synthetic):
    # The nodes publish their fully qualified name ("/arm1/controller") in the config JSON.
    run = load_run(write_synthetic_bag(tmp_path, "namespaced", namespace="/arm1"))
    assert set(run.parameters) == {"arm_sim", "controller"}
    assert run.parameter_true is not None
    np.testing.assert_array_equal(run.parameter_true, load_run(synthetic).parameter_true)
    assert not [w for w in run.warnings if "configuration" in w or "true parameters" in w]


def test_runs_of_unequal_length_are_compared_over_their_common_window_and_it_is_said(tmp_path, synthetic,
                                                                                     capsys):
    # The same signals for 1 s instead of 2 s: IAE grows with time, so over unequal windows the
    # 2 s run would look twice as bad; over the common first second the two are identical.
    short = write_synthetic_bag(tmp_path, name="short", duration_s=1.0)
    long_run, short_run = load_run(synthetic), load_run(short)
    full = [summarize_run(run)["metrics"]["iae"] for run in (long_run, short_run)]
    np.testing.assert_allclose(full[0], 2 * np.array(full[1]), rtol=1e-3)  # the closed form: two periods vs one

    summaries, note = comparable_summaries([long_run, short_run], DEFAULT_TRANSIENT)
    assert note == ("the runs differ in length (last samples at 1.999 s, 0.999 s): compared over their common "
                    "window t <= 0.999 s")
    np.testing.assert_array_equal(compare(summaries).ratios["iae"][1], [1.0, 1.0])

    assert analyze([str(synthetic), str(short)]) == 0
    out = capsys.readouterr().out
    assert note in out.split("comparison (ratios to")[1]
    assert long_run.t_ns[-1] == 1_999_000_000  # cutting for the comparison left the run itself whole


def test_runs_of_equal_length_are_compared_whole_without_a_note(synthetic, tmp_path):
    other = write_synthetic_bag(tmp_path, name="same_length", law="adaptive_pd_unknown")
    summaries, note = comparable_summaries([load_run(synthetic), load_run(other)], DEFAULT_TRANSIENT)
    assert note is None and summaries[0] == summarize_run(load_run(synthetic), DEFAULT_TRANSIENT)


LOOP = {"control_period": PERIOD_NS * 1e-9, "duration": DURATION_S}   # 2000 steps of 1 ms


@pytest.mark.parametrize("arm, skip_states, skip_commands, written_s, lost", [
    (LOOP, (), (), DURATION_S, None),
    (LOOP, {500, 501, 1700}, (), DURATION_S, {"expected": 2000, "states": 3, "tail": 0, "commands": 0}),
    (LOOP, (), {0, 999}, DURATION_S, {"expected": 2000, "states": 0, "tail": 0, "commands": 2}),
    # Ended at 1.5 s (state 1500 is its last, never answered): 500 steps short of the duration.
    (LOOP, (), (), 1.5, {"expected": 2000, "states": 0, "tail": 500, "commands": 0}),
    # Real time: a state without a command is a zero-torque step, not a lost message.
    ({**LOOP, "mode": "realtime"}, (), {999}, DURATION_S, None),
    ({**LOOP, "duration": 0.0}, {10}, (), DURATION_S, {"expected": 2000, "states": 1, "tail": 0, "commands": 0}),
])
def test_lost_steps_are_counted_against_the_runs_period_and_duration(tmp_path, arm, skip_states, skip_commands,
                                                                     written_s, lost):
    bag = write_synthetic_bag(tmp_path, arm_parameters=arm, skip_states=skip_states, skip_commands=skip_commands,
                              duration_s=written_s)
    run = load_run(bag)
    assert run.lost == lost
    summary = summarize_run(run)
    assert summary.get("lost") == lost
    text = " ".join(run.warnings)
    if lost and lost["states"]:
        first = min(skip_states) * PERIOD_NS * 1e-9
        assert f"{lost['states']} of 2000 steps have no /joint_states in the bag (first at t = {first:.4f} s)" in text
    if lost and lost["tail"]:
        assert f"states end at t = {1.5 - PERIOD_NS * 1e-9:.4f} s, 500 steps before the run's duration 2 s" in text
    if lost is None:
        assert "lost" not in text and "end at" not in text
