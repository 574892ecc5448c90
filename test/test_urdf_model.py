"""URDF arms (core/urdf_model.py) against what we did not write: the paper's closed form (40)–(41),
Pinocchio's own M, C, G and inverse dynamics, the three-evaluation regressor of issue 13, the URDF
text read with ElementTree, and finite differences for (B2)."""

import math
import pickle
import xml.etree.ElementTree as ElementTree

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robust_pid_control.core.model import TwoLinkPlanarArm
from robust_pid_control.core.robots import ROBOTS, load_arm, robot_urdf_path
from robust_pid_control.core.urdf_model import Payload, UrdfArm, UrdfError

pytestmark = pytest.mark.core

unit = st.floats(-1.0, 1.0, allow_nan=False)


def state(arm, draw_unit, speed=3.0, acceleration=20.0):
    """(q inside the joint limits, q̇, q̇_r, q̈_r) from 4n numbers in [−1, 1]."""
    n = arm.n_joints
    values = np.array(draw_unit, dtype=float).reshape(4, n)
    lower = np.clip(arm.position_limits[:, 0], -math.pi, None)
    upper = np.clip(arm.position_limits[:, 1], None, math.pi)
    q = lower + (values[0] + 1.0) / 2.0 * (upper - lower)
    return q, speed * values[1], speed * values[2], acceleration * values[3]


def units(n):
    return st.lists(unit, min_size=4 * n, max_size=4 * n)


def pinocchio_dynamics(arm, q, qd):
    """M (CRBA, mirrored), C (computeCoriolisMatrix) and G straight from Pinocchio."""
    model, data = arm.model, model_data(arm)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    return M, pin.computeCoriolisMatrix(model, data, q, qd).copy(), pin.computeGeneralizedGravity(model, data, q).copy()


def model_data(arm):
    return arm.model.createData()


PAPER = TwoLinkPlanarArm()
PAPER_URDF = load_arm("two_link_paper")


@settings(max_examples=200, deadline=None)
@given(values=units(2))
def test_paper_urdf_gives_the_closed_form_M_C_G_of_eqs_40_41(values):
    q, qd, _, _ = state(PAPER_URDF, values, speed=20.0)
    assert np.allclose(PAPER_URDF.mass_matrix(q), PAPER.mass_matrix(q), rtol=0, atol=1e-12)
    assert np.allclose(PAPER_URDF.coriolis_matrix(q, qd), PAPER.coriolis_matrix(q, qd), rtol=0, atol=1e-12)
    assert np.allclose(PAPER_URDF.gravity_vector(q), PAPER.gravity_vector(q), rtol=0, atol=1e-12)


def test_paper_urdf_has_the_papers_links_masses_and_joints():
    assert PAPER_URDF.joint_names == ["joint1", "joint2"]
    masses = PAPER_URDF.parameters().reshape(2, 10)[:, 0]
    assert masses.tolist() == [0.5, 0.5]


def _reference_regressor(arm, q, qd, qd_r, qdd_r):
    """Issue 13's form: Y(q, 0, q̈_r) + ¼[Y(q, q̇+q̇_r, 0) − Y(q, q̇−q̇_r, 0)], Y = Pinocchio's."""
    model, data, zero = arm.model, model_data(arm), np.zeros(arm.n_joints)
    Y = lambda v, a: pin.computeJointTorqueRegressor(model, data, q, v, a).copy()   # noqa: E731
    return Y(zero, qdd_r) + 0.25 * (Y(qd + qd_r, zero) - Y(qd - qd_r, zero))


@pytest.mark.parametrize("name", list(ROBOTS))
def test_regressor_times_parameters_equals_dynamics_for_every_shipped_robot(name):
    """Ψ(q, q̇, q̇_r, q̈_r) P = M q̈_r + C(q, q̇) q̇_r + G to 1e-10 (M, C, G from Pinocchio), Ψ equals
    the three-evaluation form, and Ψ(q, q̇, q̇, q̈) P = RNEA(q, q̇, q̈)."""
    arm = load_arm(name)

    @settings(max_examples=60, deadline=None)
    @given(values=units(arm.n_joints))
    def check(values):
        q, qd, qd_r, qdd_r = state(arm, values)
        psi = arm.regressor(q, qd, qd_r, qdd_r)
        M, C, G = pinocchio_dynamics(arm, q, qd)
        assert np.abs(psi @ arm.parameters() - (M @ qdd_r + C @ qd_r + G)).max() <= 1e-10
        assert np.abs(psi - _reference_regressor(arm, q, qd, qd_r, qdd_r)).max() <= 1e-10
        rnea = pin.rnea(arm.model, model_data(arm), q, qd, qdd_r)
        assert np.abs(arm.regressor(q, qd, qd, qdd_r) @ arm.parameters() - rnea).max() <= 1e-10
        assert np.abs(arm.inverse_dynamics(q, qd, qdd_r) - rnea).max() <= 1e-10

    check()


@pytest.mark.parametrize("name", list(ROBOTS))
def test_mdot_minus_2c_is_skew_symmetric_B2_for_every_shipped_robot(name):
    """Ṁ along q̇ by central differences (h = 1e-6): Ṁ − 2C is skew, so C is the Christoffel form."""
    arm = load_arm(name)

    @settings(max_examples=40, deadline=None)
    @given(values=units(arm.n_joints))
    def check(values):
        q, qd, _, _ = state(arm, values)
        h = 1e-6
        m_dot = (arm.mass_matrix(q + h * qd) - arm.mass_matrix(q - h * qd)) / (2 * h)
        N = m_dot - 2 * arm.coriolis_matrix(q, qd)
        assert np.abs(N + N.T).max() <= 1e-6 * (1 + np.abs(m_dot).max())
        M = arm.mass_matrix(q)
        assert np.array_equal(M, M.T) and np.linalg.eigvalsh(M).min() > 0        # (B1)

    check()


@pytest.mark.parametrize("name", list(ROBOTS))
def test_forward_dynamics_inverts_inverse_dynamics(name):
    arm = load_arm(name)
    rng = np.random.default_rng(3)
    q, qd, _, qdd = state(arm, rng.uniform(-1, 1, 4 * arm.n_joints))
    tau = arm.inverse_dynamics(q, qd, qdd)
    assert np.allclose(arm.forward_dynamics(q, qd, tau), qdd, rtol=0, atol=1e-8)
    # The RK4 stages' form (into a slope row) is the same call: the same bits.
    slope = np.full(arm.n_joints, np.nan)
    arm.forward_dynamics_into(q, qd, tau, slope)
    assert np.array_equal(slope, arm.forward_dynamics(q, qd, tau))


def _inertial(link):
    """(mass, com, 3×3 inertia about the COM) of a URDF <link> (rpy = 0 in our URDFs)."""
    inertial = link.find("inertial")
    mass = float(inertial.find("mass").get("value"))
    com = np.array([float(v) for v in inertial.find("origin").get("xyz").split()])
    i = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
    inertia = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]],
                        [i["ixz"], i["iyz"], i["izz"]]])
    return mass, com, inertia


def test_parameters_are_barycentric_in_the_order_m_mc_Ixx_Ixy_Iyy_Ixz_Iyz_Izz():
    """P of three_link_planar from its URDF text by hand: per link m, m c, and the inertia about the
    joint frame origin I_c + m(‖c‖² 1 − c cᵀ) (parallel axes), in toDynamicParameters' order."""
    root = ElementTree.parse(robot_urdf_path("three_link_planar")).getroot()
    expected = []
    for name in ("link1", "link2", "link3"):
        mass, com, inertia = _inertial(next(link for link in root.iter("link") if link.get("name") == name))
        about_origin = inertia + mass * (com @ com * np.eye(3) - np.outer(com, com))
        expected += [mass, *(mass * com), about_origin[0, 0], about_origin[0, 1], about_origin[1, 1],
                     about_origin[0, 2], about_origin[1, 2], about_origin[2, 2]]
    arm = load_arm("three_link_planar")
    assert np.allclose(arm.parameters(), expected, rtol=0, atol=1e-12)
    assert arm.parameter_names[:4] == ["joint1.m", "joint1.mcx", "joint1.mcy", "joint1.mcz"]


def _links_fixed_to_the_world(root):
    """Links reached from the URDF root through fixed joints only (they never move)."""
    fixed = {link.get("name") for link in root.iter("link")} - {j.find("child").get("link") for j in root.iter("joint")}
    changed = True
    while changed:
        changed = False
        for joint in root.iter("joint"):
            child = joint.find("child").get("link")
            if joint.get("type") == "fixed" and joint.find("parent").get("link") in fixed and child not in fixed:
                fixed.add(child)
                changed = True
    return fixed


def test_panda_fingers_are_locked_and_their_mass_merged_into_the_hand():
    """Panda: 7 joints (fingers locked), and the moving bodies' masses add up to the URDF's mass
    of every link not fixed to the world (the fingers' included)."""
    arm = load_arm("panda")
    assert arm.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    root = ElementTree.parse(robot_urdf_path("panda")).getroot()
    fixed = _links_fixed_to_the_world(root)
    moving_mass = sum(float(link.find("inertial/mass").get("value")) for link in root.iter("link")
                      if link.get("name") not in fixed and link.find("inertial") is not None)
    assert arm.parameters().reshape(7, 10)[:, 0].sum() == pytest.approx(moving_mass, abs=1e-12)
    assert any("finger" in link.get("name") and link.find("inertial") is not None for link in root.iter("link"))


def test_payload_adds_a_point_mass_on_its_link():
    """UR5 + 2 kg at 5 cm along tool0's z: the gravity difference is −Jᵀ(m g) of that point (frame
    Jacobian of the unloaded model), and only the last body's mass grows, by 2 kg."""
    nominal = load_arm("ur5")
    loaded = load_arm("ur5", payload=Payload("tool0", 2.0, (0.0, 0.0, 0.05)))
    q = np.array([0.3, -1.0, 1.2, -0.5, 0.7, 0.2])
    model, data = nominal.model, model_data(nominal)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    frame = model.getFrameId("tool0")
    offset = data.oMf[frame].rotation @ np.array([0.0, 0.0, 0.05])
    J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
    point_jacobian = J[:3] - pin.skew(offset) @ J[3:]          # velocity of the point tool0 + offset
    expected = point_jacobian.T @ (2.0 * np.array([0.0, 0.0, 9.81]))
    assert np.allclose(loaded.gravity_vector(q) - nominal.gravity_vector(q), expected, rtol=0, atol=1e-10)
    mass_change = (loaded.parameters() - nominal.parameters()).reshape(6, 10)[:, 0]
    assert mass_change == pytest.approx([0, 0, 0, 0, 0, 2.0], abs=1e-12)


def test_mass_scale_scales_every_parameter():
    nominal, scaled = load_arm("three_link_planar"), load_arm("three_link_planar", mass_scale=1.3)
    assert np.allclose(scaled.parameters(), 1.3 * nominal.parameters(), rtol=1e-14, atol=0)


def test_a_urdf_arm_pickles_and_keeps_its_payload():
    arm = load_arm("ur5", payload=Payload("tool0", 1.0))
    copy = pickle.loads(pickle.dumps(arm))
    assert np.array_equal(copy.parameters(), arm.parameters()) and copy.joint_names == arm.joint_names


def _three_link_text():
    return robot_urdf_path("three_link_planar").read_text()


def test_continuous_joints_are_handled_as_one_angle_each():
    """joint2 made continuous (Pinocchio: nq = 2, nv = 1): the same M, C, G and Ψ as revolute."""
    revolute = UrdfArm(_three_link_text())
    continuous = UrdfArm(_retyped("joint2", "continuous")(_three_link_text()))
    assert continuous.model.nq == 4 and continuous.n_joints == 3
    assert continuous.position_limits[1].tolist() == [-math.inf, math.inf]
    q, qd = np.array([0.3, 2.9, -0.4]), np.array([0.5, -1.0, 2.0])
    assert np.allclose(continuous.mass_matrix(q), revolute.mass_matrix(q), rtol=0, atol=1e-13)
    assert np.allclose(continuous.coriolis_matrix(q, qd), revolute.coriolis_matrix(q, qd), rtol=0, atol=1e-13)
    assert np.allclose(continuous.regressor(q, qd, qd, qd), revolute.regressor(q, qd, qd, qd), rtol=0, atol=1e-12)


def _retyped(joint, kind):
    return lambda text: text.replace(f'<joint name="{joint}" type="revolute">', f'<joint name="{joint}" type="{kind}">')


def _without_inertial(link):
    def edit(text):
        start = text.index(f'<link name="{link}">')
        return text[:start] + f'<link name="{link}">' + text[text.index("</link>", start):]
    return edit


def _mimic(joint, leader):
    def edit(text):
        end = text.index("</joint>", text.index(f'<joint name="{joint}"'))
        return text[:end] + f'  <mimic joint="{leader}"/>\n  ' + text[end:]
    return edit


BAD_URDFS = {
    "does not parse": ("<robot name='x'><link name='a'>", "does not parse"),
    "not a robot": ("<model/>", "root element is <model>, expected <robot>"),
    "zero mass": (lambda t: t.replace('<mass value="1.5"/>', '<mass value="0"/>'),
                  r"body moved by joint 'joint2' \(links: link2\) has zero mass"),
    "no inertial": (_without_inertial("link3"), r"body moved by joint 'joint3' \(links: link3, tip\) has zero mass"),
    "floating base": (_retyped("joint1", "floating"), "joint 'joint1' is floating: only fixed-base arms"),
    "planar joint": (_retyped("joint3", "planar"), "joint 'joint3' is planar"),
    "mimic": (_mimic("joint3", "joint2"), "joint 'joint3' mimics 'joint2'; mimic joints are not supported: lock it"),
}


@pytest.mark.parametrize("case", list(BAD_URDFS))
def test_bad_urdf_gives_one_line_naming_the_problem(case):
    make, message = BAD_URDFS[case]
    text = make(_three_link_text()) if callable(make) else make
    assert text != _three_link_text()
    with pytest.raises(UrdfError, match=message) as raised:
        UrdfArm(text, source="test.urdf")
    assert "\n" not in str(raised.value)


def test_unlocked_panda_fingers_are_refused_naming_the_mimic_joint():
    text = robot_urdf_path("panda").read_text()
    with pytest.raises(UrdfError, match="joint 'panda_finger_joint2' mimics 'panda_finger_joint1'"):
        UrdfArm(text)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"locked_joints": ["elbow"]}, "locked joint 'elbow' is not a joint of the URDF .*valid: joint1, joint2, joint3"),
    ({"payload": Payload("hand", 1.0)}, "payload.link = 'hand' is not a link .*valid: .*link3, tip"),
    ({"mass_scale": 0.0}, "mass_scale = 0.0: must be a finite number > 0"),
])
def test_bad_options_name_the_option(kwargs, message):
    with pytest.raises(UrdfError, match=message):
        UrdfArm(_three_link_text(), **kwargs)


@pytest.mark.parametrize(("payload", "message"), [
    (("tool0", -1.0), "payload.mass = -1.0: must be a finite number >= 0 kg"),
    (("tool0", 1.0, (0.0, 0.0)), "payload.com = \\[0.0, 0.0\\]: must be 3 finite numbers"),
])
def test_bad_payload_is_refused(payload, message):
    with pytest.raises(UrdfError, match=message):
        Payload(*payload)


def test_unreadable_urdf_file_is_one_line(tmp_path):
    with pytest.raises(UrdfError, match=r"cannot read URDF file .*missing\.urdf"):
        UrdfArm.from_file(tmp_path / "missing.urdf")
