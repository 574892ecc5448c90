"""``simulate``: the closed loop offline, without ROS — the paper's experiment or a config's.

    simulate --law robust_adaptive_pid_known --duration 10 --control-rate 2000
    simulate --law adaptive_pd_unknown --config my_params.yaml --json
    simulate --law robust_adaptive_pid_known --output runs/offline   # a rosbag2 MCAP bag
    simulate --robot ur5 --law adaptive_pd_known      # a shipped robot: config/robots/ur5/
    simulate --robot my_arm.urdf --config my_gains.yaml

``--config`` takes ``--params-file`` YAML (sections ``arm_sim:``, ``controller:``,
``trajectory:`` with ``ros__parameters:``); the nodes read the same files.
"""

import argparse
import sys
import warnings

from robust_pid_control.analysis.json_text import json_text
from robust_pid_control.analysis.tables import format_summary
from robust_pid_control.bag.writer import COMPRESSIONS, DEFAULT_COMPRESSION, compression_problem
from robust_pid_control.cli.common import CliError, run_cli, summary_line
from robust_pid_control.core.config import PLANT_ENGINES, loop_parameters
from robust_pid_control.core.delay import COMPENSATIONS
from robust_pid_control.core.laws import LAWS
from robust_pid_control.core.metrics import DEFAULT_TRANSIENT_S
from robust_pid_control.core.offline import experiment_parameters, run_offline, summarize
from robust_pid_control.core.robots import ROBOTS
from robust_pid_control.core.simulation import DivergenceError


def parser():
    p = argparse.ArgumentParser(prog="simulate", description=summary_line(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--law", choices=list(LAWS), help="control law (default: the config's, else "
                   "robust_adaptive_pid_known)")
    p.add_argument("--duration", type=float, help="simulated time, s (default: the config's, 10)")
    p.add_argument("--control-rate", type=float, help="control rate, Hz (default 2000)")
    p.add_argument("--robot", metavar="NAME|FILE.urdf",
                   help=f"a shipped robot ({', '.join(ROBOTS)}; its config/robots/<name>/ gains, reference "
                   "and payload) or a URDF file (gains from --config); default: the paper's closed-form arm")
    p.add_argument("--command-delay", type=int, metavar="D", help="apply each command D control periods after "
                   "the state it answers (arm_sim's and the controller's command_delay_periods; default: the "
                   "config's, 0)")
    p.add_argument("--delay-compensation", choices=COMPENSATIONS, help="the controller's delay_compensation "
                   "(default: the config's, predict)")
    p.add_argument("--plant", choices=PLANT_ENGINES, help="arm_sim's plant.engine: model (eq. (1) of the plant "
                   "model by RK4) or mujoco (MuJoCo with the mujoco.* joint effects; default: the config's, model)")
    p.add_argument("--render", metavar="FILE.mp4|FILE.gif", help="also render the arm following the reference "
                   "(a translucent ghost at q_d, time and law in a corner) to this video, offscreen (needs mujoco)")
    p.add_argument("--config", action="append", default=[], metavar="YAML",
                   help="parameter file(s) in --params-file layout, applied in order")
    p.add_argument("--transient", type=float, default=DEFAULT_TRANSIENT_S,
                   help="seconds excluded by the 'after transient' metrics (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--output", metavar="DIR", help="also write the run as a rosbag2 MCAP bag under DIR")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag in --output")
    p.add_argument("--compression", choices=list(COMPRESSIONS), default=DEFAULT_COMPRESSION,
                   help=f"the bag's MCAP chunk compression (default {DEFAULT_COMPRESSION}; none: uncompressed)")
    return p


def simulate(argv):
    args = parser().parse_args(argv)
    if args.duration is not None and not args.duration > 0:
        raise CliError(f"--duration {args.duration}: must be > 0 s")
    if not args.transient >= 0:
        raise CliError(f"--transient {args.transient}: must be >= 0 s")
    if args.render and not args.render.lower().endswith((".mp4", ".gif")):
        raise CliError(f"--render {args.render}: must end in .mp4 or .gif")
    problem = compression_problem(args.compression) if args.output else ""
    if problem:   # before the run, not after it
        raise CliError(f"--compression {args.compression}: {problem}")
    parameters = loop_parameters(experiment_parameters(args.law, args.config, args.duration, args.control_rate,
                                                       args.robot, args.command_delay, args.delay_compensation,
                                                       args.plant))
    try:
        log = run_offline(parameters, warn=lambda message: print(f"simulate: warning: {message}",
                                                                  file=sys.stderr, flush=True))
    except DivergenceError as error:
        raise CliError(str(error), status=1) from None
    summary = summarize(log, args.transient)
    if args.render:
        summary["render"] = render(log, parameters, args.render)
    if args.output:
        from robust_pid_control.bag.export import write_simulation_bag

        path = write_simulation_bag(log, parameters, args.output, overwrite=args.overwrite,
                                    compression=args.compression)
        summary["bag"] = str(path)
    if args.json:
        print(json_text(summary))
    else:
        print(format_summary(summary))
        if args.output:
            print(f"bag: {summary['bag']}")
        if args.render:
            print(f"render: {summary['render']}")
    return 0


def render(log, parameters, path):
    """Render the run to ``path`` (the plant's arm, its URDF; the paper arm's for robot ''); the path."""
    from robust_pid_control.analysis.render import RenderError, plant_arm, render_run

    try:
        render_run(plant_arm(parameters["arm_sim"]), log.t, log.q, log.q_d, log.law, path)
    except (RenderError, ValueError) as error:
        raise CliError(str(error)) from None
    return str(path)


def main(argv=None):
    warnings.simplefilter("default")
    sys.exit(run_cli("simulate", simulate, argv))


if __name__ == "__main__":
    main()
