"""A sweep's report in its directory: report.json and report.md of ``report.sweep_report``, and
the figures of plots.py (which need matplotlib)."""

from dataclasses import asdict
from pathlib import Path

from robust_pid_control.analysis.json_text import json_text
from robust_pid_control.sweep.report import markdown, sweep_report
from robust_pid_control.sweep.store import load_manifest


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
    written[0].write_text(json_text(asdict(report), indent=1) + "\n")
    written[1].write_text(markdown(report, title, figure_paths))
    return written + figure_paths
