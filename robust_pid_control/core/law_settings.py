"""The laws' settings: each one's default, description and rule in one entry.

``SETTINGS`` is the schema of every law (``core.laws``: a law class names the entries it uses),
of the controller's ROS parameters (``core.config`` builds them from it) and of
docs/parameters.md. A rule takes the raw value and the law being configured (its n joints, m
parameters, joint names) and returns the value the law keeps, or raises ``GainError`` naming the
setting, the value and what is valid. Rules between settings (K_I = K_D, condition (28); a
consistent P̂(0) for the consistent adaptations) belong to the law classes.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from robust_pid_control.core.consistency import ADAPTATIONS, PARAMETERS_PER_LINK


class GainError(ValueError):
    """A gain or setting is invalid; the message names it, the value and the rule."""


def _vector(key, value, length, positive=True, names=None):
    """``value`` as a (length,) array; ``names`` (one per entry: the joints) are named in the error
    for a wrong length and for the first bad entry."""
    value = np.asarray(value, dtype=float).reshape(-1)
    if value.shape != (length,):
        listing = f" ({', '.join(names)})" if names else ""
        raise GainError(f"{key} = {value.tolist()}: must have {length} entries (one per "
                        f"{'parameter' if key in ('phi', 'p_hat0') else 'joint'}{listing}), got {value.size}")
    good = np.isfinite(value) & (value > 0) if positive else np.isfinite(value)
    if not np.all(good):
        first = int(np.argmin(good))
        where = f" ({names[first]}: {value[first]})" if names else ""
        raise GainError(f"{key} = {value.tolist()}: every entry must be a finite number{' > 0' if positive else ''}"
                        f"{where}")
    return value


def per_joint(key, value, law):
    """n finite numbers > 0, one per joint."""
    return _vector(key, value, law.n, names=law.joint_names)


def per_joint_or_empty(key, value, law):
    """[] (None: the law's default for it) or n finite numbers > 0."""
    return per_joint(key, value, law) if len(value) else None


def per_parameter_or_empty(key, value, law):
    """[] (None: the law's default for it) or m finite numbers."""
    return _vector(key, value, law.m, positive=False) if np.size(value) else None


def positive(key, value, law=None):
    number = float(value)
    if not (math.isfinite(number) and number > 0):
        raise GainError(f"{key} = {value!r}: must be a finite number > 0")
    return number


def non_negative(key, value, law=None):
    number = float(value)
    if not (math.isfinite(number) and number >= 0):
        raise GainError(f"{key} = {value!r}: must be a finite number >= 0")
    return number


def non_zero(key, value, law=None):
    number = float(value)
    if not math.isfinite(number) or number == 0:
        raise GainError(f"{key} = {value!r}: must be finite and != 0 (eq. 34: ε(0) ≠ 0)")
    return number


def flag(key, value, law=None):
    return bool(value)


def gain_matrix(key, value, law):
    """Φ: one value (φ I), m diagonal entries or a full m×m matrix, symmetric positive definite."""
    raw, size = np.asarray(value, dtype=float), law.m
    if raw.size == 1:
        matrix = np.diag(np.full(size, float(raw.reshape(-1)[0])))
    elif raw.size == size:
        matrix = np.diag(raw.reshape(-1))
    elif raw.size == size * size:
        matrix = raw.reshape(size, size)
    else:
        raise GainError(f"{key} has {raw.size} entries: give {size} (diagonal), {size * size} "
                        f"(row-major {size}x{size} matrix) or 1 (the same for every parameter)")
    if not np.all(np.isfinite(matrix)) or not np.abs(matrix - matrix.T).max() <= 1e-12:
        raise GainError(f"{key} = {matrix.tolist()}: must be symmetric positive definite (not symmetric)")
    # A diagonal Φ's eigenvalues are its entries (a sweep builds thousands of laws).
    smallest = matrix.diagonal().min() if raw.size <= size else np.linalg.eigvalsh(matrix).min()
    if smallest <= 0:
        raise GainError(f"{key} = {matrix.tolist()}: must be symmetric positive definite "
                        f"(smallest eigenvalue {smallest:.3g} <= 0)")
    return matrix


def known_bound(key, value, law=None):
    bound = np.asarray(value, dtype=float).reshape(-1)
    if bound.shape != (4,) or not np.all(np.isfinite(bound)) or np.any(bound < 0):
        raise GainError(f"{key} = {bound.tolist()}: must be 4 finite numbers b1..b4 >= 0 (C2)")
    return bound


def adaptation(key, value, law=None):
    if value not in ADAPTATIONS:
        raise GainError(f"{key} = {value!r}: must be one of {', '.join(ADAPTATIONS)}")
    return value


def per_link(key, value, law):
    """One finite number > 0 for every link, or one per link (None for a model without links:
    the paper's closed form, base parameters)."""
    if not getattr(law.model, "barycentric", False):
        return None
    links = law.m // PARAMETERS_PER_LINK
    gain = np.asarray(value, dtype=float).reshape(-1)
    gain = np.full(links, gain[0]) if gain.size == 1 else gain
    if gain.size != links or not np.all(np.isfinite(gain) & (gain > 0)):
        raise GainError(f"{key} = {np.asarray(value).tolist()}: must be one finite number > 0 for every link, "
                        f"or {links} of them (one per link)")
    return gain


@dataclass(frozen=True)
class Setting:
    """One law setting: its default, what it is, and the rule (``rule(key, value, law)``)."""

    default: object
    description: str
    rule: Callable


SETTINGS = {
    # The paper's gains, eq. (45), and Sec. 4.2.
    "kp": Setting([1000.0, 400.0], "K_P diagonal, one per joint (> 0)", per_joint),
    "kd": Setting([180.0, 150.0], "K_D diagonal (> 0)", per_joint),
    # [] (the default): K_I = K_D, the proof's condition (28); so changing kd alone retunes both.
    "ki": Setting([], "K_I diagonal (> 0); [] = equal to kd, the PID laws' condition (28) (an explicit K_I ≠ "
                  "K_D needs allow_kd_ne_ki)", per_joint_or_empty),
    "gamma": Setting(5.0, "γ in x = ė + γe + ∫e (> 0)", positive),
    # One value for every parameter fits any model: the paper's Φ = diag(5, 5, 5) on its arm.
    "phi": Setting([5.0], "Φ adaptation gain: m diagonal entries, m×m row-major, or one value for every "
                   "parameter", gain_matrix),
    "bound": Setting([2.0, 3.0, 6.0, 1.0], "b1..b4 of the known bound (C2), used by the *_known laws",
                     known_bound),
    "lambda1": Setting(40.0, "λ1, adaptation rate of b̂ (eq. 33)", positive),
    "lambda2": Setting(40.0, "λ2, decay rate of ε (eq. 34)", positive),
    # Not printed in the paper (NOTES.md): P̂(0) = 0, b̂(0) = 0 (eq. 33), ε(0) = 1.
    "p_hat0": Setting([], "P̂(0), m entries (not printed in the paper: 0); [] = 0, or with adaptation projected or "
                      "bregman the URDF's own parameters", per_parameter_or_empty),
    "b_hat0": Setting(0.0, "b̂(0) (eq. 33: 0)", non_negative),
    "epsilon0": Setting(1.0, "ε(0) ≠ 0 (not printed in the paper: 1)", non_zero),
    # Off by default (paper behaviour); see docs/paper.md.
    "allow_kd_ne_ki": Setting(False, "run a PID law with K_D ≠ K_I anyway (violates (28); logs a warning)", flag),
    "boundary_layer": Setting(0.0, "known bound: replace sgn(x) by sat(x/φ) with this φ (0 = paper's sgn)",
                              non_negative),
    "epsilon_floor": Setting(0.0, "unknown bound: keep ε >= this floor (0 = paper)", non_negative),
    "bound_leakage": Setting(0.0, "unknown bound: σ-leakage on b̂, db̂/dt = λ1ξ‖x‖ − σb̂ (0 = paper)",
                             non_negative),
    # How P̂ adapts (issue 24): the paper's gradient (10), or kept a real body (URDF, barycentric).
    "adaptation": Setting("gradient", "how P̂ adapts — gradient: the paper's (10); projected: (10), then each "
                          "link's pseudo-inertia clipped to eigenvalues >= projection_floor; bregman: the log-det "
                          "Bregman law, P̂ a real body on every step (needs a p_hat0 that is one). projected and "
                          "bregman: URDF models, barycentric only", adaptation),
    "bregman_gain": Setting([1.0], "adaptation bregman: γ of each link (one value for all, or one per link; > 0): "
                            "dĴ/dt = γ⁻¹ Ĵ S Ĵ, larger is slower", per_link),
    "projection_floor": Setting(1e-8, "adaptation projected: smallest eigenvalue ε kept in each link's "
                                "pseudo-inertia (> 0)", positive),
}

DEFAULT_SETTINGS = {key: setting.default for key, setting in SETTINGS.items()}


def problems(law, settings):
    """The message of every setting in ``settings`` its rule refuses for ``law`` (anything with
    n, m, joint_names and model), each on its own; [] when none."""
    found = []
    for key, value in settings.items():
        try:
            SETTINGS[key].rule(key, value, law)
        except (GainError, TypeError, ValueError) as error:
            found.append(str(error))
    return found


def checked(law, settings, keys):
    """{key: the rule's value} of ``settings`` for ``keys``, in order (the first bad one raises)."""
    return {key: SETTINGS[key].rule(key, settings[key], law) for key in keys}
