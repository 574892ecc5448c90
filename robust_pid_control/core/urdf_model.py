"""Any fixed-base URDF arm as a ``ManipulatorModel`` (eq. 1), computed by Pinocchio.

M(q) by CRBA, C(q, q̇) in the Christoffel form (Pinocchio's ``computeCoriolisMatrix``, so
Ṁ − 2C is skew: property (B2) the proofs of (12) and (35) use), G(q), and the Slotine–Li
regressor of eq. (5) with P = the barycentric parameters of every moving body stacked, 10 per
body in the order of Pinocchio's ``Inertia.toDynamicParameters``:
[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] (inertia about the joint frame's origin).

Pinocchio's joint-torque regressor Y(q, v, a) has Y P = M a + C(q, v) v + G: quadratic in v.
Because the Christoffel C(q, v) w is a symmetric bilinear form in (v, w), polarisation gives the
two-velocity regressor from two evaluations:

    Ψ(q, q̇, q̇_r, q̈_r) = 2 Y(q, (q̇ + q̇_r) / (2√2), q̈_r / 2) − Y(q, (q̇ − q̇_r) / 2, 0)

(the gravity columns enter with 2 − 1 = 1, the accelerations with 2 · ½, and the velocity terms as
¼[B(q̇+q̇_r) − B(q̇−q̇_r)] = C(q, q̇) q̇_r). test_urdf_model.py checks it against the three-call form
Y(q, 0, q̈_r) + ¼[Y(q, q̇+q̇_r, 0) − Y(q, q̇−q̇_r, 0)] and against M q̈_r + C q̇_r + G.

Continuous joints (nq = 2, nv = 1 in Pinocchio) are handled: q stays one angle per joint here and
is mapped to (cos q, sin q) for Pinocchio. Locked joints (Panda's fingers) are removed by
``buildReducedModel``; their bodies are merged into their parents. A payload (point mass on a
named link) and a mass scaling make a true plant that differs from the nominal URDF.
"""

import math
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass

import numpy as np

from robust_pid_control.core.model import ManipulatorModel

PINOCCHIO_INSTALL = "pip install pin, or apt install ros-jazzy-pinocchio"
pin = None  # the pinocchio module, imported by _import_pinocchio when a URDF is first built


def _import_pinocchio():
    """Import Pinocchio on first use: the paper's closed-form arm (no URDF) runs without it."""
    global pin
    if pin is None:
        try:
            import pinocchio
        except ImportError as error:
            raise UrdfError(f"a URDF robot needs Pinocchio, which cannot be imported ({error}): "
                            f"{PINOCCHIO_INSTALL}; the closed-form paper arm (robot unset) runs without it") from None
        pin = pinocchio


PARAMETERS_PER_BODY = 10
# Pinocchio's Inertia.toDynamicParameters order (test_urdf_model.py checks it numerically).
BODY_PARAMETER_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
_ONE_DOF = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
            "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}
_CONTINUOUS = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned"}


class UrdfError(ValueError):
    """The URDF (or what was asked of it) cannot give a model; the message names the problem."""


@dataclass(frozen=True)
class Payload:
    """A point mass ``mass`` (kg) at ``com`` (m, in the frame of link ``link``) the plant carries."""

    link: str
    mass: float
    com: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not (math.isfinite(self.mass) and self.mass >= 0):
            raise UrdfError(f"payload.mass = {self.mass!r}: must be a finite number >= 0 kg")
        if len(self.com) != 3 or not all(math.isfinite(v) for v in self.com):
            raise UrdfError(f"payload.com = {list(self.com)}: must be 3 finite numbers (x, y, z in m)")


def _parse_xml(xml, source):
    """The URDF's root element; UrdfError when it does not parse or is not a <robot>."""
    try:
        root = ElementTree.fromstring(xml)
    except ElementTree.ParseError as error:
        raise UrdfError(f"URDF from {source} does not parse: {error}") from None
    if root.tag != "robot":
        raise UrdfError(f"URDF from {source}: the root element is <{root.tag}>, expected <robot>")
    return root


def _build(xml, source):
    _import_pinocchio()
    root = _parse_xml(xml, source)
    for joint in root.iter("joint"):
        kind = joint.get("type")
        if kind in ("floating", "planar"):
            raise UrdfError(f"URDF from {source}: joint {joint.get('name')!r} is {kind}: only fixed-base "
                            "arms are supported (a floating base is not; fix the base to the world)")
    try:
        model = pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError) as error:
        reason = " ".join(str(error).split())
        raise UrdfError(f"URDF from {source} does not parse: {reason}") from None
    mimics = {j.get("name"): j.find("mimic").get("joint") for j in root.iter("joint") if j.find("mimic") is not None}
    return model, mimics


def _lock(model, locked, source):
    """The reduced model with the joints ``locked`` ({name: position}) fixed."""
    if not locked:
        return model
    q_lock = pin.neutral(model)
    ids = []
    for name, position in locked.items():
        if not model.existJointName(name):
            valid = ", ".join(model.names[j] for j in range(1, model.njoints))
            raise UrdfError(f"locked joint {name!r} is not a joint of the URDF from {source}; valid: {valid}")
        joint_id = model.getJointId(name)
        joint = model.joints[joint_id]
        if joint.nq != 1:
            raise UrdfError(f"locked joint {name!r}: only 1-DOF joints can be locked at a position")
        q_lock[joint.idx_q] = float(position)
        ids.append(joint_id)
    return pin.buildReducedModel(model, ids, q_lock)


def _link_frame(model, link, source):
    if not model.existBodyName(link):
        bodies = ", ".join(f.name for f in model.frames if f.type == pin.FrameType.BODY)
        raise UrdfError(f"payload.link = {link!r} is not a link of the URDF from {source}; valid: {bodies}")
    return model.frames[model.getBodyId(link)]


def _moving_links(model, joint_id):
    """The URDF links carried by joint ``joint_id`` (its body frames)."""
    return [f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == joint_id]


class UrdfArm(ManipulatorModel):
    """A fixed-base URDF arm: M, C (Christoffel), G, the regressor Ψ of eq. (5) and P, by Pinocchio.

    Build it with ``from_xml`` or ``from_file``. Joint vectors are (n,) in the order of
    ``joint_names`` (the URDF's movable, unlocked joints, parents before children): rad for
    revolute and continuous joints, m for prismatic ones."""

    barycentric = True

    def __init__(self, xml, source="robot_description", locked_joints=None, payload=None, mass_scale=1.0):
        """``xml``: the URDF text; ``source`` names it in errors. ``locked_joints``: {name: position}
        (or names, locked at 0) removed from the model. ``mass_scale``: every body's mass and inertia
        multiplied by it; then ``payload`` (a ``Payload``, not scaled) is added to its link.
        UrdfError on bad input."""
        if isinstance(locked_joints, (list, tuple)):
            locked_joints = dict.fromkeys(locked_joints, 0.0)
        locked = dict(locked_joints or {})
        if not (math.isfinite(mass_scale) and mass_scale > 0):
            raise UrdfError(f"mass_scale = {mass_scale!r}: must be a finite number > 0")
        self._arguments = (xml, source, locked, payload, float(mass_scale))
        self.source = source
        model, mimics = _build(xml, source)
        for name, leader in mimics.items():
            if name not in locked:
                raise UrdfError(f"URDF from {source}: joint {name!r} mimics {leader!r}; mimic joints are not "
                                f"supported: lock it (locked_joints: {name})")
        model = _lock(model, locked, source)
        self._check_joints(model)
        self._check_masses(model)
        if mass_scale != 1.0:
            for j in range(1, model.njoints):
                scaled = mass_scale * model.inertias[j].toDynamicParameters()
                model.inertias[j] = pin.Inertia.FromDynamicParameters(scaled)
        if payload is not None and payload.mass > 0:
            frame = _link_frame(model, payload.link, source)
            point = pin.Inertia(payload.mass, np.asarray(payload.com, dtype=float), np.zeros((3, 3)))
            model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + frame.placement.act(point)
        self.model, self.data = model, model.createData()
        self.n_joints = model.nv
        self.n_parameters = PARAMETERS_PER_BODY * self.n_joints
        self.joint_names = [model.names[j] for j in range(1, model.njoints)]
        self.parameter_names = [f"{joint}.{p}" for joint in self.joint_names for p in BODY_PARAMETER_NAMES]
        self._zero = np.zeros(self.n_joints)
        self._limits()
        probe = pin.crba(model, self.data, pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq)))
        # Pinocchio 4's Python crba returns the whole symmetric M; older versions the upper triangle.
        self._crba_full = bool(np.array_equal(probe, probe.T) and np.any(np.tril(probe, -1)))
        self._check_mass_matrix()

    @classmethod
    def from_file(cls, path, **kwargs):
        """The arm of the URDF file ``path`` (see ``__init__`` for the keyword arguments)."""
        try:
            with open(path, encoding="utf-8") as file:
                xml = file.read()
        except OSError as error:
            raise UrdfError(f"cannot read URDF file {path}: {error.strerror}") from None
        return cls(xml, source=str(path), **kwargs)

    def __reduce__(self):           # Pinocchio's Data does not pickle: rebuild from the URDF
        xml, source, locked, payload, scale = self._arguments
        return (_rebuild, (xml, source, locked, payload, scale))

    def __repr__(self):
        return f"UrdfArm({self.model.name!r}, {self.n_joints} joints, from {self.source})"

    # -- validation ----------------------------------------------------------------------
    def _check_joints(self, model):
        self._continuous = []
        for j in range(1, model.njoints):
            kind, name = model.joints[j].shortname(), model.names[j]
            if kind in _CONTINUOUS:
                self._continuous.append(j)
            elif kind not in _ONE_DOF:
                joint = model.joints[j]
                raise UrdfError(f"URDF from {self.source}: joint {name!r} is a {kind} (nq = {joint.nq}, nv = "
                                f"{joint.nv}); only revolute, continuous and prismatic joints are supported")

    def _check_masses(self, model):
        for j in range(1, model.njoints):
            if not model.inertias[j].mass > 0:
                links = ", ".join(_moving_links(model, j)) or "none"
                raise UrdfError(f"URDF from {self.source}: the body moved by joint {model.names[j]!r} (links: {links}) "
                                "has zero mass: every moving link needs an <inertial> with mass > 0")

    def _check_mass_matrix(self):
        smallest = np.linalg.eigvalsh(self.mass_matrix(self.neutral_position())).min()
        if not smallest > 1e-12:
            raise UrdfError(f"URDF from {self.source}: M(q) is singular at q = 0 (smallest eigenvalue "
                            f"{smallest:.3g}): some joint moves no inertia; give its links an <inertia>")

    # -- configuration -------------------------------------------------------------------
    def _limits(self):
        model = self.model
        lower = np.full(self.n_joints, -np.inf)
        upper = np.full(self.n_joints, np.inf)
        self._continuous_v = [model.joints[j].idx_v for j in self._continuous]
        self._continuous_q = [model.joints[j].idx_q for j in self._continuous]
        regular = [j for j in range(1, model.njoints) if j not in self._continuous]
        self._regular_v = [model.joints[j].idx_v for j in regular]
        self._regular_q = [model.joints[j].idx_q for j in regular]
        lower[self._regular_v] = model.lowerPositionLimit[self._regular_q]
        upper[self._regular_v] = model.upperPositionLimit[self._regular_q]
        self.position_limits = np.column_stack((lower, upper))
        self.velocity_limit = np.array(model.velocityLimit, dtype=float)
        self.effort_limit = np.array(model.effortLimit, dtype=float)

    def neutral_position(self):
        """q = 0 clipped into the joint limits, (n,)."""
        return np.clip(self._zero, self.position_limits[:, 0], self.position_limits[:, 1])

    def configuration(self, q):
        """Pinocchio's configuration vector for joint positions q: (cos q, sin q) for continuous joints."""
        q = np.asarray(q, dtype=float)
        if not self._continuous:
            return q
        configuration = np.empty(self.model.nq)
        configuration[self._regular_q] = q[self._regular_v]
        angles = q[self._continuous_v]
        configuration[self._continuous_q] = np.cos(angles)
        configuration[[i + 1 for i in self._continuous_q]] = np.sin(angles)
        return configuration

    # -- dynamics ------------------------------------------------------------------------
    def parameters(self):
        """P: the barycentric parameters of every moving body, (10 n,) (order: ``parameter_names``)."""
        return np.concatenate([self.model.inertias[j].toDynamicParameters() for j in range(1, self.model.njoints)])

    def mass_matrix(self, q):
        """M(q) by CRBA, (n, n), kg·m² (mirrored from the upper triangle where Pinocchio fills only that)."""
        matrix = pin.crba(self.model, self.data, self.configuration(q))
        if self._crba_full:
            return matrix.copy()
        upper = np.triu(matrix)
        return upper + np.triu(upper, 1).T

    def coriolis_matrix(self, q, qd):
        """C(q, q̇) in the Christoffel form, (n, n): Ṁ − 2C is skew (B2)."""
        qd = np.asarray(qd, dtype=float)
        return pin.computeCoriolisMatrix(self.model, self.data, self.configuration(q), qd).copy()

    def gravity_vector(self, q):
        """G(q), (n,), N·m."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.configuration(q)).copy()

    def joint_torque_regressor(self, q, v, a):
        """Pinocchio's Y(q, v, a), (n, 10 n): Y P = M a + C(q, v) v + G."""
        return pin.computeJointTorqueRegressor(self.model, self.data, self.configuration(q),
                                               np.asarray(v, dtype=float), np.asarray(a, dtype=float)).copy()

    def regressor(self, q, qd, qd_k, qdd_k):
        """Ψ(q, q̇, q̇k, q̈k) of eq. (5), (n, 10 n), by the two-evaluation polarisation (module docstring)."""
        configuration = self.configuration(q)
        qd, qd_k, qdd_k = np.asarray(qd, dtype=float), np.asarray(qd_k, dtype=float), np.asarray(qdd_k, dtype=float)
        model, data = self.model, self.data
        psi = 2.0 * pin.computeJointTorqueRegressor(model, data, configuration, (qd + qd_k) * POLAR, 0.5 * qdd_k)
        psi -= pin.computeJointTorqueRegressor(model, data, configuration, 0.5 * (qd - qd_k), self._zero)
        return psi

    def inverse_dynamics(self, q, qd, qdd):
        """M q̈ + C q̇ + G by RNEA, (n,), N·m."""
        return pin.rnea(self.model, self.data, self.configuration(q), np.asarray(qd, dtype=float),
                        np.asarray(qdd, dtype=float)).copy()

    def forward_dynamics(self, q, qd, net_torque):
        """q̈ = M⁻¹ (τ − u − C q̇ − G) by the articulated-body algorithm, (n,), rad/s²."""
        return pin.aba(self.model, self.data, self.configuration(q), np.asarray(qd, dtype=float),
                       np.asarray(net_torque, dtype=float)).copy()

    def forward_dynamics_into(self, q, qd, net_torque, out):
        """``forward_dynamics`` of float arrays, written into ``out`` (n,) (the RK4 stages' slopes)."""
        out[:] = pin.aba(self.model, self.data, self.configuration(q) if self._continuous else q, qd, net_torque)


POLAR = 1.0 / (2.0 * math.sqrt(2.0))      # 1/(2√2) of the polarisation (module docstring)


def _rebuild(xml, source, locked, payload, scale):
    return UrdfArm(xml, source, locked, payload, scale)
