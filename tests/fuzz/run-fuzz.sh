#!/usr/bin/env bash
# Fuzzes the expression parser/compiler: tests/fuzz/run-fuzz.sh [SECONDS]
# (default 60). Builds expression_fuzz with clang in build-fuzz/, runs it on a
# scratch copy of the seed corpus, and exits non-zero if it finds a crash;
# reproducers are left in build-fuzz/fuzz-artifacts/.
set -euo pipefail

seconds="${1:-60}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="$root/build-fuzz"

CC=clang CXX=clang++ cmake -S "$root" -B "$build" -G Ninja \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DISOSLICE_FUZZ=ON -DISOSLICE_BUILD_TESTS=OFF -DISOSLICE_BUILD_BENCH=OFF >/dev/null
ninja -C "$build" -j"${JOBS:-2}" expression_fuzz

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp -r "$here/corpus" "$work/corpus"
mkdir -p "$build/fuzz-artifacts"

# FUZZ_SEED and FUZZ_RUNS make a run reproducible (CI uses them): the same
# seed and number of inputs explore the same inputs on every machine.
extra=""
[ -n "${FUZZ_SEED:-}" ] && extra="$extra -seed=$FUZZ_SEED"
[ -n "${FUZZ_RUNS:-}" ] && extra="$extra -runs=$FUZZ_RUNS"
# shellcheck disable=SC2086
"$build/bin/expression_fuzz" $extra \
  -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=4096 \
  -artifact_prefix="$build/fuzz-artifacts/" -print_final_stats=1 \
  "$work/corpus"
