"""The paper's equations as compiled kernels, each written once, over a leading batch axis.

A kernel loops over B scenarios (B = 1: a node's or ``simulate``'s single run; B = thousands: a
sweep's batch) on plain float arrays: state and gains packed per scenario (``law_terms``'s
layouts). ``law_terms`` holds the laws' equations (3), (7)/(31), (9), (32), (10), (33), (34),
(12)/(35); ``rk4`` the RK4 stages of eq. (1) for any model; ``two_link`` the paper arm
(40)–(44) and its RK4 period in one call; ``loop`` the closed loop of B paper arms over many
steps (what ``simulate`` and a sweep's batches run); ``consistency`` the per-link pseudo-inertia
work of the consistent adaptations (issue 24); ``run_metrics`` the measures of a run
(``core.metrics``); ``envelope_scan`` a whole run's first state outside arm_sim's safety
envelope (``SafetyEnvelope.first_breach``).

Compiled by numba (``@njit(cache=True)``). The machine code is cached on disk under
``NUMBA_CACHE_DIR``, which defaults here to ``$XDG_CACHE_HOME/robust_pid_control/numba/<digest>``
(``~/.cache/robust_pid_control/numba/…``) so that a read-only install tree (a colcon install, a
system package) still caches; set ``NUMBA_CACHE_DIR`` to put it elsewhere. ``<digest>`` is that of
these kernels' sources (``sources_digest``): numba invalidates a cached kernel when its own file
changes, not when a kernel it calls from another file does (the loop kernel inlines the laws), so
an edited law would otherwise run its old machine code inside the loop. ``NUMBA_DISABLE_JIT=1``
runs the same source as plain Python (debugging, coverage, mutation tools; slow).
``warm_up()`` compiles (or loads from the cache) every kernel: the nodes call it at start-up, so
that no control step pays for compilation.
"""

import hashlib
import os
import sys
from pathlib import Path


def sources_digest(directory=Path(__file__).parent):
    """A digest of the kernel modules' sources in ``directory`` (names and bytes)."""
    digest = hashlib.sha256()
    for path in sorted(directory.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def default_cache_dir():
    """Where compiled kernels are cached when ``NUMBA_CACHE_DIR`` is not set: one directory per
    version of the kernels' sources."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "robust_pid_control" / "numba" / sources_digest())


if not os.environ.get("NUMBA_CACHE_DIR"):
    os.environ["NUMBA_CACHE_DIR"] = default_cache_dir()
    if "numba" in sys.modules:        # imported before us: make it read the variable again
        from numba.core import config as _numba_config
        _numba_config.reload_config()

import numba  # noqa: E402  (after NUMBA_CACHE_DIR is set)

# error_model "numpy": x / 0.0 is ±inf or NaN, as in numpy arrays (a diverged state must reach the
# divergence checks, not raise inside a kernel).
njit = numba.njit(cache=True, error_model="numpy")
# Helpers that take arrays are inlined into their kernels: a call passes each array with a
# reference count taken and given back (two atomic calls per array) that costs more than the helper.
njit_inline = numba.njit(cache=True, error_model="numpy", inline="always")


def jit_disabled():
    """True when ``NUMBA_DISABLE_JIT`` makes the kernels plain Python."""
    return bool(numba.config.DISABLE_JIT)


_warm = False


def warm_up():
    """Compile (or load from the cache) every kernel the laws and the plant call, with the
    argument types they are called with; once per process (a law and a plant call it when they
    are built: a node's start-up, never its first control step). Seconds the first time on a
    machine, a few hundred ms from the cache. Without JIT there is nothing to compile (and the
    warm-up's dummy arguments would only print numpy's warnings)."""
    global _warm
    if _warm or jit_disabled():
        return
    from robust_pid_control.core.kernels import consistency, law_terms, loop, rk4, two_link
    consistency.warm_up()
    rk4.warm_up()
    law_terms.warm_up()
    two_link.warm_up()
    loop.warm_up()
    _warm = True
