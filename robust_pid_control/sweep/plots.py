"""Figures of a ``SweepReport`` (plotting only; report.py computes): for each factor, the headline
metrics against the factor's levels, one line per law (median) with its IQR as a band, and the
PID/PD ratio with its 95 % bootstrap CI."""

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from robust_pid_control.sweep.report import HEADLINE


def _series(levels, key, name, metric, fields):
    return [np.array([getattr(level, key)[name][metric][f] for level in levels], dtype=float) for f in fields]


def factor_figure(report, factor):
    """A Figure: one column per headline metric and joint, laws (top row) and ratios (bottom row)."""
    levels = [level for level in report.levels if level.factor == factor]
    metrics = [m for m in report.metrics if m.split("/")[0] in HEADLINE]
    rows = 2 if report.pairs else 1
    figure = Figure(figsize=(3.2 * len(metrics), 3.0 * rows), layout="constrained")
    axes = figure.subplots(rows, len(metrics), squeeze=False)
    numeric = all(isinstance(level.value, (int, float)) for level in levels)
    x = np.array([level.value for level in levels], dtype=float) if numeric else np.arange(len(levels))
    for column, metric in enumerate(metrics):
        ax = axes[0, column]
        for law in report.laws:
            median, low, high = _series(levels, "laws", law, metric, ("median", "q25", "q75"))
            (line,) = ax.plot(x, median, marker="o", label=law)
            ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2)
        ax.set_title(metric, fontsize=9)
        ax.set_yscale("log")
        for pair in report.pairs:
            ax_ratio = axes[1, column]
            median, low, high = _series(levels, "ratios", pair, metric, ("median", "low", "high"))
            (line,) = ax_ratio.plot(x, median, marker="o", label=pair)
            ax_ratio.fill_between(x, low, high, color=line.get_color(), alpha=0.2)
            ax_ratio.axhline(1.0, color="0.5", linewidth=0.8)
            ax_ratio.set_ylabel("PID / PD (median, 95 % CI)", fontsize=8)
            ax_ratio.set_xlabel(factor)
        if not numeric:
            for ax_any in axes[:, column]:
                ax_any.set_xticks(x, [str(level.value) for level in levels])
    axes[0, 0].legend(fontsize=7)
    if report.pairs:
        axes[1, 0].legend(fontsize=7)
    axes[0, 0].set_ylabel("median, IQR band", fontsize=8)
    return figure


def plot_report(report, directory):
    """figures/<factor>.png for every factor; the paths written."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for factor in report.factors:
        path = directory / f"{factor.replace('.', '_')}.png"
        factor_figure(report, factor).savefig(path, dpi=90)
        written.append(path)
    return written
