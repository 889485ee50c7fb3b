#!/bin/sh
# Peak memory of the service for one large extract job (issue 5's target:
# at most 3x the size of the mesh and its outputs).
#   server: a fresh isoslice-server on 127.0.0.1; its VmRSS when idle, then
#     its VmHWM (peak resident set, from /proc/PID/status) after one extract
#     job sent by `isoslice extract --server`;
#   core:   the same job in process (isoslice extract without --server), its
#     maximum resident set from /usr/bin/time -v; this includes reading the
#     OFF file and writing the OBJ.
# The mesh's size is its in-memory payload (double positions, uint32
# indices: 24 V + 12 F bytes); the outputs' size is the polylines' (a double
# point and a uint32 face per point: 28 bytes a point). Both outputs are
# checked byte for byte against each other.
#
# Usage: sh deploy/run-memory-bench.sh [BUILD_DIR]
#   (default build/; TORUS=NUxNV sets the torus, default 1000x500 =
#   1,000,000 faces; FIELD, ISO and WORKERS the job; MESH=file.off uses that
#   mesh instead of the torus.) Prints a Markdown table.
set -eu

ROOT=$(CDPATH='' cd -- "$(dirname -- "$0")/.." && pwd)
BUILD=${1:-"$ROOT/build"}
TORUS=${TORUS:-1000x500}
FIELD=${FIELD:-'sin(3*x) + cos(3*y) - z'}
ISO=${ISO:--0.5,0,0.5}
WORKERS=${WORKERS:-2}
CLI="$BUILD/bin/isoslice"
SERVER="$BUILD/bin/isoslice-server"
for f in "$CLI" "$SERVER" /usr/bin/time; do
  [ -x "$f" ] || { echo "run-memory-bench: $f not found" >&2; exit 1; }
done

TMP=$(mktemp -d)
SPID=""
cleanup() {
  if [ -n "$SPID" ]; then
    kill -TERM "$SPID" 2>/dev/null || true
    wait "$SPID" 2>/dev/null || true
  fi
  rm -rf "$TMP"
}
trap cleanup EXIT

if [ -n "${MESH:-}" ]; then
  NAME=$(basename "$MESH")
else
  MESH="$TMP/torus-$TORUS.off"
  sh "$ROOT/deploy/gen-torus.sh" "${TORUS%x*}" "${TORUS#*x}" "$MESH"
  NAME="torus $TORUS"
fi

# kib PID FIELD: a /proc/PID/status figure (VmRSS, VmHWM) in KiB.
kib() { sed -n "s/^$2:[[:space:]]*\([0-9]*\) kB/\1/p" "/proc/$1/status"; }
# stat KEY FILE: an integer from the CLI's stats JSON.
stat() { sed -n "s/^ *\"$1\": \([0-9]*\).*/\1/p" "$2" | head -n 1; }

# The job in process.
/usr/bin/time -v "$CLI" extract --mesh "$MESH" --field "$FIELD" --iso="$ISO" --threads "$WORKERS" \
  --out "$TMP/local.obj" --stats "$TMP/local.json" --quiet 2>"$TMP/local.time"
core_kib=$(sed -n 's/^.*Maximum resident set size (kbytes): *\([0-9]*\)/\1/p' "$TMP/local.time")
core_s=$(sed -n 's/^.*Elapsed (wall clock) time.*: \([0-9:.]*\)$/\1/p' "$TMP/local.time")

# A fresh server, then the same job over loopback.
"$SERVER" --listen=127.0.0.1:0 --metrics_listen= --port_file="$TMP/ports" --workers="$WORKERS" \
  --log_level=info >"$TMP/server.log" 2>&1 &
SPID=$!
PORT=""
for _ in $(seq 1 300); do
  if [ -s "$TMP/ports" ] && grep -q '^grpc=' "$TMP/ports"; then
    PORT=$(sed -n 's/^grpc=//p' "$TMP/ports")
    break
  fi
  sleep 0.1
done
[ -n "$PORT" ] || { echo "run-memory-bench: the server did not start" >&2; cat "$TMP/server.log" >&2; exit 1; }
idle_kib=$(kib "$SPID" VmRSS)
t0=$(date +%s.%N)
"$CLI" extract --mesh "$MESH" --field "$FIELD" --iso="$ISO" --server "127.0.0.1:$PORT" \
  --out "$TMP/remote.obj" --stats "$TMP/remote.json" --quiet
t1=$(date +%s.%N)
hwm_kib=$(kib "$SPID" VmHWM)
after_kib=$(kib "$SPID" VmRSS)
cmp -s "$TMP/local.obj" "$TMP/remote.obj" || { echo "run-memory-bench: outputs differ" >&2; exit 1; }
# The server's job log line (written as the call ends) has the wire bytes.
for _ in $(seq 1 50); do grep -q ' job .*bytes_out=' "$TMP/server.log" && break; sleep 0.1; done
wire_in=$(sed -n 's/.* job .*bytes_in=\([0-9]*\).*/\1/p' "$TMP/server.log" | head -n 1)
wire_out=$(sed -n 's/.* job .*bytes_out=\([0-9]*\).*/\1/p' "$TMP/server.log" | head -n 1)

faces=$(stat faces "$TMP/remote.json")
vertices=$(stat vertices "$TMP/remote.json")
points=$(stat points "$TMP/remote.json")
mesh_b=$((24 * vertices + 12 * faces))
out_b=$((28 * points))
obj_b=$(wc -c <"$TMP/remote.obj")

echo "run-memory-bench: $NAME ($faces faces, $vertices vertices), f = $FIELD, c = $ISO, $WORKERS workers" >&2
awk -v idle="$idle_kib" -v hwm="$hwm_kib" -v after="$after_kib" -v core="$core_kib" \
    -v mesh="$mesh_b" -v out="$out_b" -v obj="$obj_b" -v wire_in="${wire_in:-0}" -v wire_out="${wire_out:-0}" -v job="$(echo "$t1 - $t0" | bc -l)" \
    -v core_s="$core_s" -v stats_s="$(sed -n 's/^ *"total": \([0-9.e+-]*\).*/\1/p' "$TMP/remote.json")" 'BEGIN {
  mb = 1e6; base = mesh + out
  printf "| figure | value |\n|---|---:|\n"
  printf "| mesh in memory (24 V + 12 F bytes) | %.1f MB |\n", mesh / mb
  printf "| outputs (polylines, 28 B a point; OBJ %.1f MB) | %.2f MB |\n", obj / mb, out / mb
  printf "| on the wire: in, out | %.1f MB, %.2f MB |\n", wire_in / mb, wire_out / mb
  printf "| server idle RSS | %.1f MB |\n", idle * 1024 / mb
  printf "| server VmHWM after the job | %.1f MB |\n", hwm * 1024 / mb
  printf "| server RSS after the job | %.1f MB |\n", after * 1024 / mb
  printf "| VmHWM / (mesh + outputs) | %.2f |\n", hwm * 1024 / base
  printf "| (VmHWM - idle) / (mesh + outputs) | %.2f |\n", (hwm - idle) * 1024 / base
  printf "| in process (CLI) max RSS | %.1f MB |\n", core * 1024 / mb
  printf "| in process max RSS / (mesh + outputs) | %.2f |\n", core * 1024 / base
  printf "| job wall time over loopback | %.2f s |\n", job
  printf "| extraction on the server (stats total) | %.2f s |\n", stats_s
  printf "| in process wall time | %s |\n", core_s
}'
