"""Figures of a ``SweepReport`` (plotting only; report.py computes). For each factor:
``<factor>.png``, each headline metric (rows) of each joint (columns) against the factor's
levels, one line per law (median) with its IQR as a band; and, for each paper pair,
``<factor>_ratio.png``, the PID/PD ratio per case (median, bootstrap 95 % CI as a band; 1 = equal).
Titles and axes name the metric, its unit and the factor's; the legend sits below the panels."""

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from robust_pid_control.analysis.plotting import figure_legend
from robust_pid_control.sweep.report import BINS, CONFIDENCE, HEADLINE, factor_label, metric_parts

PANEL_WIDTH, PANEL_HEIGHT = 4.6, 2.3  # inches per panel; 2 joints: 960 × ~1000 px at DPI
DPI = 100


def _series(levels, key, name, metric, fields):
    return [np.array([getattr(level, key)[name][metric][f] for level in levels], dtype=float) for f in fields]


def _grid(report, factor, title):
    """(figure, {metric: axes}, x, levels): headline metrics as rows, joints as columns."""
    levels = [level for level in report.levels if level.factor == factor]
    metrics = [m for m in report.metrics if m.split("/")[0] in HEADLINE]
    joints = list(dict.fromkeys(metric_parts(m)[2] for m in metrics))
    names = list(dict.fromkeys(m.split("/")[0] for m in metrics))
    figure = Figure(figsize=(PANEL_WIDTH * len(joints), PANEL_HEIGHT * len(names) + 1.2), layout="constrained")
    axes = figure.subplots(len(names), len(joints), squeeze=False, sharex=True)
    figure.suptitle(title)
    numeric = all(isinstance(level.value, (int, float)) for level in levels)
    x = np.array([level.value for level in levels], dtype=float) if numeric else np.arange(len(levels))
    binned = report.factors.get(factor) == "binned"
    panels = {}
    for row, name in enumerate(names):
        for column, joint in enumerate(joints):
            ax = axes[row, column]
            label, unit, _ = metric_parts(f"{name}/{joint}")
            ax.set_title(f"{label}, {joint}", fontsize=10)
            ax.set_ylabel(f"[{unit}]")
            ax.grid(True, alpha=0.3)
            if not numeric:
                ax.set_xticks(x, [str(level.value) for level in levels])
            panels[f"{name}/{joint}"] = ax
    for ax in axes[-1]:
        ax.set_xlabel(factor_label(factor) + (f" (median of each of {BINS} quantile bins)" if binned else ""))
    return figure, panels, x, levels


def law_figure(report, factor, title=""):
    """Per law: the median of each headline metric per level, its IQR as a band (log axes)."""
    figure, panels, x, levels = _grid(report, factor, f"{title}: metrics against {factor}".lstrip(": ")
                                      + "\nmedian per law; band: 25–75 % of the scenarios")
    for metric, ax in panels.items():
        for law in report.laws:
            median, low, high = _series(levels, "laws", law, metric, ("median", "q25", "q75"))
            (line,) = ax.plot(x, median, marker="o", label=law)
            ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2)
        if np.any(np.isfinite(ax.get_ylim())) and ax.dataLim.y0 > 0:
            ax.set_yscale("log")
    figure_legend(figure)
    return figure


def ratio_figure(report, factor, title=""):
    """Per paper pair: the PID/PD ratio per case of each headline metric, median and CI band."""
    subtitle = f"median; band: bootstrap {CONFIDENCE:.0%} CI; below 1 the PID law is smaller"
    figure, panels, x, levels = _grid(report, factor, f"{title}: PID / PD per case against {factor}".lstrip(": ")
                                      + f"\n{subtitle}")
    for metric, ax in panels.items():
        for pair in report.pairs:
            median, low, high = _series(levels, "ratios", pair, metric, ("median", "low", "high"))
            (line,) = ax.plot(x, median, marker="o", label=pair)
            ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2)
        ax.axhline(1.0, color="0.4", linewidth=0.9, linestyle="--", label="ratio 1 (equal)")
        ax.set_ylabel("PID / PD [–]")
    figure_legend(figure)
    return figure


def plot_report(report, directory, title=""):
    """figures/<factor>.png (and <factor>_ratio.png with a paper pair) for every factor; the paths written."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for factor in report.factors:
        stem = factor.replace(".", "_")
        drawings = [(stem, law_figure)] + ([(f"{stem}_ratio", ratio_figure)] if report.pairs else [])
        for name, draw in drawings:
            path = directory / f"{name}.png"
            draw(report, factor, title).savefig(path, dpi=DPI)
            written.append(path)
    return written
