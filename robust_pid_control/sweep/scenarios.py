"""Scenarios of a normalized spec: their factor values (computed from the id alone, so a sweep
never holds its design in memory) and the node parameters ``simulate --config`` would run.

Scenario id s = law index × cases + case id. Case c's grid values come from c's position in the
grid (structural factors slowest); its random values from ``default_rng([seed, c])``, one draw
per random factor in name order — the same for every law.
"""

import math
from dataclasses import dataclass

import numpy as np
import yaml

from robust_pid_control.core.config import nested_parameters
from robust_pid_control.core.consistency import perturbed_body
from robust_pid_control.core.offline import experiment_parameters
from robust_pid_control.core.robots import load_arm
from robust_pid_control.sweep.robots import robot_from
from robust_pid_control.sweep.spec import case_count, grid_factors, random_factors

DISTURBANCE_COEFFICIENTS = ("disturbance.constant", "disturbance.error_gain", "disturbance.velocity_error_gain",
                            "disturbance.amplitude")


@dataclass(frozen=True)
class Scenario:
    scenario_id: int
    case_id: int
    law: str
    factors: dict          # {factor name: value}, grid and random


def _draw(rng, distribution):
    kind, argument = next(iter(distribution.items()))
    if kind == "uniform":
        return float(rng.uniform(*argument))
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(argument[0]), math.log(argument[1]))))
    if kind == "integers":
        return int(rng.integers(argument[0], argument[1], endpoint=True))
    return argument[int(rng.integers(len(argument)))]     # choice


def case_factors(spec, case_id):
    """{factor: value} of case ``case_id``."""
    grids = grid_factors(spec)
    cells = case_id // spec["samples"]
    values = {}
    for name, grid in reversed(grids):        # the last grid factor varies fastest
        cells, index = divmod(cells, len(grid))
        values[name] = grid[index]
    randoms = random_factors(spec)
    if randoms:
        rng = np.random.default_rng([spec["seed"], case_id])
        values.update((name, _draw(rng, distribution)) for name, distribution in randoms)
    return {name: values[name] for name in spec["factors"]}


def scenario(spec, scenario_id):
    cases = case_count(spec)
    if not 0 <= scenario_id < cases * len(spec["laws"]):
        raise ValueError(f"scenario {scenario_id}: this sweep has scenarios 0..{cases * len(spec['laws']) - 1}")
    law_index, case_id = divmod(scenario_id, cases)
    return Scenario(scenario_id, case_id, spec["laws"][law_index], case_factors(spec, case_id))


def settings(spec, factors):
    """The run-level settings of a scenario: duration_s, control_rate_hz, transient_s."""
    return {"duration_s": float(factors.get("duration", spec["duration"])),
            "control_rate_hz": float(factors.get("control_rate_hz", spec["control_rate_hz"])),
            "transient_s": float(factors.get("transient", spec["transient"]))}


def scenario_parameters(spec, item):
    """{node: parameters} of a scenario: the config defaults, the spec's config files, then the factors."""
    run = settings(spec, item.factors)
    robot = robot_from(spec["robot"])
    # A shipped URDF robot's files hold its gains per law (the paper arm's are the defaults).
    law = item.law if robot.config_robot else None
    parameters = experiment_parameters(law, (), run["duration_s"], run["control_rate_hz"], robot=robot.config_robot)
    for node, values in spec["overrides"].items():
        for target in parameters if node == "**" else (node,):
            if target in parameters:        # /** entries go to the nodes that have them
                parameters[target].update(values if node != "**" else
                                          {name: v for name, v in values.items() if name in parameters[target]})
    parameters["controller"]["law"] = item.law
    arm, controller, factors = parameters["arm_sim"], parameters["controller"], item.factors
    if "adaptation" in factors:
        controller["adaptation"] = factors["adaptation"]
    if factors.get("initial_estimate_error"):
        # a grid of seeds gives every other grid cell (each adaptation, each payload) the same draws
        rng = np.random.default_rng(factors.get("initial_estimate_seed", item.case_id))
        controller["p_hat0"] = perturbed_body(load_arm(robot.name).parameters(), factors["initial_estimate_error"],
                                              rng).tolist()
    if "disturbance_type" in factors:
        arm["disturbance.type"] = factors["disturbance_type"]
    if "plant" in factors:
        arm["plant.engine"] = factors["plant"]
    if "disturbance_seed" in factors:
        arm["disturbance.seed"] = factors["disturbance_seed"]
    scale = factors.get("disturbance_scale")
    if scale is not None:
        for key in DISTURBANCE_COEFFICIENTS:
            value = arm[key]
            arm[key] = [scale * float(v) for v in value] if isinstance(value, list) else scale * float(value)
    # The nominal model is the unloaded plant with the relative errors; the payload is unmodelled.
    robot.apply_nominal_error(parameters, {name.split(".", 1)[1]: value for name, value in factors.items()
                                           if name.startswith("nominal_error.")})
    if "payload" in factors:
        robot.apply_payload(parameters, factors["payload"])
    if "gain_scale" in factors:
        for key in ("kp", "kd"):
            controller[key] = [factors["gain_scale"] * float(v) for v in controller[key]]
    offsets = [factors.get(f"initial_position_offset.{joint}", factors.get("initial_position_offset", 0.0))
               for joint in robot.joint_names]
    if any(offsets):
        arm["initial_position"] = [float(q) + dq for q, dq in zip(arm["initial_position"], offsets, strict=True)]
    for factor, key in (("position_noise_sigma", "sensor_noise.position_sigma"),
                        ("velocity_noise_sigma", "sensor_noise.velocity_sigma"), ("noise_seed", "sensor_noise.seed")):
        if factor in factors:
            arm[key] = factors[factor]
    if factors.get("position_noise_sigma") or factors.get("velocity_noise_sigma"):
        if "noise_seed" not in factors:      # each case its own noise, the same for every law
            arm["sensor_noise.seed"] = item.case_id
    return parameters




def scenario_yaml(spec, item, source):
    """The scenario as a ``simulate --config`` file (all three nodes' parameters), with the command."""
    run = settings(spec, item.factors)
    document = {f"/**/{node}": {"ros__parameters": nested_parameters(values)}
                for node, values in scenario_parameters(spec, item).items()}
    header = (f"# Scenario {item.scenario_id} of the sweep in {source}: law {item.law}, case {item.case_id}\n"
              f"# factors: {item.factors}\n"
              f"# Reproduce its row: simulate --config THIS_FILE --transient {run['transient_s']!r} --json\n")
    return header + yaml.safe_dump(document, sort_keys=False, allow_unicode=True)
