"""External disturbances u of eq. (1) (subtracted from the applied torque) and their bound (C2):
‖u‖ ≤ b1 + b2‖e‖ + b3‖ė‖ + b4‖∫e‖. Each model reports the tightest such (b1, b2, b3, b4).

``model(t, e, ė)`` takes and returns arrays; ``model.evaluate(t, e, ė)`` is the same value on
Python floats (sequences in, a list out: what another physics engine's step calls, e.g. MuJoCo's).
``uses_errors`` says whether u depends on e, ė at all (if not, e and ė may be None)."""

import math

import numpy as np


class NoDisturbance:
    """u = 0."""

    uses_errors = False

    def __init__(self, n_joints=2):
        self._zero = np.zeros(n_joints)

    def __call__(self, t, e, de):
        return self._zero

    def evaluate(self, t, e, de):
        return [0.0] * self._zero.size

    def bound(self):
        return (0.0, 0.0, 0.0, 0.0)


class AffineDisturbance:
    """u = c + k_e e + k_ė ė; the paper's u = [1, 1]ᵀ + 2e + 5ė by default (Sec. 4)."""

    uses_errors = True

    def __init__(self, constant=(1.0, 1.0), error_gain=2.0, velocity_error_gain=5.0):
        self.constant = np.asarray(constant, dtype=float)
        self.error_gain, self.velocity_error_gain = float(error_gain), float(velocity_error_gain)
        self._constant = self.constant.tolist()

    def __call__(self, t, e, de):
        return self.constant + self.error_gain * e + self.velocity_error_gain * de

    def evaluate(self, t, e, de):
        k_e, k_de = self.error_gain, self.velocity_error_gain
        return [c + k_e * a + k_de * b for c, a, b in zip(self._constant, e, de, strict=True)]

    def bound(self):
        return (float(np.linalg.norm(self.constant)), abs(self.error_gain), abs(self.velocity_error_gain), 0.0)


class ConstantDisturbance(AffineDisturbance):
    """u = c, a constant load torque (N·m)."""

    def __init__(self, constant=(1.0, 1.0)):
        super().__init__(constant, 0.0, 0.0)


class SinusoidalDisturbance:
    """u_i = amplitude_i sin(ω t + i·π/2), N·m."""

    def __init__(self, amplitude=(1.0, 1.0), omega=2 * math.pi):
        self.amplitude = np.asarray(amplitude, dtype=float)
        self.omega = float(omega)
        self._shift = np.arange(self.amplitude.size) * math.pi / 2

    uses_errors = False

    def __call__(self, t, e, de):
        return self.amplitude * np.sin(self.omega * t + self._shift)

    def evaluate(self, t, e, de):
        return self(t, e, de).tolist()

    def bound(self):
        return (float(np.linalg.norm(self.amplitude)), 0.0, 0.0, 0.0)


class RandomDisturbance:
    """u uniform in [−amplitude, amplitude] per joint, held for ``hold_s`` s, seeded: the value
    in hold interval k depends only on (seed, k), so any run with the same seed sees the same u."""

    def __init__(self, amplitude=(1.0, 1.0), hold_s=0.0005, seed=0):
        self.amplitude = np.asarray(amplitude, dtype=float)
        if not hold_s > 0:
            raise ValueError(f"hold = {hold_s!r}: must be > 0 s")
        self.hold_ns, self.seed = round(hold_s * 1e9), int(seed)
        self._cached = (None, None)

    def __call__(self, t, e, de):
        index = round(t * 1e9) // self.hold_ns
        if self._cached[0] != index:
            draw = np.random.default_rng([self.seed, index]).uniform(-1.0, 1.0, self.amplitude.size)
            self._cached = (index, self.amplitude * draw)
        return self._cached[1]

    uses_errors = False

    def evaluate(self, t, e, de):
        return self(t, e, de).tolist()

    def bound(self):
        return (float(np.linalg.norm(self.amplitude)), 0.0, 0.0, 0.0)


DISTURBANCE_TYPES = {"none": NoDisturbance, "paper": AffineDisturbance, "affine": AffineDisturbance,
                     "constant": ConstantDisturbance, "sinusoidal": SinusoidalDisturbance,
                     "random": RandomDisturbance}
