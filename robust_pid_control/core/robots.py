"""The robots that ship (``robot`` parameter / ``--robot``) and where their URDFs and configs are.

``two_link_paper`` and ``three_link_planar`` are this package's URDFs (``urdf/``, installed under
``share/robust_pid_control/urdf/``); ``ur5`` and ``panda`` come from ``example-robot-data`` (PyPI
wheel, or its ROS package on a ROS install). Each has ``config/robots/<name>.yaml``: gains for
the laws, a reference inside its joint limits, its disturbance and (UR5, Panda) a payload the
nominal model does not know. A ``robot`` value that is not a shipped name is a URDF file path.
"""

import os
import sys
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from robust_pid_control.core.urdf_model import Payload, UrdfArm, UrdfError

PACKAGE = "robust_pid_control"


@dataclass(frozen=True)
class Robot:
    """A shipped robot: its URDF (``package`` share, relative ``path``) and the joints it locks."""

    name: str
    package: str
    path: str
    locked_joints: dict = field(default_factory=dict)
    description: str = ""


ROBOTS = {robot.name: robot for robot in (
    Robot("two_link_paper", PACKAGE, "urdf/two_link_paper.urdf",
          description="the paper's 2-link planar arm (Sec. 4), point masses at the tips"),
    Robot("three_link_planar", PACKAGE, "urdf/three_link_planar.urdf",
          description="a 3-link planar arm of uniform rods"),
    Robot("ur5", "example-robot-data", "robots/ur_description/urdf/ur5_robot.urdf",
          description="Universal Robots UR5 (example-robot-data)"),
    Robot("panda", "example-robot-data", "robots/panda_description/urdf/panda.urdf",
          locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
          description="Franka Emika Panda (example-robot-data), fingers locked"),
)}


def _share_directories(package):
    """Candidate share directories of ``package``: a source checkout (this package), the ament
    index (a ROS install), then the Python prefix (pip wheels: example-robot-data is a cmeel wheel)."""
    if package == PACKAGE:
        yield Path(__file__).resolve().parents[2]
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        pass
    else:
        try:
            yield Path(get_package_share_directory(package))
        except (PackageNotFoundError, ValueError, OSError):   # OSError: no AMENT_PREFIX_PATH
            pass
    for prefix in dict.fromkeys((sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep))):
        if prefix:
            yield Path(prefix) / "share" / package
    if package == "example-robot-data":
        try:
            from importlib.metadata import PackageNotFoundError as NotInstalled
            from importlib.metadata import distribution
            yield Path(distribution(package).locate_file("cmeel.prefix/share/example-robot-data"))
        except NotInstalled:
            pass


def share_file(package, relative):
    """The installed file ``relative`` of ``package``'s share; UrdfError naming where it looked."""
    looked = []
    for directory in _share_directories(package):
        candidate = directory / relative
        if candidate.is_file():
            return candidate
        looked.append(str(directory))
    hint = " (pip install example-robot-data, or apt install ros-$ROS_DISTRO-example-robot-data)" \
        if package == "example-robot-data" else ""
    raise UrdfError(f"cannot find {relative} of package {package}{hint}; looked in: {', '.join(looked)}")


def robot_urdf_path(name):
    return share_file(ROBOTS[name].package, ROBOTS[name].path)


def robot_config_files(name, law):
    """config/robots/<name>/sim.yaml (arm_sim, trajectory and the controller's robot) and
    config/robots/<name>/<law>.yaml (the law's gains) of a shipped robot."""
    return [share_file(PACKAGE, f"config/robots/{name}/{file}.yaml") for file in ("sim", law)]


def is_shipped(robot):
    return robot in ROBOTS


def looks_like_path(robot):
    return robot.endswith(".urdf") or os.sep in robot


def resolve(robot="", robot_description=""):
    """(URDF XML, source, locked joints) for the ``robot`` / ``robot_description`` parameters
    (the description wins); None when both are empty (the paper's closed-form arm)."""
    if robot_description:
        return robot_description, "robot_description", {}
    if not robot:
        return None
    if robot in ROBOTS:
        path, locked = robot_urdf_path(robot), ROBOTS[robot].locked_joints
    elif looks_like_path(robot):
        path, locked = Path(robot), {}
    else:
        raise UrdfError(f"robot = {robot!r}: not a shipped robot ({', '.join(ROBOTS)}) nor a URDF file path (*.urdf)")
    try:
        return path.read_text(encoding="utf-8"), str(path), locked
    except OSError as error:
        raise UrdfError(f"robot = {robot!r}: cannot read URDF file {path}: {error.strerror}") from None


@lru_cache(maxsize=16)
def _cached_arm(xml, source, locked, payload, mass_scale):
    return UrdfArm(xml, source, dict(locked), payload, mass_scale)


def load_urdf(xml, source):
    """The ``UrdfArm`` of URDF text ``xml`` (cached by text), ``source`` naming it in errors."""
    return _cached_arm(xml, source, (), None, 1.0)


def load_arm(robot="", robot_description="", locked_joints=(), payload=None, mass_scale=1.0):
    """The ``UrdfArm`` for these parameters (cached: the nodes validate parameters often), or
    None for the closed-form arm. ``locked_joints``: extra names to lock at 0."""
    resolved = resolve(robot, robot_description)
    if resolved is None:
        return None
    xml, source, locked = resolved
    locked = {**locked, **dict.fromkeys(locked_joints, 0.0)}
    return _cached_arm(xml, source, tuple(sorted(locked.items())), payload, float(mass_scale))


__all__ = ["ROBOTS", "Payload", "Robot", "UrdfError", "load_arm", "resolve", "robot_config_files"]
