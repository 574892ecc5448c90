"""B closed loops over many steps in one kernel call per segment of steps: the paper arms'
(``kernels.loop.closed_loop``) and URDF arms' with the Pinocchio shim
(``kernels.pinocchio_loop.closed_loop``), what ``simulate`` and a sweep's batches run (``loop_kernel``
says which, or None: ``core.model_loop`` runs the rest in Python). ``LoopRun`` sets up and returns
what both kinds of loop share.
"""

import numpy as np

from robust_pid_control.core import pinocchio_shim
from robust_pid_control.core.kernels import loop
from robust_pid_control.core.noise import BLOCK
from robust_pid_control.core.urdf_model import UrdfArm


class LoopRun:
    """What ``run_loop`` and ``core.model_loop.run_model_loop`` set up alike for B loops of n
    joints, and return: the state (``final_q``, ``final_qd``, stepped in place), records
    (N, B, ·) of q, q̇, τ, internals (``internals``: a single run's), the references (N, n), the
    sensor noise and effort limits (none: (0, n)), the first divergence per scenario
    (``diverged_step`` (B,), −1 while fine; ``diverged_kind`` ``kernels.loop``'s), and once run
    ``steps_run`` and the law state before the last step (``last``, as ``LawBatch.state_columns``)."""

    def __init__(self, law, q0, qd0, steps, noises, controller_limit, plant_limit, internals):
        size, n = law.size, law.n
        self.final_q, self.final_qd = (np.array(v, dtype=float).reshape(size, n) for v in (q0, qd0))
        self.q, self.qd, self.tau = (np.empty((steps, size, n)) for _ in range(3))
        self.internals = np.empty((steps if internals else 1, size, law.width))
        self.q_d, self.qd_d, self.qdd_d = (np.empty((steps, n)) for _ in range(3))
        self.noises = noises
        self.noisy = np.array([noise is not None for noise in noises], dtype=np.bool_)
        self.sigma = np.array([(0.0, 0.0) if noise is None else (noise.position_sigma, noise.velocity_sigma)
                               for noise in noises], dtype=float).reshape(size, 2)
        no_limit = np.zeros((0, n))
        self.controller_limit, self.plant_limit = (no_limit if limit is None else np.array(limit, dtype=float)
                                                   for limit in (controller_limit, plant_limit))
        self.diverged_step, self.diverged_kind = np.full(size, -1, dtype=np.int64), np.zeros(size, dtype=np.int64)
        self.steps_run, self.last = 0, (law.state_columns() if steps == 0 else None)    # no step: the state as is

    def segment(self, trajectory, period_ns, start, end):
        """Steps ``start`` .. ``end`` − 1: their times (K,) ns, references (K, 3, n) (recorded) and
        sensor noise draws (B, K, 2n) (a (B, 1, 2n) of zeros when no scenario is noisy)."""
        t_ns = np.arange(start, end, dtype=np.int64) * period_ns
        reference = np.ascontiguousarray(np.stack(trajectory.sample_many_ns(t_ns), axis=1))
        self.q_d[start:end], self.qd_d[start:end], self.qdd_d[start:end] = reference.transpose(1, 0, 2)
        width = 2 * self.q.shape[2]
        if not self.noisy.any():
            return t_ns, reference, np.zeros((len(self.noisy), 1, width))
        block = start // BLOCK
        return t_ns, reference, np.stack([np.zeros((end - start, width)) if item is None else
                                          item.block(block)[start - block * BLOCK:end - block * BLOCK]
                                          for item in self.noises])


SEGMENT = BLOCK      # steps per kernel call: one block of sensor noise draws


def loop_kernel(law, plant_kernel, trajectory):
    """The kernel that runs a LawBatch ``law`` with a PlantKernel ``plant_kernel`` over many steps
    and its model arguments (the law's, the true arms', the plant's), or None: the paper arms'
    ``loop.closed_loop`` (their constant rows), or for URDF arms with the Pinocchio shim
    ``pinocchio_loop.closed_loop`` (its handles: an adaptive law with gradient adaptation, arms
    without continuous joints); a trajectory with ``sample_many_ns`` and a disturbance the kernels
    evaluate in either case."""
    if not hasattr(trajectory, "sample_many_ns") or plant_kernel.mixed(trajectory):
        return None
    if law.two_link and law.n == 2 and plant_kernel.compiled:
        return loop.closed_loop, (law.model.constants, law.true_model.constants, plant_kernel.model.constants)
    arms = [law.model.models, law.true_model.models, plant_kernel.model.models]
    if not (law.adaptive and not law.consistent and law.n == plant_kernel.model.n_joints
            and all(type(arm) is UrdfArm and not arm._continuous for group in arms for arm in group)):
        return None
    handles = [[pinocchio_shim.handle(arm, arm.model) for arm in group] for group in arms]
    if any(value is None for group in handles for value in group):
        return None
    # Imported once the shim is loaded: its external functions resolve then.
    from robust_pid_control.core.kernels import pinocchio_loop
    return pinocchio_loop.closed_loop, tuple(np.array(group, dtype=np.int64) for group in handles)


def loop_kernel_runs(law, plant_kernel, trajectory):
    """Whether ``run_loop`` can run a LawBatch ``law`` with a PlantKernel ``plant_kernel``
    (``loop_kernel``)."""
    return loop_kernel(law, plant_kernel, trajectory) is not None


def run_loop(law, plant_kernel, trajectory, q0, qd0, period_ns, steps, noises, controller_limit=None,
                plant_limit=None, state_limit=1e6, dt_first=None, stop=False, internals=False):
    """``steps`` control periods of B closed loops in ``loop_kernel``'s kernel, SEGMENT steps per
    call (``loop_kernel_runs`` must hold). ``noises``: a ``SensorNoise`` or None per scenario;
    limits (B, n) or None; ``dt_first``: the law's first dt (default the period); ``stop``: end at
    the first divergence; ``internals``: record them (else only the last step's)."""
    run = LoopRun(law, q0, qd0, steps, noises, controller_limit, plant_limit, internals)
    size, q, qd, width = law.size, run.final_q, run.final_qd, law.width
    dt = period_ns * 1e-9
    dt_first = dt if dt_first is None else dt_first
    plan = plant_kernel
    kernel, (law_model, true_model, plant_model) = loop_kernel(law, plant_kernel, trajectory)
    u_kind, _, constant, error_gain, velocity_error_gain = plan.stage_arguments(size, law.n,
                                                                                plan.with_errors(trajectory))[:5]
    bounds = [(start, min(start + SEGMENT, steps)) for start in range(0, steps, SEGMENT)]
    if steps > 1:       # the last step alone: the law's state before it is LoopRun.last
        bounds[-1:] = [(bounds[-1][0], steps - 1), (steps - 1, steps)] if bounds[-1][1] - bounds[-1][0] > 1 \
            else bounds[-1:]
    for start, end in (bound for bound in bounds if bound[1] > bound[0]):
        if end == steps:
            run.last = law.state_columns()
        t_ns, reference, noise = run.segment(trajectory, period_ns, start, end)
        stage_reference, table = plan.inputs(trajectory, t_ns)
        rows = slice(start, end) if internals else slice(0, 1)
        scratch = run.internals[rows] if internals else np.empty((end - start, size, width))
        ran = kernel(start, q, qd, law.kind, law.integral, law.with_truth, law_model, true_model, law.gains, law.state,
                     law.truth, dt_first, dt, reference, plant_model, plan.steps, u_kind, constant, error_gain,
                     velocity_error_gain, stage_reference, table, run.noisy, noise, run.sigma, run.controller_limit,
                     run.plant_limit, state_limit, stop, run.q[start:end], run.qd[start:end], run.tau[start:end],
                     scratch, run.diverged_step, run.diverged_kind)
        if not internals and ran:
            run.internals[0] = scratch[ran - 1]
        run.steps_run = start + ran
        if ran < end - start:
            break
    return run
