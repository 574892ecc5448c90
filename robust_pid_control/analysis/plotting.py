"""Drawing primitives the figures share: the min/max envelope of long signals, a grid of panels
with time on x, and a figure legend below the panels (never over a curve)."""

import numpy as np
from matplotlib.figure import Figure

MAX_POINTS = 4000  # envelope bins per line (two points each)
FIGURE_WIDTH = 10.0


def envelope(t, y, max_points=MAX_POINTS):
    """(t, y) reduced to the min and max of ``max_points`` equal bins (unchanged when short)."""
    t, y = np.asarray(t), np.asarray(y)
    if t.size <= 2 * max_points:
        return t, y
    bins = t.size // max_points
    count = bins * max_points
    shaped = y[:count].reshape(max_points, bins)
    times = t[:count].reshape(max_points, bins)
    low, high = np.nanargmin(shaped, axis=1), np.nanargmax(shaped, axis=1)
    first, second = np.minimum(low, high), np.maximum(low, high)
    rows = np.arange(max_points)
    t_out = np.stack([times[rows, first], times[rows, second]], 1).ravel()
    y_out = np.stack([shaped[rows, first], shaped[rows, second]], 1).ravel()
    return np.append(t_out, t[count:]), np.append(y_out, y[count:])


def plot(axes, t, y, *args, **kwargs):
    finite = np.isfinite(y)
    axes.plot(*envelope(t[finite], y[finite]), *args, **kwargs)


def grid(rows, columns, title, height_per_row=2.6):
    figure = Figure(figsize=(FIGURE_WIDTH, height_per_row * rows + 0.9), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False, sharex=True)
    figure.suptitle(title)
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    return figure, axes


def figure_legend(figure):
    """One legend for the whole figure, below the panels (never over a curve): every label of
    its panels once, in order of appearance."""
    entries = {}
    for ax in figure.axes:
        lines, names = ax.get_legend_handles_labels()
        for line, label in zip(lines, names, strict=True):
            entries.setdefault(label, line)
    # as many columns as the longest entry lets fit across the figure (≈ 7 px a character at 10 pt)
    widest = 50 + 7 * max((len(label) for label in entries), default=0)
    columns = int(figure.get_figwidth() * figure.dpi // widest)
    figure.legend(list(entries.values()), list(entries), loc="outside lower center",
                  ncols=max(1, min(len(entries), 4, columns)))


