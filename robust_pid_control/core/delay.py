"""Command delay: the D commands in flight between a controller and its plant, and the
controller's compensation of them by prediction (issue 20).

Every real interface applies a command at least one period after the state it answers (a
ros2_control JointGroupEffortController, a fieldbus, the real-time loop over topics). With D
periods of delay the answer to state k acts over [t_{k+D}, t_{k+D+1}); before the first answers
arrive the plant applies zero torque. The paper's gains diverge with one period (NOTES.md).

The plant's side, its queue of commands in flight, is ``simulation.CommandPipeline`` (arm_sim's
and the offline loop's). ``DelayCompensator`` is the controller's side: from the measured state x_k
it integrates the controller's nominal model (no disturbance: the model does not know it) over
the D commands it already sent, with the plant's integrator (RK4 at the control period, τ
held), adds the last prediction error — x_k minus the prediction of x_k made D periods ago,
which removes the bias the unknown disturbance and model error put into the prediction — and
evaluates the law at that predicted state and at the time the command will act, t_k + D·T
(reference, integral term and adaptation included: the law sees a loop without delay).
"""

from collections import deque

import numpy as np

from robust_pid_control.core.disturbance import NoDisturbance
from robust_pid_control.core.simulation import ArmPlant

MAX_DELAY_PERIODS = 50
COMPENSATIONS = ("predict", "none")


def delay_periods_from(name, value):
    """``value`` as whole periods of delay, 0 ≤ D ≤ ``MAX_DELAY_PERIODS``; ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value <= MAX_DELAY_PERIODS:
        raise ValueError(f"{name} = {value!r}: must be an integer from 0 to {MAX_DELAY_PERIODS} (control periods "
                         "between a state and the application of its command)")
    return int(value)


def compensation_from(value):
    if value not in COMPENSATIONS:
        raise ValueError(f"delay_compensation = {value!r}: must be one of {', '.join(COMPENSATIONS)}")
    return value


class DelayCompensator:
    """A ``ControllerStep`` whose command will act ``delay_periods`` = D periods after the state
    it answers; ``compensation`` predict (default) or none (the law at the measured state and
    time, as a plain controller would: diverges with the paper's gains at D = 1).

    ``command(t, q, q̇)`` returns the command for tick t + D·T. ``observe_applied(τ)`` tells it
    the torque the plant applies at the current tick (arm_sim's /joint_states effort), which
    replaces its own belief about the oldest command in flight: what a late or dropped command
    changed, or the pipeline a restarted controller joins."""

    def __init__(self, controller, delay_periods, compensation="predict", period_ns=None):
        self.controller = controller
        self.delay_periods = delay_periods_from("command_delay_periods", delay_periods)
        self.compensation = compensation_from(compensation)
        self.period_ns = int(period_ns or controller.default_period_ns)
        n = controller.law.n
        # Commands sent and not yet applied, oldest first: the ones for ticks k .. k+D−1.
        self.pending = deque(np.zeros(n) for _ in range(self.delay_periods))
        # Predicted states of the next D ticks (t_ns, q, q̇), oldest first, for the correction.
        self._predictions = deque()
        self._predictor = None        # (model, its ArmPlant)
        self._state_t_ns = None       # the answered state's time (the log's reference is sampled there)

    @property
    def law(self):
        return self.controller.law

    @property
    def trajectory(self):
        return self.controller.trajectory

    @property
    def _reference(self):
        """The reference at the answered state's time t_k (a predicting law sampled it at t_k + D·T);
        sampled only when asked (the offline log asks, the node does not)."""
        if self.delay_periods and self.compensation == "predict":
            return self.controller.trajectory.sample_ns(self._state_t_ns)
        return self.controller._reference

    @property
    def last_t_ns(self):
        """None before the first command (the law's own time runs D·T ahead of the states')."""
        return self.controller.last_t_ns

    def reset(self):
        self.controller.reset()
        self._predictions.clear()

    def observe_applied(self, tau):
        """The torque the plant applies over the current period (``pending[0]``'s true value).
        Before this compensator's first command (a controller started or restarted mid-run) it
        stands for every command in flight: the plant holds what it applies until ours arrive."""
        if self.pending:
            tau = np.asarray(tau, dtype=float)
            if self.controller.last_t_ns is None:
                self.pending = deque(tau for _ in range(self.delay_periods))
            else:
                self.pending[0] = tau

    def _predictor_plant(self):
        # Built lazily and again after a law switch that changed the nominal model.
        model = self.controller.law.model
        if self._predictor is None or self._predictor[0] is not model:
            self._predictor = (model, ArmPlant(model, NoDisturbance(model.n_joints), state_limit=np.inf))
        return self._predictor[1]

    def predict(self, t_ns, q, qd):
        """(q̂, q̂̇) at t + D·T: the nominal model from (q, q̇) over the pending commands, plus
        the last prediction error (zero until a prediction for now exists)."""
        plant, period_ns = self._predictor_plant(), self.period_ns
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        predicted_q, predicted_qd = q, qd
        for j, tau in enumerate(self.pending):
            predicted_q, predicted_qd = plant.step(t_ns + j * period_ns, period_ns, predicted_q, predicted_qd, tau)
        predictions = self._predictions
        while predictions and predictions[0][0] < t_ns:     # made for ticks this state has passed
            predictions.popleft()
        predictions.append((t_ns + self.delay_periods * period_ns, predicted_q, predicted_qd))
        if predictions[0][0] == t_ns:
            _, then_q, then_qd = predictions.popleft()
            predicted_q = predicted_q + (q - then_q)
            predicted_qd = predicted_qd + (qd - then_qd)
        return predicted_q, predicted_qd

    def command(self, t_ns, q, qd):
        """The command for tick t + D·T, computed from the state (q, q̇) measured at ``t_ns``."""
        controller, delay = self.controller, self.delay_periods
        self._state_t_ns = t_ns
        if not delay or self.compensation == "none":
            tau = controller.command(t_ns, q, qd)
        else:
            tau = controller.command(t_ns + delay * self.period_ns, *self.predict(t_ns, q, qd))
        if self.pending:
            self.pending.popleft()
            self.pending.append(tau)
        return tau
