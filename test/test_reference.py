"""Reference trajectories (C1) and their sampled JointTrajectory form (quintic Hermite)."""

import math

import numpy as np
import pytest

from robust_pid_control.core.reference import (
    CosineReference,
    MultiSineReference,
    PointToPointReference,
    SampledTrajectory,
)

pytestmark = pytest.mark.core


class Quintic:
    """q(t) = Σ a_j t^j per joint: quintic Hermite interpolation must reproduce it exactly."""

    coefficients = np.array([[0.3, -1.0, 0.5, 2.0, -0.7, 0.11], [-0.2, 0.4, -1.5, 0.3, 0.25, -0.05]])

    def sample(self, t):
        powers = np.array([t**j for j in range(6)])
        d1 = np.array([j * t ** (j - 1) if j else 0.0 for j in range(6)])
        d2 = np.array([j * (j - 1) * t ** (j - 2) if j > 1 else 0.0 for j in range(6)])
        return self.coefficients @ powers, self.coefficients @ d1, self.coefficients @ d2


def test_interpolation_reproduces_a_quintic_exactly():
    trajectory = SampledTrajectory.from_reference(Quintic(), 2.0, 0.1)
    for t in np.linspace(0.0, 1.99, 97):
        for got, want in zip(trajectory.sample(float(t)), Quintic().sample(round(t * 1e9) * 1e-9), strict=True):
            assert got == pytest.approx(want, rel=1e-9, abs=1e-9)


def test_interpolation_matches_the_analytic_cosine():
    """1 ms spacing, q_d = cos πt: the quintic's error is O(h⁶ ω⁶) ≈ 1e-15 rad; we allow 1e-10
    (velocity 1e-8 rad/s, acceleration 1e-5 rad/s², one and two derivatives lose h each)."""
    reference = CosineReference()
    trajectory = SampledTrajectory.from_reference(reference, 2.0, 0.001)
    for t_ns in range(0, 2_000_000_000, 7_777_777):
        got, want = trajectory.sample_ns(t_ns), reference.sample(t_ns * 1e-9)
        assert got[0] == pytest.approx(want[0], abs=1e-10)
        assert got[1] == pytest.approx(want[1], abs=1e-8)
        assert got[2] == pytest.approx(want[2], abs=1e-5)


def test_the_papers_reference_is_cos_pi_t():
    q, qd, qdd = CosineReference().sample(0.25)
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    assert q == pytest.approx([c, c]) and qd == pytest.approx([-math.pi * s] * 2)
    assert qdd == pytest.approx([-math.pi**2 * c] * 2)


def test_first_point_is_held_before_and_last_position_after_with_zero_rates():
    trajectory = SampledTrajectory([1000, 2000], [[1.0, 2.0], [3.0, 4.0]], [[0.5, 0.5], [0.7, 0.7]],
                                   [[0.1, 0.1], [0.2, 0.2]])
    before = trajectory.sample_ns(0)
    assert [a.tolist() for a in before] == [[1.0, 2.0], [0.5, 0.5], [0.1, 0.1]]
    after = trajectory.sample_ns(10_000)
    assert [a.tolist() for a in after] == [[3.0, 4.0], [0.0, 0.0], [0.0, 0.0]]


def test_from_reference_includes_the_end_point():
    trajectory = SampledTrajectory.from_reference(CosineReference(), 1.0, 0.001)
    assert trajectory.times_ns[0] == 0 and trajectory.duration_ns == 1_000_000_000
    assert trajectory.times_ns.size == 1001


def test_non_uniform_spacing_is_interpolated_too():
    times = np.array([0, 100_000_000, 250_000_000, 600_000_000])
    points = [Quintic().sample(t * 1e-9) for t in times]
    trajectory = SampledTrajectory(times, *(np.array([p[i] for p in points]) for i in range(3)))
    t_ns = 400_000_000
    assert trajectory.sample_ns(t_ns)[0] == pytest.approx(Quintic().sample(0.4)[0], abs=1e-12)


@pytest.mark.parametrize("times", [[0, 0, 1], [0, 2, 1]])
def test_times_must_increase(times):
    with pytest.raises(ValueError, match=r"strictly increasing"):
        SampledTrajectory(times, np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)))


@pytest.mark.parametrize("field", ["positions", "velocities", "accelerations"])
def test_nan_is_rejected_naming_the_field(field):
    arrays = {name: np.zeros((2, 2)) for name in ("positions", "velocities", "accelerations")}
    arrays[field][1, 0] = np.nan
    with pytest.raises(ValueError, match=rf"{field} contains NaN"):
        SampledTrajectory([0, 1], **arrays)


def test_shape_mismatch_is_rejected():
    with pytest.raises(ValueError, match=r"velocities has shape \(2, 3\); expected \(2, n_joints\)"):
        SampledTrajectory([0, 1], np.zeros((2, 2)), np.zeros((2, 3)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"at least one point"):
        SampledTrajectory([], [], [], [])


def test_point_to_point_ends_at_rest_with_minimum_jerk_midpoint():
    reference = PointToPointReference((0.6, 0.3), (1.2, -0.4), move_duration=2.0, start_time=0.5)
    for t, position in ((0.0, (0.6, 0.3)), (0.5, (0.6, 0.3)), (2.5, (1.2, -0.4)), (5.0, (1.2, -0.4))):
        q, qd, qdd = reference.sample(t)
        assert q == pytest.approx(position, abs=1e-15)
        assert qd == pytest.approx([0.0, 0.0], abs=1e-15) and qdd == pytest.approx([0.0, 0.0], abs=1e-15)
    q, qd, _ = reference.sample(1.5)
    assert q == pytest.approx([0.9, -0.05]) and qd == pytest.approx(np.array([0.6, -0.7]) * 15 / 8 / 2.0)


def test_multisine_derivatives_are_consistent():
    reference, h = MultiSineReference(), 1e-6
    q_plus, qd_plus, _ = reference.sample(1.0 + h)
    q_minus, qd_minus, _ = reference.sample(1.0 - h)
    _, qd, qdd = reference.sample(1.0)
    assert (q_plus - q_minus) / (2 * h) == pytest.approx(qd, abs=1e-7)
    assert (qd_plus - qd_minus) / (2 * h) == pytest.approx(qdd, abs=1e-7)


def test_vectors_of_unequal_length_are_rejected():
    with pytest.raises(ValueError, match=r"equal lengths"):
        CosineReference(amplitude=(1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match=r"move_duration"):
        PointToPointReference(move_duration=0.0)


@pytest.mark.parametrize("reference", [CosineReference(), MultiSineReference(), PointToPointReference()],
                         ids=["cosine", "multisine", "point_to_point"])
def test_vectorized_sampling_is_bit_identical_to_sample_ns(reference):
    uniform = SampledTrajectory.from_reference(reference, 3.0, 0.001)
    # Non-uniform spacing takes the searchsorted branch.
    times = np.cumsum(np.r_[0, np.random.default_rng(3).integers(400_000, 1_600_000, 2000)])
    samples = [reference.sample(t * 1e-9) for t in times.tolist()]
    irregular = SampledTrajectory(times, *(np.array([s[i] for s in samples]) for i in range(3)))
    for trajectory in (uniform, irregular):
        # Sorted, as a simulation asks for them (random order reloads a chunk of segments each time).
        t_ns = np.r_[-5, 0, np.sort(np.random.default_rng(4).integers(0, trajectory.duration_ns, 3000)),
                     trajectory.duration_ns, trajectory.duration_ns + 10**9]
        many = trajectory.sample_many_ns(t_ns)
        ones = [trajectory.sample_ns(t) for t in t_ns.tolist()]
        for k in range(3):
            one_by_one = np.array([one[k] for one in ones])
            differs = np.flatnonzero(np.any(many[k] != one_by_one, axis=-1))
            assert differs.size == 0, f"{('q', 'qd', 'qdd')[k]} differs at t = {t_ns[differs[:5]]} ns"
