"""Put known bugs into a scratch copy of the package, one at a time, and list the tests that fail.

    .venv/bin/python bench/known_bugs.py                      # the pure-core test files
    .venv/bin/python bench/known_bugs.py test/test_laws.py    # only these test files

Each bug is a textual edit of ``robust_pid_control/core/`` (the four that once survived the
core tests; each equation has one form now, the kernels of core/kernels/law_terms.py, so each
bug is planted once). The copy is put first on PYTHONPATH (and ``python -P`` keeps the checkout
off sys.path), so the checkout is never modified; its kernels compile into a cache of its own.
Exit status 1 if any bug survives.
"""

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE_TESTS = ["test/test_laws.py", "test/test_laws_terms.py", "test/test_model.py", "test/test_simulation.py"]
LAW_TERMS = "robust_pid_control/core/kernels/law_terms.py"      # the laws' equations, one form

# (name, file, text, replacement): the text must occur exactly once.
BUGS = [
    ("bound_leakage sign flipped", LAW_TERMS,
     "- gains[b, scalars + LEAKAGE] * b_hat)", "+ gains[b, scalars + LEAKAGE] * b_hat)"),
    ("epsilon_floor ignored", LAW_TERMS,
     "state[b, n + m + 1] = _larger(decayed, gains[b, scalars + FLOOR])", "state[b, n + m + 1] = decayed"),
    ("xi without the norm of the integral error ((32) and (33))", LAW_TERMS,
     "_larger(_larger(_larger(1.0, e_norm), de_norm), ie_norm)", "_larger(_larger(1.0, e_norm), de_norm)"),
    ("PD + gravity without G(q)", LAW_TERMS,
     "internals[b, 4 * n + i] = feedback + gravity[b, i]", "internals[b, 4 * n + i] = feedback"),
]


def environment(copy):
    return {**os.environ, "PYTHONPATH": str(copy), "NUMBA_CACHE_DIR": str(copy / "numba-cache")}


def failing_tests(copy, tests):
    result = subprocess.run([sys.executable, "-P", "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rf", *tests],
                            cwd=ROOT, env=environment(copy), capture_output=True, text=True, check=False)
    return re.findall(r"^FAILED (\S+)", result.stdout, flags=re.MULTILINE), result


def main(argv):
    tests = argv or CORE_TESTS
    survivors = 0
    with tempfile.TemporaryDirectory() as scratch:
        copy = Path(scratch)
        for name, path, text, replacement in BUGS:
            shutil.rmtree(copy / "robust_pid_control", ignore_errors=True)
            shutil.copytree(ROOT / "robust_pid_control", copy / "robust_pid_control",
                            ignore=shutil.ignore_patterns("__pycache__"))
            source = (ROOT / path).read_text()
            if source.count(text) != 1:
                sys.exit(f"known_bugs: {path}: the text of bug '{name}' occurs {source.count(text)} times, not once")
            (copy / path).write_text(source.replace(text, replacement))
            probe = "import robust_pid_control; print(robust_pid_control.__file__)"
            imported = subprocess.run([sys.executable, "-P", "-c", probe], cwd=ROOT, env=environment(copy),
                                      capture_output=True, text=True, check=True).stdout
            if not imported.startswith(str(copy)):
                sys.exit(f"known_bugs: the tests would import {imported.strip()}, not the scratch copy")
            failed, result = failing_tests(copy, tests)
            if not failed and result.returncode != 0:
                sys.exit(f"known_bugs: pytest failed without failing tests for '{name}':\n{result.stdout[-2000:]}")
            survivors += not failed
            print(f"{'CAUGHT  ' if failed else 'SURVIVED'} {name}: {len(failed)} failing tests")
            for test in failed:
                print(f"    {test}")
    print(f"{len(BUGS) - survivors} of {len(BUGS)} bugs caught by {' '.join(tests)}")
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
