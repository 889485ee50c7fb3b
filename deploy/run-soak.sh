#!/bin/sh
# Soak and fault run against one isoslice-server (issue 14): starts the
# server of a build directory on ephemeral 127.0.0.1 ports, then
# tests/soak/soak.py drives it for --minutes of mixed load (verified
# well-formed jobs, cancels and short deadlines, malformed input, stalled
# Run and UploadMesh calls, trickling metrics clients) and a hostile burst
# of 100 calls at once, and reports jobs, wrong results, non-OK codes,
# latencies, the server's RSS over time and whether it survived.
#
# Usage: deploy/run-soak.sh [--build DIR] [--minutes N] [--idle-timeout S]
#                           [--json FILE] [--keep] [--server-flag FLAG]...
#                           [-- DRIVER FLAGS (see soak.py --help)]
#   --build DIR         build directory with bin/isoslice-server and bin/isoslice (default: build)
#   --minutes N         length of the mixed phase (default 30; 1 is a short but complete run);
#                       setup, the burst (idle timeout + 10 s, or 40 s) and the end add about a minute
#   --idle-timeout S    passed as --input_idle_timeout_seconds if the server has that flag
#                       (default 10); stalled calls are held S + 10 s, and the server must end them
#                       first; without the flag their fate is reported, not failed
#   --json FILE         the report as JSON as well
#   --keep              keep the work directory (server log, stubs, references)
#   --server-flag FLAG  one more server flag (repeatable), e.g. --server-flag=--workers=2
# Exits 0 if every check passed, 1 if one failed (a crash, a wrong result, a
# well-formed job not OK, ...), 2 on usage or setup errors. Needs only
# Debian 12 packages: python3-grpcio, python3-protobuf, protobuf-compiler,
# protobuf-compiler-grpc (grpc_python_plugin). Every process it starts is
# stopped by PID on exit, errors and signals included.
set -eu

SRC=$(cd "$(dirname "$0")/.." && pwd)
. "$SRC/deploy/proc-lib.sh"

BUILD=build
MINUTES=30
IDLE=10
JSON=
KEEP=0
SERVER_FLAGS=
while [ $# -gt 0 ]; do
  case $1 in
    --build) BUILD=$2; shift 2 ;;
    --build=*) BUILD=${1#*=}; shift ;;
    --minutes) MINUTES=$2; shift 2 ;;
    --minutes=*) MINUTES=${1#*=}; shift ;;
    --idle-timeout) IDLE=$2; shift 2 ;;
    --idle-timeout=*) IDLE=${1#*=}; shift ;;
    --json) JSON=$2; shift 2 ;;
    --json=*) JSON=${1#*=}; shift ;;
    --keep) KEEP=1; shift ;;
    --server-flag) SERVER_FLAGS="$SERVER_FLAGS $2"; shift 2 ;;
    --server-flag=*) SERVER_FLAGS="$SERVER_FLAGS ${1#*=}"; shift ;;
    --) shift; break ;;
    -h|--help) sed -n '2,28p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "run-soak: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case $MINUTES in ''|*[!0-9.]*) echo "run-soak: --minutes wants a number" >&2; exit 2 ;; esac
case $IDLE in ''|*[!0-9]*) echo "run-soak: --idle-timeout wants whole seconds" >&2; exit 2 ;; esac

[ -d "$BUILD" ] || { echo "run-soak: no build directory $BUILD" >&2; exit 2; }
BIN=$(cd "$BUILD" && pwd)/bin
SERVER=$BIN/isoslice-server
CLI=$BIN/isoslice
PY=/usr/bin/python3  # Debian's python3-grpcio lives here, not in other interpreters
[ -x "$SERVER" ] || { echo "run-soak: no $SERVER (build it first)" >&2; exit 2; }
[ -x "$CLI" ] || { echo "run-soak: no $CLI: results are checked against the first server answer only" >&2; CLI=; }
for tool in protoc grpc_python_plugin; do
  command -v $tool >/dev/null 2>&1 || { echo "run-soak: $tool is missing (apt-get install protobuf-compiler protobuf-compiler-grpc)" >&2; exit 2; }
done
"$PY" -c 'import grpc, google.protobuf' 2>/dev/null ||
  { echo "run-soak: $PY lacks grpc or protobuf (apt-get install python3-grpcio python3-protobuf)" >&2; exit 2; }

WORK=$(mktemp -d "${TMPDIR:-/tmp}/isoslice-soak.XXXXXX")
SERVER_PID=
DRIVER_PID=
cleanup() {
  status=$?
  trap - EXIT INT TERM
  if [ -n "$DRIVER_PID" ]; then stop_pid "$DRIVER_PID" 10 TERM >/dev/null 2>&1 || true; fi
  if [ -n "$SERVER_PID" ]; then stop_pid "$SERVER_PID" 30 TERM >/dev/null 2>&1 || true; fi
  if [ "$KEEP" = 1 ]; then echo "run-soak: work directory kept: $WORK"; else rm -rf "$WORK"; fi
  exit $status
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

mkdir -p "$WORK/stubs"
protoc --proto_path="$SRC/proto" --python_out="$WORK/stubs" --grpc_out="$WORK/stubs" \
  --plugin=protoc-gen-grpc="$(command -v grpc_python_plugin)" "$SRC/proto/isoslice/v1/isoslice.proto"
touch "$WORK/stubs/isoslice/__init__.py" "$WORK/stubs/isoslice/v1/__init__.py"

# What the server supports today.
HELP=$("$SERVER" --help 2>&1 || true)
DRIVER_IDLE=0
if printf '%s\n' "$HELP" | grep -q -- '-input_idle_timeout_seconds'; then
  SERVER_FLAGS="$SERVER_FLAGS --input_idle_timeout_seconds=$IDLE"
  DRIVER_IDLE=$IDLE
  echo "run-soak: the server has --input_idle_timeout_seconds: set to $IDLE s; stalled calls must be ended by it"
else
  echo "run-soak: the server has no --input_idle_timeout_seconds yet: stalled calls are held 40 s and reported"
fi
PEER_FLAGS=$(printf '%s\n' "$HELP" | sed -n 's/^ *-\{1,2\}\([a-z_]*peer[a-z_]*\).*/\1/p' | tr '\n' ' ')
echo "run-soak: per-peer flags of the server: ${PEER_FLAGS:-none}"

# Room for the mixed load (about 8 calls at once besides the stalled ones):
# RESOURCE_EXHAUSTED for a well-formed job then means slots held by others.
# shellcheck disable=SC2086  # SERVER_FLAGS is a list of words
"$SERVER" --listen=127.0.0.1:0 --metrics_listen=127.0.0.1:0 --port_file="$WORK/ports" \
  --max_concurrent_jobs=16 $SERVER_FLAGS >"$WORK/server.log" 2>&1 &
SERVER_PID=$!
wait_for_ports "$SERVER_PID" "$WORK/ports" 300 ||
  { echo "run-soak: the server did not start:" >&2; cat "$WORK/server.log" >&2; exit 2; }
GRPC_PORT=$(port_in "$WORK/ports" grpc)
METRICS_PORT=$(port_in "$WORK/ports" metrics)
echo "run-soak: server pid $SERVER_PID, grpc 127.0.0.1:$GRPC_PORT, metrics 127.0.0.1:$METRICS_PORT, flags:$SERVER_FLAGS"

# The driver stops by itself; this bound only catches a hung driver.
LIMIT=$(awk -v m="$MINUTES" -v i="$IDLE" 'BEGIN { printf "%d", m * 60 * 1.5 + i * 3 + 400 }')
"$PY" "$SRC/tests/soak/soak.py" --stubs "$WORK/stubs" --grpc "127.0.0.1:$GRPC_PORT" \
  --metrics "$METRICS_PORT" --pid "$SERVER_PID" --cli "$CLI" --work "$WORK" --minutes "$MINUTES" \
  --idle-timeout "$DRIVER_IDLE" ${JSON:+--json "$JSON"} "$@" &
DRIVER_PID=$!
driver_status=0
wait_pid "$DRIVER_PID" "$LIMIT" || driver_status=$?
DRIVER_PID=
[ "$driver_status" = 137 ] && echo "run-soak: FAIL the driver did not finish within $LIMIT s"

status=$driver_status
state=$(sed 's/.*) \([A-Z]\).*/\1/' "/proc/$SERVER_PID/stat" 2>/dev/null || echo gone)
if [ "$state" = Z ] || [ "$state" = gone ]; then
  echo "run-soak: FAIL the server process had exited before the end"
  status=1
fi
stop_status=0
stop_pid "$SERVER_PID" 30 TERM || stop_status=$?
SERVER_PID=
echo "run-soak: server exit status after SIGTERM: $stop_status"
[ "$stop_status" = 0 ] || status=1
warns=$(grep -c 'level=warning\|level=error\|level=critical' "$WORK/server.log" || true)
echo "run-soak: server log: $(wc -l <"$WORK/server.log") lines, $warns warning/error lines"
if grep -q 'runtime error:\|AddressSanitizer\|terminate called\|Assertion' "$WORK/server.log"; then
  echo "run-soak: FAIL the server log has a crash or sanitizer report:"
  grep -m 5 'runtime error:\|AddressSanitizer\|terminate called\|Assertion' "$WORK/server.log"
  status=1
fi
[ "$status" = 0 ] && echo "run-soak: PASS" || echo "run-soak: FAIL (status $status)"
exit "$status"
