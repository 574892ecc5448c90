"""A URDF step's Pinocchio calls from compiled code (``core.pinocchio_shim``) against the same
calls from Python: each of ABA and the joint-torque regressor, and a step's six (4 ABA + the
regressor's two evaluations: ``bench_urdf.py``'s floor).

The shim is a few lines of C++ around Pinocchio, compiled at first use against the installed
Pinocchio's headers and called from numba kernels as external functions; it calls the library's
explicit template instantiations, the code Pinocchio's Python bindings call, so its numbers are
Pinocchio's to the bit — checked here on random states (and by test_pinocchio_loop.py). The whole
compiled loop's step is ``bench_urdf.py``'s. Run:
``.venv/bin/python bench/compiled_pinocchio.py [--robots ur5 panda] [--calls N]``; exits 1 with
one line when the shim cannot be built (no g++, no headers).
"""

import argparse
import sys
import time

import numpy as np
import pinocchio as pin

from robust_pid_control.core import pinocchio_shim
from robust_pid_control.core.robots import load_arm


def compiled_calls():
    """numba kernels calling the shim's ABA and regressor ``count`` times, and a step's six calls."""
    from numba import njit

    from robust_pid_control.core.kernels.pinocchio_loop import aba, regressor

    @njit
    def step_calls(count, handle, q, v, a, acceleration, y):
        for _ in range(count):
            for _ in range(4):
                aba(handle, q.ctypes.data, v.ctypes.data, a.ctypes.data, acceleration.ctypes.data)
            regressor(handle, q.ctypes.data, v.ctypes.data, a.ctypes.data, y.ctypes.data)
            regressor(handle, q.ctypes.data, v.ctypes.data, a.ctypes.data, y.ctypes.data)

    @njit
    def aba_calls(count, handle, q, v, a, acceleration):
        for _ in range(count):
            aba(handle, q.ctypes.data, v.ctypes.data, a.ctypes.data, acceleration.ctypes.data)

    @njit
    def regressor_calls(count, handle, q, v, a, y):
        for _ in range(count):
            regressor(handle, q.ctypes.data, v.ctypes.data, a.ctypes.data, y.ctypes.data)

    return step_calls, aba_calls, regressor_calls


def call_costs(model, data, handle, kernels, count):
    """Median µs per call (5 rounds) of ABA, the regressor and a step's six calls, from Python
    (``*_py``) and from the numba kernels through the shim (``*_c``)."""
    aba_calls, regressor_calls, step_calls = kernels
    n = model.nv
    q, v, a, acceleration, y = np.full(n, 0.3), np.full(n, -0.2), np.full(n, 1.5), np.empty(n), np.empty((n, 10 * n))

    def step_from_python():
        for _ in range(4):
            pin.aba(model, data, q, v, a)
        pin.computeJointTorqueRegressor(model, data, q, v, a)
        pin.computeJointTorqueRegressor(model, data, q, v, a)

    rounds = {"aba_py": (count, lambda: [pin.aba(model, data, q, v, a) for _ in range(count)]),
              "aba_c": (count, lambda: aba_calls(count, handle, q, v, a, acceleration)),
              "reg_py": (count, lambda: [pin.computeJointTorqueRegressor(model, data, q, v, a) for _ in range(count)]),
              "reg_c": (count, lambda: regressor_calls(count, handle, q, v, a, y)),
              "step_py": (count // 6, lambda: [step_from_python() for _ in range(count // 6)]),
              "step_c": (count // 6, lambda: step_calls(count // 6, handle, q, v, a, acceleration, y))}
    costs = {name: [] for name in rounds}
    for _ in range(5):
        for name, (calls, run) in rounds.items():
            began = time.process_time()
            run()
            costs[name].append((time.process_time() - began) / calls * 1e6)
    return {name: float(np.median(values)) for name, values in costs.items()}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    p.add_argument("--calls", type=int, default=20000, help="calls per timing (default 20000)")
    p.add_argument("--checks", type=int, default=2000, help="random states checked to the bit (default 2000)")
    args = p.parse_args(argv)
    start = time.perf_counter()
    if pinocchio_shim.library() is None:
        print(f"compiled_pinocchio: the shim cannot be built here: {pinocchio_shim.unavailable()}")
        return 1
    print(f"shim ready in {time.perf_counter() - start:.1f} s (built once per machine, then cached)")
    step_calls, aba_calls, regressor_calls = compiled_calls()
    print("µs per call, median of 5 (from Python: pin.aba / pin.computeJointTorqueRegressor; compiled: the shim "
          "from a numba loop); a step = 4 ABA + 2 regressors")
    for robot in args.robots:
        arm = load_arm(robot)
        model, data, n = arm.model, arm.data, arm.n_joints
        if model.nq != model.nv:
            print(f"{robot}: skipped (continuous joints: the shim takes q as Pinocchio's configuration)")
            continue
        handle = pinocchio_shim.handle(arm, model)
        rng = np.random.default_rng(0)
        acceleration, y, mismatches = np.empty(n), np.empty((n, 10 * n)), 0
        for _ in range(args.checks):
            q, v, a = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-50, 50, n)
            aba_calls(1, handle, q, v, a, acceleration)
            regressor_calls(1, handle, q, v, a, y)
            mismatches += not np.array_equal(acceleration, pin.aba(model, data, q, v, a))
            mismatches += not np.array_equal(y, pin.computeJointTorqueRegressor(model, data, q, v, a))
        median = call_costs(model, data, handle, (aba_calls, regressor_calls, step_calls), args.calls)
        print(f"{robot}: bit mismatches {mismatches} of {2 * args.checks}; ABA {median['aba_py']:.2f} → "
              f"{median['aba_c']:.2f}, regressor {median['reg_py']:.2f} → {median['reg_c']:.2f}, step's calls "
              f"{median['step_py']:.1f} → {median['step_c']:.1f} µs ({median['step_c'] / median['step_py']:.2f}× "
              "the floor)")
        if mismatches:
            print(f"compiled_pinocchio: the shim's results differ from Pinocchio's on {robot}")
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
