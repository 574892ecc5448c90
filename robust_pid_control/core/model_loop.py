"""The closed loop of B arms whose Ψ and q̈ come from their own model's Python methods, over many
steps: what ``core.whole_run.run_loop`` runs in one kernel (the paper arms', and URDF arms' with the
Pinocchio shim: ``whole_run.loop_kernel``), here a Python loop around the same pieces in the same order
— the measured state (``kernels.loop.measure``), the law (``LawBatch.step``), the torque check and
effort limits (``loop.take_torque``), RK4 (``plant_batch.PlantKernel.step``), the state check
(``loop.mark_state``). It runs what the kernels do not: the classic laws and the consistent
adaptations on URDF arms, base parameters, a user's ``ManipulatorModel``, a batch mixing
disturbance kinds, and every URDF run where the shim cannot be built.

Against the per-step path (``ControllerStep.command`` and ``ArmPlant.step`` every step) it saves the
objects' bookkeeping and samples the reference of a segment of steps and of their RK4 stages at
once (``sample_many_ns``: the same bits as ``sample_ns``); the numbers are the same bits.
"""

import numpy as np

from robust_pid_control.core.kernels import loop
from robust_pid_control.core.whole_run import SEGMENT, LoopRun


def model_loop_runs(law, plant_kernel, trajectory):
    """Whether ``run_model_loop`` can run a LawBatch ``law`` on a PlantKernel's model: a
    trajectory with ``sample_many_ns`` and as many joints on both sides."""
    return hasattr(trajectory, "sample_many_ns") and law.n == plant_kernel.model.n_joints


def run_model_loop(law, plant_kernel, trajectory, q0, qd0, period_ns, steps, noises, controller_limit=None,
                   plant_limit=None, state_limit=1e6, dt_first=None, stop=False, internals=False):
    """``run_loop`` (same arguments and result) for any model: ``plant_kernel.model``'s own
    methods give q̈ at each RK4 stage, the law's model Ψ (``model_loop_runs`` must hold)."""
    run = LoopRun(law, q0, qd0, steps, noises, controller_limit, plant_limit, internals)
    size, n, q, qd = law.size, law.n, run.final_q, run.final_qd
    dt = period_ns * 1e-9
    dt_first = dt if dt_first is None else dt_first
    noisy, sigma, controller_limit, plant_limit = run.noisy, run.sigma, run.controller_limit, run.plant_limit
    diverged_step, diverged_kind = run.diverged_step, run.diverged_kind
    tau, measured_q, measured_qd = np.empty((size, n)), np.empty((size, n)), np.empty((size, n))
    noisy_any = bool(noisy.any())
    for start in range(0, steps, SEGMENT):
        end = min(start + SEGMENT, steps)
        t_ns, reference, noise = run.segment(trajectory, period_ns, start, end)
        reference_rows = reference[:, :, None]      # (K, 3, 1, n): each step's q_d, q̇_d, q̈_d as (1, n) rows
        stage_reference, table = plant_kernel.inputs(trajectory, t_ns)      # (K, S, 3, ·) or (1, S, 3, ·) unused
        for k in range(end - start):
            step = start + k
            if step == steps - 1:       # the law's state before its last update: LoopRun.last
                run.last = law.state_columns()
            if noisy_any:
                loop.measure(k, q, qd, noisy, noise, sigma, measured_q, measured_qd)
                row = law.step(measured_q, measured_qd, *reference_rows[k], dt_first if step == 0 else dt)
            else:
                row = law.step(q, qd, *reference_rows[k], dt_first if step == 0 else dt)
            if loop.take_torque(step, row, controller_limit, plant_limit, tau, diverged_step, diverged_kind) and stop:
                return run
            run.q[step], run.qd[step], run.tau[step] = q, qd, tau
            run.internals[step if internals else 0] = row
            q, qd = plant_kernel.step(step * period_ns, trajectory, q, qd, tau,
                                      (stage_reference[k % len(stage_reference)], table[k % len(table)]))
            run.final_q, run.final_qd, run.steps_run = q, qd, step + 1
            if loop.mark_state(step, q, qd, state_limit, diverged_step, diverged_kind) and stop:
                return run
    return run
