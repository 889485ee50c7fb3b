#!/usr/bin/env bash
# Builds and runs the core and server tests under sanitizers (clang):
#  - ASan + UBSan, Debug, in build-asan/: every core test, the field tests
#    and server_test (which starts the build's own isoslice-server, so the
#    server runs instrumented too);
#  - TSan in build-tsan/: the thread pool (parallel_test) and server_test.
# Debug here is -O1 (at -O0 the CGAL-heavy tests take tens of minutes under
# ASan; server_test alone 13) without NDEBUG, with CGAL's own assertions off
# as in the release build (CGAL_NDEBUG), so that CGAL runs as it ships.
# Boost's assertions stay on (they found CGAL's Surface_mesh_shortest_path
# dereferencing an empty boost::optional on a flat grid, undefined behaviour
# in the release build; core/fields/geodesic.cpp's SPTraits). The tests that
# time themselves against release-build thresholds are left out (kTimingTests).
#
#   tests/sanitizers/run-sanitizers.sh [asan|tsan]...   (default: both)
#
# Only the test executables needed (and isoslice-server) are built. Exits
# non-zero if a test fails or any sanitizer reports (every report, also the
# server's, is written to <build>/sanitizer-reports/ and printed). Test logs:
# <build>/sanitizer-logs/<test>.log. BUILD_ASAN, BUILD_TSAN and JOBS
# override the build directories and ninja's jobs.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
cd "$root"
jobs="${JOBS:-2}"
modes=("$@")
[ "${#modes[@]}" -eq 0 ] && modes=(asan tsan)

core_tests="parallel_test mesh_io_test expression_test edge_table_test isolines_test power_diagram_test
  plm_test polyline_io_test cut_mesh_test shards_test"
field_tests="$(cd tests && ls fields_*_test.cpp | sed 's/\.cpp$//' | tr '\n' ' ')"
# Measurements with release-build thresholds (or that only report times).
kTimingTests="MeshIoPerf.*:Grid.EvaluationSpeed:MeshDistanceTiming.*:GeodesicField.ElephantTimings"
kTimingTests="$kTimingTests:VertexValues.GradientEstimationAndEvaluationTimes"

# run_mode NAME BUILD_DIR SANITIZE BUILD_TYPE TESTS...
run_mode() {
  local name="$1" build="$2" sanitize="$3" type="$4"
  shift 4
  local config_log="$build/sanitizer-configure.log"
  mkdir -p "$build"
  local tests=("$@")
  local t0 t1
  t0=$(date +%s)
  echo "== sanitizers: $name: configuring and building ${#tests[@]} tests in $build"
  if ! CC=clang CXX=clang++ cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE="$type" \
    -DCMAKE_CXX_FLAGS_DEBUG="-g -O1 -DCGAL_NDEBUG" \
    -DISOSLICE_SANITIZE="$sanitize" -DISOSLICE_BUILD_TESTS=ON -DISOSLICE_BUILD_BENCH=OFF \
    -DISOSLICE_FUZZ=OFF >"$config_log" 2>&1; then
    cat "$config_log" >&2
    return 1
  fi
  ninja -C "$build" -j"$jobs" "${tests[@]}" isoslice-server
  t1=$(date +%s)
  echo "== sanitizers: $name: built in $((t1 - t0)) s; running"

  local reports="$build/sanitizer-reports" logs="$build/sanitizer-logs"
  rm -rf "$reports" "$logs"
  mkdir -p "$reports" "$logs"
  # Reports go to files (name.PID), the server's included: server_test
  # starts isoslice-server with this environment.
  # (One set per mode: the runtimes also read each other's log_path.)
  if [ "$sanitize" = thread ]; then
    export TSAN_OPTIONS="log_path=$reports/tsan:halt_on_error=0:second_deadlock_stack=1:suppressions=$here/tsan.supp"
  else
    export ASAN_OPTIONS="log_path=$reports/asan:detect_leaks=1:detect_stack_use_after_return=1"
    export UBSAN_OPTIONS="log_path=$reports/ubsan:print_stacktrace=1:halt_on_error=1"
  fi
  local failed=()
  # Two tests at a time (each also uses the machine's threads).
  printf '%s\n' "${tests[@]}" | xargs -P 2 -I{} sh -c \
    '"$1/bin/$2" --gtest_brief=1 --gtest_filter="-$4" >"$3/$2.log" 2>&1; echo "$?" >"$3/$2.rc"' \
    sh "$build" {} "$logs" "$kTimingTests"
  for t in "${tests[@]}"; do
    rc="$(cat "$logs/$t.rc")"
    if [ "$rc" -ne 0 ]; then
      failed+=("$t")
      echo "---- $name: $t failed (exit $rc), the end of its log:" >&2
      tail -n 40 "$logs/$t.log" >&2
    fi
  done
  unset ASAN_OPTIONS UBSAN_OPTIONS TSAN_OPTIONS || true
  local n_reports
  n_reports="$(find "$reports" -type f | wc -l)"
  if [ "$n_reports" -gt 0 ]; then
    echo "---- $name: $n_reports sanitizer report file(s) in $reports:" >&2
    for f in "$reports"/*; do
      echo "-- $f" >&2
      head -n 80 "$f" >&2
    done
  fi
  echo "== sanitizers: $name: ran ${#tests[@]} tests in $(( $(date +%s) - t1 )) s (all: $(( $(date +%s) - t0 )) s)"
  if [ "${#failed[@]}" -gt 0 ] || [ "$n_reports" -gt 0 ]; then
    echo "sanitizers: $name: failed: ${failed[*]:-} ($n_reports report files)" >&2
    return 1
  fi
}

status=0
for mode in "${modes[@]}"; do
  case "$mode" in
    asan)
      # shellcheck disable=SC2086
      run_mode "ASan+UBSan" "${BUILD_ASAN:-build-asan}" "address;undefined" Debug \
        $core_tests $field_tests server_test || status=1 ;;
    tsan)
      run_mode "TSan" "${BUILD_TSAN:-build-tsan}" thread RelWithDebInfo parallel_test server_test || status=1 ;;
    *) echo "run-sanitizers: unknown mode '$mode' (asan or tsan)" >&2; exit 2 ;;
  esac
done
exit "$status"
