#!/usr/bin/env bash
# Run every test: tools/setup.sh (venv, FMU build), the Rust tests, pyflakes on the Python
# package and the tests, then the pytest suite.
# Exits non-zero if either runner fails; both runners' summary lines are printed, and a last
# line "total: N passed, M failed" adds them up.
#
# Why `cargo test --release`: the Rust tests include closed-loop simulations of the plant and
# the controller (fmu-controller/tests), which unoptimised code runs about 20x slower.
# Measured on the 2-core machine: with an empty target/ after the release FMU build (54 s),
# compiling the tests took 108 s in release and 66 s in debug (debug recompiles every
# dependency but skips optimisation); running them took about 4 s in release and about 88 s
# in debug. Release also reuses the dependencies that tools/setup.sh has just built for the
# FMUs, and tools/tests loads the release FMU anyway.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
if ! command -v cargo >/dev/null 2>&1 && [ -x "${CARGO_HOME:-$HOME/.cargo}/bin/cargo" ]; then
    export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
fi

bash tools/setup.sh || { echo "run-tests.sh: tools/setup.sh failed" >&2; exit 1; }

LOGS="$(mktemp -d)"
trap 'rm -rf "$LOGS"' EXIT

# The fuzz harness's CI budget: 2 000 cases per FMU (the full size, fmi2_slave::harness::
# DEFAULT_CASES, is a documented command in docs/results.md); FUZZ_CASES set outside wins.
export FUZZ_CASES="${FUZZ_CASES:-2000}"
echo "==> cargo test --workspace --release (fuzz budget FUZZ_CASES=$FUZZ_CASES)"
start=$SECONDS
cargo test --workspace --release 2>&1 | tee "$LOGS/cargo.log"
cargo_rc=${PIPESTATUS[0]}
echo "==> cargo test took $((SECONDS - start)) s"

echo "==> .venv/bin/python -m pyflakes tools/em_mes tests"
.venv/bin/python -m pyflakes tools/em_mes tests
lint_rc=$?

# Both cores (pytest-xdist), one test file per worker: a file's module fixtures (the engines'
# runs, the campaign, the learner benchmark) are computed once, and no two workers share a
# directory (every fixture writes under pytest's tmp_path). The 15 slowest tests are listed, so
# that a CI log shows where the time goes.
echo "==> .venv/bin/python -m pytest tests -q -n 2 --dist loadfile --durations=15"
start=$SECONDS
.venv/bin/python -m pytest tests -q -n 2 --dist loadfile --durations=15 2>&1 | tee "$LOGS/pytest.log"
pytest_rc=${PIPESTATUS[0]}
echo "==> pytest took $((SECONDS - start)) s"

# Add up what both runners reported.
read -r cargo_passed cargo_failed < <(awk '/^test result:/ {
        for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed;?$/) p += $i; if ($(i+1) ~ /^failed;?$/) f += $i }
    } END { print p + 0, f + 0 }' "$LOGS/cargo.log")
read -r py_passed py_failed < <(tail -n 1 "$LOGS/pytest.log" | awk '{
        for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^(failed|errors?)/) f += $i }
    } END { print p + 0, f + 0 }')

echo "==> cargo test: exit $cargo_rc ($cargo_passed passed, $cargo_failed failed); pytest: exit $pytest_rc ($py_passed passed, $py_failed failed); pyflakes: exit $lint_rc"
status=0
[ "$cargo_rc" -eq 0 ] || status=1
[ "$pytest_rc" -eq 0 ] || status=1
[ "$lint_rc" -eq 0 ] || status=1
echo "total: $((cargo_passed + py_passed)) passed, $((cargo_failed + py_failed)) failed"
exit $status
