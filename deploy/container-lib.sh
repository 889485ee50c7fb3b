# Shared by the container scripts (sourced, after `set -eu`; SCRIPT names the
# caller in messages): the repository root as working directory, podman's
# configuration for this sandbox, the image names, and small helpers.
ROOT=$(CDPATH='' cd -- "$(dirname -- "$0")/.." && pwd)
cd "$ROOT"
CONTAINERS_CONF=${CONTAINERS_CONF:-"$ROOT/deploy/containers.conf"}
export CONTAINERS_CONF
IMAGE=${IMAGE:-localhost/isoslice:latest}
BASE_IMAGE=${BASE_IMAGE:-localhost/bookworm-base}
export BASE_IMAGE

step() { printf '\n== %s\n' "$*"; }
fail() { echo "${SCRIPT:-isoslice}: FAIL: $*" >&2; exit 1; }
now() { date +%s; }

# pm ARGS...: podman, with its stderr filtered. Without systemd (as here) it
# logs errors about the timers it would use to run HEALTHCHECKs periodically;
# they are harmless. Needs WORK (a scratch directory).
pm() {
  if podman "$@" 2>"$WORK/podman.err"; then pm_rc=0; else pm_rc=$?; fi
  grep -v 'unable to get systemd connection' "$WORK/podman.err" >&2 || true
  return "$pm_rc"
}
