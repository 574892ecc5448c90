"""The robots a sweep can run: what the factors need to know about each.

A robot says its joints, the physical parameters a nominal-model error applies to, where a
payload goes, and whether the batched engine (batch.py) can run it. The paper's arm is the only
one today; a URDF robot plugs in by adding an entry to ``ROBOTS`` whose ``apply_*`` methods write
its node parameters (its scenarios then run through ``run_offline`` one by one, or batched once
its model offers the batched methods batch.py asks for).
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperArm:
    """The 2-link planar arm of the paper (eqs. 40, 41; node parameters ``plant.*``, ``nominal.*``)."""

    name: str = "paper_arm"
    joint_names: tuple = ("joint1", "joint2")
    model_parameters: tuple = ("r1", "r2", "m1", "m2")
    batched: bool = True

    def apply_nominal_error(self, parameters, errors):
        """nominal.p = plant.p × (1 + error_p) for each {p: relative error} (the plant keeps its own)."""
        arm, controller = parameters["arm_sim"], parameters["controller"]
        for name, error in errors.items():
            controller[f"nominal.{name}"] = float(arm[f"plant.{name}"]) * (1.0 + error)

    def apply_payload(self, parameters, kg):
        """A point mass at the tool, carried by the tip mass m2 of the plant only."""
        parameters["arm_sim"]["plant.m2"] = float(parameters["arm_sim"]["plant.m2"]) + kg


ROBOTS = {robot.name: robot for robot in (PaperArm(),)}


def robot_from(name, error=ValueError):
    """The robot registered under ``name``; ``error`` (an exception class) names the valid ones."""
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        raise error(f"robot = {name!r}: unknown robot; valid: {', '.join(ROBOTS)}") from None
