#!/bin/sh
# Runs deploy/compose.yaml with podman-compose: the server plus one bounded
# load-generator run (isoslice-load against server:50051 on the compose
# network), then checks that the load run exited 0, that the server counted the
# jobs, and that the server stops with SIGTERM and exits 0. Exits non-zero on
# any failure. Builds the image first if it is missing (REBUILD=1: always).
#
# KEEP_REPORT=DIR copies the load report (load.json, load.png) there.
# Environment: IMAGE (localhost/isoslice:latest), GRPC_PORT (35051),
# METRICS_PORT (39090), LOAD_CONCURRENCY (4), LOAD_DURATION (10 s).
set -eu

T0=$(date +%s)
SCRIPT=compose-test
. "$(dirname -- "$0")/container-lib.sh"
. "$(dirname -- "$0")/proc-lib.sh"
PROJECT=isoslice-compose-test
export ISOSLICE_IMAGE="$IMAGE"
export ISOSLICE_GRPC_PORT="${GRPC_PORT:-35051}"
export ISOSLICE_METRICS_PORT="${METRICS_PORT:-39090}"
export LOAD_CONCURRENCY="${LOAD_CONCURRENCY:-4}"
export LOAD_DURATION="${LOAD_DURATION:-10}"
COMPOSE="podman-compose -p $PROJECT -f deploy/compose.yaml"
SERVER_C=${PROJECT}_server_1
LOAD_C=${PROJECT}_load_1
UP=0

compose() { $COMPOSE "$@" 2>&1 | grep -v 'failed to connect to syslog'; }
WORK=$(mktemp -d "${TMPDIR:-/tmp}/isoslice-compose.XXXXXX")
cleanup() {
  rc=$?
  if [ "$UP" = 1 ]; then
    if [ "$rc" -ne 0 ]; then
      for c in "$SERVER_C" "$LOAD_C"; do
        echo "---- $c (last 30 lines)" >&2
        podman logs --tail 30 "$c" >&2 2>&1 || true
      done
    fi
    $COMPOSE down -t 30 >/dev/null 2>&1 || true
  fi
  rm -rf "$WORK"
  [ "$rc" -eq 0 ] || echo "compose-test: FAILED after $(( $(date +%s) - T0 )) s" >&2
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

step "Image and meshes"
sh deploy/container-base.sh
if [ "${REBUILD:-0}" = 1 ] || ! podman image exists "$IMAGE"; then
  IMAGE="$IMAGE" sh deploy/build-image.sh
fi
podman run --rm --entrypoint /bin/sh "$IMAGE" -c 'test -x /usr/local/bin/isoslice-load' ||
  fail "$IMAGE has no isoslice-load (rebuild it once the tree has the load tester: REBUILD=1)"
sh deploy/fetch-meshes.sh data/meshes >/dev/null

step "podman-compose up (project $PROJECT)"
UP=1
$COMPOSE up -d >/dev/null 2>&1 || { compose up -d; fail "podman-compose up failed"; }
podman ps -a --filter "label=io.podman.compose.project=$PROJECT" \
  --format '{{.Names}}  {{.Status}}  {{.Ports}}'

[ "$(podman inspect --format '{{.State.Status}}' "$SERVER_C")" = running ] ||
  fail "the server container is not running"

step "Waiting for the load generator to finish"
t=$(now)
while :; do
  status=$(podman inspect --format '{{.State.Status}}' "$LOAD_C")
  case "$status" in
    running) ;;
    exited) break ;;
    *) fail "load generator container is '$status'" ;;
  esac
  [ $(( $(now) - t )) -lt 300 ] || fail "load generator still running after 300 s"
  sleep 1
done
podman logs "$LOAD_C" 2>&1
code=$(podman inspect --format '{{.State.ExitCode}}' "$LOAD_C")
[ "$code" = 0 ] || fail "load generator exited with $code"
echo "load generator exited 0 after $(( $(now) - t )) s"
podman cp "$LOAD_C:/tmp/load.json" "$WORK/load.json"
podman cp "$LOAD_C:/tmp/load.png" "$WORK/load.png" || true
[ -z "${KEEP_REPORT:-}" ] || cp "$WORK/load.json" "$WORK/load.png" "$KEEP_REPORT/"
LOAD_SUMMARY=$(/usr/bin/python3 - "$WORK/load.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
bad = []
for lv in r["levels"]:
    if lv["ok"] == 0 or lv["errors"] or lv["mismatches"]:
        bad.append(lv["label"])
    print(f'{lv["label"]}: {lv["ok"]} jobs OK, {lv["errors"]} errors, {lv["mismatches"]} mismatches, '
          f'{lv["jobs_per_second"]:.2f} jobs/s, p50 {lv["latency_seconds"]["p50"]*1e3:.0f} ms, '
          f'p99 {lv["latency_seconds"]["p99"]*1e3:.0f} ms')
sys.exit(1 if bad else 0)
PY
) || { echo "$LOAD_SUMMARY" >&2; fail "the load run had errors, mismatches or no successful job"; }
echo "$LOAD_SUMMARY"

step "Server metrics"
metrics=$(http_get "http://127.0.0.1:$ISOSLICE_METRICS_PORT/metrics" 5) ||
  fail "no /metrics on 127.0.0.1:$ISOSLICE_METRICS_PORT"
echo "$metrics" | grep '^isoslice_jobs_total' || fail "no isoslice_jobs_total"
ok=$(echo "$metrics" | awk '/^isoslice_jobs_total/ && /code="OK"/ { s += $NF } END { printf "%d", s }')
[ "$ok" -gt 0 ] || fail "the server counted no successful jobs"

step "Stop (SIGTERM, 30 s timeout) and down"
t=$(now)
$COMPOSE stop -t 30 server >/dev/null 2>&1
code=$(podman inspect --format '{{.State.ExitCode}}' "$SERVER_C")
podman logs "$SERVER_C" 2>&1 | tail -n 4
echo "server stopped in $(( $(now) - t )) s, exit code $code"
[ "$code" = 0 ] || fail "server exit code $code"
$COMPOSE down -t 30 >/dev/null 2>&1
UP=0

step "Result"
echo "compose-test: PASS in $(( $(now) - T0 )) s ($ok jobs OK)"
