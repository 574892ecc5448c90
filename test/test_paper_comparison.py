"""The experiment report's PID/PD table (README.md shows it) and the verdicts of ``analyze``,
checked on bags whose signals are scaled copies of known ones: every metric of a run scales
with its signals, so each PID/PD ratio is the ratio of the scales, and each value the closed form
of ``test_analyze.closed_form_metrics`` times the scale."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from test_analyze import JOINTS, closed_form_metrics, write_synthetic_bag

from robust_pid_control.analysis.compare import compare, verdict_lines
from robust_pid_control.analysis.report import write_report
from robust_pid_control.analysis.run import load_run, summarize_run
from robust_pid_control.analysis.tables import METRIC_LABELS
from robust_pid_control.cli.analyze import analyze
from robust_pid_control.core.metrics import METRIC_NAMES

README = Path(__file__).resolve().parents[1] / "README.md"
TITLE = "the paper's comparison, PID law / adaptive PD law (< 1: the PID law is smaller):"
# Signal scale of each law's bag: PID/PD = 0.5 / 2 = 0.25 (known bound), 3 / 1.5 = 2 (unknown bound).
SCALES = {"robust_adaptive_pid_known": 0.5, "adaptive_pd_known": 2.0,
          "robust_adaptive_pid_unknown": 3.0, "adaptive_pd_unknown": 1.5}
PAIRS = (("known bound", "robust_adaptive_pid_known", "adaptive_pd_known"),
         ("unknown bound", "robust_adaptive_pid_unknown", "adaptive_pd_unknown"))


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    directory = tmp_path_factory.mktemp("paper_comparison")
    return {law: write_synthetic_bag(directory, name=law, law=law, scale=scale) for law, scale in SCALES.items()}


def table_after(text, title):
    """The rows (lists of cells; cells are separated by 2+ spaces) of the table under ``title``."""
    lines = text[text.index(title) + len(title):].strip("\n").splitlines()
    rows = []
    for line in lines:
        if not line.strip():
            break
        rows.append(re.split(r"\s{2,}", line.strip()))
    return rows


def readme_table():
    block = README.read_text().split("```")
    text = next(part for part in block if TITLE in part)
    return table_after(text, TITLE)


def test_paper_table_has_the_readme_layout_and_the_ratio_of_the_scales(bags, tmp_path):
    report = write_report(bags, tmp_path, plots=False)
    header, rule, *rows = table_after(report.table, TITLE)
    expected_header = ["metric", "joint"]
    for title, _, _ in PAIRS:
        expected_header += [f"PID ({title})", f"PD ({title})", "PID/PD"]
    assert header == expected_header
    assert all(set(cell) == {"-"} for cell in rule) and len(rule) == len(header)
    # rows: metric × joint, in METRIC_NAMES order, labelled "name [unit]"
    labels = [[f"{METRIC_LABELS[name][0]} [{METRIC_LABELS[name][1]}]", joint]
              for name in METRIC_NAMES for joint in JOINTS]
    assert [row[:2] for row in rows] == labels
    for row, (name, j) in zip(rows, [(name, j) for name in METRIC_NAMES for j in range(len(JOINTS))], strict=True):
        cells = list(map(float, row[2:]))
        for pair_index, (_, pid, pd) in enumerate(PAIRS):
            pid_value, pd_value, ratio = cells[3 * pair_index:3 * pair_index + 3]
            closed = closed_form_metrics()[name][j]
            assert pid_value == pytest.approx(SCALES[pid] * closed, rel=5e-4), (name, pid)   # 4 digits shown
            assert pd_value == pytest.approx(SCALES[pd] * closed, rel=5e-4), (name, pd)
            assert ratio == pytest.approx(SCALES[pid] / SCALES[pd], rel=5e-4), (name, pid)
    saved = json.loads(report.json_path.read_text())["paper_comparison"]
    for title, pid, pd in PAIRS:
        assert (saved[title]["pid"], saved[title]["pd"]) == (pid, pd)
        for name in METRIC_NAMES:
            np.testing.assert_allclose(saved[title]["metrics"][name]["ratio"], SCALES[pid] / SCALES[pd], rtol=1e-9)
    assert "```\n" + report.table in report.markdown_path.read_text()


def test_readme_table_has_the_layout_the_report_prints():
    """The table in README.md was printed by ``make demo``: same columns, same row labels, and each
    PID/PD cell is the ratio of its row's PID and PD cells (to the 4 digits shown)."""
    header, _, *rows = readme_table()
    assert header[:2] == ["metric", "joint"] and header[2:5] == ["PID (known bound)", "PD (known bound)", "PID/PD"]
    assert header[5:] == ["PID (unknown bound)", "PD (unknown bound)", "PID/PD"]
    assert [row[:2] for row in rows] == [[f"{METRIC_LABELS[name][0]} [{METRIC_LABELS[name][1]}]", joint]
                                         for name in METRIC_NAMES for joint in JOINTS]
    for row in rows:
        values = list(map(float, row[2:]))
        for pid, pd, ratio in (values[0:3], values[3:6]):
            assert ratio == pytest.approx(pid / pd, rel=2e-3), row


def test_paper_table_is_left_out_without_both_laws_of_a_pair(bags, tmp_path):
    only_known = {law: bags[law] for law in ("robust_adaptive_pid_known", "adaptive_pd_known", "adaptive_pd_unknown")}
    report = write_report(only_known, tmp_path, plots=False)
    header = table_after(report.table, TITLE)[0]
    assert header == ["metric", "joint", "PID (known bound)", "PD (known bound)", "PID/PD"]
    assert list(report.paper_comparison) == ["known bound"]
    report = write_report({"adaptive_pd_known": bags["adaptive_pd_known"]}, tmp_path / "one", plots=False)
    assert TITLE not in report.table and report.paper_comparison == {}


def _summary(bags, law):
    return summarize_run(load_run(bags[law]))


@pytest.mark.parametrize(("baseline", "other", "word", "torque"), [
    ("adaptive_pd_known", "robust_adaptive_pid_known", "better", "less"),      # scale 0.5 against 2: ×0.25
    ("robust_adaptive_pid_known", "adaptive_pd_known", "worse", "more"),       # ×4
    ("adaptive_pd_unknown", "robust_adaptive_pid_unknown", "worse", "more"),   # ×2
])
def test_verdict_says_better_or_worse_with_the_ratios_of_the_scales(bags, baseline, other, word, torque):
    ratio = SCALES[other] / SCALES[baseline]
    headline, *per_metric = verdict_lines(compare([_summary(bags, baseline), _summary(bags, other)]))
    assert headline == (f"{other} vs {baseline}: tracks {word} than {baseline} after the transient (RMS e: {word}, "
                        f"max |e|: {word}), with {torque} RMS torque (per joint; ratios within ×0.952–×1.05 count "
                        "as about equal)")
    assert per_metric == [f"    {METRIC_LABELS[name][0]}: {word} on joint1 ×{ratio:.3g}, joint2 ×{ratio:.3g}"
                          for name in ("rms_error_after_transient", "max_error_after_transient", "rms_torque",
                                       "torque_variation_per_s")]


def test_analyze_prints_the_verdict_of_each_run_against_the_first(bags, capsys):
    laws = ("adaptive_pd_known", "robust_adaptive_pid_known", "robust_adaptive_pid_unknown")
    paths = [str(bags[law]) for law in laws]
    assert analyze(paths) == 0
    out = capsys.readouterr().out
    verdicts = [line for line in out.splitlines() if " vs adaptive_pd_known: " in line]
    assert len(verdicts) == 2
    assert verdicts[0].startswith("robust_adaptive_pid_known vs adaptive_pd_known: tracks better than "
                                  "adaptive_pd_known after the transient (RMS e: better, max |e|: better), "
                                  "with less RMS torque")
    assert verdicts[1].startswith("robust_adaptive_pid_unknown vs adaptive_pd_known: tracks worse than "
                                  "adaptive_pd_known after the transient (RMS e: worse, max |e|: worse), "
                                  "with more RMS torque")


def test_no_samples_after_the_transient_is_not_comparable(bags):
    summaries = [summarize_run(load_run(bags[law]), transient_s=5.0) for law in ("adaptive_pd_known",
                                                                                  "robust_adaptive_pid_known")]
    line, = verdict_lines(compare(summaries))
    assert line == ("robust_adaptive_pid_known vs adaptive_pd_known: tracking not comparable "
                    "(no samples after the transient)")
    assert math.isnan(compare(summaries).mean_ratio("rms_error_after_transient", 1))
