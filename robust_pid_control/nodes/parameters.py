"""ROS parameters from the specs in ``core.config``: declaration, reading, run-time validation.

Every node declares exactly its spec tuple (``config.ARM_SIM``, ``CONTROLLER``, ``TRAJECTORY``)
with a descriptor carrying the spec's description (and ``read_only`` for the names the node
cannot change while running — rclpy then rejects a change with its own reason). Values are
declared with ``dynamic_typing`` and checked here against the spec default's type, so the
``--params-file`` YAML the offline simulator reads (``kp: [1000, 400]``: integers where floats
are meant) works unchanged: integers are accepted where a float is expected, everything else
of the wrong type is a ``ValueError`` naming the parameter.

Unknown names are refused at start-up (``refuse_unknown_overrides``): an override from
``--params-file`` / ``-p`` that the node does not declare stops it with the CLIs' message
(``controller has no parameter 'kpp'; valid: ...``). rclpy's own parameters (``use_sim_time``,
``start_type_description_service``, ``qos_overrides.*``) are accepted, and so is a parameter of
another node of this package: a ``/**:`` section of a file shared by every node (the launch's
``params_file``) carries them all. (rcl merges the sections before the node sees them, so a
name another node declares cannot be told apart from one meant for this node by mistake.)
"""

import sys

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter

from robust_pid_control.core import config, parameter_types
from robust_pid_control.nodes.runtime import ParameterError

# The type rule is core's (the CLIs and the launch check files with it too).
_element, coerce = parameter_types.element, parameter_types.coerce


def declare(node, specs, read_only=()):
    """Declare every spec on ``node``; returns {name: value} (coerced). ParameterError on a bad
    type. ``read_only``: names that cannot change after start-up (``True`` = all of them)."""
    values = {}
    for spec in specs:
        frozen = read_only is True or spec.name in read_only
        # ``ros2 param describe`` shows additional_constraints as "Constraints:".
        constraints = f"one of: {', '.join(spec.choices)}" if spec.choices else ""
        descriptor = ParameterDescriptor(description=spec.description, read_only=frozen,
                                         dynamic_typing=True, additional_constraints=constraints)
        parameter = node.declare_parameter(spec.name, spec.default, descriptor)
        try:
            values[spec.name] = coerce(spec, parameter.value)
        except ValueError as error:
            raise ParameterError(str(error)) from None
        if values[spec.name] == [] and not frozen:
            # An empty list has no type of its own (rclpy: byte[], rcl: not set): make it the
            # double[] (or string[]) it stands for, so ``ros2 param get``/``describe`` show it.
            kind = Parameter.Type.STRING_ARRAY if isinstance(_element(spec), str) else Parameter.Type.DOUBLE_ARRAY
            node.set_parameters([Parameter(spec.name, kind, [])])
    refuse_unknown_overrides(node, [spec.name for spec in specs])
    refuse_mistyped_file_values(node, specs)
    return values


def params_files(argv):
    """The ``--params-file`` paths among the ROS arguments of ``argv`` (a process's command line)."""
    files, ros = [], False
    for index, argument in enumerate(argv):
        if argument == "--ros-args":
            ros = True
        elif argument == "--":
            ros = False
        elif ros and argument == "--params-file" and index + 1 < len(argv):
            files.append(argv[index + 1])
    return files


def refuse_mistyped_file_values(node, specs, argv=None):
    """ParameterError for a value of the wrong type in any of the node's ``--params-file``s.

    rcl merges the files before the node sees them and keeps an earlier file's value when a later
    one has another type (``gamma: "five"`` after config/'s ``gamma: 5.0``): the node would run
    with 5.0. Each file's sections for this node (``/**``, ``<name>``, ``/<name>``, ``/**/<name>``)
    are checked with the type rule the CLIs use (``parameter_types.coerce``)."""
    by_name = {spec.name: spec for spec in specs}
    for path in params_files(sys.argv if argv is None else argv):
        try:
            sections = config.load_parameter_file(path)
        except ValueError:
            continue                    # rcl has read it; a file it cannot parse fails rclpy.init
        for section in ("**", node.get_name()):
            for name, value in sections.get(section, {}).items():
                if name in by_name:
                    try:
                        coerce(by_name[name], value)
                    except ValueError as error:
                        raise ParameterError(f"{error} (in --params-file {path})") from None


def refuse_unknown_overrides(node, own_names):
    """ParameterError when the node was given (by ``--params-file`` or ``-p``) a parameter that
    neither it (``own_names``), rclpy, nor another node of this package declares."""
    # rclpy keeps the overrides rcl matched to this node in ``_parameter_overrides`` (Dashing
    # to Rolling; no public accessor). Without it, unknown names cannot be detected.
    given = getattr(node, "_parameter_overrides", {})
    own = set(own_names)
    unknown = sorted(name for name in given if name not in own and not node.has_parameter(name)
                     and not config.is_standard_parameter(name))
    if unknown:
        foreign = config.package_parameter_names()
        unknown = [name for name in unknown if name not in foreign]
    if unknown:
        raise ParameterError(config.unknown_parameter_message(node.get_name(), unknown[0], own))


def build_or_fail(build, values):
    """``build(values)`` at start-up, with a ValueError turned into a one-line ParameterError."""
    try:
        return build(values)
    except ValueError as error:
        raise ParameterError(str(error)) from None


class ParameterGuard:
    """The shared on-set validation: a change is accepted only if ``build`` accepts the whole
    new parameter set; then ``apply(built, new_values, changed_names)`` runs (between two
    callbacks of the single-threaded executor, so between two control steps).

    ``build(values)`` raises ``ValueError`` (e.g. ``GainError``) with the reason, which becomes
    ``SetParametersResult.reason``; the running configuration stays untouched on rejection.
    Parameters not in the specs (``use_sim_time``) pass through."""

    def __init__(self, node, specs, values, build, apply):
        self.specs = {spec.name: spec for spec in specs}
        self.values = values
        self._build, self._apply = build, apply
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters):
        candidate = dict(self.values)
        changed = []
        try:
            for parameter in parameters:
                spec = self.specs.get(parameter.name)
                if spec is None:
                    continue
                candidate[parameter.name] = coerce(spec, parameter.value)
                changed.append(parameter.name)
            if not changed:
                return SetParametersResult(successful=True)
            built = self._build(candidate)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self.values.clear()
        self.values.update(candidate)
        self._apply(built, candidate, changed)
        return SetParametersResult(successful=True)


def help_text(executable, summary, specs, notes=""):
    """``--help`` output: usage, summary and every parameter with its default and description."""
    width = max(len(spec.name) for spec in specs)
    lines = [f"usage: {executable} [--ros-args -p NAME:=VALUE ... --params-file FILE]", "", summary, "",
             "parameters (name, default, description):"]
    for spec in specs:
        choices = f" (one of: {', '.join(spec.choices)})" if spec.choices else ""
        lines.append(f"  {spec.name:<{width}}  {spec.default!r}  {spec.description}{choices}")
    if notes:
        lines += ["", notes]
    return "\n".join(lines)
