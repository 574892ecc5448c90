"""Several runs side by side: each metric's ratio to the first run (the baseline).

``compare(summaries)`` returns a ``Comparison`` (data only); ``format_comparison`` in
``analysis.tables`` renders the full table and ``verdict_lines`` answers the usual question in
one line per run — "does it track better than the baseline, and at what torque cost".

Runs of unequal length are compared over their common window (``comparable_summaries``): the
metrics that grow with time (IAE, the time after the transient) would otherwise make the longer
run look worse by its length alone. The caller prints the returned note, so it is never silent.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robust_pid_control.analysis.run import summarize_run, truncated
from robust_pid_control.core.metrics import METRIC_NAMES

VERDICT_METRICS = ("rms_error_after_transient", "max_error_after_transient", "rms_torque",
                   "torque_variation_per_s")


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


def verdict_lines(comparison):
    """One line per non-baseline run: mean ratios of error and torque metrics to the baseline."""
    base = comparison.labels[0]
    lines = []
    for index, label in enumerate(comparison.labels[1:], start=1):
        parts = [f"{name.replace('_', ' ')} ×{comparison.mean_ratio(name, index):.3g}" for name in VERDICT_METRICS]
        error = comparison.mean_ratio("rms_error_after_transient", index)
        torque = comparison.mean_ratio("rms_torque", index)
        if math.isnan(error):
            judgement = "tracking not comparable (no samples after the transient)"
        else:
            judgement = (f"tracks {'better' if error < 1 else 'worse' if error > 1 else 'as well'} than {base} "
                         f"after the transient at {torque:.3g}× its RMS torque")
        lines.append(f"{label} vs {base}: {judgement} ({', '.join(parts)})")
    return lines
