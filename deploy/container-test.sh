#!/bin/sh
# End-to-end test of the isoslice container image on this machine (no registry,
# podman + runc; see deploy/container-base.sh). Exits non-zero on any failure.
#
#   1. installs podman & co. and builds the base image if missing;
#   2. builds the image from deploy/Dockerfile;
#   3. starts a container with its ports on 127.0.0.1 and waits for health
#      (the host's CLI from outside, the image's HEALTHCHECK from inside);
#   4. runs an extract and a slice job with the host's CLI against it and
#      compares the files byte for byte with the same CLI in local mode;
#   5. scrapes /metrics and checks the job counters;
#   6. starts a longer job, sends SIGTERM (podman stop) while it is in flight,
#      and checks that the job still completed, the log says the server
#      drained, and the container exited with status 0.
#
# Usage: sh deploy/container-test.sh
# Environment (all optional):
#   IMAGE=localhost/isoslice:latest   image to build and test
#   BASE_IMAGE=localhost/bookworm-base  FROM image (debian:bookworm-slim with a registry)
#   SKIP_BUILD=1                      test an already built IMAGE
#   BUILD_DIR=build                   where the host's CLI is (built there if missing)
#   ISOSLICE=BUILD_DIR/bin/isoslice   the host CLI
#   GRPC_PORT=15051 METRICS_PORT=19090  host ports (127.0.0.1 only)
#   DRAIN_SECONDS=20                  the server's --drain_seconds
set -eu

T0=$(date +%s)
SCRIPT=container-test
. "$(dirname -- "$0")/container-lib.sh"
. "$(dirname -- "$0")/proc-lib.sh"
BUILD_DIR=${BUILD_DIR:-build}
ISOSLICE=${ISOSLICE:-"$BUILD_DIR/bin/isoslice"}
GRPC_PORT=${GRPC_PORT:-15051}
METRICS_PORT=${METRICS_PORT:-19090}
DRAIN_SECONDS=${DRAIN_SECONDS:-20}
NAME=isoslice-ctest-$$
SERVER=127.0.0.1:$GRPC_PORT
METRICS_URL=http://127.0.0.1:$METRICS_PORT/metrics
MESHES=data/meshes

WORK=$(mktemp -d "${TMPDIR:-/tmp}/isoslice-ctest.XXXXXX")
cleanup() {
  rc=$?
  if [ "$rc" -ne 0 ] && podman container exists "$NAME" 2>/dev/null; then
    echo "---- container log (last 40 lines)" >&2
    podman logs --tail 40 "$NAME" >&2 2>&1 || true
  fi
  podman rm -f -t 0 "$NAME" >/dev/null 2>&1 || true
  rm -rf "$WORK"
  if [ "$rc" -ne 0 ]; then
    echo "container-test: FAILED after $(( $(date +%s) - T0 )) s" >&2
  fi
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM


scrape() {  # prints the metrics text, fails if the endpoint does not answer
  http_get "$METRICS_URL" 5
}
# metric NAME [LABEL_SUBSTRING]: sum of the samples of NAME (0 if none).
metric() {
  awk -v n="$1" -v l="${2:-}" '
    /^#/ { next }
    { split($1, a, "{"); if (a[1] == n && index($1, l) > 0) { s += $NF; found = 1 } }
    END { printf "%d\n", found ? s : 0 }' "$WORK/metrics.txt"
}

# Compares two output trees: every file byte for byte, except *.json files
# (statistics with timings), whose non-timing fields must agree, floating-point
# values to 1e-9 relative (any such difference is printed).
compare_trees() {
  a=$1 b=$2
  (cd "$a" && find . -type f | sort) >"$WORK/files.a"
  (cd "$b" && find . -type f | sort) >"$WORK/files.b"
  cmp -s "$WORK/files.a" "$WORK/files.b" ||
    { diff "$WORK/files.a" "$WORK/files.b" >&2 || true; fail "$a and $b hold different files"; }
  [ -s "$WORK/files.a" ] || fail "$a is empty"
  while read -r f; do
    case "$f" in
      *.json)
        /usr/bin/python3 - "$a/$f" "$b/$f" <<'PY' || fail "$f differs (ignoring timings)"
import json, re, sys
TIMING = re.compile(r"(second|time|_ms$|^ms$|elapsed|duration)", re.I)
notes = []
def same(x, y, path):
    if isinstance(x, dict) and isinstance(y, dict):
        kx = {k for k in x if not TIMING.search(k)}
        ky = {k for k in y if not TIMING.search(k)}
        return kx == ky and all(same(x[k], y[k], path + "." + k) for k in sorted(kx))
    if isinstance(x, list) and isinstance(y, list):
        return len(x) == len(y) and all(same(u, v, f"{path}[{i}]") for i, (u, v) in enumerate(zip(x, y)))
    if isinstance(x, float) and isinstance(y, float) and x != y:
        if abs(x - y) <= 1e-9 * max(abs(x), abs(y)):
            notes.append(f"{path}: {x!r} vs {y!r}")
            return True
        return False
    return x == y
ok = same(json.load(open(sys.argv[1])), json.load(open(sys.argv[2])), "")
for n in notes:
    print(f"note: {sys.argv[1].rsplit('/', 1)[-1]}{n} (container vs local, last digits)")
sys.exit(0 if ok else 1)
PY
        ;;
      *) cmp "$a/$f" "$b/$f" || fail "$f differs between container and local mode" ;;
    esac
  done <"$WORK/files.a"
  echo "identical: $(wc -l <"$WORK/files.a") file(s) ($(cd "$a" && find . -type f | sort | tr '\n' ' '))"
}

step "Tools and base image"
sh deploy/container-base.sh

step "Host CLI and meshes"
sh deploy/install-deps.sh
if [ ! -x "$ISOSLICE" ]; then
  [ -f "$BUILD_DIR/CMakeCache.txt" ] ||
    cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release \
      -DISOSLICE_BUILD_TESTS=OFF -DISOSLICE_BUILD_BENCH=OFF
  cmake --build "$BUILD_DIR" --target isoslice
fi
"$ISOSLICE" --version
sh deploy/fetch-meshes.sh "$MESHES"

step "Image $IMAGE (FROM $BASE_IMAGE)"
BUILD_INFO=skipped
if [ "${SKIP_BUILD:-0}" != 1 ]; then
  t=$(now)
  IMAGE="$IMAGE" sh deploy/build-image.sh
  BUILD_INFO="$(( $(now) - t )) s"
fi
podman image exists "$IMAGE" || fail "no image $IMAGE"
podman image ls --format '{{.Repository}}:{{.Tag}} {{.Size}}' "$IMAGE"

step "Start container $NAME (gRPC $SERVER, metrics $METRICS_URL)"
pm run -d --name "$NAME" \
  -p "127.0.0.1:$GRPC_PORT:50051" -p "127.0.0.1:$METRICS_PORT:9090" \
  "$IMAGE" --workers=2 --drain_seconds="$DRAIN_SECONDS" >/dev/null
t=$(now)
until "$ISOSLICE" health --server "$SERVER" >/dev/null 2>&1; do
  [ "$(podman inspect --format '{{.State.Running}}' "$NAME")" = true ] ||
    fail "container exited (status $(podman inspect --format '{{.State.ExitCode}}' "$NAME"))"
  [ $(( $(now) - t )) -lt 60 ] || fail "not SERVING after 60 s"
  sleep 0.5
done
echo "SERVING after $(( $(now) - t )) s"
"$ISOSLICE" health --server "$SERVER"
podman healthcheck run "$NAME" || fail "the image's HEALTHCHECK failed"
echo "image HEALTHCHECK (isoslice health inside the container): healthy"
uid=$(podman exec "$NAME" id -u)
[ "$uid" = 10001 ] || fail "server runs as uid $uid, not 10001"
echo "server runs as uid $uid"

step "Extract job: container vs local"
mkdir -p "$WORK/remote-extract" "$WORK/local-extract"
EXTRACT="extract --mesh $MESHES/bunny00.off --field torus --iso 2,3 --normalize --quiet"
# shellcheck disable=SC2086
"$ISOSLICE" $EXTRACT --out "$WORK/remote-extract/lines.obj" --server "$SERVER"
# shellcheck disable=SC2086
"$ISOSLICE" $EXTRACT --out "$WORK/local-extract/lines.obj"
compare_trees "$WORK/remote-extract" "$WORK/local-extract"

step "Slice job: container vs local"
SLICE="slice --mesh $MESHES/bear.off --field torus --iso 2,3 --normalize --quiet"
# shellcheck disable=SC2086
"$ISOSLICE" $SLICE --out-dir "$WORK/remote-slice" --server "$SERVER"
# shellcheck disable=SC2086
"$ISOSLICE" $SLICE --out-dir "$WORK/local-slice"
compare_trees "$WORK/remote-slice" "$WORK/local-slice"

step "Metrics"
scrape >"$WORK/metrics.txt" || fail "no answer from $METRICS_URL"
grep -E '^isoslice_(jobs_total|faces_processed_total|bytes_in_total|bytes_out_total|busy_workers|queue_depth)' \
  "$WORK/metrics.txt" || true
for m in isoslice_jobs_total isoslice_job_seconds_count isoslice_faces_processed_total \
         isoslice_bytes_in_total isoslice_bytes_out_total isoslice_busy_workers isoslice_queue_depth \
         isoslice_inflight_jobs; do
  grep -q "^${m}[{ ]" "$WORK/metrics.txt" || fail "metric $m missing"
done
ok=$(metric isoslice_jobs_total 'code="OK"')
[ "$ok" -ge 2 ] || fail "isoslice_jobs_total{code=\"OK\"} is $ok, expected >= 2"
[ "$(metric isoslice_faces_processed_total)" -gt 0 ] || fail "isoslice_faces_processed_total is 0"
echo "isoslice_jobs_total{code=\"OK\"} = $ok"

step "SIGTERM with a job in flight"
# A job of a few seconds: a finer mesh, 200 samples per edge, 6 isovalues.
BIG="extract --mesh $MESHES/refined_elephant.off --field torus --iso 1,2,3,4,5,6 --normalize --samples 200 --quiet"
mkdir -p "$WORK/remote-big" "$WORK/local-big"
# shellcheck disable=SC2086
"$ISOSLICE" $BIG --out "$WORK/remote-big/lines.obj" --server "$SERVER" >"$WORK/big.log" 2>&1 &
BIG_PID=$!
inflight=0
t=$(now)
while [ $(( $(now) - t )) -lt 20 ] && kill -0 "$BIG_PID" 2>/dev/null; do
  if scrape >"$WORK/metrics.txt" 2>/dev/null && [ "$(metric isoslice_inflight_jobs)" -gt 0 ]; then
    inflight=1
    break
  fi
  sleep 0.1
done
[ "$inflight" = 1 ] || echo "note: the job was not seen in flight (it finished first or never started)"
t=$(now)
pm stop -t $((DRAIN_SECONDS + 10)) "$NAME" >/dev/null
STOP_SECONDS=$(( $(now) - t ))
big_rc=0
wait "$BIG_PID" || big_rc=$?
cat "$WORK/big.log"
[ "$big_rc" -eq 0 ] || fail "the in-flight job failed (exit $big_rc) instead of draining"
code=$(podman inspect --format '{{.State.ExitCode}}' "$NAME")
echo "container stopped in $STOP_SECONDS s, exit code $code; server log:"
podman logs "$NAME" >"$WORK/server.log" 2>&1
grep -E 'msg=(draining|drained|stopped)|level=(warn|error)' "$WORK/server.log" || true
[ "$code" = 0 ] || fail "container exit code $code, expected 0"
[ "$STOP_SECONDS" -lt $((DRAIN_SECONDS + 10)) ] || fail "stop took $STOP_SECONDS s: SIGKILL after the timeout?"
grep -q 'msg=draining' "$WORK/server.log" || fail "the server log does not say it started draining"
grep -q 'msg=stopped' "$WORK/server.log" || fail "the server log does not say it stopped"
if [ "$inflight" = 1 ]; then
  grep 'msg=draining' "$WORK/server.log" | grep -q 'inflight_jobs=0' &&
    fail "the log says no job was in flight at SIGTERM"
  # shellcheck disable=SC2086
  "$ISOSLICE" $BIG --out "$WORK/local-big/lines.obj"
  compare_trees "$WORK/remote-big" "$WORK/local-big"
  echo "the job in flight at SIGTERM completed during the drain, identical to local mode"
fi

step "Result"
echo "container-test: PASS in $(( $(now) - T0 )) s (image build: $BUILD_INFO; drain and exit: $STOP_SECONDS s)"
