"""Several runs side by side: each metric's ratio to the first run (the baseline).

``compare(summaries)`` returns a ``Comparison`` (data only); ``format_comparison`` in
``analysis.tables`` renders the full table and ``verdict_lines`` answers the usual question in
one line per run — "does it track better than the baseline, and at what torque cost".
"""

import math
from dataclasses import dataclass
from pathlib import Path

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
