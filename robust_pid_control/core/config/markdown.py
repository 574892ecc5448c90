"""docs/parameters.md: the parameter tables as Markdown (``python -m robust_pid_control.core.config``)."""

from robust_pid_control.core.config.parameters import LAUNCH_ARGUMENTS, NODE_PARAMETERS


def markdown_reference():
    """The parameter reference of every node as Markdown tables (docs/parameters.md)."""
    lines = ["# Parameters", "",
             "Generated from `robust_pid_control/core/config/parameters.py` and, for the laws' settings, "
             "`robust_pid_control/core/law_settings.py` (the nodes declare exactly these):",
             "`python -m robust_pid_control.core.config > docs/parameters.md`. "
             "The recorder's parameters are in its `--help`.", ""]
    tables = [*((f"## {node}", specs) for node, specs in NODE_PARAMETERS.items()),
              ("## launch/experiment.launch.py arguments (`name:=value`)", LAUNCH_ARGUMENTS)]
    for title, specs in tables:
        lines += [title, "", "| parameter | default | description |", "|---|---|---|"]
        for p in specs:
            choices = f" One of: {', '.join(p.choices)}." if p.choices else ""
            lines.append(f"| `{p.name}` | `{p.default!r}` | {p.description}.{choices} |".replace(".. |", ". |"))
        lines.append("")
    return "\n".join(lines)
