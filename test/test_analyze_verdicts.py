"""What ``analyze`` says about runs: the comparison's verdict is judged joint by joint with a
stated tolerance ("mixed" when joints disagree, "about equal" near 1), and a run whose law was
switched is labelled by the laws in force over the analysed window. Driven as the user does:
``analyze`` as a subprocess on bags whose signals are scaled copies of known ones (every
metric of a joint scales with its signal's scale, so each ratio is the ratio of the scales)."""

import json
import subprocess
import sys

import numpy as np
import pytest
from test_analyze import LAW, write_synthetic_bag

from robust_pid_control.analysis.compare import TOLERANCE, judge, overall
from robust_pid_control.analysis.figures import run_figures
from robust_pid_control.analysis.run import load_run

SWITCHED_TO = "adaptive_pd_unknown"
SWITCH_STEP = 1000  # t = 1 s of the synthetic bag's 2 s at 1 kHz


def _analyze(*argv):
    result = subprocess.run([sys.executable, "-m", "robust_pid_control.cli.analyze", *map(str, argv)],
                            capture_output=True, text=True, check=False, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout


def _verdict(out, label):
    """The verdict block of run ``label``: its headline and per-metric lines."""
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"{label} vs "))
    block = [lines[start]]
    block += [line for line in lines[start + 1:start + 5] if line.startswith("    ")]
    return block


@pytest.mark.parametrize(("ratio", "word"), [
    (1.0, "about equal"), (1.01, "about equal"), (1 + TOLERANCE * 0.99, "about equal"),
    (1 + TOLERANCE * 1.01, "worse"), (1 / (1 + TOLERANCE * 0.99), "about equal"),
    (1 / (1 + TOLERANCE * 1.01), "better"), (0.818, "better"), (float("nan"), "n/a"),
])
def test_a_ratio_is_judged_with_the_stated_tolerance(ratio, word):
    assert judge(ratio) == word


@pytest.mark.parametrize(("verdicts", "word"), [
    (["better", "worse"], "mixed"), (["better", "about equal"], "better"), (["about equal", "worse"], "worse"),
    (["about equal", "about equal"], "about equal"), (["n/a", "better"], "better"), (["n/a"], "n/a"),
])
def test_joints_combine_into_one_word_and_disagreeing_joints_are_mixed(verdicts, word):
    assert overall(verdicts) == word


@pytest.fixture(scope="module")
def scaled_bags(tmp_path_factory):
    """The baseline and, per case, a bag with per-joint scales (joint1, joint2)."""
    directory = tmp_path_factory.mktemp("verdicts")
    scales = {"mixed": [0.5, 1.4], "equal": [1.01, 0.99], "worse": [1.06, 1.0]}
    bags = {"baseline": write_synthetic_bag(directory, "baseline", law="pd_gravity")}
    for name, scale in scales.items():
        bags[name] = write_synthetic_bag(directory, name, law="computed_torque", scale=np.array(scale))
    return bags


def test_a_run_better_on_one_joint_and_worse_on_another_is_mixed_with_per_joint_verdicts(scaled_bags):
    out = _analyze(scaled_bags["baseline"], scaled_bags["mixed"])
    headline, rms, peak, torque, variation = _verdict(out, "computed_torque")
    assert headline == ("computed_torque vs pd_gravity: tracks better on some joints and worse on others than "
                        "pd_gravity after the transient (RMS e: mixed, max |e|: mixed), with mixed RMS torque "
                        "(per joint; ratios within ×0.952–×1.05 count as about equal)")
    assert rms == "    RMS e after transient: better on joint1 ×0.5; worse on joint2 ×1.4"
    assert peak == "    max |e| after transient: better on joint1 ×0.5; worse on joint2 ×1.4"
    assert torque == "    RMS τ: better on joint1 ×0.5; worse on joint2 ×1.4"
    assert variation.startswith("    τ variation per s: better on joint1 ×0.5; worse on joint2 ×1.4")


@pytest.mark.parametrize(("case", "tracking", "rms_line"), [
    ("equal", "tracks about as well as", "about equal on joint1 ×1.01, joint2 ×0.99"),
    ("worse", "tracks worse than", "worse on joint1 ×1.06; about equal on joint2 ×1"),
])
def test_ratios_within_the_tolerance_are_about_equal_not_better_or_worse(scaled_bags, case, tracking, rms_line):
    headline, rms, *_ = _verdict(_analyze(scaled_bags["baseline"], scaled_bags[case]), "computed_torque")
    word = tracking.split()[1] if case == "worse" else "about equal"
    assert headline.startswith(f"computed_torque vs pd_gravity: {tracking} pd_gravity after the transient "
                               f"(RMS e: {word}, max |e|: {word})")
    assert rms == f"    RMS e after transient: {rms_line}"


@pytest.fixture(scope="module")
def switched(tmp_path_factory):
    return write_synthetic_bag(tmp_path_factory.mktemp("switched"), "switched", switch=(SWITCH_STEP, SWITCHED_TO))


def test_a_switched_run_is_labelled_by_both_laws_in_its_table_json_and_figures(switched):
    label = f"{LAW}→{SWITCHED_TO}"
    out = _analyze(switched)
    assert f"law {label}: 2.000 s" in out
    assert f"switched: {LAW} for 0–1 s, then {SWITCHED_TO} for 1–1.999 s" in out
    summary = json.loads(_analyze(switched, "--json"))
    assert summary["law"] == label
    assert summary["law_segments"] == [{"law": LAW, "start_s": 0.0, "end_s": 1.0},
                                       {"law": SWITCHED_TO, "start_s": 1.0, "end_s": pytest.approx(1.999)}]
    figures = run_figures(load_run(switched))
    assert all(figure._suptitle.get_text().startswith(f"{label}: ") for figure in figures.values())


def test_a_comparison_window_before_the_switch_is_labelled_by_the_law_then_in_force(tmp_path, switched):
    # A 1 s run cuts the comparison to t <= 0.999 s: the switched run was still under its first law.
    short = write_synthetic_bag(tmp_path, "short", law="pd_gravity", duration_s=1.0)
    out = _analyze(short, switched)
    assert f"{LAW} vs pd_gravity: " in out
    assert f"{LAW} (ratio)" in out and "→" not in out.split("comparison (ratios")[1]
    assert f"law {LAW}→{SWITCHED_TO}: 2.000 s" in out  # its own table covers the whole run


def test_an_unswitched_run_keeps_its_law_and_has_no_segments(tmp_path):
    summary = json.loads(_analyze(write_synthetic_bag(tmp_path, "plain"), "--json"))
    assert summary["law"] == LAW and "law_segments" not in summary
