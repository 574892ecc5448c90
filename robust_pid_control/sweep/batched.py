"""The batched engine of a sweep: the scenarios of a chunk that share what one batch must share
(law, control period, duration, RK4 sub-steps, reference, disturbance model) run as one
``core.simulation.simulate_batch``; each scenario keeps its own plant, nominal model, gains,
disturbance size, effort limit, initial state and sensor noise.

Every scenario is built by ``build_loop`` from the same node parameters as a single run, and the
batched arithmetic follows the scalar path's operation order, so its row is the single run's
(test_batch.py: bit-identical for every law on the paper's arm).
"""

import json

from robust_pid_control.core.base_parameters import estimate_coordinates
from robust_pid_control.core.config import trajectory_from
from robust_pid_control.core.offline import build_loop, summary_of
from robust_pid_control.core.simulation import DivergenceError, batch_bytes, simulate_batch
from robust_pid_control.sweep.robots import robot_from
from robust_pid_control.sweep.rows import envelope_breach, make_row, run_single
from robust_pid_control.sweep.scenarios import scenario_parameters, settings

# Every group that has a batched form runs batched, however small: with the kernels a batch of one
# costs less than simulate's run of it (CPU per scenario, batched / single, paper arm: B = 1: 0.65,
# 2: 0.42, 8: 0.22, 64: 0.15; bench/bench_sweep.py --crossover --duration 0.5, 2026-12-21), and
# both give the same rows to the bit (test_sweep.py).
# What one batch may record (its scenarios' q, q̇, τ at every step): a bound per worker process.
MEMORY_BYTES = 256 * 2**20


def _built(spec, item, trajectories):
    """(batch key, (item, parameters, plant, controller, arm)); equal references built once."""
    parameters = scenario_parameters(spec, item)
    reference = json.dumps(parameters["trajectory"], sort_keys=True)
    if reference not in trajectories:
        trajectories[reference] = trajectory_from(parameters["trajectory"])
    plant, controller, arm = build_loop(parameters, warn=False, trajectory=trajectories[reference])
    key = (item.law, arm.period_ns, arm.duration_ns or controller.trajectory.duration_ns, arm.substeps,
           reference, type(arm.disturbance).__name__,
           bool(plant.command_delay_periods or getattr(controller, "delay_periods", 0) or plant.engine is not None))
    return key, (item, parameters, plant, controller, arm)


def run_batched(spec, items, auto=False):
    """{scenario id: row} of ``items`` (scenarios of a robot with a batched model), batch by batch.

    A group of scenarios with command delay (ros2_control's command_type) or a MuJoCo plant has no
    batched form: refused, or with ``auto`` run one by one by simulate's code."""
    if not robot_from(spec["robot"]).batched:
        raise ValueError(f"robot {spec['robot']} has no batched model; use --engine single")
    groups, trajectories = {}, {}
    for item in items:
        key, built = _built(spec, item, trajectories)
        groups.setdefault(key, []).append(built)
    rows = {}
    for (_, period_ns, duration_ns, *_, unbatchable), members in groups.items():
        if unbatchable and not auto:
            raise ValueError("command_type float64_multi_array (one period of command delay) and plant.engine mujoco "
                             "have no batched form; use --engine single")
        if unbatchable:
            rows.update((member[0].scenario_id, run_single(spec, member[0])) for member in members)
            continue
        steps = int(duration_ns // period_ns)
        size = max(1, MEMORY_BYTES // batch_bytes(steps, len(members[0][4].joint_names)))
        for start in range(0, len(members), size):
            rows.update(_run_group(spec, members[start:start + size], period_ns, steps))
    return rows


def _run_group(spec, members, period_ns, steps):
    items, _, plants, controllers, arms = zip(*members, strict=True)
    laws = [controller.law for controller in controllers]
    run = simulate_batch(laws, plants, controllers[0].trajectory, [arm.initial_position for arm in arms],
                         [arm.initial_velocity for arm in arms], period_ns, steps)
    labels = laws[0].labels
    t = run.t_ns * 1e-9
    rows = {}
    for i, (item, law, arm) in enumerate(zip(items, laws, arms, strict=True)):
        if run.diverged_at_s[i] == run.diverged_at_s[i]:      # not NaN
            failure = DivergenceError("diverged", float(run.diverged_at_s[i]))
            rows[item.scenario_id] = make_row(spec, item, failure=failure)
            continue
        last = run.last
        p_hat = None if last["parameter_estimate"] is None else last["parameter_estimate"][i]
        estimates = {} if last["bound_estimate"] is None else {
            "b_hat": float(last["bound_estimate"][i]), "epsilon": float(last["epsilon"][i])}
        estimates = {label: estimates[label] for label in labels if label in estimates}
        q, qd, tau = (getattr(run, name)[:, i] for name in ("q", "qd", "tau"))
        q_d, qd_d = run.q_d, run.qd_d
        summary = summary_of(law.name, arm.joint_names, t, q - q_d, qd - qd_d, tau, p_hat, estimates,
                             estimate_coordinates(law.model, arm.model), settings(spec, item.factors)["transient_s"])
        breach = envelope_breach(arm.envelope, period_ns, q, qd, q_d, tau)
        rows[item.scenario_id] = make_row(spec, item, summary, breach)
    return rows
