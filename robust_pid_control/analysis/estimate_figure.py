"""The parameter-estimate figure of an adaptive run (from ``RunSignals`` only).

Up to ``PANELS_UP_TO`` entries (the paper's arm: p1..p3) each p̂i gets its panel with the true pi
dashed. A longer P̂ — a URDF robot's 10 barycentric parameters per link, 60 on the UR5 and 70 on
the Panda, or its base parameters — would be that many stacked panels; it is drawn in two:
the relative error ‖p̂_link − p_link‖ / ‖p_link‖ of each link's group (and of all of P̂) over time,
and every entry's final value against the truth, grouped by link.
"""

import numpy as np
from matplotlib.figure import Figure

from robust_pid_control.analysis.consistency import parameter_groups
from robust_pid_control.analysis.plotting import FIGURE_WIDTH, figure_legend, grid, plot

PANELS_UP_TO = 6
UNITS = "kg, kg·m, kg·m²"


def estimate_figure(run):
    """p̂ over time against the true P (None for laws without estimates)."""
    labels = run.estimate_labels()
    if not labels:
        return None
    if len(labels) <= PANELS_UP_TO:
        return _panels(run, labels)
    return _grouped(run, labels)


def _true(run, size):
    true = run.parameter_true
    return None if true is None or len(true) != size else np.asarray(true, dtype=float)


def _panels(run, labels):
    figure, axes = grid(len(labels), 1, f"{run.law}: parameter estimates", height_per_row=2.2)
    true = _true(run, len(labels))
    for i, label in enumerate(labels):
        ax = axes[i, 0]
        plot(ax, run.internals_t, run.internals[label], label="estimate p̂i")
        if true is not None:
            ax.axhline(true[i], linestyle="--", color="k", label="true pi")
        ax.set(title=f"p{i + 1}", ylabel=f"p̂{i + 1} [kg·m²]")
    figure_legend(figure)
    return figure


def _group_norm(run, labels, rows, true):
    """(M,) ‖p̂_rows − p_rows‖ / ‖p_rows‖ over time, or ‖p̂_rows‖ when P is unknown (or zero there)."""
    squares = np.zeros(run.internals_t.size)
    for i in range(rows.start, rows.stop):
        squares += (run.internals[labels[i]] - (true[i] if true is not None else 0.0)) ** 2
    scale = np.linalg.norm(true[rows]) if true is not None else 0.0
    return np.sqrt(squares) / scale if scale > 0 else np.sqrt(squares)


def _grouped(run, labels):
    m = len(labels)
    true = _true(run, m)
    groups = parameter_groups(run, m)
    figure = Figure(figsize=(FIGURE_WIDTH, 8.0), layout="constrained")
    over_time, final = figure.subplots(2, 1)
    figure.suptitle(f"{run.law}: parameter estimates ({m} entries)")
    known = true is not None
    for name, rows in groups:
        plot(over_time, run.internals_t, _group_norm(run, labels, rows, true), label=name, linewidth=1.2)
    if len(groups) > 1:
        plot(over_time, run.internals_t, _group_norm(run, labels, slice(0, m), true), "k", linewidth=2.2,
             label="all of P̂")
    over_time.set(title="relative estimation error per link ‖p̂ − p‖ / ‖p‖" if known else
                  "estimate norm per link ‖p̂‖ (true P unknown)",
                  ylabel="relative error [–]" if known else f"‖p̂‖ [{UNITS}]")
    over_time.set(xlabel="time t [s]", ylim=(0, None))
    over_time.grid(True, alpha=0.3)
    _final_values(final, run, labels, groups, true)
    figure_legend(figure)
    return figure


def _final_values(ax, run, labels, groups, true):
    index = np.arange(1, len(labels) + 1)
    last = np.array([_last_finite(run.internals[label]) for label in labels])
    ax.plot(index, last, "o", markersize=3.5, label="final estimate p̂i")
    if true is not None:
        ax.plot(index, true, "x", color="k", markersize=5, label="true pi")
    for _, rows in groups[1:]:
        ax.axvline(rows.start + 0.5, color="0.6", linewidth=0.8)
    values = np.abs(np.concatenate([last[np.isfinite(last)], true if true is not None else []]))
    # linear within 10⁻³ of the largest entry: smaller ones (and exact zeros) sit near the axis
    ax.set_yscale("symlog", linthresh=float(1e-3 * values.max()) if values.size and values.max() > 0 else 1e-6)
    if len(groups) > 1:
        ax.set_xticks([(rows.start + rows.stop + 1) / 2 for _, rows in groups],
                      [name.split(" (")[0] for name, _ in groups])
    per_link = ", 10 per link (m, m·c, inertia)" if len(groups) > 1 else ""
    ax.set(title=f"final values: entries p1 … p{len(labels)}{per_link}", xlabel="entry i",
           ylabel=f"p̂i [{UNITS}], symlog")
    ax.grid(True, alpha=0.3)


def _last_finite(values):
    finite = values[np.isfinite(values)]
    return finite[-1] if finite.size else np.nan



def consistency_figure(run):
    """Is P̂ a real body? Each link's smallest pseudo-inertia eigenvalue over time (above 0: a
    body) and, with P known, the affine-invariant distance of P̂ to P (defined while P̂ is one)."""
    series = run.consistency
    if series is None:
        return None
    panels = 2 if series.distance is not None else 1
    figure, axes = grid(panels, 1, f"{run.law}: physical consistency of P̂", height_per_row=3.2)
    ax = axes[0, 0]
    for link, name in enumerate(series.links):
        plot(ax, series.t, series.smallest[:, link], label=name, linewidth=1.2)
    ax.axhline(0.0, color="k", linewidth=1.0)
    scale = float(np.max(np.abs(series.smallest))) if series.smallest.size else 1.0
    ax.set_yscale("symlog", linthresh=max(1e-3 * scale, 1e-9))
    ax.set(title=f"smallest eigenvalue of each link's pseudo-inertia Ĵ (a real body above 0; "
                 f"{100 * np.mean(series.consistent):.3g} % of samples)", ylabel="λ_min(Ĵ) [SI, symlog]")
    if series.distance is not None:
        ax = axes[1, 0]
        defined = np.isfinite(series.distance)
        if np.any(defined):
            plot(ax, series.t, np.where(defined, series.distance, np.nan), "k", label="affine-invariant distance")
            ax.set_ylim(0, None)
        else:
            ax.text(0.5, 0.5, "P̂ is never a real body: no distance defined", transform=ax.transAxes,
                    ha="center", va="center")
        ax.set(title="distance of P̂ to the true P, √Σ‖log(J^-½ Ĵ J^-½)‖²", ylabel="distance [–]")
    figure_legend(figure)
    return figure
