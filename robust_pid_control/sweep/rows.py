"""One result row per scenario: its factors, the run settings, ``diverged`` and the metrics of
``simulate --json`` flattened to ``<metric>/<joint>`` columns.

A scenario diverged when its state blew up (the simulation stops: metrics NaN) or when it left
arm_sim's safety envelope (a ROS run would stop there; the offline run goes on, its metrics are
kept): the time and the reason are in ``divergence_time_s`` and ``failure``."""

import math
import warnings

from robust_pid_control.core import config
from robust_pid_control.core.consistency import estimate_summary
from robust_pid_control.core.metrics import METRIC_NAMES
from robust_pid_control.core.offline import run_offline, summarize
from robust_pid_control.core.simulation import DivergenceError
from robust_pid_control.sweep.robots import robot_from
from robust_pid_control.sweep.scenarios import scenario_parameters, settings

# A barycentric estimate's physical consistency over the run (core.consistency.estimate_summary).
CONSISTENCY_COLUMNS = ("consistent_fraction", "smallest_eigenvalue_min", "relative_error_final",
                       "log_det_divergence_final", "affine_invariant_distance_final")


def metric_columns(robot):
    """The metric columns of a robot's rows, in order."""
    columns = [f"{metric}/{joint}" for metric in METRIC_NAMES for joint in robot.joint_names]
    columns += [f"parameter_estimate_final/p{i + 1}" for i in range(robot.n_parameters)]
    columns += ["final_b_hat", "final_epsilon"]
    return columns + list(CONSISTENCY_COLUMNS if robot.barycentric else ())


def columns(spec):
    """(name, kind) of every column; kind is int, float, bool or str."""
    factor_kinds = []
    for name, distribution in spec["factors"].items():
        values = next(iter(distribution.values()))
        kind = str if isinstance(values[0], str) else int if all(isinstance(v, int) for v in values) else float
        factor_kinds.append((name, kind))
    base = [("scenario_id", int), ("case_id", int), ("law", str), ("duration_s", float),
            ("control_rate_hz", float), ("transient_s", float)]
    base += [(name, kind) for name, kind in factor_kinds if name not in ("duration", "control_rate_hz", "transient")]
    base += [("diverged", bool), ("divergence_time_s", float), ("failure", str)]
    return base + [(name, float) for name in metric_columns(robot_from(spec["robot"]))]


def summary_values(summary):
    """{metric column: value} of a ``simulate --json`` summary."""
    metrics, joints = summary["metrics"], summary["joints"]
    values = {f"{metric}/{joint}": value for metric in METRIC_NAMES
              for joint, value in zip(joints, metrics[metric], strict=True)}
    estimate = metrics["parameter_estimate_final"] or []
    values.update((f"parameter_estimate_final/p{i + 1}", v) for i, v in enumerate(estimate))
    final = summary.get("final_estimates", {})
    values.update(final_b_hat=final.get("b_hat", math.nan), final_epsilon=final.get("epsilon", math.nan))
    values.update(summary.get("consistency", {}))
    return values


def envelope_breach(envelope, period_ns, q, qd, q_d, tau):
    """(t s, reason) of the first state k >= 1 outside ``envelope`` (a ``SafetyEnvelope``), or None:
    ``SafetyEnvelope.first_breach`` of the whole log — state k = (q, q̇)[k] against q_d[k], with the
    torque tau[k − 1] applied over the period before it (test_sweep.py checks it agrees with ``check``)."""
    k = envelope.first_breach(period_ns, q, qd, q_d, tau)
    if k is None:
        return None
    return k * period_ns * 1e-9, "safety envelope broken (max_tracking_error, max_velocity or max_saturated_time)"


def make_row(spec, item, summary=None, failure=None):
    """The row of a scenario from its summary and ``failure``: None, a ``DivergenceError`` (no
    summary) or (time s, reason) of an envelope breach."""
    row = {"scenario_id": item.scenario_id, "case_id": item.case_id, "law": item.law, **settings(spec, item.factors)}
    row.update((name, value) for name, value in item.factors.items()
               if name not in ("duration", "control_rate_hz", "transient"))
    if isinstance(failure, tuple):
        failure_time, failure = failure
    elif failure is not None:       # the same text from every engine
        failure_time = math.nan if failure.t_s is None else failure.t_s
        failure = (f"diverged at t = {failure_time:.4f} s: a torque or the state not finite or beyond "
                   "the state limit")
    else:
        failure_time = math.nan
    row.update(diverged=failure is not None, failure="" if failure is None else str(failure),
               divergence_time_s=failure_time)
    values = {} if summary is None else summary_values(summary)
    for name, kind in columns(spec):
        if kind is float and name not in row:
            row[name] = float(values.get(name, math.nan))
    return row


def run_single(spec, item):
    """A scenario's row computed by ``simulate``'s own code (``run_offline`` + ``summarize``)."""
    parameters = scenario_parameters(spec, item)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # sampling-margin warnings: a diverged row says it all
        try:
            log = run_offline(parameters, warn=lambda message: None, check_envelope=False)
        except DivergenceError as error:
            return make_row(spec, item, failure=error)
    arm = config.arm_setup(parameters["arm_sim"])
    breach = envelope_breach(arm.envelope, arm.period_ns, log.q, log.qd, log.q_d, log.tau)
    summary = summarize(log, settings(spec, item.factors)["transient_s"])
    estimates = log.internals[:, [i for i, label in enumerate(log.labels) if label.startswith("p_hat/")]]
    if robot_from(spec["robot"]).barycentric and estimates.shape[1]:
        summary["consistency"] = estimate_summary(estimates, log.parameter_true)
    return make_row(spec, item, summary, breach)
