#!/usr/bin/env bash
# Install check at the dependency bounds (issue 16): creates two clean venvs,
# one with the LOWEST allowed versions of drake, osqp and numpy, one with the
# HIGHEST allowed (whatever pip resolves today inside pyproject's bounds), installs
# this checkout with its test extra in each, prints the versions and runs a test
# subset that exercises every dependency at its bound:
#
#   tests/test_forces.py      OSQP (every QP criterion, infeasibility certificates), numba, numpy
#   tests/test_api_values.py  every method's status, a 1-pose study (wrapping -> forces -> Drake contact)
#   tests/test_contact.py     Drake: hydroelastic plant, equilibria, stability ratios
#   tests/test_sdf.py         Drake: the SDFormat model parsed by plain Drake, pressure surfaces
#   tests/test_aot.py         the kernels compiled at install, against this numba and numpy
#
# (the whole suite takes ~11 min on 2 cores; twice over is too long for CI).
#
# It installs and tests the COMMITTED tree (git archive HEAD into a temporary
# folder), so edits in progress in the working tree do not change the verdict;
# SRC=worktree tests a copy of the working tree (tracked and untracked files,
# not the ignored ones) instead.  Either way nothing in the checkout is written
# (the kernels are compiled into the copy).
#
# Usage:  tools/check_install_bounds.sh [low|high|both]       (default both)
# Env:    LOW_DRAKE, LOW_OSQP, LOW_NUMPY  override the lowest pins (to search for a floor)
#         TESTS  the test files to run (default the five above; tests/test_aot.py always runs)
#         PYTHON  the interpreter for the venvs (default python3)
#         KEEP_VENVS=1  keep the venvs (printed) instead of removing them
# Exit status 0 only if every requested environment installs and passes.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
# Keep these equal to the lower bounds in pyproject.toml.
LOW_DRAKE=${LOW_DRAKE:-1.46.0}
LOW_OSQP=${LOW_OSQP:-1.0.3}
LOW_NUMPY=${LOW_NUMPY:-1.26.4}
PYTHON=${PYTHON:-python3}
# shellcheck disable=SC2206
TESTS=(${TESTS:-tests/test_forces.py tests/test_api_values.py tests/test_contact.py tests/test_sdf.py tests/test_aot.py})
case " ${TESTS[*]} " in *" tests/test_aot.py "*) ;; *) TESTS+=(tests/test_aot.py) ;; esac
# Files are read as UTF-8 whatever the locale (a bare C locale would make Python read ASCII).
export PYTHONUTF8=1
WHICH=${1:-both}
case "$WHICH" in low|high|both) ;; *) echo "usage: $0 [low|high|both]" >&2; exit 2 ;; esac

WORK=$(mktemp -d "${TMPDIR:-/tmp}/sd_bounds.XXXXXX")
[ "${KEEP_VENVS:-0}" = 1 ] || trap 'rm -rf "$WORK"' EXIT
mkdir "$WORK/src"
if [ "${SRC:-head}" = head ]; then
    git -C "$ROOT" archive HEAD | tar -x -C "$WORK/src"
    echo "== testing commit $(git -C "$ROOT" rev-parse --short HEAD)"
else
    (cd "$ROOT" && git ls-files -z --cached --others --exclude-standard | xargs -0 tar -c) | tar -x -C "$WORK/src"
    echo "== testing a copy of the working tree (HEAD $(git -C "$ROOT" rev-parse --short HEAD))"
fi
ROOT=$WORK/src
status=0

run_env() {  # name, pins...
    local name=$1; shift
    local venv=$WORK/$name
    echo "== $name: creating $venv"
    "$PYTHON" -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade pip
    # The pins go on the same command line as the package, so pip must find one
    # resolution that satisfies both pyproject's bounds and the pins.
    if ! "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -e "$ROOT[test]" "$@"; then
        echo "== $name: INSTALL FAILED ($*)"; status=1; return
    fi
    "$venv/bin/python" - <<'PY'
import importlib.metadata as m, sys
print("== versions: python", sys.version.split()[0], *(f"{p} {m.version(p)}" for p in ("drake", "osqp", "numpy", "scipy", "numba")))
PY
    # pip's isolated build environment compiles the kernels against the numpy it resolves (2.x); under
    # another numpy major the package refuses that module (with a warning) and rebuilds nothing itself.
    # Rebuild it here against this environment's numpy, as the warning says, so that the tests run the
    # built kernels at this bound too (tests/test_aot.py requires them).
    if ! (cd "$WORK" && "$venv/bin/python" -m shoulder_drake._aot_build); then
        echo "== $name: KERNEL BUILD FAILED"; status=1; return
    fi
    if ! (cd "$WORK" && "$venv/bin/python" -c "from shoulder_drake import _aot; assert _aot.built_module() is not None"); then
        echo "== $name: THE BUILT KERNELS ARE NOT USED"; status=1; return
    fi
    # A private cache per environment (never the user's), as the test suite does.
    if (cd "$ROOT" && SHOULDER_DRAKE_TEST_CACHE= SHOULDER_DRAKE_REQUIRE_AOT=1 "$venv/bin/python" -m pytest -q \
            -p no:cacheprovider "${TESTS[@]}"); then
        echo "== $name: PASSED"
    else
        echo "== $name: TESTS FAILED"; status=1
    fi
}

if [ "$WHICH" = low ] || [ "$WHICH" = both ]; then
    run_env lowest "drake==$LOW_DRAKE" "osqp==$LOW_OSQP" "numpy==$LOW_NUMPY"
fi
if [ "$WHICH" = high ] || [ "$WHICH" = both ]; then
    run_env highest --upgrade --upgrade-strategy eager
fi
exit $status
