"""Parameter files (``--params-file`` YAML, as rcl reads them) into node parameters: loading,
the layout, and every problem of a file at once (unknown names with the closest real one, values
of the wrong type, sections for no node of the package)."""

import difflib
import re
from pathlib import Path

import yaml

from robust_pid_control.core.config.parameters import (
    NODE_PARAMETERS,
    RECORDER_PARAMETER_NAMES,
    defaults,
    is_standard_parameter,
    package_parameter_names,
)
from robust_pid_control.core.parameter_types import coerce


def _flatten(tree, prefix=""):
    flat = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


class _RclYamlLoader(yaml.SafeLoader):
    """YAML as rcl reads parameter files: ``1.0e12`` (no exponent sign) is a double, as in YAML
    1.2, not the string PyYAML's YAML 1.1 makes of it (which the type check would then refuse)."""


_RclYamlLoader.add_implicit_resolver("tag:yaml.org,2002:float",
                                     re.compile(r"^[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+)[eE][-+]?[0-9]+$"),
                                     list("-+0123456789."))


def read_yaml(path, what, error=ValueError):
    """The YAML document of ``path``; ``error`` naming ``what`` and the path if it cannot be read
    or parsed."""
    try:
        return yaml.load(Path(path).read_text(), Loader=_RclYamlLoader)
    except OSError as failure:
        raise error(f"cannot read {what} {path}: {failure.strerror}") from None
    except yaml.YAMLError as failure:
        raise error(f"{what} {path} is not valid YAML: {' '.join(str(failure).split())}") from None


def nested_parameters(flat):
    """{"a.b": v} → {"a": {"b": v}}: the ``--params-file`` layout the nodes and rcl read."""
    tree = {}
    for name, value in flat.items():
        *parents, leaf = name.split(".")
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def load_parameter_file(path):
    """{node_name: {dotted.parameter: value}} from a ``--params-file`` YAML (``node: ros__parameters:``).

    ``/**`` (all nodes) sections apply to every node; ``/controller``, ``controller`` and
    ``/**/controller`` (the controller in any namespace, the form config/ uses) all mean ``controller``."""
    path = Path(path)
    document = read_yaml(path, "parameter file")
    if not isinstance(document, dict):
        raise ValueError(f"parameter file {path}: expected 'node_name: ros__parameters: ...' mappings")
    result = {}
    for node, body in document.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ValueError(f"parameter file {path}: section {node!r} has no 'ros__parameters' mapping")
        name = str(node).lstrip("/")
        result[name.removeprefix("**/") if name != "**" else name] = _flatten(body["ros__parameters"] or {})
    return result


def foreign_parameter_message(file, name):
    """The line for a ``/**`` (all nodes) entry that no node of this package declares (``file``
    None: without the file's name, for a list of that file's problems)."""
    close = difflib.get_close_matches(name, sorted(package_parameter_names()), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else "; the nodes' parameters are in docs/parameters.md"
    where = f"parameter file {file}: " if file is not None else ""
    return f"{where}section /** sets {name!r}, which no node of robust_pid_control has{hint}"


def unknown_parameter_message(node, name, valid):
    """The one line every entry point (CLIs and nodes) uses for a parameter ``node`` lacks."""
    return f"{node} has no parameter {name!r}; valid: {', '.join(sorted(valid))}"


# The nodes a parameter file may have sections for: every node of the package, and /** (all).
FILE_SECTIONS = ("**", *NODE_PARAMETERS, "recorder")


def _section_problems(node, values):
    """The problems of one section's {name: value}: unknown names (a typo: the closest real one
    is named) and values of the wrong type (``parameter_types.coerce``)."""
    if node == "recorder":
        return [unknown_parameter_message(node, name, RECORDER_PARAMETER_NAMES) for name in values
                if name not in RECORDER_PARAMETER_NAMES and not is_standard_parameter(name)]
    nodes = list(NODE_PARAMETERS) if node == "**" else [node]
    specs = {spec.name: spec for n in nodes for spec in NODE_PARAMETERS[n]}
    problems = []
    for name, value in values.items():
        if name in specs:
            try:
                coerce(specs[name], value)
            except ValueError as error:
                problems.append(f"{'/**' if node == '**' else node}: {error}")
        elif is_standard_parameter(name) or (node == "**" and name in package_parameter_names()):
            continue
        elif node == "**":
            problems.append(foreign_parameter_message(None, name))
        else:
            problems.append(unknown_parameter_message(node, name, specs))
    return problems


def file_problems(path, sections):
    """Every problem of a parameter file's ``sections`` (``load_parameter_file``), for any node
    of the package: a section for no node of it (with the closest name), an unknown name, a value
    of the wrong type. One line for the file, problems separated by '; '; None when it is valid."""
    problems = []
    for node, values in sections.items():
        if node not in FILE_SECTIONS:
            close = difflib.get_close_matches(node, FILE_SECTIONS[1:], n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            problems.append(f"section {node!r} is for no node of robust_pid_control (valid: "
                            f"{', '.join(FILE_SECTIONS[1:])}, /**, each optionally /**/<node> or /<node>){hint}")
        else:
            problems += _section_problems(node, values)
    return f"parameter file {path}: {'; '.join(problems)}" if problems else None


def node_parameters(node, files=(), overrides=None):
    """Defaults of ``node`` updated by the files (in order) and ``overrides``. The files are checked
    whole first (``file_problems``): every problem of every file in one ValueError."""
    parameters = defaults(NODE_PARAMETERS[node])
    loaded = [(file, load_parameter_file(file)) for file in files]
    problems = [problem for problem in (file_problems(file, sections) for file, sections in loaded) if problem]
    if problems:
        raise ValueError("; ".join(problems))
    specs = {spec.name: spec for spec in NODE_PARAMETERS[node]}
    for _file, sections in loaded:
        for section in ("**", node):
            for name, value in sections.get(section, {}).items():
                if name in specs:
                    parameters[name] = coerce(specs[name], value)
    parameters.update(overrides or {})
    return parameters
