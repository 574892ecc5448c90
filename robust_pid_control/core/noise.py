"""Sensor noise: what the controller measures, q + n_q and q̇ + n_q̇, with Gaussian n (off by default).

The noise of state k (the state at t = k·T) depends only on (seed, k): it is drawn in blocks of
``BLOCK`` states, block j from ``numpy.random.default_rng([seed, j])``, so an offline run, a
lockstep ROS run and a batch of scenarios see the same numbers for the same seed.
"""

import numpy as np

BLOCK = 1024


class SensorNoise:
    """n_q ~ N(0, position_sigma²) rad and n_q̇ ~ N(0, velocity_sigma²) rad/s per joint, seeded.

    >>> noise = SensorNoise(0.0, 0.0, seed=3, n_joints=2)
    >>> noise.offsets(5)
    ([0.0, 0.0], [0.0, 0.0])
    """

    def __init__(self, position_sigma, velocity_sigma, seed=0, n_joints=2):
        for name, value in (("position_sigma", position_sigma), ("velocity_sigma", velocity_sigma)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"sensor_noise.{name} = {value!r}: must be a finite number >= 0 (0 = off)")
        self.position_sigma, self.velocity_sigma = float(position_sigma), float(velocity_sigma)
        self.seed, self.n = int(seed), int(n_joints)
        self._block = (None, None)

    @property
    def active(self):
        return self.position_sigma > 0 or self.velocity_sigma > 0

    def block(self, index):
        """(BLOCK, 2n) array of standard normal draws for states index·BLOCK .. (index+1)·BLOCK − 1."""
        if self._block[0] != index:
            draws = np.random.default_rng([self.seed, index]).standard_normal((BLOCK, 2 * self.n))
            self._block = (index, draws)
        return self._block[1]

    def offsets(self, k):
        """(n_q, n_q̇) of state k as float lists (rad, rad/s)."""
        row = self.block(k // BLOCK)[k % BLOCK].tolist()
        n, sq, sv = self.n, self.position_sigma, self.velocity_sigma
        return [sq * z for z in row[:n]], [sv * z for z in row[n:]]

    def measure(self, k, q, qd):
        """The measured (q, q̇) of state k: arrays q + n_q, q̇ + n_q̇ (the inputs themselves when off)."""
        if not self.active:
            return q, qd
        noise_q, noise_qd = self.offsets(k)
        return np.asarray(q, dtype=float) + noise_q, np.asarray(qd, dtype=float) + noise_qd
