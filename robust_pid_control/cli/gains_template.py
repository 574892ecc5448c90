"""``gains_template``: write a starting ``--config`` file for a URDF, sized to its joints and model.

    gains_template --robot my2link.urdf --output gains.yaml
    simulate --robot my2link.urdf --config gains.yaml

The file sets what a model of another size needs (one entry per joint: gains, q(0), the
disturbance, the reference), each line commented with the parameter's description; the values
are the paper's (eq. 45 and Sec. 4), joint 2's repeated for further joints — a start, not a tuning.
"""

import argparse
import sys
from pathlib import Path

from robust_pid_control.cli.common import CliError, run_cli, summary_line
from robust_pid_control.core import config
from robust_pid_control.core.consistency import ADAPTATIONS
from robust_pid_control.core.laws import LAWS
from robust_pid_control.core.robots import ROBOTS, load_arm, looks_like_path

# What the file sets, per node; the names in JOINT_VECTORS get one entry per joint.
TEMPLATE = {
    "controller": ("law", "kp", "kd", "ki", "gamma", "phi", "p_hat0", "bound", "lambda1", "lambda2",
                   "parameterization", "adaptation"),
    "arm_sim": ("initial_position", "initial_velocity", "disturbance.type", "disturbance.constant",
                "disturbance.amplitude"),
    "trajectory": ("reference.type", "cosine.amplitude", "cosine.omega", "cosine.offset", "cosine.phase"),
}
JOINT_VECTORS = {"kp", "kd", "initial_position", "initial_velocity", "disturbance.constant", "disturbance.amplitude",
                 "cosine.amplitude", "cosine.omega", "cosine.offset", "cosine.phase"}


def _value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return repr(value) if isinstance(value, float) else str(value)


def _per_joint(values, n):
    """The paper's 2-joint ``values`` for ``n`` joints: the last one repeated (or cut)."""
    return [values[min(i, len(values) - 1)] for i in range(n)]


# Adaptations that keep P̂ a real body: the file also sets their gain.
CONSISTENT_SETTINGS = {"projected": ("projection_floor",), "bregman": ("bregman_gain",)}


def template(robot, law=None, adaptation=None):
    """The commented YAML text for ``robot`` (a URDF path or a shipped robot's name), for ``law``
    and ``adaptation`` (default: the controller's)."""
    arm = load_arm(robot)
    n, m = len(arm.joint_names), arm.n_parameters
    joints = ", ".join(arm.joint_names)
    sized = {"phi": f"Φ = 5 I over the {m} parameters (or {m} diagonal entries, or {m * m} row-major)",
             "p_hat0": f"P̂(0) = 0 for the {m} parameters (or {m} values, 10 per moving body in Pinocchio's order)"}
    lines = [f"# Starting parameters for {arm.source}: {n} joints ({joints}), {m} model parameters.",
             f"# Written by: gains_template --robot {robot}. Values are the paper's, joint 2's repeated: tune them.",
             f"# Use: simulate --robot {robot} --config THIS.yaml (experiment takes the same options), or",
             "#   ros2 launch robust_pid_control experiment.launch.py robot:=/abs/arm.urdf params_file:=/abs/THIS.yaml",
             "# Every parameter: docs/parameters.md."]
    chosen = {"law": law, "adaptation": adaptation}
    extra = CONSISTENT_SETTINGS.get(adaptation, ())
    if extra:
        sized["p_hat0"] = f"[]: P̂(0) = this URDF's own {m} parameters, a real body (adaptation {adaptation} needs one)"
    for node, names in TEMPLATE.items():
        names = (*names, *extra) if node == "controller" else names
        specs = {spec.name: spec for spec in config.NODE_PARAMETERS[node]}
        lines += [f"/**/{node}:", "  ros__parameters:"]
        group = None
        for name in names:
            spec = specs[name]
            value = chosen.get(name) or spec.default
            if name in JOINT_VECTORS:
                value = _per_joint(value, n)
            comment = sized.get(name, spec.description) + (f"; one of: {', '.join(spec.choices)}" if spec.choices
                                                           else "")
            prefix, _, leaf = name.rpartition(".")
            if prefix and prefix != group:
                lines.append(f"    {prefix}:")
            group = prefix or None
            indent = "      " if prefix else "    "
            lines.append(f"{indent}{leaf}: {_value(value)}  # {comment}")
    return "\n".join(lines) + "\n"


def parser():
    p = argparse.ArgumentParser(prog="gains_template", description=summary_line(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n", 1)[1])
    p.add_argument("--robot", required=True, metavar="FILE.urdf|NAME",
                   help=f"a URDF file (or a shipped robot: {', '.join(ROBOTS)})")
    p.add_argument("--law", choices=list(LAWS), help="the law the file selects (default: the controller's)")
    p.add_argument("--adaptation", choices=list(ADAPTATIONS),
                   help="how P̂ adapts (default: gradient, the paper's); projected, bregman start P̂ from the URDF's P")
    p.add_argument("--output", metavar="FILE", help="write here (default: standard output); an existing file is kept")
    return p


def gains_template(argv):
    args = parser().parse_args(argv)
    if args.robot not in ROBOTS and not looks_like_path(args.robot):
        raise CliError(f"--robot {args.robot!r}: give a URDF file path or one of {', '.join(ROBOTS)}")
    text = template(args.robot, args.law, args.adaptation)
    if not args.output:
        sys.stdout.write(text)
        return 0
    output = Path(args.output)
    if output.exists():
        raise CliError(f"--output {output}: exists; choose another name or delete it")
    output.write_text(text)
    print(f"gains_template: wrote {output} (simulate --robot {args.robot} --config {output})")
    return 0


def main(argv=None):
    sys.exit(run_cli("gains_template", gains_template, argv))


if __name__ == "__main__":
    main()
