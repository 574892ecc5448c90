"""``analyze``: metrics, estimates and figures of recorded runs (rosbag2 MCAP bags), without ROS.

    analyze runs/robust_adaptive_pid_known                       # table of one run
    analyze runs/pid runs/pd --plots figures/                    # side by side, ratios to the first
    analyze runs/pid/pid_0.mcap --json                           # simulate --json's shape

BAG is a rosbag2 directory (metadata.yaml + .mcap files, from the recorder, ``simulate --output``
or ``ros2 bag record -s mcap``) or a single .mcap file. Errors are recomputed from
/joint_states and /joint_trajectory; the torque is the applied /joint_command effort.
Bags of unequal length are compared over their common window (the comparison says so); each
bag's own table covers its whole run.
"""

import argparse
import sys
from pathlib import Path

from robust_pid_control.analysis.json_text import json_text
from robust_pid_control.analysis.tables import format_comparison, format_summary
from robust_pid_control.cli.common import CliError, require_plotting, run_cli, summary_line
from robust_pid_control.core.metrics import DEFAULT_TRANSIENT_S

NAME = "analyze"


def parser():
    p = argparse.ArgumentParser(prog=NAME, description=summary_line(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bags", nargs="+", metavar="BAG", help="bag directory or .mcap file; the first is the "
                   "baseline of a comparison")
    p.add_argument("--json", action="store_true", help="print JSON (one object per bag, a list for several)")
    p.add_argument("--plots", metavar="DIR", help="write PNG figures to DIR")
    p.add_argument("--render", metavar="FILE.mp4|FILE.gif", help="render the first bag's arm following its "
                   "reference (a translucent ghost at q_d, time and law in a corner), offscreen (needs mujoco)")
    p.add_argument("--transient", type=float, default=DEFAULT_TRANSIENT_S,
                   help="seconds excluded by the 'after transient' metrics (default 1)")
    return p


def _load(path):
    from robust_pid_control.analysis.run import load_run
    from robust_pid_control.bag.reader import BagReadError

    try:
        return load_run(path)
    except BagReadError as error:
        raise CliError(str(error)) from None
    except (MemoryError, KeyboardInterrupt):
        raise
    except Exception as error:  # a bag this reader did not foresee: still one line, no traceback
        raise CliError(f"{path}: cannot analyze: {type(error).__name__}: {error}") from None


def _prefixes(runs):
    names = [Path(run.bag).name.removesuffix(".mcap") or "bag" for run in runs]
    return [name if names.count(name) == 1 else f"{index + 1}_{name}" for index, name in enumerate(names)]


def _settings_line(run):
    from robust_pid_control.analysis.laws import key_settings

    settings = key_settings(run)
    return "settings: " + (", ".join(f"{name}={value}" for name, value in settings) if settings else "none recorded")


def analyze(argv):
    args = parser().parse_args(argv)
    if not args.transient >= 0:
        raise CliError(f"--transient {args.transient}: must be >= 0 s")
    if args.plots:
        require_plotting("leave out --plots")
    if args.render and not args.render.lower().endswith((".mp4", ".gif")):
        raise CliError(f"--render {args.render}: must end in .mp4 or .gif")
    from robust_pid_control.analysis.compare import comparable_summaries, compare, run_labels, verdict_lines
    from robust_pid_control.analysis.run import summarize_run

    runs = [_load(path) for path in args.bags]
    for run in runs:
        for warning in run.warnings:
            print(f"{NAME}: warning: {run.bag}: {warning}", file=sys.stderr, flush=True)
    summaries = [summarize_run(run, args.transient) for run in runs]
    paths = []
    if args.plots:
        from robust_pid_control.analysis.figures import write_figures

        paths = write_figures(runs, _prefixes(runs), args.plots)
    if args.json:
        print(json_text(summaries[0] if len(summaries) == 1 else summaries))
    else:
        blocks = []
        for run, summary in zip(runs, summaries, strict=True):
            blocks.append("\n".join([f"bag {run.bag} ({run.message_count} messages, {run.t_ns.size} samples)",
                                     _settings_line(run), format_summary(summary)]))
        if len(runs) > 1:
            compared, note = comparable_summaries(runs, args.transient)
            comparison = compare(compared)
            blocks.append(f"comparison (ratios to {comparison.labels[0]}):\n" + (f"{note}\n" if note else "")
                          + format_comparison(compared, run_labels(compared)) + "\n"
                          + "\n".join(verdict_lines(comparison)))
        print("\n\n".join(blocks))
    if paths:
        print(f"{NAME}: wrote {len(paths)} figures to {args.plots}", file=sys.stderr)
    if args.render:
        _render(runs[0], args.render)
        print(f"{NAME}: rendered {runs[0].bag} to {args.render}", file=sys.stderr)
    return 0


def _render(run, path):
    """The bag's arm (arm_sim's recorded robot and plant) following its reference, to ``path``."""
    from robust_pid_control.analysis.render import RenderError, plant_arm, render_run

    try:
        arm = plant_arm(run.parameters.get("arm_sim", {}))
        render_run(arm, run.t, run.q, run.q_d, run.law, path)
    except (RenderError, ValueError) as error:
        raise CliError(str(error)) from None


def main(argv=None):
    sys.exit(run_cli(NAME, analyze, argv))


if __name__ == "__main__":
    main()
