#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz with clang in build-fuzz/ (our
# libraries instrumented too: ASan, UBSan, libFuzzer coverage) and fuzzes
# each from its seed corpus, tests/fuzz/corpus/<target>/:
#
#   tests/fuzz/run-fuzz.sh [SECONDS]
#
# SECONDS (default 300) is the fuzzing time of all targets together, shared
# by weight (below: the core target, the slowest and deepest, gets the
# largest share). Environment:
#   FUZZ_RUNS     at most this many inputs per target, divided by the
#                 target's divisor below (its inputs are slower), on top of
#                 the time;
#   FUZZ_SEED     libFuzzer's random seed (with FUZZ_RUNS: the same inputs
#                 on every run of the same sources and compiler, as long as
#                 the time does not run out first; another build of changed
#                 code explores differently);
#   FUZZ_TARGETS  the targets to run (default: all);
#   BUILD_FUZZ    the build directory (default build-fuzz), JOBS its ninja jobs.
# Prints per target the executions, executions per second and coverage
# (libFuzzer's cov: and ft:), and exits non-zero if any target found a
# crash, a sanitizer report, a broken invariant, an input running over 10 s
# or an out-of-memory (2 GB); the reproducers are in $BUILD_FUZZ/fuzz-artifacts/
# (replay one with: $BUILD_FUZZ/bin/<target> <file>). The corpus each run
# grew is kept in $BUILD_FUZZ/fuzz-corpus/<target>/ (reset to the seeds at
# the start of every run).
set -euo pipefail

total_seconds="${1:-300}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${BUILD_FUZZ:-$root/build-fuzz}"
case "$build" in /*) ;; *) build="$root/$build" ;; esac

# target:weight:max_len:runs_divisor. The weights share the time; the
# divisors scale FUZZ_RUNS to each target's speed (about 200, 800, 4000,
# 8000 and 4000 inputs a second on two cores), so that with FUZZ_RUNS the
# input count, not the clock, normally ends a run.
all_targets="core_fuzz:10:512:5 wire_fuzz:4:4096:4 mesh_io_fuzz:2:4096:2 field_io_fuzz:2:4096:1 expression_fuzz:1:4096:2"
selected="${FUZZ_TARGETS:-core_fuzz wire_fuzz mesh_io_fuzz field_io_fuzz expression_fuzz}"

targets=()
weights=0
for spec in $all_targets; do
  name="${spec%%:*}"
  case " $selected " in *" $name "*) targets+=("$spec"); weights=$((weights + $(echo "$spec" | cut -d: -f2))) ;; esac
done
if [ "${#targets[@]}" -eq 0 ]; then
  echo "run-fuzz: no known target in FUZZ_TARGETS='$selected'" >&2
  exit 2
fi

echo "== run-fuzz: building ${#targets[@]} targets in $build"
t0=$(date +%s)
CC=clang CXX=clang++ cmake -S "$root" -B "$build" -G Ninja \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DISOSLICE_FUZZ=ON -DISOSLICE_BUILD_TESTS=OFF -DISOSLICE_BUILD_BENCH=OFF >/dev/null
names=()
for spec in "${targets[@]}"; do names+=("${spec%%:*}"); done
ninja -C "$build" -j"${JOBS:-2}" "${names[@]}"
echo "== run-fuzz: built in $(( $(date +%s) - t0 )) s"

artifacts="$build/fuzz-artifacts"
mkdir -p "$artifacts"
# A finding of an earlier run must not be taken for one of this run.
before="$(ls "$artifacts" | wc -l)"

export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:detect_stack_use_after_return=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"

summary=()
failed=()
for spec in "${targets[@]}"; do
  name="${spec%%:*}"
  weight="$(echo "$spec" | cut -d: -f2)"
  max_len="$(echo "$spec" | cut -d: -f3)"
  divisor="$(echo "$spec" | cut -d: -f4)"
  seconds=$(( total_seconds * weight / weights ))
  [ "$seconds" -lt 1 ] && seconds=1
  corpus="$build/fuzz-corpus/$name"
  rm -rf "$corpus"
  mkdir -p "$corpus"
  cp "$here/corpus/${name%_fuzz}/"* "$corpus/"
  extra=()
  [ -n "${FUZZ_SEED:-}" ] && extra+=("-seed=$FUZZ_SEED")
  if [ -n "${FUZZ_RUNS:-}" ]; then
    runs=$(( FUZZ_RUNS / divisor ))
    extra+=("-runs=$runs")
  fi
  dict="$here/${name%_fuzz}.dict"
  [ -f "$dict" ] && extra+=("-dict=$dict")
  log="$build/fuzz-$name.log"
  echo "== run-fuzz: $name for ${seconds} s${FUZZ_RUNS:+ or $runs inputs} (log: $log)"
  status=0
  "$build/bin/$name" "${extra[@]}" \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len="$max_len" \
    -artifact_prefix="$artifacts/$name-" -print_final_stats=1 -print_pcs=0 \
    "$corpus" >"$log" 2>&1 || status=$?
  execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)"
  rate="$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -n 1)"
  cov="$(grep -E '^#[0-9]+' "$log" | grep -o 'cov: [0-9]* ft: [0-9]*' | tail -n 1)"
  line="$(printf '%-16s %9s inputs %7s/s  %s' "$name" "${execs:-?}" "${rate:-?}" "${cov:-cov: ?}")"
  if [ "$status" -ne 0 ]; then
    line="$line  FAILED (exit $status)"
    failed+=("$name")
    echo "---- $name: the end of its log" >&2
    tail -n 60 "$log" >&2
  fi
  echo "$line"
  summary+=("$line")
done

echo "== run-fuzz: summary"
printf '%s\n' "${summary[@]}"
after="$(ls "$artifacts" | wc -l)"
if [ "${#failed[@]}" -gt 0 ] || [ "$after" -ne "$before" ]; then
  echo "run-fuzz: findings in ${failed[*]:-(artifacts only)}; reproducers in $artifacts:" >&2
  ls -t "$artifacts" | head -n $(( after - before > 0 ? after - before : 10 )) >&2
  exit 1
fi
echo "== run-fuzz: no findings ($(( $(date +%s) - t0 )) s with the build)"
