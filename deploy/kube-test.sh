#!/bin/sh
# Tries the Kubernetes Deployment's pod spec (deploy/k8s/deployment.yaml) on
# this machine with `podman kube play`, against the image built by
# deploy/build-image.sh, and runs a job against it with the host's CLI.
#
# The pod spec is taken from deployment.yaml as it is (resources, non-root
# securityContext, read-only root with an emptyDir /tmp, the server's args)
# with only what a single machine needs changed: 1 replica, the local image,
# and hostPort/hostIP 127.0.0.1 on both ports. The generated file is printed
# with KEEP_YAML=FILE. Podman does not run the native gRPC probes; this script
# checks the same grpc.health.v1 status with `isoslice health` instead.
#
#   1. builds the image if missing (REBUILD=1: always);
#   2. plays the pod, waits for SERVING;
#   3. runs an extract job against it and compares it with local mode;
#   4. scrapes /metrics;
#   5. stops the pod with SIGTERM and a timeout = terminationGracePeriodSeconds,
#      checks the exit code 0, and tears it down (podman kube down).
#
# Environment: IMAGE (localhost/isoslice:latest), BUILD_DIR (build), ISOSLICE
# (host CLI), GRPC_PORT (25051), METRICS_PORT (29090).
set -eu

T0=$(date +%s)
SCRIPT=kube-test
. "$(dirname -- "$0")/container-lib.sh"
. "$(dirname -- "$0")/proc-lib.sh"
BUILD_DIR=${BUILD_DIR:-build}
ISOSLICE=${ISOSLICE:-"$BUILD_DIR/bin/isoslice"}
GRPC_PORT=${GRPC_PORT:-25051}
METRICS_PORT=${METRICS_PORT:-29090}
SERVER=127.0.0.1:$GRPC_PORT
METRICS_URL=http://127.0.0.1:$METRICS_PORT/metrics
MESHES=data/meshes

WORK=$(mktemp -d "${TMPDIR:-/tmp}/isoslice-ktest.XXXXXX")
POD_YAML=$WORK/pod-local.yaml
PLAYED=0
CONTAINER=""
cleanup() {
  rc=$?
  if [ "$PLAYED" = 1 ]; then
    if [ "$rc" -ne 0 ] && [ -n "$CONTAINER" ]; then
      echo "---- pod log (last 40 lines)" >&2
      podman logs --tail 40 "$CONTAINER" >&2 2>&1 || true
    fi
    podman kube down "$POD_YAML" >/dev/null 2>&1 || true
  fi
  rm -rf "$WORK"
  [ "$rc" -eq 0 ] || echo "kube-test: FAILED after $(( $(date +%s) - T0 )) s" >&2
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM


step "Image"
sh deploy/container-base.sh
if [ "${REBUILD:-0}" = 1 ] || ! podman image exists "$IMAGE"; then
  IMAGE="$IMAGE" sh deploy/build-image.sh
fi
podman image exists "$IMAGE" || fail "no image $IMAGE"
[ -x "$ISOSLICE" ] || fail "no host CLI $ISOSLICE (build it, or run deploy/container-test.sh first)"
sh deploy/fetch-meshes.sh "$MESHES" >/dev/null

step "Pod spec from deploy/k8s/deployment.yaml"
# python3-yaml comes with podman-compose (deploy/container-base.sh).
cat >"$WORK/pod.py" <<'PY'
import sys, yaml
src, dst, image, grpc_port, metrics_port = sys.argv[1:6]
d = yaml.safe_load(open(src))
assert d["kind"] == "Deployment"
d["spec"]["replicas"] = 1
spec = d["spec"]["template"]["spec"]
(c,) = [c for c in spec["containers"] if c["name"] == "server"]
c["image"] = image
c["imagePullPolicy"] = "Never"
host = {"grpc": int(grpc_port), "metrics": int(metrics_port)}
for p in c["ports"]:
    p["hostPort"] = host[p["name"]]
    p["hostIP"] = "127.0.0.1"
yaml.safe_dump(d, open(dst, "w"), sort_keys=False)
grace = spec["terminationGracePeriodSeconds"]
drain = [int(a.split("=", 1)[1]) for a in c["args"] if a.startswith("--drain_seconds=")]
assert drain and grace >= drain[0] + 5, "terminationGracePeriodSeconds must exceed --drain_seconds"
print(d["metadata"]["name"], grace, drain[0])
PY
info=$(/usr/bin/python3 "$WORK/pod.py" deploy/k8s/deployment.yaml "$POD_YAML" "$IMAGE" \
  "$GRPC_PORT" "$METRICS_PORT") || fail "cannot derive the pod spec"
read -r NAME GRACE DRAIN <<EOF2
$info
EOF2
[ -z "${KEEP_YAML:-}" ] || cp "$POD_YAML" "$KEEP_YAML"
echo "Deployment $NAME, 1 replica, gRPC on $SERVER, metrics on $METRICS_URL," \
  "terminationGracePeriodSeconds $GRACE, --drain_seconds $DRAIN"

step "podman kube play"
PLAYED=1
podman kube play "$POD_YAML" >"$WORK/play.log" 2>&1 || {
  grep -v 'failed to connect to syslog' "$WORK/play.log" >&2; fail "podman kube play failed"; }
# Its output: "Pod:" <id> "Container:" <id> ...
POD_ID=$(awk 'p { print; exit } /^Pod:/ { p = 1 }' "$WORK/play.log")
CONTAINER_ID=$(awk 'p && NF { print; exit } /^Containers?:/ { p = 1 }' "$WORK/play.log")
POD=$(podman pod inspect --format '{{.Name}}' "$POD_ID")
CONTAINER=$(podman inspect --format '{{.Name}}' "$CONTAINER_ID")
podman container exists "$CONTAINER" || fail "no container $CONTAINER"
podman ps --pod --filter "pod=$POD"
t=$(now)
until "$ISOSLICE" health --server "$SERVER" >/dev/null 2>&1; do
  [ "$(podman inspect --format '{{.State.Running}}' "$CONTAINER")" = true ] ||
    fail "container exited (status $(podman inspect --format '{{.State.ExitCode}}' "$CONTAINER"))"
  [ $(( $(now) - t )) -lt 60 ] || fail "not SERVING after 60 s"
  sleep 0.5
done
echo "SERVING after $(( $(now) - t )) s"
uid=$(podman inspect --format '{{.Config.User}}' "$CONTAINER")
ro=$(podman inspect --format '{{.HostConfig.ReadonlyRootfs}}' "$CONTAINER")
echo "container user $uid, read-only root: $ro"
[ "$ro" = true ] || fail "root filesystem is not read-only"

step "Extract job against the pod, and in local mode"
EXTRACT="extract --mesh $MESHES/bunny00.off --field torus --iso 2,3 --normalize --quiet"
# shellcheck disable=SC2086
"$ISOSLICE" $EXTRACT --out "$WORK/remote.obj" --server "$SERVER"
# shellcheck disable=SC2086
"$ISOSLICE" $EXTRACT --out "$WORK/local.obj"
cmp "$WORK/remote.obj" "$WORK/local.obj" || fail "the pod's result differs from local mode"
echo "identical: $(wc -l <"$WORK/remote.obj") lines"

step "Metrics"
http_get "$METRICS_URL" 5 >"$WORK/metrics.txt" || fail "no /metrics at $METRICS_URL"
grep '^isoslice_jobs_total' "$WORK/metrics.txt" || fail "no isoslice_jobs_total in /metrics"

step "SIGTERM (podman pod stop -t $GRACE) and kube down"
t=$(now)
pm pod stop -t "$GRACE" "$POD" >/dev/null
code=$(podman inspect --format '{{.State.ExitCode}}' "$CONTAINER")
podman logs "$CONTAINER" 2>&1 | tail -n 5
echo "stopped in $(( $(now) - t )) s, exit code $code"
[ "$code" = 0 ] || fail "exit code $code, expected 0"
pm kube down "$POD_YAML" >/dev/null
PLAYED=0
if podman pod exists "$POD"; then fail "pod $POD still exists after kube down"; fi

step "Result"
echo "kube-test: PASS in $(( $(now) - T0 )) s"
