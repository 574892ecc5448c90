"""Timing of a real-time run, from its bag alone.

Exact, from the message contents: the **command age at use**. The effort of state k+1 is the
torque applied over [t_k, t_{k+1}]; it equals (after the effort limit) the answer to state k
when that answer was in time (age 0: the step is the lockstep step), the answer to state k−a
when arm_sim held an older one (age a: a **late step**), or none of them (zero torque after
``command_timeout``: late as well).

Indicative, from receive times: ``experiment --mode realtime`` records with wall-clock log times
(the recorder without ``use_sim_time``), so for state k and the answer stamped t_k the bag gives
state→command latency (receive time of the answer − of the state), answers received after state
k+1, and period jitter (|interval between states k and k+1 − T|). These include the recorder's own
delays: a recorder that is not scheduled in time receives in batches (latencies near 0 and far
above T). arm_sim's ``timing:`` log line measures latency and jitter at the source.
"""

import numpy as np

MAX_AGE = 16                 # older commands are counted together with "none"


def _first_receptions(series):
    """(stamps, rows) of the first received message of every stamp, in stamp order."""
    order = np.argsort(series.log_time_ns, kind="stable")
    stamps, first = np.unique(series.stamp_ns[order], return_index=True)
    return stamps, order[first]


def _percentiles_us(values_ns):
    if values_ns.size == 0:
        return {"p50": None, "p99": None, "max": None}
    p50, p99 = np.percentile(values_ns * 1e-3, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "max": float(values_ns.max() * 1e-3)}


def has_wall_log_times(states):
    """False when the log times are sim times (a ``use_sim_time`` recorder: log time = stamp)."""
    return bool(states.count) and not np.array_equal(states.log_time_ns, states.stamp_ns)


def run_timing(states, commands, names, period_ns, effort_limit=None):
    """The ``timing`` block: {states, steps, late_steps, late_fraction, command_age, receive_times:
    {answers_after_next_state, latency_us, period_jitter_us}} plus per-state and per-step arrays
    for the figure under ``"series"``."""
    state_stamps, state_rows = _first_receptions(states)
    command_stamps, command_rows = _first_receptions(commands)
    state_wall, command_wall = states.log_time_ns[state_rows], commands.log_time_ns[command_rows]
    position = np.clip(np.searchsorted(command_stamps, state_stamps), 0, max(command_stamps.size - 1, 0))
    answered = command_stamps.size > 0
    matched = (command_stamps[position] == state_stamps) if answered else np.zeros(state_stamps.size, bool)
    latency = np.where(matched, command_wall[position] - state_wall, np.nan) if answered else \
        np.full(state_stamps.size, np.nan)
    # Steps k -> k+1 between consecutive states (the last state was never stepped from).
    step = np.flatnonzero(np.diff(state_stamps) == period_ns)
    late = ~matched[step] | (latency[step] > (state_wall[step + 1] - state_wall[step]))
    jitter = np.abs(np.diff(state_wall)[step] - period_ns)
    applied = states.field("effort", names)[state_rows][step + 1]       # over [t_k, t_k+1]
    ages = _command_ages(applied, commands.field("effort", names)[command_rows], command_stamps,
                         state_stamps[step], period_ns, effort_limit)
    counts = {str(age): int((ages == age).sum()) for age in range(MAX_AGE) if (ages == age).any()}
    counts["none"] = int((ages < 0).sum())
    valid = latency[np.isfinite(latency)]
    late_steps = int((ages != 0).sum())
    return {
        "states": int(state_stamps.size),
        "steps": int(step.size),
        "late_steps": late_steps,
        "late_fraction": late_steps / step.size if step.size else None,
        "command_age": counts,
        "receive_times": {
            "source": "recorder receive times (wall clock; include the recorder's own delays)",
            "answers_after_next_state": int(late.sum()),
            "latency_us": _percentiles_us(valid),
            "period_jitter_us": _percentiles_us(jitter.astype(float)),
        },
        "series": {"t_s": state_stamps * 1e-9, "latency_us": latency * 1e-3,
                   "step_t_s": state_stamps[step] * 1e-9, "command_age": ages},
    }


def _command_ages(applied, effort, command_stamps, step_stamps, period_ns, effort_limit):
    """(steps,) age in periods of the command whose effort was ``applied`` over the step from
    each of ``step_stamps``; −1 when none of the last ``MAX_AGE`` answers matches."""
    ages = np.full(step_stamps.size, -1)
    if command_stamps.size == 0 or step_stamps.size == 0:
        return ages
    if effort_limit is not None:
        limit = np.asarray(effort_limit, dtype=float)
        effort = np.minimum(np.maximum(effort, -limit), limit)
    for age in range(MAX_AGE):
        wanted = step_stamps - age * period_ns
        position = np.clip(np.searchsorted(command_stamps, wanted), 0, command_stamps.size - 1)
        hit = (ages < 0) & (command_stamps[position] == wanted) & np.all(effort[position] == applied, axis=1)
        ages[hit] = age
    return ages
