"""Several runs side by side: each metric's ratio to the first run (the baseline).

``compare(summaries)`` returns a ``Comparison`` (data only); ``format_comparison`` in
``analysis.tables`` renders the full table and ``verdict_lines`` answers the usual question per
run — "does it track better than the baseline, and at what torque cost" — joint by joint: a run
that is better on one joint and worse on another tracks "better on some joints and worse on
others", and a ratio within ``TOLERANCE`` (±5 %) of 1 is "about equal", not better or worse.

Runs of unequal length are compared over their common window (``comparable_summaries``): the
metrics that grow with time (IAE, the time after the transient) would otherwise make the longer
run look worse by its length alone. The caller prints the returned note, so it is never silent.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robust_pid_control.analysis.run import summarize_run, truncated
from robust_pid_control.analysis.tables import METRIC_LABELS
from robust_pid_control.core.metrics import METRIC_NAMES

VERDICT_METRICS = ("rms_error_after_transient", "max_error_after_transient", "rms_torque",
                   "torque_variation_per_s")
TRACKING_METRICS = VERDICT_METRICS[:2]  # what "tracks better" is judged on, joint by joint
TOLERANCE = 0.05  # a ratio within ×1/1.05 … ×1.05 of the baseline is "about equal"


def run_labels(summaries):
    """A unique column label per summary: the law, plus the bag name when laws repeat."""
    laws = [s["law"] for s in summaries]
    labels = []
    for index, summary in enumerate(summaries):
        label = summary["law"]
        if laws.count(label) > 1:
            label = f"{label} [{Path(summary.get('bag', str(index))).name or index}]"
        labels.append(label)
    return labels


def _ratio(value, reference):
    if value is None or reference is None or reference == 0 or math.isnan(reference) or math.isnan(value):
        return math.nan
    return value / reference


@dataclass
class Comparison:
    """Summaries (baseline first), their labels and {metric: [per run [per joint ratio]]}."""

    summaries: list
    labels: list
    ratios: dict

    def mean_ratio(self, metric, run_index):
        """Mean over joints of a run's ratio to the baseline for ``metric`` (NaN if undefined)."""
        values = [r for r in self.ratios[metric][run_index] if not math.isnan(r)]
        return sum(values) / len(values) if values else math.nan


def compare(summaries):
    """``Comparison`` of summaries (``simulate --json`` / ``analyze --json`` objects); the first is the
    baseline. Joints are matched by name; a joint a run lacks gets NaN."""
    if len(summaries) < 2:
        raise ValueError("a comparison needs at least two runs")
    base = summaries[0]
    ratios = {}
    for name in METRIC_NAMES:
        per_run = []
        for other in summaries:
            row = []
            for j, joint in enumerate(base["joints"]):
                k = other["joints"].index(joint) if joint in other["joints"] else None
                row.append(math.nan if k is None else _ratio(other["metrics"][name][k], base["metrics"][name][j]))
            per_run.append(row)
        ratios[name] = per_run
    return Comparison(list(summaries), run_labels(summaries), ratios)


def comparable_summaries(runs, transient_s):
    """(summaries, note) of ``RunSignals`` for a comparison: over the whole runs when they are
    equally long (within one sample period), else each over the common window t <= the shortest
    run's last sample, with ``note`` saying so (None when nothing was cut)."""
    ends = [int(run.t_ns[-1]) for run in runs]
    period = max(float(np.median(np.diff(run.t_ns))) if run.t_ns.size > 1 else 0.0 for run in runs)
    end = min(ends)
    if max(ends) - end <= period:
        return [summarize_run(run, transient_s) for run in runs], None
    lengths = ", ".join(f"{value * 1e-9:.4g} s" for value in ends)
    note = (f"the runs differ in length (last samples at {lengths}): compared over their common window "
            f"t <= {end * 1e-9:.4g} s")
    return [summarize_run(truncated(run, end), transient_s) for run in runs], note


def judge(ratio, tolerance=TOLERANCE):
    """"better" (ratio < 1/(1 + tolerance)), "worse" (> 1 + tolerance), "about equal" between, "n/a" for NaN."""
    if math.isnan(ratio):
        return "n/a"
    return "better" if ratio < 1 / (1 + tolerance) else "worse" if ratio > 1 + tolerance else "about equal"


def overall(verdicts):
    """One word for several per-joint verdicts: the common one, "mixed" when some are better and
    some worse (an "about equal" joint agrees with either), "n/a" when none is defined."""
    defined = set(verdicts) - {"n/a"}
    if not defined:
        return "n/a"
    if defined == {"about equal"}:
        return "about equal"
    return "mixed" if {"better", "worse"} <= defined else (defined - {"about equal"}).pop()


def _per_joint(comparison, metric, index):
    """"better on joint1 ×0.236, worse on joint2 ×1.4" (joints grouped by verdict)."""
    joints = comparison.summaries[0]["joints"]
    groups = {}
    for joint, ratio in zip(joints, comparison.ratios[metric][index], strict=True):
        groups.setdefault(judge(ratio), []).append(f"{joint} ×{ratio:.3g}")
    return "; ".join(f"{word} on {', '.join(items)}" for word, items in groups.items())


TRACKING_WORDS = {"better": "tracks better than", "worse": "tracks worse than",
                  "about equal": "tracks about as well as",
                  "mixed": "tracks better on some joints and worse on others than"}

TORQUE_WORDS = {"better": "less", "worse": "more", "about equal": "about the same", "mixed": "mixed"}


def verdict_lines(comparison):
    """Per non-baseline run: a headline (tracking after the transient, judged per joint on the RMS
    and the max error, with a tolerance of ±``TOLERANCE``), then one indented line per metric of
    ``VERDICT_METRICS`` with each joint's verdict and ratio to the baseline."""
    base = comparison.labels[0]
    lines = []
    for index, label in enumerate(comparison.labels[1:], start=1):
        words = {metric: overall([judge(r) for r in comparison.ratios[metric][index]]) for metric in VERDICT_METRICS}
        tracking = overall([judge(r) for metric in TRACKING_METRICS for r in comparison.ratios[metric][index]])
        if tracking == "n/a":
            lines.append(f"{label} vs {base}: tracking not comparable (no samples after the transient)")
            continue
        detail = ", ".join(f"{METRIC_LABELS[metric][0].removesuffix(' after transient')}: {words[metric]}"
                           for metric in TRACKING_METRICS)
        lines.append(f"{label} vs {base}: {TRACKING_WORDS[tracking]} {base} after the transient ({detail}), with "
                     f"{TORQUE_WORDS.get(words['rms_torque'], 'n/a')} RMS torque (per joint; ratios within "
                     f"×{1 / (1 + TOLERANCE):.3g}–×{1 + TOLERANCE:.3g} count as about equal)")
        lines += [f"    {METRIC_LABELS[name][0]}: {_per_joint(comparison, name, index)}" for name in VERDICT_METRICS]
    return lines
