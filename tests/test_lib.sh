# Shared by the shell tests (sourced, bash): pass/fail counters, the summary
# line, deploy/proc-lib.sh's process helpers (bounded stops, waiting for an
# isoslice-server's --port_file, HTTP GET without curl), servers on
# ephemeral ports that the EXIT trap stops (spawn_server), and the CLI's
# checks (expect_ok, expect_error, expect_bad_input).

passed=0
failed=0
pass() { passed=$((passed + 1)); echo "ok   $1"; }
fail() {
  failed=$((failed + 1))
  echo "FAIL $1"
  shift
  for line in "$@"; do echo "       $line"; done
}

# summary [PREFIX]: prints the counts; succeeds only if nothing failed.
summary() {
  echo "${1:+$1: }$passed passed, $failed failed"
  [ "$failed" -eq 0 ]
}

. "$(dirname "${BASH_SOURCE[0]:-$0}")/../deploy/proc-lib.sh"

# skip_unless_executable TEST FILE: exits 77 (ctest's skip) if FILE is not built.
skip_unless_executable() {
  if [ ! -x "$2" ]; then
    echo "$1: $2 not built; skipping"
    exit 77
  fi
}

# require_executables TEST FILE...: exits 1, naming the first FILE that is not
# an executable.
require_executables() {
  local test=$1
  shift
  for f in "$@"; do
    if [ ! -x "$f" ]; then
      echo "$test: $f not found or not executable" >&2
      exit 1
    fi
  done
}

# ---- Servers on ephemeral ports ------------------------------------------------
# Every server spawn_server starts, by the PID recorded at its start (a
# restarted one does not hide the first): stop_spawned_servers, called from
# the test's EXIT trap, stops them all.
SPAWNED_PIDS=()

# spawn_server TEST EXE LOG PORTS TRIES FLAGS...: starts EXE with
# --metrics_listen on an ephemeral port, --port_file=PORTS and FLAGS (which
# give --listen), its output appended to LOG; waits up to TRIES x 0.1 s for
# its ports, and exits 1 with the log if they do not come. Sets SPAWNED_PID.
spawn_server() {
  local test=$1 exe=$2 log=$3 ports=$4 tries=$5
  shift 5
  rm -f "$ports"
  "$exe" --metrics_listen=127.0.0.1:0 --port_file="$ports" "$@" >>"$log" 2>&1 &
  SPAWNED_PID=$!
  SPAWNED_PIDS+=("$SPAWNED_PID")
  if ! wait_for_ports "$SPAWNED_PID" "$ports" "$tries"; then
    echo "$test: server did not start ($exe $*):" >&2
    cat "$log" >&2
    exit 1
  fi
}

# stop_spawned_servers SECONDS SIGNAL: SIGTERM to each, then SIGNAL to those
# still running after SECONDS (deploy/proc-lib.sh stop_pid).
stop_spawned_servers() {
  for pid in "${SPAWNED_PIDS[@]}"; do stop_pid "$pid" "$1" "$2" || true; done
}

# ---- Inputs ------------------------------------------------------------------

# uv_sphere_obj R S RADIUS DX: an OBJ UV sphere (R rings, S segments),
# counter-clockwise outward, shifted by DX in x.
uv_sphere_obj() {
  awk -v R="$1" -v S="$2" -v rad="$3" -v dx="$4" 'BEGIN {
    pi = atan2(0, -1)
    printf "v %.12f 0 %.12f\n", dx, rad
    for (i = 1; i < R; i++) {
      th = pi * i / R
      for (j = 0; j < S; j++) {
        ph = 2 * pi * j / S
        printf "v %.12f %.12f %.12f\n", dx + rad * sin(th) * cos(ph), rad * sin(th) * sin(ph), rad * cos(th)
      }
    }
    printf "v %.12f 0 %.12f\n", dx, -rad
    south = 2 + (R - 1) * S
    for (j = 0; j < S; j++) {
      k = (j + 1) % S
      printf "f 1 %d %d\n", 2 + j, 2 + k
      for (i = 1; i < R - 1; i++) {
        a = 2 + (i - 1) * S + j; b = 2 + (i - 1) * S + k
        c = a + S; d = b + S
        printf "f %d %d %d\nf %d %d %d\n", a, c, d, a, d, b
      }
      printf "f %d %d %d\n", 2 + (R - 2) * S + j, south, 2 + (R - 2) * S + k
    }
  }'
}

# ---- The CLI's checks (cli_test.sh, remote_cli_test.sh): they run $BIN,
# writing to $TMP. --------------------------------------------------------------

# run ARGS...: runs the CLI, leaving $rc, $TMP/stdout and $TMP/stderr.
run() {
  "$BIN" "$@" >"$TMP/stdout" 2>"$TMP/stderr" </dev/null
  rc=$?
}

# expect_ok NAME ARGS...: exit 0 and nothing on stderr.
expect_ok() {
  local name=$1
  shift
  run "$@"
  if [ "$rc" -ne 0 ]; then
    fail "$name" "exit code $rc, expected 0" "stderr: $(head -c 600 "$TMP/stderr")"
    return 1
  elif [ -s "$TMP/stderr" ]; then
    fail "$name" "unexpected stderr" "stderr: $(head -c 600 "$TMP/stderr")"
    return 1
  fi
  pass "$name"
}

# expect_error NAME CODE PATTERN ARGS...: exit CODE, exactly one stderr line,
# starting "isoslice: error: " and matching the extended regex PATTERN
# (empty: any message).
expect_error() {
  local name=$1 code=$2 pattern=$3
  shift 3
  run "$@"
  local msg lines
  msg=$(head -c 600 "$TMP/stderr")
  lines=$(wc -l <"$TMP/stderr")
  if [ "$rc" -ne "$code" ]; then
    fail "$name" "exit code $rc, expected $code" "stderr: $msg"
  elif [ "$lines" -ne 1 ]; then
    fail "$name" "$lines stderr lines, expected 1" "stderr: $msg"
  elif ! grep -q '^isoslice: error: ' "$TMP/stderr"; then
    fail "$name" "stderr lacks the 'isoslice: error: ' prefix" "stderr: $msg"
  elif [ -n "$pattern" ] && ! grep -Eqi -- "$pattern" "$TMP/stderr"; then
    fail "$name" "message does not match /$pattern/" "stderr: $msg"
  else
    pass "$name"
  fi
}

# expect_bad_input NAME PATTERN ARGS...: expect_error with exit 2.
expect_bad_input() {
  local name=$1 pattern=$2
  shift 2
  expect_error "$name" 2 "$pattern" "$@"
}

# check NAME COMMAND...: passes if the command succeeds.
check() {
  local name=$1
  shift
  if "$@"; then pass "$name"; else fail "$name" "check failed: $*"; fi
}
