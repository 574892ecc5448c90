"""Plain-text tables of run summaries (the JSON objects of ``simulate --json`` / ``analyze --json``)."""

import math

import numpy as np

from robust_pid_control.analysis.consistency import format_consistency
from robust_pid_control.core.metrics import METRIC_NAMES

METRIC_LABELS = {
    "rms_error": ("RMS e", "rad"),
    "rms_error_after_transient": ("RMS e after transient", "rad"),
    "max_error_after_transient": ("max |e| after transient", "rad"),
    "iae": ("IAE", "rad·s"),
    "rms_velocity_error": ("RMS ė", "rad/s"),
    "rms_torque": ("RMS τ", "N·m"),
    "max_torque": ("max |τ|", "N·m"),
    "torque_variation_per_s": ("τ variation per s", "N·m/s"),
}


def format_number(value):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.4g}"


def render_table(rows, header):
    widths = [max(len(str(row[i])) for row in [header, *rows]) for i in range(len(header))]
    line = lambda row: "  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w)  # noqa: E731
                                 for i, (c, w) in enumerate(zip(row, widths, strict=True)))
    return "\n".join([line(header), "  ".join("-" * w for w in widths), *(line(r) for r in rows)])


def format_summary(summary):
    """One run: a header line, the per-joint metrics table, final estimates."""
    joints = summary["joints"]
    metrics = summary["metrics"]
    lines = [f"law {summary['law']}: {summary['duration_s']:.3f} s, transient {summary['transient_s']:g} s"]
    if summary.get("law_segments"):
        lines[0] += " — switched: " + ", then ".join(
            f"{s['law']} for {s['start_s']:.4g}–{s['end_s']:.4g} s" for s in summary["law_segments"])
    rows = [[f"{METRIC_LABELS[name][0]} [{METRIC_LABELS[name][1]}]", *map(format_number, metrics[name])]
            for name in METRIC_NAMES]
    lines.append(render_table(rows, ["metric", *joints]))
    if metrics.get("parameter_estimate_final") is not None:
        lines.append(format_estimate(metrics["parameter_estimate_final"], metrics.get("parameter_true")))
    if summary.get("consistency"):
        lines.append(format_consistency(summary["consistency"]))
    for label, value in summary.get("final_estimates", {}).items():
        lines.append(f"final {label}: {format_number(value)}")
    timing = summary.get("timing")
    if timing:
        lines.append(format_timing(timing))
    return "\n".join(lines)


LISTED_ESTIMATES = 6  # a longer P̂ (URDF robots: 10 per link) is summarised, the JSON has every entry
WORST_LISTED = 3


def format_estimate(estimate, true):
    """``final P̂:`` each p̂i with its true pi; for more than ``LISTED_ESTIMATES`` entries, the
    relative error ‖P̂ − P‖ / ‖P‖ and the entries furthest from the truth instead."""
    if len(estimate) <= LISTED_ESTIMATES:
        true = true if true else [None] * len(estimate)
        return "final P̂: " + ", ".join(f"p{i + 1} {format_number(e)} (true {format_number(t)})"
                                        for i, (e, t) in enumerate(zip(estimate, true, strict=True)))
    estimate = np.asarray(estimate, dtype=float)
    if not true or len(true) != estimate.size:
        return (f"final P̂ ({estimate.size} entries, true P unknown): ‖P̂‖ = {format_number(np.linalg.norm(estimate))}, "
                f"largest |p̂i| {format_number(np.abs(estimate).max())} (all entries: --json)")
    true = np.asarray(true, dtype=float)
    error = estimate - true
    norm = np.linalg.norm(true)
    worst = np.argsort(-np.abs(error), kind="stable")[:WORST_LISTED]
    listed = ", ".join(f"p{i + 1} {format_number(estimate[i])} (true {format_number(true[i])})" for i in worst)
    return (f"final P̂ ({estimate.size} entries): ‖P̂ − P‖ = {format_number(np.linalg.norm(error))}, ‖P‖ = "
            f"{format_number(norm)} (relative {format_number(np.linalg.norm(error) / norm if norm else math.nan)}); "
            f"furthest from P: {listed} (all entries: --json)")


def format_timing(timing):
    """The timing block of a real-time run in two lines."""
    def spread(values):
        return "/".join(format_number(values[k]) for k in ("p50", "p99", "max"))

    share = timing["late_fraction"]
    ages = ", ".join(f"{age}: {count}" for age, count in timing["command_age"].items())
    received = timing["receive_times"]
    return "\n".join([
        f"timing: {timing['late_steps']} of {timing['steps']} steps late"
        f" ({format_number(None if share is None else 100 * share)} %); command age at use (periods: steps): {ages}",
        f"  as received by the recorder: {received['answers_after_next_state']} answers after the next state, "
        f"state→command latency p50/p99/max {spread(received['latency_us'])} µs, "
        f"period jitter p50/p99/max {spread(received['period_jitter_us'])} µs"])


def format_comparison(summaries, labels=None):
    """Several runs side by side per metric and joint, with each run's ratio to the first.

    ``labels``: one column title per run (default: the laws)."""
    base = summaries[0]
    labels = list(labels) if labels is not None else [s["law"] for s in summaries]
    header = ["metric", "joint", labels[0], *(f"{label} (ratio)" for label in labels[1:])]
    rows = []
    for name in METRIC_NAMES:
        for j, joint in enumerate(base["joints"]):
            reference = base["metrics"][name][j]
            row = [f"{METRIC_LABELS[name][0]} [{METRIC_LABELS[name][1]}]", joint, format_number(reference)]
            for other in summaries[1:]:
                k = other["joints"].index(joint) if joint in other["joints"] else None
                value = None if k is None else other["metrics"][name][k]
                ratio = (value / reference if reference not in (0, None) and value is not None
                         and not math.isnan(reference) else math.nan)
                row.append(f"{format_number(value)} ({format_number(ratio)}x)")
            rows.append(row)
    return render_table(rows, header)
