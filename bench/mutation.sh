#!/usr/bin/env bash
# Mutation testing of the pure core (core/laws.py, core/model.py, core/simulation.py and the
# kernels of core/kernels/) with mutmut, the kernels run as Python (NUMBA_DISABLE_JIT=1: mutmut
# rewrites functions, which numba cannot compile).
#
#   bench/mutation.sh                 # mutate, run the pure-core tests against every mutant
#   MUTATION_JOBS=1 bench/mutation.sh # fewer workers on a busy machine
#   bench/mutation.sh --show          # list the survivors of the last run (diffs: `mutmut show NAME` there)
#   bench/mutation.sh 'robust_pid_control.core.laws.x_sampling*'   # only these mutants (names or globs)
#
# A tool for developers, not part of CI: it installs mutmut into the project venv on demand and
# works in a scratch copy (MUTATION_DIR, default /tmp/robust_pid_control-mutation), so the
# checkout's files and setup.cfg stay untouched. The test selection is the pure-core test files
# below (no ROS processes): a mutant the full suite would kill only through a node test counts
# as a survivor here. The last lines print the counts (killed, survived, timeouts, ...).
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
VENV=${VENV:-$ROOT/.venv}
WORK=${MUTATION_DIR:-/tmp/robust_pid_control-mutation}
JOBS=${MUTATION_JOBS:-2}
TESTS=${MUTATION_TESTS:-"test_laws.py test_laws_terms.py test_model.py test_simulation.py test_core_edges.py"}
MUTATE="robust_pid_control/core/laws.py robust_pid_control/core/model.py robust_pid_control/core/simulation.py
        robust_pid_control/core/kernels/law_terms.py robust_pid_control/core/kernels/two_link.py"
export NUMBA_DISABLE_JIT=1

if [[ ${1:-} == --show ]]; then
    cd "$WORK" && exec "$VENV/bin/mutmut" results
fi
"$VENV/bin/python" -c "import mutmut" 2>/dev/null || "$VENV/bin/python" -m pip install --quiet "mutmut>=3.10,<4"

rm -rf "$WORK"
mkdir -p "$WORK/test"
cp -r "$ROOT/robust_pid_control" "$WORK/"
find "$WORK/robust_pid_control" -name __pycache__ -prune -exec rm -rf {} +
cp "$ROOT/test/conftest.py" "$WORK/test/"
selected=()
for name in $TESTS; do
    if [[ -f $ROOT/test/$name ]]; then
        cp "$ROOT/test/$name" "$WORK/test/"
        selected+=("test/$name")
    fi
done
{
    echo "[mutmut]"
    echo "source_paths = robust_pid_control"
    echo "only_mutate ="
    for path in $MUTATE; do echo "    $path"; done
    echo "pytest_add_cli_args_test_selection ="
    for path in "${selected[@]}"; do echo "    $path"; done
    echo "pytest_add_cli_args = -p no:cacheprovider -q"
    # Mutants run in processes forked from a server that has collected the tests but run none:
    # forking from the process that ran the clean suite (mutmut's default) would hand every
    # mutant the cached paper runs of the unmutated code. Objects the test modules build at
    # import (the module-level arm and its float closures) still come from the unmutated code.
    echo "process_isolation = forkserver"
    echo "forkserver_warmup = collect"
} > "$WORK/setup.cfg"

cd "$WORK"
start=$(date +%s)
"$VENV/bin/mutmut" run --max-children "$JOBS" "$@" > mutmut-run.log 2>&1 || { tail -40 mutmut-run.log; exit 1; }
end=$(date +%s)
"$VENV/bin/mutmut" export-cicd-stats > /dev/null
echo "mutmut over: $MUTATE"
echo "tests: ${selected[*]}"
echo "wall time: $((end - start)) s with $JOBS workers"
"$VENV/bin/python" - <<'EOF'
import json
stats = json.load(open("mutants/mutmut-cicd-stats.json"))
print("  ".join(f"{key} {value}" for key, value in stats.items()))
EOF
