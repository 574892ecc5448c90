"""What a URDF step would cost with Pinocchio called from compiled code instead of from Python.

The design measured here (issue 21's "UR5 ≤ 2× its Pinocchio floor", out of reach for a step
orchestrated from Python: ``bench_urdf.py``'s bare Python step is 1.9–2.4× the floor): a C shim of
a few lines around Pinocchio's ABA and joint-torque regressor, compiled with g++ against the
headers of the installed Pinocchio (the ``pin`` wheel's, or ros-jazzy-pinocchio's) and Eigen
(``cmeel-eigen``, or libeigen3-dev), loaded into the process with llvmlite and called from a numba
kernel as an external function (so the kernel still caches on disk). The shim calls the
library's explicit template instantiations — the code Pinocchio's Python bindings call — so its
results should be Pinocchio's to the bit; this bench checks that on random states, then times
each call from a numba loop against the same call from Python, and prints a step's Pinocchio
calls (4 ABA + the regressor's two evaluations) both ways against ``bench_urdf.py``'s floor.

It builds the shim in a temporary directory (≈ 30 s of g++: Pinocchio's serialization headers,
which hand the Python-built model to the shim exactly). It is a measurement, not the package's
code path. Run: ``.venv/bin/python bench/compiled_pinocchio.py [--robots ur5 panda] [--calls N]``.
Exits 1 with one line when g++ or the headers are missing.
"""

import argparse
import ctypes
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from robust_pid_control.core.robots import load_arm

SHIM = r"""
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/serialization.hpp>
#include <cstring>
using Vector = Eigen::VectorXd;
using ConstRef = Eigen::Ref<const Vector>;
struct Arm {
  pinocchio::Model model; pinocchio::Data data; Vector q, v, a;
  explicit Arm(const pinocchio::Model& m) : model(m), data(m), q(m.nq), v(m.nv), a(m.nv) {}
};
extern "C" {
void* shim_load(const char* path) { pinocchio::Model model; model.loadFromBinary(path); return new Arm(model); }
void shim_free(void* arm) { delete static_cast<Arm*>(arm); }
// q̈ = ABA(q, q̇, τ) into out (nv): the instantiation for Eigen::Ref arguments, as the bindings call it.
void shim_aba(void* handle, const double* q, const double* v, const double* tau, double* out) {
  Arm& arm = *static_cast<Arm*>(handle);
  Eigen::Map<const Vector> qm(q, arm.model.nq), vm(v, arm.model.nv), tm(tau, arm.model.nv);
  const Vector& a = pinocchio::aba(arm.model, arm.data, ConstRef(qm), ConstRef(vm), ConstRef(tm));
  std::memcpy(out, a.data(), sizeof(double) * arm.model.nv);
}
// Y(q, v, a) (nv, 10 nv) row-major into out: the instantiation for VectorXd arguments.
void shim_regressor(void* handle, const double* q, const double* v, const double* a, double* out) {
  Arm& arm = *static_cast<Arm*>(handle);
  arm.q = Eigen::Map<const Vector>(q, arm.model.nq);
  arm.v = Eigen::Map<const Vector>(v, arm.model.nv);
  arm.a = Eigen::Map<const Vector>(a, arm.model.nv);
  const auto& y = pinocchio::computeJointTorqueRegressor(arm.model, arm.data, arm.q, arm.v, arm.a);
  Eigen::Map<Eigen::Matrix<double, -1, -1, Eigen::RowMajor>>(out, y.rows(), y.cols()) = y;
}
}
"""
# Pinocchio's CMake targets pass these to every user (lib/cmake/pinocchio): without them its joint
# variant does not compile.
DEFINES = ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12")


def prefixes():
    """(Pinocchio's install prefix, Eigen's include directory) or a reason why not."""
    prefix = Path(pin.__file__).resolve().parents[4]        # <prefix>/lib/pythonX.Y/site-packages/pinocchio
    if not (prefix / "include" / "pinocchio").is_dir():
        return None, f"no Pinocchio headers under {prefix}/include"
    for eigen in (prefix / "include" / "eigen3", Path(sys.prefix) / "lib" / f"python{sys.version_info.major}."
                  f"{sys.version_info.minor}" / "site-packages" / "cmeel.prefix" / "include" / "eigen3",
                  Path("/usr/include/eigen3")):
        if (eigen / "Eigen").is_dir():
            return prefix, eigen
    return None, "no Eigen headers (pip install cmeel-eigen, or apt install libeigen3-dev)"


def build(directory):
    """The shim's path, built by g++ in ``directory``; (None, reason) when it cannot be."""
    compiler = shutil.which("g++") or shutil.which("c++")
    prefix, eigen = prefixes()
    if compiler is None or prefix is None:
        return None, "no C++ compiler on PATH" if compiler is None else eigen
    source, library = directory / "shim.cpp", directory / "libshim.so"
    source.write_text(SHIM)
    command = [compiler, "-O2", "-std=c++17", "-shared", "-fPIC", *(f"-D{d}" for d in DEFINES), str(source), "-o",
               str(library), f"-I{prefix / 'include'}", f"-I{eigen}", f"-L{prefix / 'lib'}", "-lpinocchio_default",
               "-lboost_serialization", f"-Wl,-rpath,{prefix / 'lib'}"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode:
        errors = [line for line in result.stderr.splitlines() if "error" in line]
        return None, f"g++ failed: {(errors or result.stderr.splitlines() or ['?'])[0][:300]}"
    return library, None


def compiled_calls(library):
    """numba kernels calling the shim N times (the library loaded into the process: cacheable)."""
    import llvmlite.binding as llvm
    from numba import njit, types

    llvm.load_library_permanently(str(library))
    signature = types.void(types.voidptr, types.voidptr, types.voidptr, types.voidptr, types.voidptr)
    aba, regressor = types.ExternalFunction("shim_aba", signature), types.ExternalFunction("shim_regressor", signature)

    @njit
    def step_calls(count, handle, q, v, a, acceleration, y):
        """A step's Pinocchio calls, ``count`` times: 4 ABA and 2 regressors."""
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
    with tempfile.TemporaryDirectory() as scratch:
        directory = Path(scratch)
        start = time.perf_counter()
        library, reason = build(directory)
        if library is None:
            print(f"compiled_pinocchio: cannot build the shim: {reason}")
            return 1
        print(f"shim built by g++ in {time.perf_counter() - start:.1f} s")
        shim = ctypes.CDLL(str(library))
        shim.shim_load.restype, shim.shim_load.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
        shim.shim_free.argtypes = [ctypes.c_void_p]
        step_calls, aba_calls, regressor_calls = compiled_calls(library)
        print("µs per call, median of 5 (from Python: pin.aba / pin.computeJointTorqueRegressor; compiled: the shim "
              "from a numba loop); a step = 4 ABA + 2 regressors")
        for robot in args.robots:
            arm = load_arm(robot)
            model, data, n = arm.model, arm.data, arm.n_joints
            if model.nq != model.nv:
                print(f"{robot}: skipped (continuous joints: the shim takes q as Pinocchio's configuration)")
                continue
            path = directory / f"{robot}.bin"
            model.saveToBinary(str(path))
            handle = shim.shim_load(str(path).encode())
            rng = np.random.default_rng(0)
            acceleration, y, mismatches = np.empty(n), np.empty((n, 10 * n)), 0
            for _ in range(args.checks):
                q, v, a = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-50, 50, n)
                aba_calls(1, handle, q, v, a, acceleration)
                regressor_calls(1, handle, q, v, a, y)
                mismatches += not np.array_equal(acceleration, pin.aba(model, data, q, v, a))
                mismatches += not np.array_equal(y, pin.computeJointTorqueRegressor(model, data, q, v, a))
            median = call_costs(model, data, handle, (aba_calls, regressor_calls, step_calls), args.calls)
            shim.shim_free(handle)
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
