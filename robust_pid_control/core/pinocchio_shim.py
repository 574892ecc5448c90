"""Pinocchio called from compiled code: a C++ shim around its ABA, joint-torque regressor and
CRBA with a C ABI, so that a URDF arm's whole run is one numba loop (``kernels.pinocchio_loop``)
instead of a Python loop around Pinocchio's Python calls (``core.model_loop``), whose
orchestration costs about twice the Pinocchio calls themselves (docs/results.md, "Pinocchio from
compiled code").

The shim is compiled once per machine at first use (a line on stderr says so), ≈ 30 s, by g++
against the headers of the installed Pinocchio (the ``pin`` wheel's, or ros-jazzy-pinocchio's),
Eigen (``cmeel-eigen``, or libeigen3-dev) and Boost.Serialization (the wheel's ``cmeel-boost``,
or libboost-serialization-dev), and cached beside numba's kernels
(``$XDG_CACHE_HOME/robust_pid_control/pinocchio_shim/<digest>``). It calls the library's explicit
template instantiations — the code Pinocchio's Python bindings call — so its numbers are
Pinocchio's to the bit (``test_pinocchio_loop.py`` checks them against the Python calls, and the
compiled loop against ``core.model_loop``). The model reaches it exactly, through Pinocchio's
binary serialization. Where the shim cannot be built (no compiler, no headers: ``unavailable()``
says why) the Python loop gives the same numbers, slower; ``ROBUST_PID_PINOCCHIO_SHIM=0`` turns
the shim off.
"""

import ctypes
import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import weakref
from pathlib import Path

SOURCE = r"""
// Pinocchio 4's module headers, or Pinocchio 3's (ros-jazzy-pinocchio) per-class ones.
#if __has_include(<pinocchio/multibody/model.hpp>)
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/multibody/data.hpp>
#else
#include <pinocchio/multibody.hpp>
#endif
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#if __has_include(<pinocchio/serialization/model.hpp>)
#include <pinocchio/serialization/model.hpp>
#else
#include <pinocchio/serialization.hpp>
#endif
#include <cstring>
#include <exception>
using Vector = Eigen::VectorXd;
using ConstRef = Eigen::Ref<const Vector>;
struct Arm {
  pinocchio::Model model; pinocchio::Data data; Vector q, v, a;
  explicit Arm(const pinocchio::Model& m) : model(m), data(m), q(m.nq), v(m.nv), a(m.nv) {}
};
extern "C" {
void* rpc_shim_load(const char* path) {
  try {
    pinocchio::Model model; model.loadFromBinary(path); return new Arm(model);
  } catch (const std::exception&) { return nullptr; }
}
void rpc_shim_free(void* arm) { delete static_cast<Arm*>(arm); }
int rpc_shim_nv(void* arm) { return static_cast<Arm*>(arm)->model.nv; }
// q̈ = ABA(q, q̇, τ) into out (nv): the instantiation for Eigen::Ref arguments, as the bindings call it.
void rpc_shim_aba(void* handle, const double* q, const double* v, const double* tau, double* out) {
  Arm& arm = *static_cast<Arm*>(handle);
  Eigen::Map<const Vector> qm(q, arm.model.nq), vm(v, arm.model.nv), tm(tau, arm.model.nv);
  const Vector& a = pinocchio::aba(arm.model, arm.data, ConstRef(qm), ConstRef(vm), ConstRef(tm));
  std::memcpy(out, a.data(), sizeof(double) * arm.model.nv);
}
// Y(q, v, a) (nv, 10 nv) row-major into out: the instantiation for VectorXd arguments.
void rpc_shim_regressor(void* handle, const double* q, const double* v, const double* a, double* out) {
  Arm& arm = *static_cast<Arm*>(handle);
  arm.q = Eigen::Map<const Vector>(q, arm.model.nq);
  arm.v = Eigen::Map<const Vector>(v, arm.model.nv);
  arm.a = Eigen::Map<const Vector>(a, arm.model.nv);
  const auto& y = pinocchio::computeJointTorqueRegressor(arm.model, arm.data, arm.q, arm.v, arm.a);
  Eigen::Map<Eigen::Matrix<double, -1, -1, Eigen::RowMajor>>(out, y.rows(), y.cols()) = y;
}
// M(q) by CRBA (nv, nv) row-major into out, the lower triangle mirrored from the upper one.
void rpc_shim_crba(void* handle, const double* q, double* out) {
  Arm& arm = *static_cast<Arm*>(handle);
  Eigen::Map<const Vector> qm(q, arm.model.nq);
  const auto& m = pinocchio::crba(arm.model, arm.data, ConstRef(qm));
  const int n = arm.model.nv;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) out[i * n + j] = j >= i ? m(i, j) : m(j, i);
}
}
"""
# Pinocchio's CMake targets give these to every user (lib/cmake/pinocchio): its joint variant
# does not compile without them.
DEFINES = ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12")
SYMBOLS = ("rpc_shim_aba", "rpc_shim_regressor", "rpc_shim_crba")

_state = {}     # "library": the loaded ctypes.CDLL or None, "reason": why it is None


def _pinocchio_prefix():
    """(the install prefix of the imported Pinocchio, its version)."""
    import pinocchio
    prefix = Path(pinocchio.__file__).resolve().parents[4]      # <prefix>/lib/pythonX.Y/site-packages/pinocchio
    return prefix, pinocchio.__version__


def _eigen(prefix):
    python = f"python{sys.version_info.major}.{sys.version_info.minor}"
    for directory in (prefix / "include" / "eigen3",
                      Path(sys.prefix) / "lib" / python / "site-packages" / "cmeel.prefix" / "include" / "eigen3",
                      Path("/usr/include/eigen3")):
        if (directory / "Eigen").is_dir():
            return directory
    return None


def _cache_directory(digest):
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "robust_pid_control" / "pinocchio_shim" / digest


def _build(compiler, prefix, eigen, library):
    """Compile the shim into ``library`` (atomically: written beside it, then renamed); the
    compiler's first error line when it fails."""
    with tempfile.TemporaryDirectory(dir=library.parent) as scratch:
        source, output = Path(scratch) / "shim.cpp", Path(scratch) / library.name
        source.write_text(SOURCE)
        command = [compiler, "-O2", "-std=c++17", "-shared", "-fPIC", *(f"-D{d}" for d in DEFINES), str(source),
                   "-o", str(output), f"-I{prefix / 'include'}", f"-I{eigen}", f"-L{prefix / 'lib'}",
                   "-lpinocchio_default", "-lboost_serialization", f"-Wl,-rpath,{prefix / 'lib'}"]
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode:
            lines = [line for line in result.stderr.splitlines() if "error" in line] or result.stderr.splitlines()
            return f"g++ failed: {(lines or ['no output'])[0][:300]}"
        os.replace(output, library)
    return None


def library():
    """The shim, built (once per machine, under a lock) and loaded; None when it cannot be
    (``unavailable()`` says why). A build that failed is not tried again until its cache
    directory is removed."""
    if not _state:
        try:
            _state["library"], _state["reason"] = _find(), None
        except _Unavailable as reason:
            _state["library"], _state["reason"] = None, str(reason)
    return _state["library"]


class _Unavailable(Exception):
    """Why the shim cannot run here."""


def _find():
    if os.environ.get("ROBUST_PID_PINOCCHIO_SHIM", "1") == "0":
        raise _Unavailable("turned off by ROBUST_PID_PINOCCHIO_SHIM=0")
    compiler = shutil.which(os.environ.get("CXX", "g++")) or shutil.which("c++")
    if compiler is None:
        raise _Unavailable("no C++ compiler (g++) on PATH")
    try:
        prefix, version = _pinocchio_prefix()
    except ImportError as error:
        raise _Unavailable(f"Pinocchio cannot be imported ({error})") from None
    eigen = _eigen(prefix)
    if not (prefix / "include" / "pinocchio").is_dir():
        raise _Unavailable(f"no Pinocchio headers under {prefix / 'include'}")
    if eigen is None:
        raise _Unavailable("no Eigen headers (pip install cmeel-eigen, or apt install libeigen3-dev)")
    digest = hashlib.sha256("\0".join((SOURCE, version, str(prefix), compiler)).encode()).hexdigest()[:16]
    directory = _cache_directory(digest)
    path, failed = directory / "librobust_pid_pinocchio_shim.so", directory / "build-failed.txt"
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with open(directory / "build.lock", "w") as lock:        # one process builds, the others wait
            fcntl.flock(lock, fcntl.LOCK_EX)
            if failed.exists():
                raise _Unavailable(f"{failed.read_text().strip()} (an earlier build; remove {directory} to retry)")
            if not path.exists():
                print(f"robust_pid_control: building the Pinocchio shim once (about 30 s) into {directory}",
                      file=sys.stderr, flush=True)
                reason = _build(compiler, prefix, eigen, path)
                if reason is not None:
                    failed.write_text(reason + "\n")
                    print(f"robust_pid_control: the Pinocchio shim did not build ({reason}); URDF runs use the "
                          "Python loop (the same numbers, slower)", file=sys.stderr, flush=True)
                    raise _Unavailable(reason)
    except OSError as error:
        raise _Unavailable(f"the shim's cache {directory}: {error.strerror or error}") from None
    try:
        return _load(path)
    except OSError as error:
        raise _Unavailable(f"{path} does not load ({error}); remove {directory} to rebuild it") from None


def _load(path):
    import llvmlite.binding as llvm
    shim = ctypes.CDLL(str(path))
    shim.rpc_shim_load.restype, shim.rpc_shim_load.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
    shim.rpc_shim_free.argtypes = [ctypes.c_void_p]
    shim.rpc_shim_nv.restype, shim.rpc_shim_nv.argtypes = ctypes.c_int, [ctypes.c_void_p]
    llvm.load_library_permanently(str(path))        # the kernels' external functions resolve by name
    return shim


def unavailable():
    """Why the shim cannot run here (None when it can)."""
    library()
    return _state["reason"]


def handle(model, data_model):
    """The shim's copy of the Pinocchio model ``data_model`` (with its own Data), as an int for
    the kernels, kept with ``model`` (freed with it); None without the shim."""
    shim = library()
    if shim is None:
        return None
    cached = getattr(model, "_shim_handle", None)
    if cached is not None:
        return cached
    with tempfile.TemporaryDirectory() as scratch:
        path = Path(scratch) / "model.bin"
        data_model.saveToBinary(str(path))
        pointer = shim.rpc_shim_load(str(path).encode())
    if not pointer or shim.rpc_shim_nv(pointer) != data_model.nv:
        raise RuntimeError(f"the Pinocchio shim could not load the model of {model!r}")
    model._shim_handle = pointer
    weakref.finalize(model, shim.rpc_shim_free, pointer)
    return pointer


def main():
    """``python -m robust_pid_control.core.pinocchio_shim``: build (or find) the shim; exit 1 with
    the reason when it cannot be built."""
    shim = library()
    if shim is None:
        print(f"pinocchio_shim: unavailable: {unavailable()}; URDF runs use the Python loop (the same numbers)")
        return 1
    print(f"pinocchio_shim: {shim._name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
