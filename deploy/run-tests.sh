#!/bin/sh
# Builds isoslice and runs every test (the README's test command).
# Works with sh or bash, on a bare Debian 12 machine as root (or with sudo):
# installs the packages, builds with -Werror, runs ctest, then the fuzz
# smoke run if the fuzz script exists. Exits non-zero on any failure,
# including a ctest run that found no tests.
set -eu
cd "$(dirname "$0")/.."

BUILD_DIR=${BUILD_DIR:-build}
JOBS=${JOBS:-$(nproc 2>/dev/null || echo 2)}

echo "== run-tests: installing dependencies"
sh deploy/install-deps.sh

echo "== run-tests: configuring and building ($BUILD_DIR, $JOBS jobs)"
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DISOSLICE_WERROR=ON
ninja -C "$BUILD_DIR" -j "$JOBS"

echo "== run-tests: ctest"
log="$BUILD_DIR/ctest-summary.log"
rm -f "$log"
# --no-tests=error turns an empty test list into a failure; the log check
# below guards against a summary that ran nothing.
ctest --test-dir "$BUILD_DIR" --output-on-failure -j2 --no-tests=error --output-log "$log"
summary=$(grep -E '[0-9]+% tests passed, [0-9]+ tests failed out of [0-9]+' "$log" || true)
total=$(printf '%s\n' "$summary" | sed -n 's/.* out of \([0-9][0-9]*\).*/\1/p' | tail -n 1)
if [ -z "$total" ] || [ "$total" -eq 0 ]; then
  echo "run-tests: ctest ran no tests" >&2
  exit 1
fi

if [ -f tests/fuzz/run-fuzz.sh ]; then
  echo "== run-tests: fuzz smoke run (30 s per target)"
  # A fixed seed and input count keep this step reproducible; longer,
  # randomly seeded runs are `bash tests/fuzz/run-fuzz.sh SECONDS`.
  FUZZ_SEED=1 FUZZ_RUNS=300000 bash tests/fuzz/run-fuzz.sh 120
fi

echo "== run-tests: all $total tests passed"
