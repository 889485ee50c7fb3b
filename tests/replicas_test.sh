#!/usr/bin/env bash
# Scale-out across replicas (issue 6), for real: three isoslice-server
# processes on ephemeral 127.0.0.1 ports behind one round_robin channel of
# isoslice-load (one process, so one channel and one rotation):
#   1. fair share: a bounded closed-loop load at concurrency 6; each
#      replica's isoslice_jobs_total{code="OK"} (from its /metrics) is within
#      [0.5, 1.5] x total/3, and every job succeeded and verified;
#   2. failover and return: a second load; once the victim has done some of
#      it, it is SIGKILLed mid-load, and no job is lost (every job succeeds,
#      retried on the others, --verify finds no mismatch). A new process on
#      the same port (the address the channel knows) then receives work from
#      that same channel again before the load ends;
#   3. a third load: the restarted replica gets its fair share again.
# Jobs are small (icosphere:3, 1280 faces) and timeouts generous, for a
# loaded 2-core machine.
#
# Usage: bash tests/replicas_test.sh BIN_DIR   (exit 77 = skipped: no server)
set -u

if [ $# -lt 1 ]; then
  echo "usage: $0 BIN_DIR" >&2
  exit 2
fi
LOAD="$1/isoslice-load"
SERVER="$1/isoslice-server"
PY=/usr/bin/python3
. "$(dirname "$0")/load_checks.sh"
skip_unless_executable replicas_test "$SERVER"
require_executables replicas_test "$LOAD"

TMP=$(mktemp -d)
declare -A PID GRPC METRICS
# The load processes this test starts; the servers are test_lib's (a
# restarted replica overwrites PID[name], but the cleanup still stops the first).
STARTED=()
LOAD_PID=""
cleanup() {
  stop_spawned_servers 5 KILL
  for pid in "${STARTED[@]}"; do stop_pid "$pid" 5 KILL; done
  rm -rf "$TMP"
}
trap cleanup EXIT
# ok_jobs ends the test from inside a command substitution by a SIGTERM.
trap 'exit 1' TERM

# start_server NAME [LISTEN]: a server on LISTEN (default an ephemeral port);
# sets PID, GRPC and METRICS of NAME from its port file.
start_server() {
  local name=$1 listen=${2:-127.0.0.1:0}
  local ports="$TMP/$name.ports"
  spawn_server replicas_test "$SERVER" "$TMP/$name.log" "$ports" 300 \
    --listen="$listen" --workers=1 --max_concurrent_jobs=8 --log_level=warn
  PID[$name]=$SPAWNED_PID
  GRPC[$name]=$(port_in "$ports" grpc)
  METRICS[$name]=$(port_in "$ports" metrics)
}

# ok_jobs NAME: the server's isoslice_jobs_total{code="OK"} (0 if the
# counter is absent). A /metrics that cannot be read ends the test at once:
# every later step depends on these counts.
ok_jobs() {
  local body
  if ! body=$(http_get "http://127.0.0.1:${METRICS[$1]}/metrics" 10); then
    echo "replicas_test: cannot read replica $1's /metrics on port ${METRICS[$1]}" >&2
    kill -TERM $$
    exit 1
  fi
  printf '%s\n' "$body" |
    awk '/^isoslice_jobs_total\{code="OK"\}/ { n = $2 } END { printf "%d\n", n + 0 }'
}


# fair NAME BEFORE_A BEFORE_B BEFORE_C: each replica's OK jobs since BEFORE_*
# within [0.5, 1.5] x their mean.
fair() {
  local name=$1
  local a=$(($(ok_jobs a) - $2)) b=$(($(ok_jobs b) - $3)) c=$(($(ok_jobs c) - $4))
  local total=$((a + b + c))
  # 2 * 3 * x >= total and 2 * 3 * x <= 3 * total: x in [0.5, 1.5] * total / 3.
  local bad=""
  for x in $a $b $c; do
    if [ $((6 * x)) -lt "$total" ] || [ $((2 * x)) -gt "$total" ]; then bad=1; fi
  done
  if [ "$total" -gt 0 ] && [ -z "$bad" ]; then
    pass "$name (a $a, b $b, c $c)"
  else
    fail "$name" "OK jobs per replica: a $a, b $b, c $c (total $total)"
  fi
}

# A closed loop over the three replicas; the rest of the flags are the run's.
LOAD_FLAGS=(--mesh icosphere:3 --field torus --iso 3 --concurrency 6 --warmup 0 --verify
            --timeout 60 --max-attempts 8 --quiet)

start_server a
start_server b
start_server c
TARGET="127.0.0.1:${GRPC[a]},127.0.0.1:${GRPC[b]},127.0.0.1:${GRPC[c]}"
echo "replicas: $TARGET"

# --- 1. fair share ------------------------------------------------------------
a0=$(ok_jobs a) b0=$(ok_jobs b) c0=$(ok_jobs c)
"$LOAD" --target "$TARGET" "${LOAD_FLAGS[@]}" --requests 150 --json "$TMP/fair.json" \
  >"$TMP/fair.out" 2>"$TMP/fair.err"
rc=$?
if [ "$rc" -ne 0 ]; then
  fail "bounded load over 3 replicas exits 0" "exit $rc" "$(head -c 600 "$TMP/fair.err")"
else
  pass "bounded load over 3 replicas exits 0"
  check "every job succeeded and verified" "$TMP/fair.json" \
    'l["jobs"] == 150 and l["ok"] == 150 and l["errors"] == 0 and l["mismatches"] == 0'
  fair "each replica got a fair share" "$a0" "$b0" "$c0"
fi

# --- 2. a replica SIGKILLed mid-load, then restarted on its port ---------------
a0=$(ok_jobs a) b0=$(ok_jobs b) c0=$(ok_jobs c)
PORT_C=${GRPC[c]}
"$LOAD" --target "$TARGET" "${LOAD_FLAGS[@]}" --duration 14 --json "$TMP/kill.json" \
  >"$TMP/kill.out" 2>"$TMP/kill.err" &
LOAD_PID=$!
STARTED+=("$LOAD_PID")
# Mid-load: once the victim has finished some of this load's jobs.
killed=""
for _ in $(seq 1 200); do
  if [ $(($(ok_jobs c) - c0)) -ge 10 ]; then
    stop_pid "${PID[c]}" 5 KILL
    killed=1
    break
  fi
  sleep 0.1
done
if [ -n "$killed" ]; then
  pass "replica c SIGKILLed mid-load after $(($(ok_jobs a) + $(ok_jobs b) - a0 - b0)) jobs on a and b"
else
  # The restart below needs c's port free: without the kill it cannot run.
  fail "replica c SIGKILLed mid-load" "it did not finish 10 jobs of the load in 20 s"
  summary replicas_test
  exit 1
fi
sleep 2
# The same address: the load's channel knows no other.
start_server c "127.0.0.1:$PORT_C"
if [ "${GRPC[c]}" = "$PORT_C" ]; then
  pass "replica c restarted on its port $PORT_C"
else
  fail "replica c restarted on its port $PORT_C" "it listens on ${GRPC[c]}"
fi
# The load runs 14 s; its jobs time out at 60 s.
wait_pid "$LOAD_PID" 90
rc=$?
LOAD_PID=""
returned=$(ok_jobs c)
if [ "$rc" -ne 0 ]; then
  fail "load through the kill exits 0" "exit $rc" "$(head -c 600 "$TMP/kill.err")"
else
  pass "load through the kill exits 0"
  check "no job lost: every job succeeded and verified" "$TMP/kill.json" \
    'l["jobs"] > 0 and l["ok"] == l["jobs"] and l["errors"] == 0 and l["mismatches"] == 0' \
    'l["cancelled_at_end"] == 0'
  "$PY" -c 'import json, sys; l = json.load(open(sys.argv[1]))["levels"][0]
print("       %d jobs, %d of them retried" % (l["jobs"], l["retried"]))' "$TMP/kill.json"
fi
if [ "$returned" -gt 0 ]; then
  pass "the restarted replica got work from the same channel ($returned jobs)"
else
  fail "the restarted replica got work from the same channel" "its jobs_total{code=\"OK\"} is 0"
fi

# --- 3. after the restart: a fair share again ---------------------------------
a0=$(ok_jobs a) b0=$(ok_jobs b) c0=$(ok_jobs c)
"$LOAD" --target "$TARGET" "${LOAD_FLAGS[@]}" --requests 150 --json "$TMP/again.json" \
  >"$TMP/again.out" 2>"$TMP/again.err"
rc=$?
if [ "$rc" -ne 0 ]; then
  fail "second bounded load exits 0" "exit $rc" "$(head -c 600 "$TMP/again.err")"
else
  check "second load: every job succeeded and verified" "$TMP/again.json" \
    'l["ok"] == 150 and l["errors"] == 0 and l["mismatches"] == 0'
  fair "the restarted replica has its fair share again" "$a0" "$b0" "$c0"
fi

summary replicas_test
