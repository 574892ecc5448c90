"""Desired trajectories q_d(t), q̇_d(t), q̈_d(t) (assumption C1) and their sampled form.

Analytic references are sampled into a ``SampledTrajectory`` — the numbers a
``trajectory_msgs/JointTrajectory`` carries (time_from_start, positions, velocities,
accelerations) — and the controller, online or offline, evaluates only the sampled form with
quintic Hermite interpolation, as joint_trajectory_controller does when all three are given.
So a ROS run and an offline run see bit-identical references.
"""

import bisect
import math

import numpy as np

NS_PER_S = 1_000_000_000


class CosineReference:
    """q_d,i = offset_i + amplitude_i cos(ω_i t + phase_i); the paper's q_d = cos(πt) by default."""

    def __init__(self, amplitude=(1.0, 1.0), omega=(math.pi, math.pi), offset=(0.0, 0.0), phase=(0.0, 0.0)):
        self.amplitude, self.omega, self.offset, self.phase = (
            np.asarray(v, dtype=float) for v in (amplitude, omega, offset, phase))
        _same_length(amplitude=self.amplitude, omega=self.omega, offset=self.offset, phase=self.phase)

    def sample(self, t):
        angle = self.omega * t + self.phase
        return (self.offset + self.amplitude * np.cos(angle),
                -self.amplitude * self.omega * np.sin(angle),
                -self.amplitude * self.omega**2 * np.cos(angle))

    def sample_many(self, t):
        """``sample`` at the times ``t`` (N,) s as three (N, n) arrays: the same ufuncs in the same
        order, broadcast over the rows (bit-identical to ``sample`` row by row)."""
        angle = self.omega * np.asarray(t, dtype=float)[:, None] + self.phase
        return (self.offset + self.amplitude * np.cos(angle),
                -self.amplitude * self.omega * np.sin(angle),
                -self.amplitude * self.omega**2 * np.cos(angle))


class MultiSineReference:
    """q_d,i = offset_i + Σ_k a_k sin(ω_k t + φ_k + i·joint_phase), rich excitation for adaptation."""

    def __init__(self, offset=(0.0, 0.0), amplitudes=(0.5, 0.3, 0.2), omegas=(1.0, 2.5, 4.0),
                 phases=(0.0, 0.0, 0.0), joint_phase=math.pi / 2):
        self.offset = np.asarray(offset, dtype=float)
        self.amplitudes, self.omegas, self.phases = (np.asarray(v, dtype=float)
                                                     for v in (amplitudes, omegas, phases))
        _same_length(amplitudes=self.amplitudes, omegas=self.omegas, phases=self.phases)
        self.shift = joint_phase * np.arange(self.offset.size)

    def sample(self, t):
        angle = self.omegas[None, :] * t + self.phases[None, :] + self.shift[:, None]
        a, w = self.amplitudes[None, :], self.omegas[None, :]
        return (self.offset + (a * np.sin(angle)).sum(axis=1),
                (a * w * np.cos(angle)).sum(axis=1),
                -(a * w**2 * np.sin(angle)).sum(axis=1))

    def sample_many(self, t):
        """``sample`` at the times ``t`` (N,) s as three (N, n) arrays: the same operations with a
        leading time axis (the sum over components stays the innermost, contiguous reduction, so
        the result is bit-identical to ``sample`` row by row)."""
        t = np.asarray(t, dtype=float)[:, None, None]
        angle = self.omegas[None, None, :] * t + self.phases[None, None, :] + self.shift[None, :, None]
        a, w = self.amplitudes[None, None, :], self.omegas[None, None, :]
        return (self.offset + (a * np.sin(angle)).sum(axis=2),
                (a * w * np.cos(angle)).sum(axis=2),
                -(a * w**2 * np.sin(angle)).sum(axis=2))


class PointToPointReference:
    """Minimum-jerk move from ``start`` to ``goal`` (rad) over ``move_duration`` s after ``start_time``:
    s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, zero velocity and acceleration at both ends."""

    def __init__(self, start=(0.0, 0.0), goal=(1.0, 1.0), move_duration=2.0, start_time=0.0):
        self.start, self.goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        _same_length(start=self.start, goal=self.goal)
        if not move_duration > 0:
            raise ValueError(f"move_duration = {move_duration!r}: must be > 0 s")
        self.move_duration, self.start_time = float(move_duration), float(start_time)

    def sample(self, t):
        tau = min(max((t - self.start_time) / self.move_duration, 0.0), 1.0)
        T = self.move_duration
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / T
        dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        delta = self.goal - self.start
        return self.start + s * delta, ds * delta, dds * delta


def _same_length(**arrays):
    lengths = {name: np.asarray(a).size for name, a in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"reference vectors must have equal lengths, got {lengths}")


class SampledTrajectory:
    """Trajectory points (t_k ns, q_k, q̇_k, q̈_k), evaluated by quintic Hermite interpolation.

    Before the first point the first point is held; after the last, its position is held with
    zero velocity and acceleration (the end of a JointTrajectory means "stay there")."""

    def __init__(self, times_ns, positions, velocities, accelerations):
        self.times_ns = np.asarray(times_ns, dtype=np.int64)
        self.positions, self.velocities, self.accelerations = (
            np.atleast_2d(np.asarray(a, dtype=float)) for a in (positions, velocities, accelerations))
        n_points = self.times_ns.size
        if n_points == 0:
            raise ValueError("a trajectory needs at least one point")
        for name, array in (("positions", self.positions), ("velocities", self.velocities),
                            ("accelerations", self.accelerations)):
            if array.shape[0] != n_points or array.shape != self.positions.shape:
                raise ValueError(f"{name} has shape {array.shape}; expected ({n_points}, n_joints) "
                                 "like positions")
            if not np.all(np.isfinite(array)):
                raise ValueError(f"{name} contains NaN or Inf")
        if n_points > 1 and not np.all(np.diff(self.times_ns) > 0):
            raise ValueError("time_from_start must be strictly increasing")
        self.n_joints = self.positions.shape[1]
        self._times = self.times_ns.tolist()
        self._coefficients = self._quintic_coefficients()
        steps = np.diff(self.times_ns)
        self._uniform_ns = int(steps[0]) if steps.size and np.all(steps == steps[0]) else 0
        self._cache, self._float_cache, self._chunk = {}, {}, (0, 0, [])
        self._last = (self.positions[-1].copy(), np.zeros(self.n_joints), np.zeros(self.n_joints))

    @classmethod
    def from_reference(cls, reference, duration_s, sample_period_s):
        """Sample ``reference`` at 0, T, 2T, ... up to and including ``duration_s`` (with its
        ``sample_many(t)`` when it has one: ``sample`` at every t at once, to the bit)."""
        if not sample_period_s > 0:
            raise ValueError(f"sample_period = {sample_period_s!r}: must be > 0 s")
        period_ns = round(sample_period_s * NS_PER_S)
        count = math.floor(duration_s * NS_PER_S / period_ns + 1e-9) + 1
        times_ns = np.arange(count, dtype=np.int64) * period_ns
        sample_many = getattr(reference, "sample_many", None)
        if sample_many is not None:     # vectorized, bit-identical to the loop below
            return cls(times_ns, *sample_many(times_ns * 1e-9))
        samples = [reference.sample(t * 1e-9) for t in times_ns.tolist()]
        return cls(times_ns, *(np.array([s[i] for s in samples]) for i in range(3)))

    @property
    def duration_ns(self):
        return int(self.times_ns[-1])

    def _quintic_coefficients(self):
        """c[k, j, :] for segment k: p(s) = Σ c_j s^j, s ∈ [0, h_k] seconds (Hermite, C2)."""
        if self.times_ns.size < 2:
            return np.zeros((0, 6, self.n_joints))
        h = (np.diff(self.times_ns) * 1e-9)[:, None]
        p0, p1 = self.positions[:-1], self.positions[1:]
        v0, v1 = self.velocities[:-1], self.velocities[1:]
        a0, a1 = self.accelerations[:-1], self.accelerations[1:]
        c3 = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h**2) / (2 * h**3)
        c4 = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h**2) / (2 * h**4)
        c5 = (12 * (p1 - p0) - 6 * (v1 + v0) * h - (a0 - a1) * h**2) / (2 * h**5)
        return np.stack([p0, v0, a0 / 2, c3, c4, c5], axis=1)

    def sample_ns(self, t_ns):
        """(q_d, q̇_d, q̈_d) at integer time ``t_ns`` (ns from the trajectory's start).

        The last few samples are cached: an RK4 step asks for the same stage times repeatedly."""
        cached = self._cache.get(t_ns)
        if cached is not None:
            return cached
        if len(self._cache) > 16:
            self._cache.clear()
        position, velocity, acceleration = self.sample_floats_ns(t_ns)
        result = self._cache[t_ns] = (np.array(position), np.array(velocity), np.array(acceleration))
        return result

    def sample_floats_ns(self, t_ns):
        """``sample_ns`` as three lists of Python floats (cached the same way; the plant's RK4
        stages use this form). The lists are shared: do not modify them."""
        cache = self._float_cache
        cached = cache.get(t_ns)
        if cached is not None:
            return cached
        if len(cache) > 16:
            cache.clear()
        times = self._times
        if not times[0] < t_ns < times[-1]:
            result = cache[t_ns] = self._endpoint(t_ns)
            return result
        # Inside segment k: the quintic of ``_quintic_coefficients`` at s = t − t_k seconds.
        uniform_ns = self._uniform_ns
        if uniform_ns:
            k = (t_ns - times[0]) // uniform_ns
        else:
            k = bisect.bisect_right(times, t_ns) - 1
        first, stop, chunk = self._chunk
        if not first <= k < stop:
            first, stop, chunk = self._load_chunk(k)
        rows = chunk[k - first]
        s = (t_ns - times[k]) * 1e-9
        s2 = s * s
        s3 = s2 * s
        s4, s5 = s3 * s, s3 * s2
        # The basis products shared by every joint, e.g. 2.0 * s of 2.0 * s * c2 = (2.0 * s) * c2.
        s_2, s2_3, s3_4, s4_5 = 2.0 * s, 3.0 * s2, 4.0 * s3, 5.0 * s4
        s_6, s2_12, s3_20 = 6.0 * s, 12.0 * s2, 20.0 * s3
        # p(s) = Σ c_j s^j and its two derivatives, joint by joint on floats.
        if len(rows) == 2:      # two joints (a, b) unrolled: the expressions of the loop below
            (a0, a1, a2, a3, a4, a5), (b0, b1, b2, b3, b4, b5) = rows
            result = cache[t_ns] = ([a0 + a1 * s + a2 * s2 + a3 * s3 + a4 * s4 + a5 * s5,
                                     b0 + b1 * s + b2 * s2 + b3 * s3 + b4 * s4 + b5 * s5],
                                    [a1 + s_2 * a2 + s2_3 * a3 + s3_4 * a4 + s4_5 * a5,
                                     b1 + s_2 * b2 + s2_3 * b3 + s3_4 * b4 + s4_5 * b5],
                                    [2.0 * a2 + s_6 * a3 + s2_12 * a4 + s3_20 * a5,
                                     2.0 * b2 + s_6 * b3 + s2_12 * b4 + s3_20 * b5])
            return result
        result = cache[t_ns] = (
            [c0 + c1 * s + c2 * s2 + c3 * s3 + c4 * s4 + c5 * s5 for c0, c1, c2, c3, c4, c5 in rows],
            [c1 + s_2 * c2 + s2_3 * c3 + s3_4 * c4 + s4_5 * c5 for _, c1, c2, c3, c4, c5 in rows],
            [2.0 * c2 + s_6 * c3 + s2_12 * c4 + s3_20 * c5 for _, _, c2, c3, c4, c5 in rows])
        return result

    def _endpoint(self, t_ns):
        """The sample at or before the first point (that point) or at or after the last (the
        last position at rest), as float lists."""
        if t_ns <= self._times[0]:
            return self.positions[0].tolist(), self.velocities[0].tolist(), self.accelerations[0].tolist()
        return self._last[0].tolist(), self._last[1].tolist(), self._last[2].tolist()

    # Segment coefficients as float lists, converted a chunk of segments at a time (consecutive
    # samples walk through the segments in order; a long trajectory is never converted whole).
    # Small chunks: converting one stalls the caller, and in the 2 kHz real-time loop a stall is a
    # late answer — 1024 segments took 1.1–1.7 ms (once a second at the default 1 ms sample
    # period), 32 take ≤ 0.1 ms; the total work is the same.
    _CHUNK = 32

    def _load_chunk(self, k):
        """(first segment, last + 1, c[first:last + 1] of ``_quintic_coefficients`` as one list
        [c0, …, c5] of floats per joint per segment) for the chunk holding segment k."""
        first = k - k % self._CHUNK
        chunk = self._coefficients[first:first + self._CHUNK]
        self._chunk = (first, first + len(chunk), chunk.transpose(0, 2, 1).tolist())
        return self._chunk

    def sample_many_ns(self, t_ns):
        """(q_d, q̇_d, q̈_d) (N, n) at integer times ``t_ns`` (N,): ``sample_ns`` vectorized for the
        analysis, with the same operations in the same order (bit-identical results)."""
        t_ns = np.asarray(t_ns, dtype=np.int64)
        times = self.times_ns
        n, count = self.n_joints, t_ns.size
        out = [np.empty((count, n)) for _ in range(3)]
        before, after = t_ns <= times[0], t_ns >= times[-1]
        for array, source in zip(out, (self.positions, self.velocities, self.accelerations),
                                 strict=True):
            array[before] = source[0]
        out[0][after & ~before] = self.positions[-1]
        out[1][after & ~before] = 0.0
        out[2][after & ~before] = 0.0
        inside = ~(before | after)
        t = t_ns[inside]
        if t.size:
            if self._uniform_ns:
                k = (t - times[0]) // self._uniform_ns
            else:
                k = np.searchsorted(times, t, side="right") - 1
            s = ((t - times[k]).astype(float) * 1e-9)[:, None]
            s2 = s * s
            s3 = s2 * s
            c = self._coefficients[k]  # (N, 6, n)
            # basis @ c summed term by term, left to right, as the 3x6 @ 6xn product in sample_ns;
            # the terms with basis entries 0 and 1 are exact.
            out[0][inside] = (c[:, 0] + s * c[:, 1] + s2 * c[:, 2] + s3 * c[:, 3] + (s3 * s) * c[:, 4]
                              + (s3 * s2) * c[:, 5])
            out[1][inside] = (c[:, 1] + (2.0 * s) * c[:, 2] + (3.0 * s2) * c[:, 3] + (4.0 * s3) * c[:, 4]
                              + (5.0 * s3 * s) * c[:, 5])
            out[2][inside] = 2.0 * c[:, 2] + (6.0 * s) * c[:, 3] + (12.0 * s2) * c[:, 4] + (20.0 * s3) * c[:, 5]
        return tuple(out)

    def sample(self, t):
        """(q_d, q̇_d, q̈_d) at ``t`` seconds (rounded to the nearest ns)."""
        return self.sample_ns(round(t * NS_PER_S))


REFERENCE_TYPES = {"cosine": CosineReference, "multisine": MultiSineReference,
                   "point_to_point": PointToPointReference}
