"""A sweep specification: laws × a robot × factors (grids and seeded random draws), validated.

A spec (YAML) names::

    laws: [robust_adaptive_pid_known, adaptive_pd_known]
    robot: paper_arm              # the paper's 2-link arm (robots.py: the registry)
    config: [extra.yaml]          # optional --params-file YAMLs applied first (relative to the spec)
    duration: 10.0                # s (also a factor)
    transient: 1.0                # s excluded by the "after transient" metrics (also a factor)
    control_rate_hz: 2000         # (also a factor)
    seed: 0                       # of the random draws
    samples: 1                    # random draws per grid cell
    chunk_size: 512               # scenarios per chunk (the unit of work, of batching, of resuming)
    factors:
      disturbance_scale: {values: [0.5, 1, 2, 4, 8]}       # a grid
      nominal_error.m2: {uniform: [-0.5, 0.5]}            # a seeded random draw per scenario

The design is the Cartesian product of the grids, times ``samples`` random draws, times the laws;
case c (one point of the design) is run with every law, so the laws are compared on equal
scenarios. Every problem is reported as ``SpecError`` naming the key, the value and the rule.
"""

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

from robust_pid_control.core.config import (
    NODE_PARAMETERS,
    PLANT_ENGINES,
    load_parameter_file,
    node_parameters,
    read_yaml,
)
from robust_pid_control.core.consistency import ADAPTATIONS
from robust_pid_control.core.disturbance import DISTURBANCE_TYPES
from robust_pid_control.core.laws import LAWS
from robust_pid_control.sweep.robots import robot_from


class SpecError(ValueError):
    """The spec is invalid; the message names the key, the value and what is valid."""


@dataclass(frozen=True)
class Factor:
    """A factor: the range its values must lie in (``low``/``high`` inclusive, None = open) or
    its ``choices``; ``integer`` for whole numbers; ``structural`` factors (rate, duration,
    disturbance type) vary slowest in the design, so that a chunk's scenarios can be batched."""

    description: str
    low: float = None
    high: float = None
    low_open: bool = False
    choices: tuple = ()
    integer: bool = False
    structural: bool = False

    def check(self, name, value):
        if self.choices:
            if value not in self.choices:
                raise SpecError(f"factor {name}: value {value!r} must be one of {', '.join(map(str, self.choices))}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SpecError(f"factor {name}: value {value!r} must be a finite number")
        if self.integer and value != int(value):
            raise SpecError(f"factor {name}: value {value!r} must be a whole number")
        below = self.low is not None and (value <= self.low if self.low_open else value < self.low)
        if below or (self.high is not None and value > self.high):
            raise SpecError(f"factor {name}: value {value!r} out of range, {self.range_text()}")
        return int(value) if self.integer else float(value)

    def range_text(self):
        low = "" if self.low is None else f"{'>' if self.low_open else '>='} {self.low:g}"
        high = "" if self.high is None else f"<= {self.high:g}"
        return "must be " + " and ".join(filter(None, (low, high))) if low or high else "any finite number"


def factor_table(robot):
    """{factor name: Factor} for ``robot`` (per-parameter and per-joint factors use its names)."""
    table = {
        "disturbance_scale": Factor("multiplies every coefficient of the disturbance u", 0.0),
        "disturbance_type": Factor("disturbance model", choices=tuple(DISTURBANCE_TYPES), structural=True),
        "disturbance_seed": Factor("seed of the random disturbance", 0, 2**32 - 1, integer=True),
        "payload": Factor("extra mass at the tool (kg), unknown to the nominal model", 0.0),
        "control_rate_hz": Factor("control rate (Hz) of plant and controller", 0.0, low_open=True, structural=True),
        "gain_scale": Factor("multiplies K_P and K_D (K_I follows K_D)", 0.0, low_open=True),
        "initial_position_offset": Factor("added to q(0) of every joint (rad)"),
        "position_noise_sigma": Factor("sensor noise σ on q (rad)", 0.0),
        "velocity_noise_sigma": Factor("sensor noise σ on q̇ (rad/s)", 0.0),
        "noise_seed": Factor("seed of the sensor noise", 0, 2**32 - 1, integer=True),
        "duration": Factor("simulated time (s)", 0.0, low_open=True, structural=True),
        "transient": Factor("seconds excluded by the 'after transient' metrics", 0.0),
        "plant": Factor("the plant's physics (arm_sim plant.engine): model = eq. (1) by RK4, mujoco = MuJoCo "
                        "(run one by one: no batched form)", choices=PLANT_ENGINES, structural=True),
    }
    if robot.barycentric:       # issue 24: how P̂ adapts, from which real body
        table["adaptation"] = Factor("the controller's adaptation of P̂", choices=ADAPTATIONS)
        table["initial_estimate_error"] = Factor(
            "P̂(0): a real body near the URDF's P, each link's pseudo-inertia A J Aᵀ, A = expm(σW), "
            "W standard normal symmetric (σ; 0 = the URDF's P)", 0.0)
        table["initial_estimate_seed"] = Factor("seed of W (default: the case id; a grid of seeds pairs the "
                                                "draws across the other factors)", 0, 2**32 - 1, integer=True)
    for parameter in robot.model_parameters:
        table[f"nominal_error.{parameter}"] = Factor(
            f"relative error of the nominal model's {parameter}: nominal = true × (1 + error)", -1.0, low_open=True)
    for joint in robot.joint_names:
        table[f"initial_position_offset.{joint}"] = Factor(f"added to q(0) of {joint} (rad)")
    return table


DISTRIBUTIONS = ("values", "uniform", "loguniform", "integers", "choice")
TOP_LEVEL = {"laws", "robot", "config", "duration", "transient", "control_rate_hz", "seed", "samples",
             "chunk_size", "factors", "name"}
DEFAULTS = {"robot": "paper_arm", "config": [], "duration": 10.0, "transient": 1.0, "control_rate_hz": 2000.0,
            "seed": 0, "samples": 1, "chunk_size": 512, "name": ""}
MAX_SCENARIOS = 10_000_000


def _positive_int(key, value, limit=None):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1 or (limit and value > limit):
        raise SpecError(f"{key} = {value!r}: must be a whole number >= 1" + (f" and <= {limit}" if limit else ""))
    return value


def _distribution(name, factor, body):
    """The normalized ``{kind: argument}`` of one factor, every value checked."""
    if not isinstance(body, dict) or len(body) != 1 or next(iter(body)) not in DISTRIBUTIONS:
        raise SpecError(f"factor {name}: {body!r} must be a mapping with one key, one of {', '.join(DISTRIBUTIONS)} "
                        f"(e.g. {{values: [1, 2]}} or {{uniform: [0.5, 2]}})")
    kind, argument = next(iter(body.items()))
    if not isinstance(argument, list) or not argument:
        raise SpecError(f"factor {name}: {kind} needs a non-empty list, got {argument!r}")
    if kind in ("values", "choice"):
        values = [factor.check(name, v) for v in argument]
        if len(set(values)) != len(values):
            raise SpecError(f"factor {name}: {kind} {argument} has repeated values")
        return {kind: values}
    if factor.choices:
        raise SpecError(f"factor {name}: a categorical factor takes values or choice, not {kind}")
    if len(argument) != 2:
        raise SpecError(f"factor {name}: {kind} needs [low, high], got {argument!r}")
    low, high = (factor.check(name, v) for v in argument)
    if not low < high:
        raise SpecError(f"factor {name}: {kind} [{low}, {high}]: low must be < high")
    if kind == "loguniform" and not low > 0:
        raise SpecError(f"factor {name}: loguniform [{low}, {high}]: low must be > 0")
    if kind == "integers" and not (factor.integer and low == int(low) and high == int(high)):
        raise SpecError(f"factor {name}: integers [low, high] need a whole-number factor and whole bounds")
    return {kind: [low, high]}


def _config_overrides(files, base):
    """{node: {parameter: value}} of the spec's ``config`` files (read now: the spec's hash covers them)."""
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise SpecError(f"config = {files!r}: must be a list of --params-file paths")
    overrides = {}
    for file in files:
        path = (base / file) if not Path(file).is_absolute() else Path(file)
        try:
            sections = load_parameter_file(path)
            for node in NODE_PARAMETERS:        # the names each node would reject, a typo in /**
                node_parameters(node, [path])
        except ValueError as error:
            raise SpecError(f"config: {error}") from None
        for node, values in sections.items():
            overrides.setdefault(node, {}).update(values)
    return overrides


def normalize(document, base=Path(".")):
    """The validated spec as a plain dict (JSON-serializable; what the run's hash is taken of)."""
    if not isinstance(document, dict):
        raise SpecError("a sweep spec must be a YAML mapping with at least 'laws' and 'factors'")
    unknown = sorted(set(document) - TOP_LEVEL)
    if unknown:
        raise SpecError(f"unknown spec key(s) {unknown}; valid: {', '.join(sorted(TOP_LEVEL))}")
    spec = {**DEFAULTS, **document}
    laws = spec.get("laws")
    if not isinstance(laws, list) or not laws:
        raise SpecError("laws: must be a non-empty list of law names; valid: " + ", ".join(LAWS))
    for law in laws:
        if law not in LAWS:
            raise SpecError(f"laws: unknown law {law!r}; valid: {', '.join(LAWS)}")
    if len(set(laws)) != len(laws):
        raise SpecError(f"laws: {laws} names a law twice")
    robot = robot_from(spec["robot"], SpecError)
    table = factor_table(robot)
    fixed = {key: table[key].check(key, spec[key]) for key in ("duration", "transient", "control_rate_hz")}
    factors = spec.get("factors") or {}
    if not isinstance(factors, dict):
        raise SpecError(f"factors = {factors!r}: must be a mapping of factor name to {{values: [...]}} "
                        "or a distribution")
    for name in factors:
        if name not in table:
            raise SpecError(f"unknown factor {name!r}; valid: {', '.join(table)}")
    if "initial_position_offset" in factors and any(n.startswith("initial_position_offset.") for n in factors):
        raise SpecError("factors: give initial_position_offset for all joints or per joint, not both")
    normalized = {name: _distribution(name, table[name], body) for name, body in factors.items()}
    samples = _positive_int("samples", spec["samples"], 1_000_000)
    if samples > 1 and not any("values" not in d for d in normalized.values()):
        raise SpecError(f"samples = {samples}: repeats identical scenarios; random factors (uniform, loguniform, "
                        "integers, choice) are needed for samples > 1")
    seed = spec["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"seed = {seed!r}: must be a whole number >= 0")
    result = {"name": str(spec["name"]), "laws": list(laws), "robot": robot.name, **fixed, "seed": seed,
              "samples": samples, "chunk_size": _positive_int("chunk_size", spec["chunk_size"], 100_000),
              "factors": normalized, "overrides": _config_overrides(spec["config"], base)}
    count = scenario_count(result)
    if count > MAX_SCENARIOS:
        raise SpecError(f"the design has {count} scenarios; at most {MAX_SCENARIOS} are allowed")
    return result


def load_spec(path):
    """The normalized spec of a YAML file (``SpecError`` for a missing file, bad YAML, bad content)."""
    path = Path(path)
    return normalize(read_yaml(path, "sweep spec", SpecError), path.parent)


def spec_hash(spec):
    """SHA-256 of the normalized spec (canonical JSON): a resume must see the same one."""
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def grid_factors(spec):
    """[(name, values)] of the grid factors, structural ones first (they vary slowest)."""
    table = factor_table(robot_from(spec["robot"], SpecError))
    grids = [(name, d["values"]) for name, d in spec["factors"].items() if "values" in d]
    return sorted(grids, key=lambda item: not table[item[0]].structural)


def random_factors(spec):
    """[(name, {kind: argument})] of the random factors, sorted by name (the order they are drawn in)."""
    return sorted((name, d) for name, d in spec["factors"].items() if "values" not in d)


def case_count(spec):
    return math.prod(len(values) for _, values in grid_factors(spec)) * spec["samples"]


def scenario_count(spec):
    return case_count(spec) * len(spec["laws"])
