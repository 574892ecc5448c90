"""A recorded run: bag -> ``RunSignals`` (time series in model order) -> summary (``core.metrics``).

A loop run in a namespace (``/arm1/joint_states``, ...) is read as if it ran at the root; a bag
with the loops of several namespaces is refused (record one loop per bag).
Errors are recomputed here, not taken from the controller: e = q − q_d and ė = q̇ − q̇_d with q,
q̇ from ``/joint_states`` and the reference from ``/joint_trajectory`` (a ``SampledTrajectory``)
sampled at each state's stamp minus the trajectory's header stamp — the quintic Hermite
interpolation the controller evaluates, vectorized with the same floating-point operations.
The torque is the one applied: the ``/joint_command`` effort answering each state (same stamp),
clipped to arm_sim's ``effort_limit`` (the plant saturates), or ``/joint_states`` effort when
the bag has no commands. The controller's own ``e/<joint>`` internals are compared with the
recomputed error and a difference above ``INTERNALS_TOLERANCE`` is reported.
"""

import json
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from robust_pid_control import interface
from robust_pid_control.analysis.consistency import consistency_series, consistency_summary
from robust_pid_control.analysis.laws import segments_from_frames, segments_in_window, window_label
from robust_pid_control.bag.reader import BagReadError, decode_joint_trajectory, read_bag
from robust_pid_control.core import config
from robust_pid_control.core.base_parameters import estimate_coordinates
from robust_pid_control.core.metrics import DEFAULT_TRANSIENT_S, run_summary
from robust_pid_control.core.reference import SampledTrajectory

INTERNALS_TOLERANCE = 1e-9
CONFIG_METADATA_NAME = "robust_pid_control"
# The loop's topics the analysis reads, in whichever namespace the loop ran (``interface``).
LOOP_NAMES = (interface.JOINT_STATES, interface.JOINT_COMMAND, interface.TRAJECTORY, interface.INTERNALS,
              interface.CONFIG)


class RunError(BagReadError):
    """The bag cannot be analyzed (missing topic, no reference, ...); one line naming the problem."""


@dataclass
class RunSignals:
    """One run's signals, samples k = 0..N−1 at the states that have an applied torque.

    t_ns (N,) state stamps; q, qd, q_d, qd_d, tau (N, n) rad, rad/s, N·m in ``joint_names``
    order; internals {label: (M,)} at ``internals_t_ns`` (M,); parameter_true (m,) or None."""

    bag: str
    law: str
    joint_names: list
    t_ns: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    tau: np.ndarray
    internals_t_ns: np.ndarray
    internals: dict
    labels: list
    parameter_true: np.ndarray
    parameters: dict
    warnings: list = field(default_factory=list)
    internals_difference: float = None  # max |e_internals − e| over matched samples (rad)
    message_count: int = 0
    timing: dict = None                 # real-time runs: analysis.timing.run_timing's block
    lost: dict = None                   # steps of the run the bag lacks (see _lost_steps), if any
    law_segments: list = field(default_factory=list)  # [(law, first stamp ns)] of the internals
    effort_limit: np.ndarray = None     # (n,) N·m, arm_sim's torque saturation, if recorded

    @property
    def law_window(self):
        """[(law, from ns, to ns)] in force over the analysed samples (``analysis.laws``)."""
        return segments_in_window(self.law_segments, int(self.t_ns[0]), int(self.t_ns[-1]))

    @property
    def t(self):
        return self.t_ns * 1e-9

    @property
    def error(self):
        return self.q - self.q_d

    @property
    def velocity_error(self):
        return self.qd - self.qd_d

    @property
    def internals_t(self):
        return self.internals_t_ns * 1e-9

    def internal(self, label):
        """(M,) values of one internals label (NaN where the law did not publish it), or None."""
        return self.internals.get(label)

    @cached_property
    def consistency(self):
        """``consistency_series`` of this run (None without a barycentric estimate), computed once
        for the summary and the figure: the eigenvalues of every sample's pseudo-inertias."""
        return consistency_series(self)

    def estimate_labels(self):
        """The p̂ labels in order (``p_hat/p1`` ...)."""
        return [label for label in self.labels if label.startswith("p_hat/")]

    @property
    def unknown_bound(self):
        return "b_hat" in self.internals


# -- configuration -----------------------------------------------------------------------------

def bag_parameters(contents):
    """{node: parameters} from the last config message per node, then the metadata record."""
    documents = {}
    for _, text in contents.strings(interface.CONFIG_TOPIC):
        _add_document(documents, text)
    for text in contents.metadata.get(CONFIG_METADATA_NAME, {}).values():
        _add_document(documents, text, only_new=True)
    return documents


def _add_document(documents, text, only_new=False):
    try:
        document = json.loads(text)
        # Keyed by the node's own name: "/arm1/controller" (a namespaced node) is "controller".
        node, parameters = str(document["node"]).rsplit("/", 1)[-1], dict(document["parameters"])
    except (ValueError, KeyError, TypeError, AttributeError):
        return
    if not (only_new and node in documents):
        documents[node] = parameters


def true_parameters(parameters):
    """P of the simulated arm (arm_sim's plant.*) in the coordinates of the controller's P̂ (its
    base parameters when its ``parameterization`` is base), or None when the bag lacks arm_sim's config."""
    if "arm_sim" not in parameters:
        return None
    merged = {**config.defaults(config.ARM_SIM), **parameters["arm_sim"]}
    try:
        plant = config.model_from(merged, "plant")
        controller = parameters.get("controller", {})
        if controller.get("parameterization", "barycentric") == "barycentric":
            return plant.parameters()
        return estimate_coordinates(config.nominal_model({**config.defaults(config.CONTROLLER), **controller}), plant)
    except (ValueError, KeyError, TypeError):
        return None


def effort_limit(parameters, names):
    """(n,) arm_sim's torque saturation, N·m (for a URDF robot left at the default: the URDF's
    <limit effort>, as arm_sim does), or None when the bag has none for these joints."""
    arm = parameters.get("arm_sim")
    if arm is None or "effort_limit" not in arm:
        return None
    try:
        limit = np.asarray(config.effort_limit({**config.defaults(config.ARM_SIM), **arm}), dtype=float)
    except (ValueError, KeyError, TypeError, ImportError):
        limit = np.asarray(arm["effort_limit"], dtype=float)
    return limit if limit.shape == (len(names),) else None


# -- reference -------------------------------------------------------------------------------

def _trajectories(contents, joint_names, path):
    """[(log time, anchor stamp ns, SampledTrajectory in ``joint_names`` order)] by log time."""
    messages = contents.messages.get(interface.TRAJECTORY_TOPIC)
    if messages is None or messages.count == 0:
        raise RunError(f"{path}: no reference — the bag has no {interface.TRAJECTORY_TOPIC} message")
    result = []
    for log_time, payload in zip(messages.log_time_ns().tolist(), messages.payloads(), strict=True):
        try:
            stamp, names, times, positions, velocities, accelerations = decode_joint_trajectory(payload)
            missing = [name for name in joint_names if name not in names]
            if missing:
                raise ValueError(f"joints {missing} are not in the trajectory's joint names {names}")
            columns = [names.index(name) for name in joint_names]
            trajectory = SampledTrajectory(times, positions[:, columns], velocities[:, columns],
                                           accelerations[:, columns])
        except (ValueError, IndexError) as error:
            raise RunError(f"{path}: unusable {interface.TRAJECTORY_TOPIC} message: {error}") from None
        result.append((log_time, stamp, trajectory))
    result.sort(key=lambda item: item[0])
    return result


def reference_at(trajectories, t_ns, receive_ns):
    """(q_d, q̇_d) at state stamps ``t_ns``, each from the last trajectory received by ``receive_ns``."""
    q_d = qd_d = None
    for index, (log_time, anchor, trajectory) in enumerate(trajectories):
        mask = receive_ns >= log_time if index else np.ones(t_ns.size, dtype=bool)
        if index + 1 < len(trajectories):
            mask &= receive_ns < trajectories[index + 1][0]
        position, velocity, _ = trajectory.sample_many_ns(t_ns[mask] - anchor)
        if q_d is None:
            q_d, qd_d = np.empty((t_ns.size, position.shape[1])), np.empty((t_ns.size, position.shape[1]))
        q_d[mask], qd_d[mask] = position, velocity
    return q_d, qd_d


# -- loading -----------------------------------------------------------------------------------

def _at_root(contents, path):
    """``contents`` with the loop's topics renamed to their root-namespace names (the namespace
    is the one of its joint_states topic); RunError when the bag holds several loops."""
    namespaces = sorted({interface.namespace_of(topic, interface.JOINT_STATES) for topic in contents.topics} - {None})
    if len(namespaces) > 1:
        raise RunError(f"{path}: the bag holds the loops of several namespaces ({', '.join(namespaces)}); "
                       "analyze a bag of one loop (record each namespace with its own recorder)")
    if not namespaces or namespaces == ["/"]:
        return contents
    namespace = namespaces[0]
    renamed = {}
    for topic in contents.topics:
        name = interface.loop_name(topic)
        if name is not None and interface.namespace_of(topic, name) == namespace:
            renamed[topic] = interface.in_namespace(name)
    return replace(contents, topics={renamed[t]: v for t, v in contents.topics.items() if t in renamed},
                   messages={renamed[t]: v for t, v in contents.messages.items() if t in renamed})


def _series(contents, topic, path, required):
    type_name = contents.topics.get(topic)
    if type_name is None or contents.count(topic) == 0:
        if required:
            listed = ", ".join(sorted(contents.topics)) or "none"
            raise RunError(f"{path}: no {topic} messages (topics in the bag: {listed})")
        return None
    expected = interface.TOPIC_TYPES[topic]
    if type_name != expected:
        raise RunError(f"{path}: topic {topic} has type {type_name}; expected {expected}")
    return contents.joint_states(topic)


def _sorted_unique(series):
    """Indices of ``series`` sorted by header stamp, the last message of each stamp kept."""
    if series.count < 2 or np.all(series.stamp_ns[1:] > series.stamp_ns[:-1]):
        return np.arange(series.count)
    order = np.argsort(series.stamp_ns, kind="stable")
    stamps = series.stamp_ns[order]
    keep = np.append(stamps[1:] != stamps[:-1], True)
    return order[keep]


def _joint_names(parameters, states):
    """The nodes' ``joint_names`` when the states carry them; else (a URDF robot, whose joint
    names come from the URDF while the parameter keeps its default) the messages' names."""
    published = next((list(group.names) for group in states.groups if group.names), None)
    for node in ("controller", "arm_sim"):
        names = parameters.get(node, {}).get("joint_names")
        if names and (published is None or set(map(str, names)) <= set(published)):
            return [str(name) for name in names]
    default = list(interface.DEFAULT_JOINT_NAMES)
    if published:
        # the nodes' default order when the names are those, else the message's order
        return default if sorted(published) == sorted(default) else published
    return default


def _applied_torque(contents, path, names, states, rows, parameters, warnings):
    """(N,) mask of the states with a torque, and the torque (N_kept, n)."""
    stamps = states.stamp_ns[rows]
    commands = _series(contents, interface.JOINT_COMMAND_TOPIC, path, required=False)
    if commands is not None:
        order = _sorted_unique(commands)
        command_stamps = commands.stamp_ns[order]
        effort = commands.field("effort", names)[order]
        position = np.clip(np.searchsorted(command_stamps, stamps), 0, command_stamps.size - 1)
        matched = command_stamps[position] == stamps
        tau = effort[position[matched]]
        # With command delay D a command is stamped with the tick it acts at; none acts before D·T:
        # those ticks apply zero torque (arm_sim's rule).
        delay_ns = _delay_ns(parameters)
        if delay_ns:
            every = np.zeros((stamps.size, effort.shape[1]))
            every[matched] = tau
            matched = matched | (stamps < delay_ns)
            tau = every[matched]
        if not np.isfinite(tau).all():
            raise RunError(f"{path}: {interface.JOINT_COMMAND_TOPIC} effort does not name every joint of {names}")
        unmatched = int((~matched).sum())
        if unmatched and not (unmatched == 1 and not matched[-1]):
            warnings.append(f"{unmatched} of {stamps.size} states have no {interface.JOINT_COMMAND_TOPIC} "
                            "with their stamp and were left out")
        limit = effort_limit(parameters, names)
        if limit is not None:
            tau = np.minimum(np.maximum(tau, -limit), limit)
        return matched, tau
    # arm_sim's rule: a state's effort is the torque applied over the period before it, so the
    # torque applied from state k on is the effort of the state after it.
    order = _sorted_unique(states)
    following = np.minimum(np.searchsorted(states.stamp_ns[order], stamps) + 1, order.size - 1)
    tau = states.field("effort", names)[order[following]]
    if not np.isfinite(tau).all():
        raise RunError(f"{path}: no applied torque — no {interface.JOINT_COMMAND_TOPIC} messages and "
                       f"{interface.JOINT_STATES_TOPIC} has no effort for every joint")
    warnings.append(f"no {interface.JOINT_COMMAND_TOPIC}: torque taken from the effort of the following "
                    f"{interface.JOINT_STATES_TOPIC} (the torque applied over the period before it)")
    return np.ones(stamps.size, dtype=bool), tau


def _predicts(parameters):
    """Whether the bag's controller ran its law at predicted states (core/delay.py)."""
    controller = parameters.get("controller", {})
    try:
        delay, compensation = config.controller_delay({**config.defaults(config.CONTROLLER), **controller})
    except (TypeError, ValueError, KeyError):
        return False
    return bool(delay) and compensation == "predict"


def _delay_ns(parameters):
    """arm_sim's command delay in ns (0 without one, or without its configuration in the bag)."""
    arm = parameters.get("arm_sim", {})
    try:
        return int(arm.get("command_delay_periods", 0)) * config.control_period_ns(arm)
    except (TypeError, ValueError, KeyError):
        return 0


def load_run(path):
    """Read the bag at ``path`` into ``RunSignals``; ``RunError``/``BagReadError`` if it cannot be."""
    contents = _at_root(read_bag(path, topics=lambda topic: interface.loop_name(topic) in LOOP_NAMES), path)
    warnings = list(contents.warnings)
    states = _series(contents, interface.JOINT_STATES_TOPIC, path, required=True)
    parameters = bag_parameters(contents)
    if not parameters:
        warnings.append(f"no {interface.CONFIG_TOPIC} configuration in the bag: law from the internals, "
                        "true parameters unknown")
    names = _joint_names(parameters, states)
    rows = _sorted_unique(states)
    q, qd = states.field("position", names)[rows], states.field("velocity", names)[rows]
    valid = np.isfinite(q).all(axis=1) & np.isfinite(qd).all(axis=1)
    if not valid.any():
        raise RunError(f"{path}: no {interface.JOINT_STATES_TOPIC} message has position and velocity for "
                       f"every joint of {names}")
    if not valid.all():
        warnings.append(f"{int((~valid).sum())} {interface.JOINT_STATES_TOPIC} messages lack some joint of "
                        f"{names} and were left out")
        rows, q, qd = rows[valid], q[valid], qd[valid]
    # A sample counts once the arm has stepped from it: the last state (arm_sim's final state, or
    # the state a stopped run ended on) has no successor, so its command was never applied.
    if rows.size > 1:
        stepped = states.stamp_ns[rows] < states.stamp_ns[rows].max()
        rows, q, qd = rows[stepped], q[stepped], qd[stepped]
    lost = _lost_steps(states.stamp_ns[rows], parameters, warnings)
    matched, tau = _applied_torque(contents, path, names, states, rows, parameters, warnings)
    if lost is not None and parameters["arm_sim"].get("mode", "lockstep") == "lockstep":
        # In lockstep every stepped state waited for its command; in real time a missing one
        # is a zero-torque step (the timing block counts those).
        lost["commands"] = int((~matched).sum())
    if lost is not None and not any(lost.get(key) for key in ("states", "tail", "commands")):
        lost = None
    rows, q, qd = rows[matched], q[matched], qd[matched]
    if rows.size == 0:
        raise RunError(f"{path}: no {interface.JOINT_STATES_TOPIC} message has a matching "
                       f"{interface.JOINT_COMMAND_TOPIC} (same stamp)")
    t_ns = states.stamp_ns[rows]
    trajectories = _trajectories(contents, names, path)
    q_d, qd_d = reference_at(trajectories, t_ns, states.log_time_ns[rows])
    internals_t, internals, labels, segments = _internals(contents, path, warnings)
    configured = str(parameters.get("controller", {}).get("law", "unknown"))
    law = window_label(segments, int(t_ns[0]), int(t_ns[-1]), configured)
    run = RunSignals(str(path), law, names, t_ns, q, qd, q_d, qd_d, tau, internals_t, internals, labels,
                     true_parameters(parameters), parameters, warnings, message_count=contents.message_count,
                     law_segments=segments, effort_limit=effort_limit(parameters, names))
    if run.parameter_true is None:
        warnings.append("true parameters unknown: the bag has no arm_sim configuration")
    _check_internals(run, parameters)
    run.timing = _timing(contents, path, names, states, parameters, warnings)
    run.lost = lost
    return run


def _lost_steps(stepped_ns, parameters, warnings):
    """The run's steps k·T (k = 0 … N−1 for a duration N·T) without a state in the bag:
    {"expected": N, "states": gaps up to the last state, "tail": steps after it} (an unlimited
    run has no tail); None when the bag has no arm_sim configuration to know T from."""
    arm = parameters.get("arm_sim", {})
    if "control_period" not in arm or stepped_ns.size == 0:
        return None
    period_ns = config.control_period_ns(arm)
    last_ns = int(stepped_ns.max())
    duration_ns = round(float(arm.get("duration", 0.0)) * 1e9)
    expected = np.arange(0, max(duration_ns, last_ns + period_ns), period_ns, dtype=np.int64)
    missing = expected[~np.isin(expected, stepped_ns)]
    gaps, tail = missing[missing < last_ns], missing[missing > last_ns]
    if gaps.size:
        warnings.append(f"{gaps.size} of {expected.size} steps have no {interface.JOINT_STATES_TOPIC} "
                        f"in the bag (first at t = {gaps[0] * 1e-9:.4f} s): messages were lost")
    if tail.size:
        warnings.append(f"the bag's states end at t = {last_ns * 1e-9:.4f} s, {tail.size} steps before the "
                        f"run's duration {duration_ns * 1e-9:g} s (stopped early, or its last messages were lost)")
    return {"expected": int(expected.size), "states": int(gaps.size), "tail": int(tail.size)}


def _timing(contents, path, names, states, parameters, warnings):
    """The timing block of a real-time run (None for lockstep runs and bags without commands)."""
    from robust_pid_control.analysis.timing import has_wall_log_times, run_timing

    arm = parameters.get("arm_sim", {})
    commands = _series(contents, interface.JOINT_COMMAND_TOPIC, path, required=False)
    if arm.get("mode") != "realtime" or commands is None:
        return None
    if not has_wall_log_times(states):
        warnings.append("real-time run recorded with sim-time log times: no timing (record without use_sim_time)")
        return None
    return run_timing(states, commands, names, config.control_period_ns(arm), arm.get("effort_limit"))


def _internals(contents, path, warnings):
    """(stamps (M,), {label: (M,)}, labels in the last law's order, law segments) or empties."""
    series = _series(contents, interface.INTERNALS_TOPIC, path, required=False)
    if series is None:
        warnings.append(f"no {interface.INTERNALS_TOPIC}: estimates and the controller cross-check unavailable")
        return np.empty(0, np.int64), {}, [], []
    order = _sorted_unique(series)
    in_order = order.size == series.count
    columns = {label: values if in_order else values[order] for label, values in series.columns("position").items()}
    frame_ids = series.frame_ids()[order]
    switches = np.flatnonzero(frame_ids[1:] != frame_ids[:-1])
    for index in switches.tolist():
        warnings.append(f"law switched from {frame_ids[index]} to {frame_ids[index + 1]} at "
                        f"t = {series.stamp_ns[order][index + 1] * 1e-9:.4f} s")
    last_row = order[-1]
    last_group = next(g for g in series.groups if np.any(g.rows == last_row))
    stamps = series.stamp_ns[order]
    return stamps, columns, list(last_group.names), segments_from_frames(stamps, frame_ids)


def _check_internals(run, parameters=None):
    """Compare e/<joint> of the internals with the recomputed error at matching stamps — unless
    the controller predicted over a command delay: its law saw the state predicted for t + D·T."""
    if run.internals_t_ns.size == 0 or _predicts(parameters or {}):
        return
    position = np.searchsorted(run.t_ns, run.internals_t_ns)
    position = np.clip(position, 0, run.t_ns.size - 1)
    matched = run.t_ns[position] == run.internals_t_ns
    differences = []
    for j, joint in enumerate(run.joint_names):
        values = run.internals.get(f"e/{joint}")
        if values is None:
            continue
        ok = matched & np.isfinite(values)
        if ok.any():
            differences.append(np.abs(values[ok] - run.error[position[ok], j]).max())
    if differences:
        run.internals_difference = float(max(differences))
        if run.internals_difference > INTERNALS_TOLERANCE:
            run.warnings.append(f"the controller's internals disagree with the recomputed tracking error: "
                                f"max |Δe| = {run.internals_difference:.3g} rad > {INTERNALS_TOLERANCE:g}")


# -- summary -----------------------------------------------------------------------------------

def truncated(run, end_ns):
    """``run`` restricted to the samples at t <= ``end_ns`` (the internals stay: the summary reads
    them at or before the last sample kept)."""
    keep = run.t_ns <= end_ns
    t_ns = run.t_ns[keep]
    law = window_label(run.law_segments, int(t_ns[0]), int(t_ns[-1]), run.law)
    return replace(run, law=law, t_ns=t_ns, q=run.q[keep], qd=run.qd[keep], q_d=run.q_d[keep],
                   qd_d=run.qd_d[keep], tau=run.tau[keep], warnings=list(run.warnings))


def final_internals(run):
    """{label: last published value} at or before the last analyzed sample."""
    if run.internals_t_ns.size == 0:
        return {}
    index = int(np.searchsorted(run.internals_t_ns, run.t_ns[-1], side="right")) - 1
    index = max(index, 0)
    return {label: float(run.internals[label][index]) for label in run.labels}


def summarize_run(run, transient_s=DEFAULT_TRANSIENT_S):
    """The ``analyze --json`` object: ``simulate --json``'s shape, plus "bag" (and, when there is
    something to say, "warnings" and "internals_disagreement")."""
    last = final_internals(run)
    estimate_labels = run.estimate_labels()
    estimate = [last[label] for label in estimate_labels] if estimate_labels else None
    estimates = {label: last[label] for label in run.labels if label in ("b_hat", "epsilon")}
    true = run.parameter_true if run.parameter_true is not None else []
    summary = run_summary(run.law, run.joint_names, run.t, run.error, run.velocity_error, run.tau, estimate,
                          true, transient_s, extra={"final_estimates": estimates} if estimates else None)
    if run.parameter_true is None:
        summary["metrics"]["parameter_true"] = None
    summary["bag"] = run.bag
    window = run.law_window
    if len(window) > 1:
        summary["law_segments"] = [{"law": law, "start_s": begin * 1e-9, "end_s": end * 1e-9}
                                   for law, begin, end in window]
    if run.internals_difference is not None and run.internals_difference > INTERNALS_TOLERANCE:
        summary["internals_disagreement"] = {"max_abs_error_difference": run.internals_difference,
                                             "tolerance": INTERNALS_TOLERANCE}
    if run.lost is not None:
        summary["lost"] = dict(run.lost)
    if run.timing is not None:
        summary["timing"] = {key: value for key, value in run.timing.items() if key != "series"}
    series = run.consistency
    if series is not None:
        summary["consistency"] = consistency_summary(series)
    if run.warnings:
        summary["warnings"] = list(run.warnings)
    return summary
