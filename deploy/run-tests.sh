#!/bin/sh
# Builds isoslice and runs every test (the README's test command).
# Works with sh or bash, on a bare Debian 12 machine as root (or with sudo):
# installs the packages, builds with -Werror, runs ctest, then the core and
# server tests under sanitizers and the fuzz targets, if their scripts
# exist. Exits non-zero on any failure, including a ctest run that found no
# tests.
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

# Both steps run even if the first fails, so that one CI run reports both.
failed=""
if [ -f tests/sanitizers/run-sanitizers.sh ]; then
  echo "== run-tests: core and server tests under ASan+UBSan (build-asan) and TSan (build-tsan)"
  bash tests/sanitizers/run-sanitizers.sh || failed="$failed sanitizers"
fi

if [ -f tests/fuzz/run-fuzz.sh ]; then
  echo "== run-tests: fuzz run (5 targets, in build-fuzz)"
  # A fixed seed and input counts keep this step reproducible (the time is
  # a cap for a slow machine); longer, randomly seeded runs are
  # `bash tests/fuzz/run-fuzz.sh SECONDS`.
  FUZZ_SEED=1 FUZZ_RUNS=100000 bash tests/fuzz/run-fuzz.sh 240 || failed="$failed fuzz"
fi

if [ -n "$failed" ]; then
  echo "run-tests: ctest passed ($total tests); failed:$failed" >&2
  exit 1
fi

echo "== run-tests: all $total tests passed"
