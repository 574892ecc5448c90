"""Figures of recorded runs, like the paper's Figures 5–10, from ``RunSignals`` only (no bag I/O).

``run_figures(run)`` -> {name: Figure}: ``tracking`` (q and q_d, q̇ and q̇_d per link),
``errors`` (e per link), ``torques`` (τ per link), for adaptive laws ``estimates`` (p̂_i with the
true p_i dashed), for unknown-bound laws ``bound`` (b̂ and ε), and ``lyapunov`` when published.
``comparison_figures(runs)`` -> overlays of the errors and torques of several runs.
``write_figures(runs, prefixes, directory)`` writes all of them as PNG files.
Long signals are drawn through a min/max envelope per pixel column, so chattering stays visible.
"""

from pathlib import Path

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


def _plot(axes, t, y, *args, **kwargs):
    finite = np.isfinite(y)
    axes.plot(*envelope(t[finite], y[finite]), *args, **kwargs)


def _grid(rows, columns, title, height_per_row=2.6):
    figure = Figure(figsize=(FIGURE_WIDTH, height_per_row * rows + 0.6), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False, sharex=True)
    figure.suptitle(title)
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    return figure, axes


def _label(run):
    """The law, and the bag's name when that is not just the law's (several runs of one law)."""
    name = Path(run.bag).name.removesuffix(".mcap")
    return run.law if name in (run.law, f"{run.law}_0") else f"{run.law} ({name})"


def tracking_figure(run):
    """Position and velocity tracking per link (cf. the paper's Figures 5, 7, 9)."""
    n = len(run.joint_names)
    figure, axes = _grid(2, n, f"{run.law}: position and velocity tracking")
    t = run.t
    for j, joint in enumerate(run.joint_names):
        _plot(axes[0, j], t, run.q[:, j], label=f"q ({joint})")
        _plot(axes[0, j], t, run.q_d[:, j], "--", label="q_d")
        axes[0, j].set(title=f"link {j + 1} ({joint}) position", ylabel="angle [rad]")
        _plot(axes[1, j], t, run.qd[:, j], label=f"q̇ ({joint})")
        _plot(axes[1, j], t, run.qd_d[:, j], "--", label="q̇_d")
        axes[1, j].set(title=f"link {j + 1} ({joint}) velocity", ylabel="angular velocity [rad/s]")
        for ax in axes[:, j]:
            ax.legend(loc="upper right")
    return figure


def _per_link(run, values, title, ylabel, name):
    n = len(run.joint_names)
    figure, axes = _grid(n, 1, f"{run.law}: {title}")
    for j, joint in enumerate(run.joint_names):
        _plot(axes[j, 0], run.t, values[:, j], label=f"{name} ({joint})")
        axes[j, 0].set(title=f"link {j + 1} ({joint})", ylabel=ylabel)
        axes[j, 0].legend(loc="upper right")
    return figure


def error_figure(run):
    """Tracking error e = q − q_d per link (cf. Figures 6, 8, 10)."""
    return _per_link(run, run.error, "tracking errors", "error e [rad]", "e")


def torque_figure(run):
    """Applied torque per link."""
    return _per_link(run, run.tau, "control torques", "torque τ [N·m]", "τ")


def estimate_figure(run):
    """p̂_i over time with the true p_i dashed (None for laws without estimates)."""
    labels = run.estimate_labels()
    if not labels:
        return None
    figure, axes = _grid(len(labels), 1, f"{run.law}: parameter estimates", height_per_row=2.2)
    for i, label in enumerate(labels):
        ax = axes[i, 0]
        _plot(ax, run.internals_t, run.internals[label], label=f"p̂{i + 1}")
        if run.parameter_true is not None and i < len(run.parameter_true):
            ax.axhline(run.parameter_true[i], linestyle="--", color="k", label=f"true p{i + 1}")
        ax.set(title=f"p{i + 1}", ylabel=f"p̂{i + 1} [kg·m²]")
        ax.legend(loc="upper right")
    return figure


def bound_figure(run):
    """b̂ and ε of the unknown-bound laws (eqs. 33, 34); None for the other laws."""
    if not run.unknown_bound:
        return None
    figure, axes = _grid(2, 1, f"{run.law}: bound estimate b̂ and ε", height_per_row=2.2)
    _plot(axes[0, 0], run.internals_t, run.internals["b_hat"], label="b̂")
    axes[0, 0].set(title="bound estimate (33)", ylabel="b̂ [N·m]")
    if "epsilon" in run.internals:
        _plot(axes[1, 0], run.internals_t, run.internals["epsilon"], label="ε")
    axes[1, 0].set(title="ε (34)", ylabel="ε [–]")
    for ax in axes[:, 0]:
        ax.legend(loc="upper right")
    return figure


def lyapunov_figure(run):
    """The Lyapunov value (12)/(35) when the controller published it."""
    if "lyapunov" not in run.internals:
        return None
    figure, axes = _grid(1, 1, f"{run.law}: Lyapunov function", height_per_row=3.0)
    _plot(axes[0, 0], run.internals_t, run.internals["lyapunov"], label="V")
    axes[0, 0].set(title="Lyapunov value V (nominal model)", ylabel="V [J]")
    axes[0, 0].set_yscale("symlog", linthresh=1e-6)
    axes[0, 0].legend(loc="upper right")
    return figure


def timing_figure(run):
    """Real-time runs: the age of the applied command per step (exact; 0 = the lockstep step) and
    the state→command latency as the recorder received them, with the control period."""
    if run.timing is None:
        return None
    series, period_us = run.timing["series"], run.parameters["arm_sim"]["control_period"] * 1e6
    figure = Figure(figsize=(FIGURE_WIDTH, 7.5), layout="constrained")
    ages, over_time, histogram = figure.subplots(3, 1)
    figure.suptitle(f"{run.law}: real-time timing")
    ages.plot(series["step_t_s"], series["command_age"], ".", markersize=1.5)
    ages.set(xlabel="time t [s]", ylabel="command age [periods]",
             title="age of the applied command (−1: none, zero torque)")
    t, latency = series["t_s"], series["latency_us"]
    answered = np.isfinite(latency) & (latency > 0)
    over_time.plot(t[answered], latency[answered], ".", markersize=1.5, alpha=0.6)
    over_time.axhline(period_us, color="tab:red", linewidth=1, label=f"control period {period_us:g} µs")
    over_time.set(xlabel="time t [s]", ylabel="latency [µs]", yscale="log",
                  title="state→command latency as received by the recorder")
    over_time.legend(loc="upper right")
    histogram.hist(latency[answered], bins=100, log=True)
    histogram.axvline(period_us, color="tab:red", linewidth=1)
    histogram.set(xlabel="latency [µs]", ylabel="states")
    for ax in (ages, over_time, histogram):
        ax.grid(True, alpha=0.3)
    return figure


def run_figures(run):
    """{name: Figure} of one run (the figures that apply to its law)."""
    figures = {"tracking": tracking_figure(run), "errors": error_figure(run), "torques": torque_figure(run),
               "estimates": estimate_figure(run), "bound": bound_figure(run), "lyapunov": lyapunov_figure(run),
               "timing": timing_figure(run)}
    return {name: figure for name, figure in figures.items() if figure is not None}


ZOOM_AFTER_S = 1.0  # the right column starts after the initial transient, where the laws differ


def _overlay(runs, attribute, title, ylabel, name):
    """Per link: the whole run (left) and, zoomed, the run after ``ZOOM_AFTER_S`` (right)."""
    joints = runs[0].joint_names
    figure = Figure(figsize=(FIGURE_WIDTH * 1.3, 2.8 * len(joints) + 1.2), layout="constrained")
    axes = figure.subplots(len(joints), 2, squeeze=False)
    figure.suptitle(f"{title} of {len(runs)} runs")
    for j, joint in enumerate(joints):
        for column, start in enumerate((None, ZOOM_AFTER_S)):
            ax = axes[j, column]
            for run in runs:
                if joint not in run.joint_names:
                    continue
                t, values = run.t, getattr(run, attribute)[:, run.joint_names.index(joint)]
                keep = slice(None) if start is None else t >= t[0] + start
                _plot(ax, t[keep], values[keep], label=_label(run) if (j, column) == (0, 0) else None, alpha=0.8)
            span = "whole run" if start is None else f"after {start:g} s"
            ax.set(title=f"link {j + 1} ({joint}) {name}, {span}", ylabel=ylabel)
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    figure.legend(loc="outside lower center", ncols=min(len(runs), 3))
    return figure


def comparison_figures(runs):
    """{name: Figure} overlaying several runs: tracking errors and torques per link."""
    return {"errors": _overlay(runs, "error", "tracking errors", "error e [rad]", "error"),
            "torques": _overlay(runs, "tau", "control torques", "torque τ [N·m]", "torque")}


def save_figures(figures, directory, prefix):
    """Write each figure as ``<directory>/<prefix>_<name>.png``; returns the paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, figure in figures.items():
        path = directory / f"{prefix}_{name}.png"
        figure.savefig(path, dpi=100)
        paths.append(path)
    return paths


def write_figures(runs, prefixes, directory):
    """Every run's figures as ``<prefix>_<name>.png`` and, for several runs, the
    ``comparison_<name>.png`` overlays, under ``directory``; returns the paths."""
    paths = []
    for run, prefix in zip(runs, prefixes, strict=True):
        paths += save_figures(run_figures(run), directory, prefix)
    if len(runs) > 1:
        paths += save_figures(comparison_figures(runs), directory, "comparison")
    return paths
