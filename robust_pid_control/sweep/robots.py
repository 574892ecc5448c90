"""The robots a sweep can run: what the factors need to know about each.

A robot says its joints, the physical parameters a nominal-model error applies to, where a
payload goes, and whether the batched engine (batch.py) can run it. The paper's arm runs
batched; the shipped URDF arms (UR5, Panda: their config/robots/<name>/ files, payload on their
configured link) run through ``run_offline`` one by one, and have barycentric estimates whose
physical consistency the rows report (issue 24).
"""

from dataclasses import dataclass
from functools import cached_property


@dataclass(frozen=True)
class PaperArm:
    """The 2-link planar arm of the paper (eqs. 40, 41; node parameters ``plant.*``, ``nominal.*``)."""

    name: str = "paper_arm"
    joint_names: tuple = ("joint1", "joint2")
    model_parameters: tuple = ("r1", "r2", "m1", "m2")
    batched: bool = True
    config_robot: str = None     # experiment_parameters' robot: the built-in closed form
    n_parameters: int = 3
    barycentric: bool = False

    def apply_nominal_error(self, parameters, errors):
        """nominal.p = plant.p × (1 + error_p) for each {p: relative error} (the plant keeps its own)."""
        arm, controller = parameters["arm_sim"], parameters["controller"]
        for name, error in errors.items():
            controller[f"nominal.{name}"] = float(arm[f"plant.{name}"]) * (1.0 + error)

    def apply_payload(self, parameters, kg):
        """A point mass at the tool, carried by the tip mass m2 of the plant only."""
        parameters["arm_sim"]["plant.m2"] = float(parameters["arm_sim"]["plant.m2"]) + kg


@dataclass(frozen=True)
class ShippedArm:
    """A shipped URDF robot with its config/robots/<name>/ files; the nominal model is its URDF."""

    name: str
    batched: bool = False
    model_parameters: tuple = ()       # no nominal_error.* factors: the URDF is the nominal model
    barycentric: bool = True

    @property
    def config_robot(self):
        return self.name

    @cached_property
    def _arm(self):
        from robust_pid_control.core.robots import load_arm  # Pinocchio only when a sweep runs one
        return load_arm(self.name)

    @property
    def joint_names(self):
        return tuple(self._arm.joint_names)

    @property
    def n_parameters(self):
        return self._arm.n_parameters

    def apply_nominal_error(self, parameters, errors):
        if errors:
            raise ValueError(f"robot {self.name}: no nominal_error.* factors (its nominal model is its URDF)")

    def apply_payload(self, parameters, kg):
        """The payload of its sim.yaml (on its configured link) with ``kg``, unknown to the controller."""
        parameters["arm_sim"]["payload.mass"] = float(kg)


ROBOTS = {robot.name: robot for robot in (PaperArm(), ShippedArm("ur5"), ShippedArm("panda"))}


def robot_from(name, error=ValueError):
    """The robot registered under ``name``; ``error`` (an exception class) names the valid ones."""
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        raise error(f"robot = {name!r}: unknown robot; valid: {', '.join(ROBOTS)}") from None
