"""The experiment's report: per-law summaries, the paper's PID-vs-PD comparison, figures,
``report.md`` and ``report.json`` — computed from the recorded bags only."""

import math
import time
from dataclasses import dataclass
from pathlib import Path

from robust_pid_control.analysis.compare import comparable_summaries, compare, run_labels, verdict_lines
from robust_pid_control.analysis.json_text import json_text
from robust_pid_control.analysis.laws import key_settings
from robust_pid_control.analysis.run import load_run, summarize_run
from robust_pid_control.analysis.tables import (
    METRIC_LABELS,
    format_comparison,
    format_number,
    format_summary,
    render_table,
)
from robust_pid_control.core.metrics import METRIC_NAMES

# The paper's two comparisons (Sec. 4.1, 4.2): proposed PID law against the adaptive PD baseline.
PAPER_PAIRS = (("known bound", "robust_adaptive_pid_known", "adaptive_pd_known"),
               ("unknown bound", "robust_adaptive_pid_unknown", "adaptive_pd_unknown"))


@dataclass
class Report:
    table: str
    summaries: dict
    paper_comparison: dict
    markdown_path: Path
    json_path: Path
    figure_paths: list


def paper_comparison(summaries):
    """{pair: {metric: {"pid": [..], "pd": [..], "ratio": [..]}}} for the pairs present (PID/PD ratio)."""
    result = {}
    for title, pid, pd in PAPER_PAIRS:
        if pid not in summaries or pd not in summaries:
            continue
        pair = {}
        for name in METRIC_NAMES:
            a, b = summaries[pid]["metrics"][name], summaries[pd]["metrics"][name]
            pair[name] = {"pid": a, "pd": b,
                          "ratio": [x / y if y and not math.isnan(y) else math.nan for x, y in zip(a, b, strict=True)]}
        result[title] = {"pid": pid, "pd": pd, "metrics": pair}
    return result


def format_paper_comparison(comparison, joints):
    """The PID/PD table: rows metric × joint, columns per bound: PID, PD, PID/PD."""
    if not comparison:
        return ""
    header = ["metric", "joint"]
    for title in comparison:
        header += [f"PID ({title})", f"PD ({title})", "PID/PD"]
    rows = []
    for name in METRIC_NAMES:
        for j, joint in enumerate(joints):
            row = [f"{METRIC_LABELS[name][0]} [{METRIC_LABELS[name][1]}]", joint]
            for pair in comparison.values():
                values = pair["metrics"][name]
                row += [format_number(values[key][j]) for key in ("pid", "pd", "ratio")]
            rows.append(row)
    return render_table(rows, header)


def write_report(bags, output, transient_s=1.0, plots=True, command=None):
    """Analyze ``bags`` ({law: bag path}); write figures/, report.md, report.json under ``output``."""
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)  # figures/ would create it; without plots nothing does
    runs = {law: load_run(path) for law, path in bags.items()}
    summaries = {law: summarize_run(run, transient_s) for law, run in runs.items()}
    figure_paths = []
    if plots:  # matplotlib is needed only here (the caller checked with ``require_plotting``)
        from robust_pid_control.analysis.figures import write_figures

        figure_paths = write_figures(list(runs.values()), list(runs), output / "figures")
    ordered = list(summaries.values())
    first_joints = ordered[0]["joints"]
    # Ratios (all laws and the paper's pairs) over the runs' common window; the note says when cut.
    compared, note = comparable_summaries(list(runs.values()), transient_s) if len(runs) > 1 else (ordered, None)
    paper = paper_comparison(dict(zip(runs, compared, strict=True)))
    blocks = [format_summary(s) for s in ordered]
    if len(ordered) > 1:
        comparison = compare(compared)
        blocks.append(f"all laws (ratio to {comparison.labels[0]}):\n" + (f"{note}\n" if note else "")
                      + format_comparison(compared, run_labels(compared)) + "\n" + "\n".join(verdict_lines(comparison)))
    if paper:
        blocks.append("the paper's comparison, PID law / adaptive PD law (< 1: the PID law is smaller):\n"
                      + (f"{note}\n" if note else "") + format_paper_comparison(paper, first_joints))
    table = "\n\n".join(blocks)

    warnings = {law: s["warnings"] for law, s in summaries.items() if s.get("warnings")}
    lines = [f"# Experiment report ({time.strftime('%Y-%m-%d %H:%M:%S %Z')})", ""]
    if command:
        lines += ["Command:", "", f"    {command}", ""]
    for law, run in runs.items():
        settings = ", ".join(f"{name}={value}" for name, value in key_settings(run))
        lines += [f"- `{law}`: bag `{bags[law]}`; {settings}"]
    lines += ["", "```", table, "```", ""]
    if warnings:
        lines += ["## Warnings", ""] + [f"- {law}: {w}" for law, ws in warnings.items() for w in ws] + [""]
    if figure_paths:
        lines += ["## Figures", ""] + [f"![{p.stem}](figures/{p.name})" for p in figure_paths] + [""]
    markdown_path, json_path = output / "report.md", output / "report.json"
    markdown_path.write_text("\n".join(lines))
    json_path.write_text(json_text({"transient_s": transient_s, "runs": summaries, "paper_comparison": paper,
                                     "comparison_note": note}))
    return Report(table, summaries, paper, markdown_path, json_path, figure_paths)
