"""A sweep's report in its directory: report.json and report.md of ``report.sweep_report``, and
the figures of plots.py (which need matplotlib)."""

import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from robust_pid_control.sweep.report import markdown, sweep_report
from robust_pid_control.sweep.store import load_manifest


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return _json_safe(value.item())
    return value


def write_report(results_path, directory, figures=True):
    """report.json, report.md and (with matplotlib) figures/ in ``directory``; the paths written."""
    directory = Path(directory)
    spec = load_manifest(directory)
    report = sweep_report(results_path, spec)
    written = [directory / "report.json", directory / "report.md"]
    title = spec.get("name") or directory.name
    figure_paths = []
    if figures:  # matplotlib is needed only here
        from robust_pid_control.sweep.plots import plot_report

        figure_paths = plot_report(report, directory / "figures", title)
    written[0].write_text(json.dumps(_json_safe(asdict(report)), indent=1) + "\n")
    written[1].write_text(markdown(report, title, figure_paths))
    return written + figure_paths
