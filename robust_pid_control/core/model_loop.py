"""The closed loop of B arms whose Ψ and q̈ come from their own model (a URDF arm: Pinocchio
cannot run inside a kernel), over many steps: what ``core.batch.run_loop`` runs in one kernel for
the paper arms, here a Python loop around the same pieces in the same order — the measured state
(``kernels.loop.measure``), the law (``LawBatch.step``), the torque check and effort limits
(``loop.take_torque``), RK4 (``batch.PlantKernel.step``), the state check (``loop.mark_state``).

Against the per-step path (``ControllerStep.command`` and ``ArmPlant.step`` every step) it saves the
objects' bookkeeping and samples the reference of a segment of steps and of their RK4 stages at
once (``sample_many_ns``: the same bits as ``sample_ns``), so that a step costs little more than
its Pinocchio calls; the numbers are the same bits.
"""

import numpy as np

from robust_pid_control.core.batch import SEGMENT, LoopRun
from robust_pid_control.core.kernels import loop
from robust_pid_control.core.noise import BLOCK


def model_loop_runs(law, plant_kernel, trajectory):
    """Whether ``run_model_loop`` can run a LawBatch ``law`` on a PlantKernel's model: a
    trajectory with ``sample_many_ns`` and as many joints on both sides."""
    return hasattr(trajectory, "sample_many_ns") and law.n == plant_kernel.model.n_joints


def run_model_loop(law, plant_kernel, trajectory, q0, qd0, period_ns, steps, noises, controller_limit=None,
                   plant_limit=None, state_limit=1e6, dt_first=None, stop=False, internals=False):
    """``run_loop`` (same arguments and result) for any model: ``plant_kernel.model``'s own
    methods give q̈ at each RK4 stage, the law's model Ψ (``model_loop_runs`` must hold)."""
    size, n = law.size, law.n
    q, qd = np.array(q0, dtype=float).reshape(size, n), np.array(qd0, dtype=float).reshape(size, n)
    dt = period_ns * 1e-9
    dt_first = dt if dt_first is None else dt_first
    record = {name: np.empty((steps, size, n)) for name in ("q", "qd", "tau")}
    record_q, record_qd, record_tau = record["q"], record["qd"], record["tau"]
    record_internals = np.empty((steps if internals else 1, size, law.width))
    references = [np.empty((steps, n)) for _ in range(3)]
    noisy = np.array([noise is not None for noise in noises], dtype=np.bool_)
    sigma = np.array([(0.0, 0.0) if noise is None else (noise.position_sigma, noise.velocity_sigma)
                      for noise in noises], dtype=float).reshape(size, 2)
    no_limit = np.zeros((0, n))
    controller_limit = no_limit if controller_limit is None else np.array(controller_limit, dtype=float)
    plant_limit = no_limit if plant_limit is None else np.array(plant_limit, dtype=float)
    diverged_step, diverged_kind = np.full(size, -1, dtype=np.int64), np.zeros(size, dtype=np.int64)
    tau, measured_q, measured_qd = np.empty((size, n)), np.empty((size, n)), np.empty((size, n))
    noisy_any = bool(noisy.any())
    last, steps_run, halted = (law.state_columns() if steps == 0 else None), 0, False     # as run_loop
    for start in range(0, steps, SEGMENT):
        end = min(start + SEGMENT, steps)
        t_ns = np.arange(start, end, dtype=np.int64) * period_ns
        reference = np.ascontiguousarray(np.stack(trajectory.sample_many_ns(t_ns), axis=1))   # (K, 3, n)
        for i in range(3):
            references[i][start:end] = reference[:, i]
        reference_rows = reference[:, :, None]      # (K, 3, 1, n): each step's q_d, q̇_d, q̈_d as (1, n) rows
        stage_reference, table = plant_kernel.inputs(trajectory, t_ns)      # (K, S, 3, ·) or (1, S, 3, ·) unused
        if noisy_any:
            block = start // BLOCK
            noise = np.stack([np.zeros((end - start, 2 * n)) if item is None else
                              item.block(block)[start - block * BLOCK:end - block * BLOCK] for item in noises])
        for k in range(end - start):
            step = start + k
            if step == steps - 1:       # the law's state before its last update: LoopRun.last
                last = law.state_columns()
            if noisy_any:
                loop.measure(k, q, qd, noisy, noise, sigma, measured_q, measured_qd)
                row = law.step(measured_q, measured_qd, *reference_rows[k], dt_first if step == 0 else dt)
            else:
                row = law.step(q, qd, *reference_rows[k], dt_first if step == 0 else dt)
            if loop.take_torque(step, row, controller_limit, plant_limit, tau, diverged_step, diverged_kind) and stop:
                halted = True
                break
            record_q[step], record_qd[step], record_tau[step] = q, qd, tau
            record_internals[step if internals else 0] = row
            q, qd = plant_kernel.step(step * period_ns, trajectory, q, qd, tau,
                                      (stage_reference[k % len(stage_reference)], table[k % len(table)]))
            steps_run = step + 1
            if loop.mark_state(step, q, qd, state_limit, diverged_step, diverged_kind) and stop:
                halted = True
                break
        if halted:
            break
    return LoopRun(steps_run=steps_run, diverged_step=diverged_step, diverged_kind=diverged_kind, final_q=q,
                   final_qd=qd, last=last, internals=record_internals, q_d=references[0], qd_d=references[1],
                   qdd_d=references[2], **record)
