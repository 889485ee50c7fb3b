#!/bin/sh
# Builds isoslice-bench (Release) and runs it: the Markdown tables go to
# stdout and to out/bench.md, the same data as JSON to out/bench.json.
# Progress lines go to stderr.
#
# Usage: deploy/run-bench.sh [isoslice-bench flags]
#   e.g. deploy/run-bench.sh --quick          (CI: one repeat, fewer cases)
#        deploy/run-bench.sh --cases speed --repeat 9
# Environment: BUILD_DIR (default build), JOBS (default nproc).
set -eu
cd "$(dirname "$0")/.."

BUILD_DIR=${BUILD_DIR:-build}
JOBS=${JOBS:-$(nproc 2>/dev/null || echo 2)}

echo "== run-bench: installing dependencies" >&2
sh deploy/install-deps.sh >&2

echo "== run-bench: fetching meshes" >&2
sh deploy/fetch-meshes.sh >&2

echo "== run-bench: configuring and building isoslice-bench ($BUILD_DIR)" >&2
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release >&2
ninja -C "$BUILD_DIR" -j "$JOBS" isoslice-bench >&2

echo "== run-bench: running" >&2
mkdir -p out
# Written to a file first so that a failing benchmark fails this script
# (POSIX sh has no pipefail for a tee pipeline); then shown.
status=0
"$BUILD_DIR/bin/isoslice-bench" --data data/meshes --json out/bench.json "$@" \
  > out/bench.md.tmp || status=$?
mv -f out/bench.md.tmp out/bench.md
cat out/bench.md
if [ "$status" -ne 0 ]; then
  echo "run-bench: isoslice-bench failed (exit $status)" >&2
  exit "$status"
fi
echo "== run-bench: tables written to out/bench.md and out/bench.json" >&2
