"""MuJoCo as the plant (issue 23): an engine independent of the controller's model, with the joint
effects a real arm has and the model does not — rotor inertia (armature), viscous damping,
Coulomb friction (frictionloss) and joint limits.

The MjModel is compiled by MuJoCo from the same URDF the Pinocchio plant uses (``UrdfArm``'s own
arguments: locked joints become fixed joints, ``mass_scale`` scales every inertial, the payload is
merged into its link's inertial), with visual and collision elements dropped and a
``<mujoco><compiler fusestatic="false" balanceinertia="false" discardvisual="true"/></mujoco>``
extension injected, so bodies keep the URDF's frames and inertias as written. Collisions are off
(no geoms). A point mass (zero rotational inertia, the paper arm) gets ``POINT_MASS_INERTIA`` on
its diagonal: MuJoCo refuses a moving body with zero inertia (mjMINVAL); it moves M by < 1e-11.

``MujocoEngine.step`` integrates eq. (1) + the effects over one control period with τ held: MuJoCo
steps of period/substeps with its ``integrator``, τ − u(t, e, ė) in ``qfrc_applied`` held over each
step (u evaluated at the step's start: MuJoCo's RK4 holds applied forces over its stages, where the
package's own RK4 re-evaluates u at every stage — the one modelling difference when effects are off).
No rclpy, and ``mujoco`` is imported on first use: the package runs without it.
"""

import math
import os
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass

import numpy as np

MUJOCO_INSTALL = "pip install mujoco (or: make venv, which installs requirements-dev.txt)"
INTEGRATORS = ("rk4", "implicitfast", "euler")
POINT_MASS_INERTIA = 1e-12      # kg·m², on each diagonal entry of a zero (point-mass) inertia
COMPILER = {"fusestatic": "false", "balanceinertia": "false", "discardvisual": "true"}
mujoco = None   # the mujoco module, imported by import_mujoco when a MuJoCo plant is first built


class MujocoError(ValueError):
    """MuJoCo cannot give the plant asked for; the message names the robot, joint or value."""


def import_mujoco():
    """The ``mujoco`` module; MujocoError with the install line when it cannot be imported."""
    global mujoco
    if mujoco is None:
        # Rendering (analysis/render.py) is offscreen: EGL unless the user chose (GL is bound at import).
        os.environ.setdefault("MUJOCO_GL", "egl")
        try:
            import mujoco as module
        except ImportError as error:
            raise MujocoError(f"plant.engine = 'mujoco' needs the Python package mujoco, which cannot be "
                              f"imported ({error}): {MUJOCO_INSTALL}; plant.engine: model runs without it") from None
        mujoco = module
    return mujoco


@dataclass(frozen=True)
class JointEffects:
    """Per-joint effects of the MuJoCo plant, in model joint order: armature kg·m² (rotor inertia
    added to M's diagonal), damping N·m·s/rad (viscous, τ = −d q̇), frictionloss N·m (Coulomb,
    MuJoCo's dry-friction constraint), and ``joint_limits``: the URDF's <limit lower upper> enforced."""

    armature: tuple
    damping: tuple
    frictionloss: tuple
    joint_limits: bool = False

    @classmethod
    def none(cls, n):
        return cls((0.0,) * n, (0.0,) * n, (0.0,) * n, False)


def _floats(text, count, default=0.0):
    values = [float(v) for v in (text or "").split()]
    return values if len(values) == count else [default] * count


def _rotation_rpy(roll, pitch, yaw):
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _read_inertial(link):
    """(mass, com (3,), inertia about the com in the link frame (3, 3)) of a link (0 without one)."""
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    origin = inertial.find("origin")
    com = np.array(_floats(None if origin is None else origin.get("xyz"), 3))
    rotation = _rotation_rpy(*_floats(None if origin is None else origin.get("rpy"), 3))
    mass_element, inertia_element = inertial.find("mass"), inertial.find("inertia")
    mass = float(mass_element.get("value", 0.0)) if mass_element is not None else 0.0
    i = {key: float(inertia_element.get(key, 0.0)) if inertia_element is not None else 0.0 for key in _INERTIA_KEYS}
    tensor = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]],
                       [i["ixz"], i["iyz"], i["izz"]]])
    return mass, com, rotation @ tensor @ rotation.T


def _write_inertial(link, mass, com, inertia):
    """Replace the link's <inertial> by (mass, com, inertia about the com, link-frame axes)."""
    for old in link.findall("inertial"):
        link.remove(old)
    if mass <= 0:
        return
    if np.linalg.eigvalsh(inertia).min() < POINT_MASS_INERTIA:     # MuJoCo refuses zero inertia
        inertia = inertia + POINT_MASS_INERTIA * np.eye(3)
    inertial = ElementTree.SubElement(link, "inertial")
    ElementTree.SubElement(inertial, "origin", xyz=" ".join(repr(float(v)) for v in com), rpy="0 0 0")
    ElementTree.SubElement(inertial, "mass", value=repr(float(mass)))
    (ixx, ixy, ixz), (_, iyy, iyz), (_, _, izz) = inertia
    ElementTree.SubElement(inertial, "inertia", **{key: repr(float(value)) for key, value in
                                                   zip(_INERTIA_KEYS, (ixx, ixy, ixz, iyy, iyz, izz), strict=True)})


def _point_inertia(offset):
    """Inertia of a unit point mass at ``offset`` about the origin: |d|² I − d dᵀ."""
    return float(offset @ offset) * np.eye(3) - np.outer(offset, offset)


def mujoco_urdf(xml, source, locked, payload, mass_scale):
    """The URDF text MuJoCo compiles for the plant ``UrdfArm(xml, source, locked, payload, mass_scale)``."""
    root = ElementTree.fromstring(xml)
    for element in list(root):
        if element.tag in ("mujoco", "gazebo", "transmission"):
            root.remove(element)
    for joint in root.iter("joint"):
        name = joint.get("name")
        if name in locked:
            if float(locked[name]) != 0.0:
                raise MujocoError(f"robot from {source}: locked joint {name!r} at {locked[name]}: the MuJoCo "
                                  "plant locks joints at 0 only")
            joint.set("type", "fixed")
            for child in joint.findall("mimic"):
                joint.remove(child)
    links = {link.get("name"): link for link in root.iter("link")}
    for link in links.values():
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
        mass, com, inertia = _read_inertial(link)
        _write_inertial(link, mass_scale * mass, com, mass_scale * inertia)
    if payload is not None and payload.mass > 0:
        if payload.link not in links:
            raise MujocoError(f"payload.link = {payload.link!r} is not a link of the URDF from {source}")
        link = links[payload.link]
        mass, com, inertia = _read_inertial(link)
        point = np.asarray(payload.com, dtype=float)
        total = mass + payload.mass
        center = (mass * com + payload.mass * point) / total
        # Parallel axes: both about the common centre of mass.
        inertia = inertia + mass * _point_inertia(com - center) + payload.mass * _point_inertia(point - center)
        _write_inertial(link, total, center, inertia)
    extension = ElementTree.SubElement(root, "mujoco")
    ElementTree.SubElement(extension, "compiler", **COMPILER)
    return ElementTree.tostring(root, encoding="unicode")


def paper_arm_urdf(xml, r1, r2, m1, m2):
    """urdf/two_link_paper.urdf (``xml``) with link lengths r1, r2 (m) and tip masses m1, m2 (kg):
    the closed-form arm of eqs. (40)–(41) with the ``plant.*`` parameters, as a URDF."""
    root = ElementTree.fromstring(xml)
    links = {link.get("name"): link for link in root.iter("link")}
    joints = {joint.get("name"): joint for joint in root.iter("joint")}
    for link, length, mass in (("link1", r1, m1), ("link2", r2, m2)):
        inertial = links[link].find("inertial")
        inertial.find("origin").set("xyz", f"{float(length)!r} 0 0")
        inertial.find("mass").set("value", repr(float(mass)))
    joints["joint2"].find("origin").set("xyz", f"{float(r1)!r} 0 0")
    joints["tip_joint"].find("origin").set("xyz", f"{float(r2)!r} 0 0")
    return ElementTree.tostring(root, encoding="unicode")


class MujocoEngine:
    """The plant ``arm`` (a ``UrdfArm``: its URDF, locks, payload, mass scale) compiled by MuJoCo,
    with ``effects`` (``JointEffects``; None = none) and ``integrator`` (one of ``INTEGRATORS``).

    Joint vectors are in ``arm.joint_names`` order. ``step`` is what ``ArmPlant`` calls; the
    accessors (``mass_matrix``, ``bias``, ``gravity``) are MuJoCo's M(q) (+ armature), C(q, q̇) q̇ + G(q)
    and G(q), for parity checks against Pinocchio. ``gravity``: g in m/s² along −z (None: the URDF
    convention, 9.81, as Pinocchio's)."""

    def __init__(self, arm, effects=None, integrator="rk4", gravity=None):
        mj = import_mujoco()
        if integrator not in INTEGRATORS:
            raise MujocoError(f"mujoco.integrator = {integrator!r}: must be one of {', '.join(INTEGRATORS)}")
        xml, source, locked, payload, scale = arm._arguments
        self.source, self.joint_names, self.integrator = source, list(arm.joint_names), integrator
        try:
            model = mj.MjModel.from_xml_string(mujoco_urdf(xml, source, locked, payload, scale))
        except ValueError as error:     # mujoco's compile errors
            raise MujocoError(f"MuJoCo cannot compile the URDF from {source}: {' '.join(str(error).split())}") from None
        names = [model.joint(j).name for j in range(model.njnt)]
        if sorted(names) != sorted(self.joint_names) or model.nq != model.nv:
            raise MujocoError(f"URDF from {source}: MuJoCo's joints {names} are not the plant's {self.joint_names}")
        joints = [names.index(name) for name in self.joint_names]
        self._qpos = np.array([model.jnt_qposadr[j] for j in joints])
        self._dof = np.array([model.jnt_dofadr[j] for j in joints])
        self._identity = bool(np.array_equal(self._qpos, np.arange(len(joints)))
                              and np.array_equal(self._dof, np.arange(len(joints))))
        if gravity is not None:
            model.opt.gravity[:] = (0.0, 0.0, -float(gravity))
        model.opt.integrator = {"rk4": mj.mjtIntegrator.mjINT_RK4, "euler": mj.mjtIntegrator.mjINT_EULER,
                                "implicitfast": mj.mjtIntegrator.mjINT_IMPLICITFAST}[integrator]
        effects = effects or JointEffects.none(len(joints))
        for name, values in (("armature", effects.armature), ("damping", effects.damping),
                             ("frictionloss", effects.frictionloss)):
            getattr(model, f"dof_{name}")[self._dof] = values
        # The URDF's limits are MuJoCo joint ranges; off unless asked (the Pinocchio plant has none).
        model.jnt_limited[joints] = [bool(effects.joint_limits and model.jnt_limited[j]) for j in joints]
        self.effects, self.model, self.data = effects, model, mj.MjData(model)
        self._mj = mj
        self._timestep_ns = None

    def _set_state(self, q, qd):
        data = self.data
        if self._identity:
            data.qpos[:], data.qvel[:] = q, qd
        else:
            data.qpos[self._qpos], data.qvel[self._dof] = q, qd

    def _forward(self, q, qd):
        self._set_state(q, qd)
        self._mj.mj_forward(self.model, self.data)

    def mass_matrix(self, q):
        """M(q) + diag(armature), (n, n)."""
        self._forward(q, np.zeros(len(self._dof)))
        full = np.zeros((self.model.nv, self.model.nv))
        self._mj.mj_fullM(self.model, self.data, full)
        return full[np.ix_(self._dof, self._dof)]

    def bias(self, q, qd):
        """C(q, q̇) q̇ + G(q) (MuJoCo's qfrc_bias; damping and friction are not in it)."""
        self._forward(q, qd)
        return self.data.qfrc_bias[self._dof].copy()

    def gravity(self, q):
        return self.bias(q, np.zeros(len(self._dof)))

    def step(self, t_ns, period_ns, q, qd, tau, disturbance_at, substeps=1):
        """State (q, q̇) one period after ``t_ns`` with τ held: ``substeps`` MuJoCo steps, each with
        τ − u in ``qfrc_applied``, u = ``disturbance_at(t_ns, q, q̇)`` at the step's start (None: no u)."""
        mj, model, data = self._mj, self.model, self.data
        h_ns = period_ns // substeps
        tau = np.asarray(tau, dtype=float)
        self._set_state(q, qd)
        for i in range(substeps):
            step_ns = h_ns if i < substeps - 1 else period_ns - (substeps - 1) * h_ns
            if step_ns != self._timestep_ns:
                model.opt.timestep, self._timestep_ns = step_ns * 1e-9, step_ns
            start_ns = t_ns + i * h_ns
            if disturbance_at is None:
                force = tau
            else:
                state = (data.qpos[self._qpos], data.qvel[self._dof]) if i else (q, qd)
                force = tau - np.asarray(disturbance_at(start_ns, *state), dtype=float)
            if self._identity:
                data.qfrc_applied[:] = force
            else:
                data.qfrc_applied[self._dof] = force
            mj.mj_step(model, data)
        return data.qpos[self._qpos].copy(), data.qvel[self._dof].copy()
