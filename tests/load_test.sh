#!/usr/bin/env bash
# Smoke test of isoslice-load against real isoslice-server processes on
# ephemeral loopback ports:
#   1. concurrency 2 for ~3 s: jobs > 0, no errors, sane percentiles, time to
#      first result, verified results, a non-empty PNG plot and a CSV;
#   2. a two-level sweep with the mesh uploaded once: one row per level;
#   3. a server capped at one job (--max_concurrent_jobs=1) under
#      concurrency 8: the overload comes back as RESOURCE_EXHAUSTED, counted
#      as shed, while jobs still succeed;
#   4. bad flags, and a job the server refuses (the probe before the load),
#      exit 2.
#
# Usage: bash tests/load_test.sh BIN_DIR   (exit 77 = skipped: no server)
set -u

if [ $# -lt 1 ]; then
  echo "usage: $0 BIN_DIR" >&2
  exit 2
fi
LOAD="$1/isoslice-load"
SERVER="$1/isoslice-server"
PY=/usr/bin/python3
. "$(dirname "$0")/load_checks.sh"
skip_unless_executable load_test "$SERVER"
require_executables load_test "$LOAD"

TMP=$(mktemp -d)
cleanup() {
  stop_spawned_servers 30 TERM
  rm -rf "$TMP"
}
trap cleanup EXIT

# start_server NAME FLAGS...: starts a server on ephemeral ports, sets PORT
# and PID.
start_server() {
  local name=$1
  shift
  spawn_server load_test "$SERVER" "$TMP/$name.log" "$TMP/$name.ports" 300 \
    --listen=127.0.0.1:0 --log_level=warn "$@"
  PID=$SPAWNED_PID
  PORT=$(port_in "$TMP/$name.ports" grpc)
}


# --- 1. a short closed-loop run ----------------------------------------------
# The cap stays well above the load's concurrency: a job's admission is
# released only after its status reached the client, so a closed loop at
# the cap itself can see a few RESOURCE_EXHAUSTED replies.
start_server main --max_concurrent_jobs=8
MAIN_PORT=$PORT
"$LOAD" --target "127.0.0.1:$MAIN_PORT" --mesh icosphere:3 --field torus --iso 3 --concurrency 2 \
  --duration 3 --warmup 0.5 --verify --json "$TMP/run.json" --plot "$TMP/run.png" --csv "$TMP/run.csv" \
  --server-pid "$PID" \
  >"$TMP/run.out" 2>"$TMP/run.err"
rc=$?
if [ "$rc" -ne 0 ]; then
  fail "closed loop run exits 0" "exit $rc" "$(head -c 600 "$TMP/run.err")"
else
  pass "closed loop run exits 0"
  check "closed loop: jobs, no errors, sane percentiles" "$TMP/run.json" \
    'd["mode"] == "closed" and len(d["levels"]) == 1' \
    'l["concurrency"] == 2' \
    'l["jobs"] > 0 and l["ok"] == l["jobs"]' \
    'l["errors"] == 0 and l["shed"] == 0 and l["mismatches"] == 0 and l["errors_by_code"] == {}' \
    'l["latency_seconds"]["count"] == l["ok"]' \
    '0 < l["latency_seconds"]["min"] <= l["latency_seconds"]["p50"] <= l["latency_seconds"]["p90"]' \
    'l["latency_seconds"]["p90"] <= l["latency_seconds"]["p99"] <= l["latency_seconds"]["p999"] <= l["latency_seconds"]["max"]' \
    'l["latency_seconds"]["min"] <= l["latency_seconds"]["mean"] <= l["latency_seconds"]["max"]' \
    '0 < l["first_result_seconds"]["p50"] <= l["first_result_seconds"]["p99"]' \
    'l["first_result_seconds"]["p50"] <= l["latency_seconds"]["max"]' \
    'l["jobs_per_second"] > 0 and abs(l["faces_per_second"] - 1280 * l["jobs_per_second"]) < 1e-6 * l["faces_per_second"]' \
    'l["mb_sent_per_second"] > 0 and l["mb_received_per_second"] > 0' \
    '2.5 < l["seconds"] < 10 and l["warmup_jobs"] > 0' \
    'l["server"]["cpu_cores"] > 0 and l["server"]["peak_rss_bytes"] > 0 and l["server"]["vm_hwm_bytes"] > 0' \
    'list(l["ok_by_peer"].values()) == [l["ok"]] and list(l["ok_by_peer"])[0].endswith(d["target"])'
  if [ -s "$TMP/run.png" ] && [ "$(head -c 8 "$TMP/run.png" | od -An -tx1 | tr -d ' \n')" = "89504e470d0a1a0a" ]; then
    pass "plot is a non-empty PNG"
  else
    fail "plot is a non-empty PNG" "$(ls -l "$TMP/run.png" 2>&1)"
  fi
  if grep -q '^c=2 ' "$TMP/run.out" && grep -q 'p99.9' "$TMP/run.out"; then
    pass "table has the level's row"
  else
    fail "table has the level's row" "$(cat "$TMP/run.out")"
  fi
  lines=$(($(wc -l <"$TMP/run.csv") - 1))
  jobs=$("$PY" -c 'import json,sys; l=json.load(open(sys.argv[1]))["levels"][0]; print(l["jobs"]+l["warmup_jobs"])' "$TMP/run.json")
  if [ "$lines" -eq "$jobs" ]; then
    pass "csv has one line per job"
  else
    fail "csv has one line per job" "$lines lines for $jobs jobs"
  fi
fi

# --- 2. a sweep, the mesh uploaded once ---------------------------------------
"$LOAD" --target "127.0.0.1:$MAIN_PORT" --mesh torus:40x20 --field z --iso 0.1 --reuse --sweep 1,2 \
  --requests 20 --warmup 0 --verify --json "$TMP/sweep.json" --quiet >"$TMP/sweep.out" 2>"$TMP/sweep.err"
rc=$?
if [ "$rc" -ne 0 ]; then
  fail "sweep with reuse exits 0" "exit $rc" "$(head -c 600 "$TMP/sweep.err")"
else
  check "sweep: one level per concurrency, 20 jobs each, uploaded mesh" "$TMP/sweep.json" \
    '[x["concurrency"] for x in d["levels"]] == [1, 2]' \
    'all(x["jobs"] == 20 and x["ok"] == 20 and x["errors"] == 0 for x in d["levels"])' \
    'len(d["mix"][0]["mesh_id"]) > 0 and d["mix"][0]["faces"] == 1600'
  if grep -q '^c=1 ' "$TMP/sweep.out" && grep -q '^c=2 ' "$TMP/sweep.out"; then
    pass "sweep table has a row per level"
  else
    fail "sweep table has a row per level" "$(cat "$TMP/sweep.out")"
  fi
fi

# --- 3. overload is shed ------------------------------------------------------
start_server capped --max_concurrent_jobs=1
"$LOAD" --target "127.0.0.1:$PORT" --mesh icosphere:4 --field torus --iso 3 --concurrency 8 \
  --duration 3 --warmup 0.5 --json "$TMP/shed.json" --quiet >"$TMP/shed.out" 2>"$TMP/shed.err"
rc=$?
if [ "$rc" -ne 0 ]; then
  fail "overload run exits 0" "exit $rc" "$(head -c 600 "$TMP/shed.err")"
else
  check "overload: RESOURCE_EXHAUSTED counted as shed, other jobs succeed" "$TMP/shed.json" \
    'l["shed"] > 0 and l["errors_by_code"].get("RESOURCE_EXHAUSTED") == l["shed"]' \
    'l["errors"] == l["shed"] and l["ok"] > 0 and l["ok"] + l["errors"] == l["jobs"]' \
    '"max_concurrent_jobs" in l["error_messages"]["RESOURCE_EXHAUSTED"]'
  if grep -q 'RESOURCE_EXHAUSTED (shed)' "$TMP/shed.out"; then
    pass "table lists the shed jobs"
  else
    fail "table lists the shed jobs" "$(cat "$TMP/shed.out")"
  fi
fi

# --- 4. bad input -------------------------------------------------------------
"$LOAD" --target "127.0.0.1:$MAIN_PORT" --mesh icosphere:2 --no-such-flag >/dev/null 2>"$TMP/bad.err"
rc=$?
if [ "$rc" -eq 2 ] && grep -q '^isoslice-load: error: ' "$TMP/bad.err"; then
  pass "unknown flag exits 2 with one error line"
else
  fail "unknown flag exits 2 with one error line" "exit $rc" "$(cat "$TMP/bad.err")"
fi

"$LOAD" --target "127.0.0.1:$MAIN_PORT" --mesh icosphere:2 --field 'sin(' --duration 1 >/dev/null 2>"$TMP/probe.err"
rc=$?
if [ "$rc" -eq 2 ] && grep -q "^isoslice-load: error: .*probe.*INVALID_ARGUMENT" "$TMP/probe.err"; then
  pass "a job the server refuses fails the probe with exit 2"
else
  fail "a job the server refuses fails the probe with exit 2" "exit $rc" "$(cat "$TMP/probe.err")"
fi

summary load_test
