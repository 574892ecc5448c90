"""Figures of recorded runs, like the paper's Figures 5–10, from ``RunSignals`` only (no bag I/O).

``run_figures(run)`` -> {name: Figure}: ``tracking`` (a row per link: q and q_d, q̇ and q̇_d),
``errors`` (e per link), ``torques`` (τ per link, with arm_sim's effort limit where τ comes near
it), for adaptive laws ``estimates`` (``estimate_figure``), for unknown-bound laws ``bound`` (b̂,
and ε on a log axis), ``lyapunov`` when published, ``timing`` for real-time runs.
``comparison_figures(runs)`` -> overlays of the errors and torques of several runs.
``write_figures(runs, prefixes, directory)`` writes all of them as PNG files.
Long signals are drawn through a min/max envelope per pixel column, so chattering stays visible;
every figure has one legend, below its panels (docs/analysis.md shows what each draws).
"""

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from robust_pid_control.analysis.estimate_figure import consistency_figure, estimate_figure
from robust_pid_control.analysis.plotting import FIGURE_WIDTH, envelope, figure_legend, grid, plot

__all__ = ["comparison_figures", "envelope", "estimate_figure", "run_figures", "write_figures"]


def _label(run):
    """The law, and the bag's name when that is not just the law's (several runs of one law)."""
    name = Path(run.bag).name.removesuffix(".mcap")
    return run.law if name in (run.law, f"{run.law}_0") else f"{run.law} ({name})"


def _link(run, j):
    return f"link {j + 1} ({run.joint_names[j]})"


def tracking_figure(run):
    """Position (left) and velocity (right) tracking, one row per link (cf. the paper's Figures 5, 7, 9)."""
    n = len(run.joint_names)
    figure, axes = grid(n, 2, f"{run.law}: position and velocity tracking", 2.6 if n <= 3 else 1.7)
    t = run.t
    for j in range(n):
        plot(axes[j, 0], t, run.q[:, j], label="actual q, q̇")
        plot(axes[j, 0], t, run.q_d[:, j], "--", label="reference q_d, q̇_d")
        axes[j, 0].set(title=f"{_link(run, j)} position", ylabel="angle [rad]")
        plot(axes[j, 1], t, run.qd[:, j])
        plot(axes[j, 1], t, run.qd_d[:, j], "--")
        axes[j, 1].set(title=f"{_link(run, j)} velocity", ylabel="velocity [rad/s]")
    figure_legend(figure)
    return figure


def _per_link(run, values, title, ylabel, name):
    """One panel per link: one column up to three links, else two (so seven links fit a screen)."""
    n = len(run.joint_names)
    columns = 1 if n <= 3 else 2
    rows = -(-n // columns)
    figure, axes = grid(rows, columns, f"{run.law}: {title}", 2.6 if n <= 3 else 2.2)
    for j in range(n):
        ax = axes.ravel(order="F")[j] if columns > 1 else axes[j, 0]
        plot(ax, run.t, values[:, j], label=name)
        ax.set(title=_link(run, j), ylabel=ylabel)
    for ax in axes.ravel(order="F")[n:]:
        ax.set_visible(False)
    if columns > 1 and n % rows:  # the last panel of the short column carries its time axis
        last = axes.ravel(order="F")[n - 1]
        last.xaxis.set_tick_params(labelbottom=True)
        last.set_xlabel("time t [s]")
    return figure, axes.ravel(order="F")[:n]


def error_figure(run):
    """Tracking error e = q − q_d per link (cf. Figures 6, 8, 10)."""
    figure, _ = _per_link(run, run.error, "tracking errors", "error e [rad]", "tracking error e")
    figure_legend(figure)
    return figure


LIMIT_SHOWN_WITHIN = 1.5  # a limit above 1.5 × max |τ| is named in the title, not drawn (it would squash τ)


def draw_effort_limit(ax, limit, peak):
    """±``limit`` (N·m) as red dashed lines when the torque (``peak`` = max |τ|) comes near it."""
    if limit is None or not np.isfinite(limit):
        return
    if peak >= limit / LIMIT_SHOWN_WITHIN:
        for sign in (1, -1):
            ax.axhline(sign * limit, color="tab:red", linestyle="--", linewidth=1,
                       label="effort limit ±τ_max" if sign > 0 else None)
        low, high = ax.get_ylim()
        ax.set_ylim(min(low, -1.1 * limit), max(high, 1.1 * limit))  # the lines clear of the frame
    else:
        ax.set_title(f"{ax.get_title()} (±{limit:.4g} N·m limit off scale)")


def torque_figure(run):
    """Applied torque per link, with arm_sim's effort limit ±τ_max where the torque comes near it."""
    figure, axes = _per_link(run, run.tau, "control torques", "torque τ [N·m]", "applied torque τ")
    limits = run.effort_limit if run.effort_limit is not None else [None] * len(axes)
    for j, (ax, limit) in enumerate(zip(axes, limits, strict=True)):
        draw_effort_limit(ax, limit, float(np.nanmax(np.abs(run.tau[:, j]))) if run.tau.size else 0.0)
    figure_legend(figure)
    return figure


def bound_figure(run):
    """b̂ and ε of the unknown-bound laws (eqs. 33, 34); None for the other laws. ε decays
    exponentially (34), so it is drawn on a log axis (symmetric log if it changes sign)."""
    if not run.unknown_bound:
        return None
    figure, axes = grid(2, 1, f"{run.law}: bound estimate b̂ and ε", height_per_row=2.2)
    plot(axes[0, 0], run.internals_t, run.internals["b_hat"], label="estimate")
    axes[0, 0].set(title="bound estimate b̂ (33)", ylabel="b̂ [N·m]")
    epsilon = run.internals.get("epsilon")
    if epsilon is not None:
        plot(axes[1, 0], run.internals_t, epsilon)
        finite = epsilon[np.isfinite(epsilon)]
        if finite.size and (finite > 0).all():
            axes[1, 0].set_yscale("log")
        elif finite.size:
            nonzero = np.abs(finite[finite != 0])
            axes[1, 0].set_yscale("symlog", linthresh=float(nonzero.min()) if nonzero.size else 1e-12)
    axes[1, 0].set(title="ε (34), log scale", ylabel="ε [–]")
    figure_legend(figure)
    return figure


def lyapunov_figure(run):
    """The Lyapunov value (12)/(35) when the controller published it."""
    if "lyapunov" not in run.internals:
        return None
    figure, axes = grid(1, 1, f"{run.law}: Lyapunov function", height_per_row=3.0)
    plot(axes[0, 0], run.internals_t, run.internals["lyapunov"], label="Lyapunov value V")
    axes[0, 0].set(title="Lyapunov value V (nominal model)", ylabel="V [J]")
    axes[0, 0].set_yscale("symlog", linthresh=1e-6)
    figure_legend(figure)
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
    figure_legend(figure)
    histogram.hist(latency[answered], bins=100, log=True)
    histogram.axvline(period_us, color="tab:red", linewidth=1)
    histogram.set(xlabel="latency [µs]", ylabel="states")
    for ax in (ages, over_time, histogram):
        ax.grid(True, alpha=0.3)
    return figure


def run_figures(run):
    """{name: Figure} of one run (the figures that apply to its law)."""
    figures = {"tracking": tracking_figure(run), "errors": error_figure(run), "torques": torque_figure(run),
               "estimates": estimate_figure(run), "consistency": consistency_figure(run),
               "bound": bound_figure(run), "lyapunov": lyapunov_figure(run),
               "timing": timing_figure(run)}
    return {name: figure for name, figure in figures.items() if figure is not None}


ZOOM_AFTER_S = 1.0  # the right column starts after the initial transient, where the laws differ


def _shared_limit(runs, joint):
    """The effort limit (N·m) of ``joint`` when every run that has it records the same one, else None."""
    limits = {float(run.effort_limit[run.joint_names.index(joint)]) if run.effort_limit is not None else None
              for run in runs if joint in run.joint_names}
    return limits.pop() if len(limits) == 1 else None


def _overlay(runs, attribute, title, ylabel, limits=False):
    """Per link: the whole run (left) and, zoomed, the run after ``ZOOM_AFTER_S`` (right);
    ``limits``: draw the runs' shared effort limit where the curves come near it."""
    joints = runs[0].joint_names
    figure = Figure(figsize=(FIGURE_WIDTH * 1.3, 2.8 * len(joints) + 1.2), layout="constrained")
    axes = figure.subplots(len(joints), 2, squeeze=False)
    figure.suptitle(f"{title} of {len(runs)} runs")
    for j, joint in enumerate(joints):
        for column, start in enumerate((None, ZOOM_AFTER_S)):
            ax = axes[j, column]
            peak = 0.0
            for run in runs:
                if joint not in run.joint_names:
                    continue
                t, values = run.t, getattr(run, attribute)[:, run.joint_names.index(joint)]
                keep = slice(None) if start is None else t >= t[0] + start
                plot(ax, t[keep], values[keep], label=_label(run), alpha=0.8)
                peak = max(peak, float(np.nanmax(np.abs(values[keep]), initial=0.0)))
            span = "whole run" if start is None else f"after {start:g} s"
            ax.set(title=f"link {j + 1} ({joint}), {span}", ylabel=ylabel)
            if limits:
                draw_effort_limit(ax, _shared_limit(runs, joint), peak)
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    figure_legend(figure)
    return figure


def comparison_figures(runs):
    """{name: Figure} overlaying several runs: tracking errors and torques per link."""
    return {"errors": _overlay(runs, "error", "tracking errors", "error e [rad]"),
            "torques": _overlay(runs, "tau", "control torques", "torque τ [N·m]", limits=True)}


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
