"""The two-link arm of eqs. (40), (41), (44): properties (B1)–(B3), Pinocchio as an independent
reference, the cos q₁ correction of the paper's misprint (NOTES.md), and the float fast paths."""

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robust_pid_control.core.batch import TwoLinkBatch
from robust_pid_control.core.model import TwoLinkPlanarArm

pytestmark = pytest.mark.core

R1, R2, M1, M2, G = 1.0, 0.8, 0.5, 0.5, 9.81
angle = st.floats(-2 * math.pi, 2 * math.pi, allow_nan=False)
rate = st.floats(-20.0, 20.0, allow_nan=False)
pair = st.tuples(angle, angle).map(np.array)
rates = st.tuples(rate, rate).map(np.array)
masses = st.floats(0.05, 5.0)
lengths = st.floats(0.1, 2.0)


@pytest.fixture(scope="module")
def arm():
    return TwoLinkPlanarArm(R1, R2, M1, M2, G)


def pinocchio_arm(r1=R1, r2=R2, m1=M1, m2=M2, g=G):
    """The same arm built by hand: revolute-Z joints, link 1 of length r1 along x, point masses
    at the link tips (zero rotational inertia), gravity −g along y (q measured from the x axis)."""
    model = pin.Model()
    no_rotation = np.zeros((3, 3))
    joint1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "joint1")
    model.appendBodyToJoint(joint1, pin.Inertia(m1, np.array([r1, 0.0, 0.0]), no_rotation), pin.SE3.Identity())
    joint2 = model.addJoint(joint1, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([r1, 0.0, 0.0])), "joint2")
    model.appendBodyToJoint(joint2, pin.Inertia(m2, np.array([r2, 0.0, 0.0]), no_rotation), pin.SE3.Identity())
    model.gravity.linear = np.array([0.0, -g, 0.0])
    return model, model.createData()


PIN_MODEL, PIN_DATA = pinocchio_arm()


@settings(max_examples=200, deadline=None)
@given(q=pair, y=rates)
def test_mass_matrix_is_symmetric_positive_definite_B1(arm, q, y):
    M = arm.mass_matrix(q)
    assert np.array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0
    assert y @ M @ y >= 0


@settings(max_examples=200, deadline=None)
@given(q=pair, qd=rates)
def test_mdot_minus_2c_is_skew_symmetric_B2(arm, q, qd):
    """Ṁ = dM/dt along q̇, by central differences (M is trigonometric: h = 1e-6 gives ~1e-9)."""
    h = 1e-6
    m_dot = (arm.mass_matrix(q + h * qd) - arm.mass_matrix(q - h * qd)) / (2 * h)
    N = m_dot - 2 * arm.coriolis_matrix(q, qd)
    assert np.allclose(N, -N.T, atol=1e-6 * (1 + np.abs(qd).max()))


@settings(max_examples=200, deadline=None)
@given(q=pair, qd=rates, qdd=rates)
def test_regressor_reproduces_inverse_dynamics_B3(arm, q, qd, qdd):
    """Ψ(q, q̇, q̇, q̈) P = M q̈ + C q̇ + G (eq. 5 with q̇k = q̇, q̈k = q̈)."""
    lhs = arm.regressor(q, qd, qd, qdd) @ arm.parameters()
    rhs = arm.mass_matrix(q) @ qdd + arm.coriolis_matrix(q, qd) @ qd + arm.gravity_vector(q)
    assert np.allclose(lhs, rhs, rtol=0, atol=1e-12 * (1 + np.abs(rhs).max()))


@settings(max_examples=100, deadline=None)
@given(q=pair, qd=rates, qd_k=rates, qdd_k=rates)
def test_regressor_is_linear_in_P_for_any_reference_B3(arm, q, qd, qd_k, qdd_k):
    """M q̈k + C(q, q̇) q̇k + G = Ψ(q, q̇, q̇k, q̈k) P with q̇k ≠ q̇ (the form the laws use, eq. 5)."""
    lhs = arm.regressor(q, qd, qd_k, qdd_k) @ arm.parameters()
    rhs = arm.mass_matrix(q) @ qdd_k + arm.coriolis_matrix(q, qd) @ qd_k + arm.gravity_vector(q)
    assert np.allclose(lhs, rhs, rtol=0, atol=1e-11 * (1 + np.abs(rhs).max()))


@settings(max_examples=100, deadline=None)
@given(q=pair, qd=rates, qdd=rates, m1=masses, m2=masses, r1=lengths, r2=lengths)
def test_dynamics_equal_pinocchio(q, qd, qdd, m1, m2, r1, r2):
    """M (crba), C q̇ (Coriolis matrix), G and the full inverse dynamics (rnea) equal Pinocchio's."""
    arm = TwoLinkPlanarArm(r1, r2, m1, m2, G)
    model, data = pinocchio_arm(r1, r2, m1, m2, G)
    M_pin = pin.crba(model, data, q)
    M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
    tol = 1e-10 * (1 + np.abs(M_pin).max() * (1 + np.abs(qd).max() ** 2 + np.abs(qdd).max()))
    assert np.allclose(arm.mass_matrix(q), M_pin, rtol=0, atol=tol)
    c_qd_pin = pin.computeCoriolisMatrix(model, data, q, qd) @ qd
    assert np.allclose(arm.coriolis_matrix(q, qd) @ qd, c_qd_pin, rtol=0, atol=tol)
    assert np.allclose(arm.gravity_vector(q), pin.computeGeneralizedGravity(model, data, q), rtol=0, atol=tol)
    assert np.allclose(arm.inverse_dynamics(q, qd, qdd), pin.rnea(model, data, q, qd, qdd), rtol=0, atol=tol)


def test_printed_G1_with_cos_q2_is_a_misprint(arm):
    """(41) prints G₁ = (m1+m2) r1 cos q₂ + m2 r2 cos(q1+q2): Pinocchio disagrees, cos q₁ agrees."""
    q = np.array([0.6, 0.3])
    pin_G1 = pin.computeGeneralizedGravity(PIN_MODEL, PIN_DATA, q)[0]
    printed = G * ((M1 + M2) * R1 * math.cos(q[1]) + M2 * R2 * math.cos(q[0] + q[1]))
    corrected = G * ((M1 + M2) * R1 * math.cos(q[0]) + M2 * R2 * math.cos(q[0] + q[1]))
    assert abs(printed - pin_G1) > 1.0          # N·m: a gross error, not rounding
    assert corrected == pytest.approx(pin_G1, abs=1e-12)
    assert arm.gravity_vector(q)[0] == pytest.approx(pin_G1, abs=1e-12)
    # ψ₁₁ carries the same correction: with q̈k = 0 the first column of Ψ is (g/r1) cos q₁.
    psi = arm.regressor(q, np.zeros(2), np.zeros(2), np.zeros(2))
    assert psi[0, 0] == pytest.approx(G / R1 * math.cos(q[0]), abs=1e-15)


def test_parameters_are_those_of_eq_44(arm):
    assert arm.parameters() == pytest.approx([(M1 + M2) * R1**2, M2 * R2**2, M2 * R1 * R2], abs=0)


@settings(max_examples=100, deadline=None)
@given(q=pair, qd=rates, f=rates)
def test_closed_form_forward_dynamics_equals_generic_solve(arm, q, qd, f):
    """The 2×2 closed form (float fast path) equals the generic n-DOF M⁻¹(f − Cq̇ − G)."""
    generic = np.linalg.solve(arm.mass_matrix(q), f - arm.coriolis_matrix(q, qd) @ qd - arm.gravity_vector(q))
    fast = arm.forward_dynamics(q, qd, f)
    assert np.allclose(fast, generic, rtol=1e-10, atol=1e-9)
    assert arm.acceleration(*q.tolist(), *qd.tolist(), *f.tolist()) == tuple(fast.tolist())


@settings(max_examples=50, deadline=None)
@given(q=pair, qd=rates, qd_k=rates, qdd_k=rates)
def test_batch_kernels_equal_the_models_methods(arm, q, qd, qd_k, qdd_k):
    """The (B, …) kernels of a sweep and the model's methods: the same scalar kernels, the same bits."""
    batch = TwoLinkBatch([arm])
    assert np.array_equal(batch.mass_matrix(q[None])[0], arm.mass_matrix(q))
    assert np.array_equal(batch.regressor(q[None], qd[None], qd_k[None], qdd_k[None])[0],
                          arm.regressor(q, qd, qd_k, qdd_k))
    assert np.array_equal(batch.forward_dynamics(q[None], qd[None], qdd_k[None])[0],
                          arm.forward_dynamics(q, qd, qdd_k))


@pytest.mark.parametrize("name", ["r1", "r2", "m1", "m2"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_link_parameters_are_rejected_by_name(name, value):
    with pytest.raises(ValueError, match=rf"{name} = .*must be a finite number > 0"):
        TwoLinkPlanarArm(**{name: value})
