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
#   (default build/; RUNS fresh servers, default 5, one job each, figures as
#   median (min-max); TORUS=NUxNV sets the torus, default 1000x500 =
#   1,000,000 faces; FIELD, ISO and WORKERS the job; MESH=file.off uses that
#   mesh instead of the torus.) Prints a Markdown table.
set -eu

ROOT=$(CDPATH='' cd -- "$(dirname -- "$0")/.." && pwd)
BUILD=${1:-"$ROOT/build"}
TORUS=${TORUS:-1000x500}
FIELD=${FIELD:-'sin(3*x) + cos(3*y) - z'}
ISO=${ISO:--0.5,0,0.5}
WORKERS=${WORKERS:-2}
RUNS=${RUNS:-5}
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

# RUNS fresh servers, each running the same job once over loopback.
idle_list="" hwm_list="" after_list="" job_list=""
for run in $(seq 1 "$RUNS"); do
  rm -f "$TMP/ports"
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
  idle_list="$idle_list $(kib "$SPID" VmRSS)"
  t0=$(date +%s.%N)
  "$CLI" extract --mesh "$MESH" --field "$FIELD" --iso="$ISO" --server "127.0.0.1:$PORT" \
    --out "$TMP/remote.obj" --stats "$TMP/remote.json" --quiet
  t1=$(date +%s.%N)
  job_list="$job_list $(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.6f", b - a }')"
  hwm_list="$hwm_list $(kib "$SPID" VmHWM)"
  after_list="$after_list $(kib "$SPID" VmRSS)"
  cmp -s "$TMP/local.obj" "$TMP/remote.obj" || { echo "run-memory-bench: outputs differ" >&2; exit 1; }
  # The server's job log line (written as the call ends) has the wire bytes.
  for _ in $(seq 1 50); do grep -q ' job .*bytes_out=' "$TMP/server.log" && break; sleep 0.1; done
  wire_in=$(sed -n 's/.* job .*bytes_in=\([0-9]*\).*/\1/p' "$TMP/server.log" | head -n 1)
  wire_out=$(sed -n 's/.* job .*bytes_out=\([0-9]*\).*/\1/p' "$TMP/server.log" | head -n 1)
  kill -TERM "$SPID" 2>/dev/null || true
  wait "$SPID" 2>/dev/null || true
  SPID=""
done

faces=$(stat faces "$TMP/remote.json")
vertices=$(stat vertices "$TMP/remote.json")
points=$(stat points "$TMP/remote.json")
mesh_b=$((24 * vertices + 12 * faces))
out_b=$((28 * points))
obj_b=$(wc -c <"$TMP/remote.obj")

echo "run-memory-bench: $NAME ($faces faces, $vertices vertices), f = $FIELD, c = $ISO, $WORKERS workers, $RUNS runs" >&2
awk -v idle="$idle_list" -v hwm="$hwm_list" -v after="$after_list" -v job="$job_list" -v core="$core_kib" \
    -v mesh="$mesh_b" -v out="$out_b" -v obj="$obj_b" -v wire_in="${wire_in:-0}" -v wire_out="${wire_out:-0}" \
    -v core_s="$core_s" -v stats_s="$(sed -n 's/^ *"total": \([0-9.e+-]*\).*/\1/p' "$TMP/remote.json")" '
function sorted(list, a,   n, i, j, t) {
  n = split(list, a, " ")
  for (i = 2; i <= n; i++) for (j = i; j > 1 && a[j - 1] > a[j]; j--) { t = a[j]; a[j] = a[j - 1]; a[j - 1] = t }
  return n
}
function median(a, n) { return n % 2 ? a[(n + 1) / 2] : (a[n / 2] + a[n / 2 + 1]) / 2 }
# "median (min-max)" of a list, scaled and printed with fmt.
function mmm(list, scale, fmt,   a, n) {
  n = sorted(list, a)
  return sprintf(fmt " (" fmt "-" fmt ")", median(a, n) * scale, a[1] * scale, a[n] * scale)
}
BEGIN {
  mb = 1e6; kb = 1024; base = mesh + out
  n = split(hwm, h, " "); split(idle, i0, " ")
  for (k = 1; k <= n; k++) { rel = rel " " h[k] * kb / base; job_rel = job_rel " " (h[k] - i0[k]) * kb / base }
  printf "| figure (median (min-max) of the runs) | value |\n|---|---:|\n"
  printf "| mesh in memory (24 V + 12 F bytes) | %.1f MB |\n", mesh / mb
  printf "| outputs (polylines, 28 B a point; OBJ %.1f MB) | %.2f MB |\n", obj / mb, out / mb
  printf "| on the wire: in, out | %.1f MB, %.2f MB |\n", wire_in / mb, wire_out / mb
  printf "| server idle RSS | %s MB |\n", mmm(idle, kb / mb, "%.1f")
  printf "| server VmHWM after the job | %s MB |\n", mmm(hwm, kb / mb, "%.1f")
  printf "| server RSS after the job | %s MB |\n", mmm(after, kb / mb, "%.1f")
  printf "| VmHWM / (mesh + outputs) | %s |\n", mmm(rel, 1, "%.2f")
  printf "| (VmHWM - idle) / (mesh + outputs) | %s |\n", mmm(job_rel, 1, "%.2f")
  printf "| in process (CLI) max RSS | %.1f MB |\n", core * kb / mb
  printf "| in process max RSS / (mesh + outputs) | %.2f |\n", core * kb / base
  printf "| job wall time over loopback | %s s |\n", mmm(job, 1, "%.2f")
  printf "| extraction on the server (stats total, last run) | %.2f s |\n", stats_s
  printf "| in process wall time | %s |\n", core_s
}'
