"""The control laws: the paper's two robust adaptive PID laws, the two adaptive PD baselines,
and two classic references, behind a registry keyed by the controller's ``law`` parameter.

Every law is sampled: ``update(q, qd, reference, dt)`` returns τ_k from the state at sample k
and then advances the law's internal state (∫e, P̂, b̂, ε) by one control period with forward
Euler (ε exactly, ε_{k+1} = ε_k e^{−λ₂ dt}). The snapshot holds the values τ_k was computed from.
The equations are the kernels of ``core.kernels.law_terms`` (one implementation each, for a
single run and for a sweep's batch alike); a law class holds its parameter schema, validation,
state, labels and carry-over.
"""

import math
import warnings

import numpy as np

from robust_pid_control.core.base_parameters import convert_estimate
from robust_pid_control.core.batch import LawBatch, as_row
from robust_pid_control.core.consistency import is_consistent, project, smallest_eigenvalues
from robust_pid_control.core.kernels import warm_up
from robust_pid_control.core.kernels.law_terms import (
    BOUND,
    COMPUTED_TORQUE,
    DIAGONAL,
    FLOOR,
    GAMMA,
    KNOWN_BOUND,
    LAMBDA1,
    LAMBDA2,
    LAYER,
    LEAKAGE,
    PD_GRAVITY,
    UNKNOWN_BOUND,
    gains_layout,
    state_size,
)
from robust_pid_control.core.law_settings import DEFAULT_SETTINGS, GainError, checked

# Per-joint internals, in publication order: e (rad), ė (rad/s), ∫e (rad·s), x (rad/s), τ (N·m).
PER_JOINT = ("e", "de", "ie", "x", "tau")


class ControlLaw:
    """What a law is besides its arithmetic: gains (validated, packed for the kernels), state,
    labels, snapshot, carry-over on a switch. Subclasses set ``name``, ``equations``, ``kind``
    (which kernel equations it runs, ``kernels.law_terms``) and the flags below."""

    name = ""
    equations = ""
    kind = None
    adaptive = False      # owns P̂ (eq. 10)
    integral = False      # owns ∫e
    bound_adaptive = False  # owns b̂, ε (eqs. 33, 34)
    has_lyapunov = False
    # Its entries of ``law_settings.SETTINGS``, checked in this order (the paper's gains first).
    uses = ("kp", "kd", "gamma")

    def __init__(self, model, settings=None, *, truth=None, warn=None, joint_names=None):
        """``model``: the nominal model (its regressor structure for the adaptive laws, all of
        M, C, G for the classic references). ``settings``: overrides of ``DEFAULT_SETTINGS``.
        ``truth``: optional ``(true_model, true_bound_sum)`` for the Lyapunov value.
        ``warn``: callable for warnings (default ``warnings.warn``). ``joint_names`` label the
        snapshot (default joint1..n)."""
        merged = {**DEFAULT_SETTINGS, **(settings or {})}
        unknown = sorted(set(merged) - set(DEFAULT_SETTINGS))
        if unknown:
            raise GainError(f"unknown law settings {unknown}; valid: {sorted(DEFAULT_SETTINGS)}")
        self.model = model
        self.n = model.n_joints
        self.m = model.n_parameters
        self._warn = warn or (lambda message: warnings.warn(message, stacklevel=3))
        self.truth = truth
        self.joint_names = list(joint_names or [f"joint{i + 1}" for i in range(self.n)])
        self.settings = merged
        self._validate(merged)
        self.gains = self._packed_gains()
        self.labels = self._labels()
        # ∫e, P̂, b̂, ε as one row (kernels.law_terms.state_size), changed in place only: a
        # LawBatch of this law alone works on this very array.
        self.state = np.zeros((1, state_size(self.n, self.m)))
        self._batch = None          # (model, truth, the LawBatch of this law alone)
        self._q = np.zeros(self.n)
        self.reset()
        warm_up()           # compiled now, not in the first update

    # -- configuration -------------------------------------------------------------------
    def _validate(self, s):
        """Each setting this law ``uses`` by its rule (``law_settings``), kept as an attribute."""
        self.__dict__.update(checked(self, s, self.uses))

    def _packed_gains(self):
        """The gains row of ``kernels.law_terms`` (zeros where this law has no such gain)."""
        n, m = self.n, self.m
        kp_at, kd_at, ki_at, e_weight_at, ie_weight_at, scalars, phi_at, inverse_at, size = gains_layout(n, m)
        row = np.zeros(size)
        row[kp_at:kp_at + n], row[kd_at:kd_at + n] = self.kp, self.kd
        row[scalars + GAMMA] = self.gamma
        if self.adaptive:
            if self.integral:
                row[ki_at:ki_at + n] = self.ki
                row[ie_weight_at:ie_weight_at + n] = self.kp + self.gamma * self.ki
            row[e_weight_at:e_weight_at + n] = self.kp + self.gamma * self.kd
            row[scalars + BOUND:scalars + BOUND + 4] = self.bound
            row[scalars + DIAGONAL] = float(self.phi_diagonal)
            row[phi_at:phi_at + m * m] = self.phi.reshape(-1)
            row[inverse_at:inverse_at + m * m] = self.phi_inverse.reshape(-1)
            if self.bound_adaptive:
                row[scalars + LAMBDA1], row[scalars + LAMBDA2] = self.lambda1, self.lambda2
                row[scalars + FLOOR], row[scalars + LEAKAGE] = self.epsilon_floor, self.bound_leakage
            else:
                row[scalars + LAYER] = self.boundary_layer
        return row[None]

    def _labels(self):
        labels = [f"{kind}/{joint}" for kind in PER_JOINT for joint in self.joint_names]
        if self.adaptive:
            labels += [f"p_hat/p{i + 1}" for i in range(self.m)]
        if self.bound_adaptive:
            labels += ["b_hat", "epsilon"]
        if self.truth is not None and self.has_lyapunov:
            labels.append("lyapunov")
        return labels

    def velocity_gain(self, mass_matrix):
        """Matrix A with v̇ ≈ −A v for the velocity error under this law (sampling estimate)."""
        return np.linalg.solve(mass_matrix, np.diag(self.kd)) + self.gamma * np.eye(self.n)

    # -- state ---------------------------------------------------------------------------
    @property
    def integral_error(self):
        """∫e (rad·s), (n,) array (a copy: assign to change it)."""
        return self.state[0, :self.n].copy()

    @integral_error.setter
    def integral_error(self, value):
        self.state[0, :self.n] = np.asarray(value, dtype=float)

    def reset(self):
        """Back to the initial internal state (∫e = 0, P̂ = P̂(0), b̂ = b̂(0), ε = ε(0))."""
        self.state[:] = 0.0
        self._snapshot = np.zeros(len(self.labels))

    def carry_over_from(self, other):
        """Take what a run-time switch keeps from the previous law: P̂ when both adapt it.

        ∫e, b̂ and ε restart (they belong to one law's proof and would jolt the new law)."""

    def update(self, q, qd, reference, dt):
        """τ_k for state (q, q̇) and reference (q_d, q̇_d, q̈_d) (float sequences); then advance
        by ``dt`` s. The law is a batch of one scenario: the kernels a sweep's batches run."""
        q = as_row(q)
        internals = self.batch().step(q, as_row(qd), *map(as_row, reference), dt)
        self._q = q[0]
        self._snapshot = snapshot = internals[0]
        return snapshot[4 * self.n:5 * self.n]

    def batch(self):
        """This law as a ``LawBatch`` of one that steps its own state row (kept until the model or
        the truth changes)."""
        cached = self._batch
        if cached is None or cached[0] is not self.model or cached[1] is not self.truth:
            cached = self._batch = (self.model, self.truth, LawBatch([self], share_state=True))
        return cached[2]

    def snapshot(self):
        """The law's internals at the last update, a vector ordered like ``labels``."""
        return np.array(self._snapshot, dtype=float)

    def snapshot_dict(self):
        return dict(zip(self.labels, self.snapshot().tolist(), strict=True))


class PDGravity(ControlLaw):
    """PD plus gravity compensation with the nominal model: τ = −K_P e − K_D ė + Ĝ(q)."""

    name = "pd_gravity"
    equations = "classic reference (not in the paper)"
    kind = PD_GRAVITY

    def velocity_gain(self, mass_matrix):
        return np.linalg.solve(mass_matrix, np.diag(self.kd))


class ComputedTorque(ControlLaw):
    """Computed torque with the nominal model: τ = M̂(q)(q̈_d − K_D ė − K_P e) + Ĉ q̇ + Ĝ.

    Here K_P (1/s²) and K_D (1/s) are acceleration gains: the error obeys ë + K_D ė + K_P e = 0
    when the nominal model is exact and there is no disturbance."""

    name = "computed_torque"
    equations = "classic reference (not in the paper)"
    kind = COMPUTED_TORQUE

    def velocity_gain(self, mass_matrix):
        return np.diag(self.kd)


class _AdaptiveLaw(ControlLaw):
    """Shared structure of eqs. (3)–(10), (31)–(34) and their PD analogues ([25], [26]); the
    equations are ``kernels.law_terms``'s."""

    adaptive = True
    has_lyapunov = True

    uses = (*ControlLaw.uses, "phi", "p_hat0", "bound", "adaptation", "projection_floor", "bregman_gain")

    def _validate(self, s):
        super()._validate(s)
        # Φ⁻¹ of V's p̃ᵀΦ⁻¹p̃: a diagonal Φ's is its reciprocal entries (a sweep builds thousands of laws).
        self.phi_diagonal = np.array_equal(self.phi, np.diag(np.diag(self.phi)))
        self.phi_inverse = np.diag(1.0 / np.diag(self.phi)) if self.phi_diagonal else np.linalg.inv(self.phi)
        self.p_hat0 = np.zeros(self.m) if self.p_hat0 is None else self.p_hat0      # [] = P̂(0) = 0
        if self.integral:
            self.ki = self.kd.copy() if self.ki is None else self.ki                # [] = K_I = K_D, (28)
            if not np.array_equal(self.ki, self.kd):
                message = (f"kd = {self.kd.tolist()} and ki = {self.ki.tolist()} differ: the stability "
                           f"proof of {self.name} needs K_D = K_I (condition (28))")
                if not self.allow_kd_ne_ki:
                    raise GainError(message + "; set allow_kd_ne_ki: true to run anyway, or ki: [] "
                                    "for K_I = K_D")
                self._warn(message + "; running anyway because allow_kd_ne_ki is set")
        if not self.integral:
            self.bound = np.append(self.bound[:3], 0.0)
        self._validate_adaptation(s)

    def _validate_adaptation(self, s):
        """adaptation (issue 24) against the model and P̂(0)."""
        barycentric = getattr(self.model, "barycentric", False)
        if self.adaptation != "gradient" and not barycentric:
            raise GainError(f"adaptation = {self.adaptation!r} needs barycentric parameters of a URDF model (10 "
                            "per link: robot ur5, panda, two_link_paper or a URDF file, parameterization: "
                            "barycentric); the paper's closed-form arm and base parameters adapt by gradient only")
        if self.adaptation == "gradient":
            return
        if not np.size(s["p_hat0"]):        # P̂(0) = 0 is no body: start from the URDF's own P
            self.p_hat0 = np.asarray(self.model.parameters(), dtype=float)
        if not is_consistent(self.p_hat0):
            worst = smallest_eigenvalues(self.p_hat0)
            raise GainError(f"p_hat0 is not a real body (link {int(np.argmin(worst)) + 1}'s pseudo-inertia has "
                            f"smallest eigenvalue {worst.min():.3g} <= 0): adaptation = {self.adaptation!r} keeps P̂ a "
                            "body and "
                            "must start from one; p_hat0: [] starts from the URDF's own parameters")

    @property
    def parameter_estimate(self):
        """P̂, (m,) array (a copy: assign to change it)."""
        return self.state[0, self.n:self.n + self.m].copy()

    @parameter_estimate.setter
    def parameter_estimate(self, value):
        self.state[0, self.n:self.n + self.m] = np.asarray(value, dtype=float)

    @property
    def bound_estimate(self):
        """b̂ of (33) (the unknown-bound laws)."""
        return float(self.state[0, self.n + self.m])

    @bound_estimate.setter
    def bound_estimate(self, value):
        self.state[0, self.n + self.m] = value

    @property
    def epsilon(self):
        """ε of (34) (the unknown-bound laws)."""
        return float(self.state[0, self.n + self.m + 1])

    @epsilon.setter
    def epsilon(self, value):
        self.state[0, self.n + self.m + 1] = value

    def reset(self):
        super().reset()
        self.parameter_estimate = self.p_hat0
        if self.bound_adaptive:
            self.bound_estimate = self.b_hat0
            self.epsilon = self.epsilon0

    def carry_over_from(self, other):
        """P̂ from ``other`` when it adapts one: as is when the sizes agree, converted between the
        barycentric and base parameters of the same model (``core.base_parameters.convert_estimate``:
        Ψ P̂ unchanged), else not at all."""
        if not getattr(other, "adaptive", False):
            return
        estimate = (other.parameter_estimate if other.m == self.m
                    else convert_estimate(other.model, self.model, other.parameter_estimate))
        if estimate is None:
            return
        if self.adaptation != "gradient" and not is_consistent(estimate):
            # a gradient law's P̂ is rarely a body: the nearest one (the Bregman step needs Ĵ ≻ 0)
            self._warn(f"{other.name}'s P̂ is not a real body (smallest pseudo-inertia eigenvalue "
                       f"{smallest_eigenvalues(estimate).min():.3g}): {self.name} with adaptation "
                       f"{self.adaptation} takes its projection onto eigenvalues >= {self.projection_floor:g}")
            estimate = project(estimate, self.projection_floor)
        self.parameter_estimate = estimate


class _KnownBound(_AdaptiveLaw):
    kind = KNOWN_BOUND
    uses = (*_AdaptiveLaw.uses, "boundary_layer")


class _UnknownBound(_AdaptiveLaw):
    kind = UNKNOWN_BOUND
    bound_adaptive = True
    uses = (*_AdaptiveLaw.uses, "lambda1", "lambda2", "epsilon0", "b_hat0", "epsilon_floor", "bound_leakage")


class RobustAdaptivePIDKnown(_KnownBound):
    """Robust adaptive PID, known disturbance bound: eqs. (3), (7)–(10); V of (12)."""

    name = "robust_adaptive_pid_known"
    equations = "(3), (7)-(10); Lyapunov (12)"
    integral = True
    uses = (*_KnownBound.uses, "ki", "allow_kd_ne_ki")


class RobustAdaptivePIDUnknown(_UnknownBound):
    """Robust adaptive PID, unknown bound: eqs. (3), (10), (31)–(34) (misprints corrected:
    Ψ(q, q̇, q̇k, q̈k) P̂ in (31), (33) is the rate of b̂); V of (35)."""

    name = "robust_adaptive_pid_unknown"
    equations = "(3), (10), (31)-(34); Lyapunov (35)"
    integral = True
    uses = (*_UnknownBound.uses, "ki", "allow_kd_ne_ki")


class AdaptivePDKnown(_KnownBound):
    """Adaptive PD baseline [25], known bound: x = ė + γe, τ = −K_P e − K_D ė + ΨP̂ + V,
    v_i = −(b1 + b2‖e‖ + b3‖ė‖) sgn(x_i), dP̂/dt = −ΦΨᵀx (not printed in the paper; NOTES.md)."""

    name = "adaptive_pd_known"
    equations = "[25] as in NOTES.md (PD analogue of (7)-(10))"


class AdaptivePDUnknown(_UnknownBound):
    """Adaptive PD baseline [26], unknown bound: (32)–(34) with ξ = max(1, ‖e‖, ‖ė‖)."""

    name = "adaptive_pd_unknown"
    equations = "[26] as in NOTES.md (PD analogue of (31)-(34))"


LAWS = {cls.name: cls for cls in (RobustAdaptivePIDKnown, RobustAdaptivePIDUnknown, AdaptivePDKnown,
                                  AdaptivePDUnknown, PDGravity, ComputedTorque)}
PAPER_LAWS = ("robust_adaptive_pid_known", "robust_adaptive_pid_unknown",
              "adaptive_pd_known", "adaptive_pd_unknown")


def law_class(name):
    """The class registered under ``name``; a clear error listing the valid names otherwise."""
    try:
        return LAWS[name]
    except KeyError:
        raise GainError(f"law = {name!r}: unknown law; valid: {', '.join(LAWS)}") from None


def make_law(name, model, settings=None, **kwargs):
    """Build the law registered under ``name`` (see ``ControlLaw.__init__`` for the arguments)."""
    return law_class(name)(model, settings, **kwargs)


def delay_stability_limit(delay_periods):
    """The largest T·a for which v_{k+1} = v_k − T a v_{k−d} is stable: 2 sin(π / (4d + 2)).

    The roots of z^{d+1} − z^d + T a = 0 stay inside the unit circle for 0 < T a below this
    limit: 2 with no delay (d = 0, the zero-order hold alone), 1 with one period (d = 1, a
    command applied at the next update, as through ros2_control's topics), 0.618 with two."""
    d = int(delay_periods)
    if d < 0:
        raise ValueError(f"delay_periods = {delay_periods!r}: must be an integer >= 0")
    return 2.0 * math.sin(math.pi / (4 * d + 2))


def sampling_margin(law, model, period_s, configurations=None, delay_periods=0):
    """limit(d) / (T · max eig(A)) for the law's velocity-loop matrix A over joint configurations.

    A zero-order-hold loop v_{k+1} = (I − T A) v_{k−d}, each command applied ``delay_periods``
    = d periods late, is stable only if every eigenvalue of T·A is below
    ``delay_stability_limit(d)`` (2 for d = 0): a margin below 1 predicts divergence (the
    paper's gains at 1 kHz, or at 2 kHz with one period of delay; NOTES.md)."""
    if configurations is None:
        rng = np.random.default_rng(0)
        configurations = rng.uniform(-np.pi, np.pi, size=(64, model.n_joints))
    worst = max(np.max(np.real(np.linalg.eigvals(law.velocity_gain(model.mass_matrix(q)))))
                for q in configurations)
    return delay_stability_limit(delay_periods) / (period_s * worst)


SAMPLING_MARGIN_WARNING = 1.25


def sampling_warning(law, model, period_s, delay_periods=0):
    """A warning message when the control period is too long for the gains, else None.

    ``delay_periods``: whole periods between a state and the application of its command (0:
    applied at once, as arm_sim's lockstep loop does; 1: at the next update, ros2_control)."""
    margin = sampling_margin(law, model, period_s, delay_periods=delay_periods)
    if margin >= SAMPLING_MARGIN_WARNING:
        return None
    fastest = SAMPLING_MARGIN_WARNING / margin / period_s
    verdict = "the sampled loop is predicted to diverge" if margin < 1 else "the stability margin is thin"
    delay = f" and {delay_periods} period(s) of command delay" if delay_periods else ""
    return (f"control rate {1 / period_s:.0f} Hz is too low for law {law.name} with these gains{delay}: "
            f"{verdict} (margin {margin:.2f}; use >= {fastest:.0f} Hz or lower kd)")


def delay_advice(law, delay_periods):
    """A warning for an unknown-bound law run with command delay without ε floor and σ-leakage,
    else None. Their b̂ (33) only grows and ε (34) → 0: the gain of V (32) grows without bound,
    and with one period of delay they diverged within 5 s even at the rate the sampling check
    accepts (bench/delay_stability.py; test/test_command_delay.py)."""
    settings = law.settings
    if not delay_periods or not law.bound_adaptive or (settings["epsilon_floor"] > 0 and settings["bound_leakage"] > 0):
        return None
    return (f"law {law.name} with {delay_periods} period(s) of command delay: without epsilon_floor and "
            "bound_leakage its robust term's gain grows without bound and the delayed loop diverges even at the "
            "rate the sampling check accepts; set both (0.1 and 0.5 track, docs/architecture.md)")
