"""Disturbances u of eq. (1) and the bound (C2) each reports: ‖u‖ ≤ b1 + b2‖e‖ + b3‖ė‖ + b4‖∫e‖."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robust_pid_control.core.disturbance import (
    AffineDisturbance,
    ConstantDisturbance,
    NoDisturbance,
    RandomDisturbance,
    SinusoidalDisturbance,
)

pytestmark = pytest.mark.core

DISTURBANCES = {
    "none": NoDisturbance(), "paper": AffineDisturbance(), "affine": AffineDisturbance((0.5, -2.0), -3.0, 0.7),
    "constant": ConstantDisturbance((1.0, -2.0)), "sinusoidal": SinusoidalDisturbance((1.5, 0.5), 3.0),
    "random": RandomDisturbance((2.0, 0.5), 0.001, seed=7),
}
vector = st.tuples(st.floats(-50, 50), st.floats(-50, 50)).map(np.array)


@pytest.mark.parametrize("name", list(DISTURBANCES))
@settings(max_examples=200, deadline=None)
@given(t=st.floats(0.0, 100.0), e=vector, de=vector)
def test_reported_bound_holds_C2(name, t, e, de):
    disturbance = DISTURBANCES[name]
    b1, b2, b3, _ = disturbance.bound()
    u = disturbance(t, e, de)
    assert np.linalg.norm(u) <= b1 + b2 * np.linalg.norm(e) + b3 * np.linalg.norm(de) + 1e-9


@pytest.mark.parametrize("name", list(DISTURBANCES))
@settings(max_examples=50, deadline=None)
@given(t=st.floats(0.0, 100.0), e=vector, de=vector)
def test_float_form_equals_the_array_form(name, t, e, de):
    """``evaluate`` (the plant's RK4 fast path) returns exactly the value of ``__call__``."""
    disturbance = DISTURBANCES[name]
    assert list(disturbance.evaluate(t, e.tolist(), de.tolist())) == disturbance(t, e, de).tolist()


def test_float_form_of_the_affine_disturbance_in_n_joints():
    disturbance = AffineDisturbance((1.0, 2.0, 3.0), 2.0, 5.0)
    e, de = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -3.0])
    assert list(disturbance.evaluate(0.0, e.tolist(), de.tolist())) == disturbance(0.0, e, de).tolist()


def test_paper_disturbance_is_one_plus_2e_plus_5de():
    u = AffineDisturbance()(0.0, np.array([0.1, -0.2]), np.array([1.0, 2.0]))
    assert u.tolist() == pytest.approx([1.0 + 0.2 + 5.0, 1.0 - 0.4 + 10.0])
    assert AffineDisturbance().bound() == (pytest.approx(2**0.5), 2.0, 5.0, 0.0)


def test_random_is_reproducible_by_seed_and_held_per_interval():
    a, b, c = (RandomDisturbance((2.0, 0.5), 0.001, seed=s) for s in (3, 3, 4))
    times = np.arange(0.0, 0.2, 0.00025)
    ua = np.array([a(t, None, None) for t in times])
    ub = np.array([b(t, None, None) for t in times[::-1]])[::-1]     # order of queries does not matter
    uc = np.array([c(t, None, None) for t in times])
    assert np.array_equal(ua, ub) and not np.array_equal(ua, uc)
    assert np.all(np.abs(ua) <= [2.0, 0.5]) and np.abs(ua).max(axis=0) == pytest.approx([2.0, 0.5], rel=0.1)
    assert np.array_equal(ua[0], ua[3]) and not np.array_equal(ua[0], ua[4])   # 1 ms hold, 0.25 ms queries


def test_random_hold_must_be_positive():
    with pytest.raises(ValueError, match=r"hold = 0.0: must be > 0 s"):
        RandomDisturbance(hold_s=0.0)
