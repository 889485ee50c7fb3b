#!/bin/sh
# Sharded-job speedup and the cost of the network, on this machine:
#   1. one ~1M-face job (a generated torus) on 1 replica against the same job
#      in 2 shards (isoslice extract --shards 2) on 2 replicas: with
#      --workers=1 each (the same 2 threads in all as 1 replica with
#      --workers=2) and with --workers=2 each (4 threads on 2 cores); also 2
#      shards on the 1 replica, which is the sharding overhead alone;
#      and the shards' own work, run one after the other on one thread,
#      which is what separate machines would each do;
#   2. end to end, in process (isoslice extract) against over loopback
#      (--server), for bear.off (~28K faces) and the 1M-face torus.
# Every figure is the median of RUNS runs: the wall time of the whole CLI
# process (reading the mesh, the job, writing the OBJ) and the extraction's
# compute time from its stats; every output is checked byte for byte against
# the in-process one. All servers and the client share this machine's cores:
# here replicas add no hardware.
#
# Usage: sh deploy/run-scaleout-bench.sh [BUILD_DIR] [RUNS]
#   (default build/ and 5 runs; TORUS=NUxNV sets the torus, default 1000x500
#   = 1,000,000 faces; FIELD and ISO the job.) Needs bin/isoslice and
#   bin/isoslice-server in BUILD_DIR, and data/meshes/bear.off
#   (sh deploy/fetch-meshes.sh). Prints a Markdown table.
set -eu

ROOT=$(CDPATH='' cd -- "$(dirname -- "$0")/.." && pwd)
BUILD=${1:-"$ROOT/build"}
RUNS=${2:-5}
TORUS=${TORUS:-1000x500}
FIELD=${FIELD:-'sin(3*x) + cos(3*y) - z'}
ISO=${ISO:--0.5,0,0.5}
CLI="$BUILD/bin/isoslice"
SERVER="$BUILD/bin/isoslice-server"
BEAR="$ROOT/data/meshes/bear.off"
for f in "$CLI" "$SERVER"; do
  [ -x "$f" ] || { echo "run-scaleout-bench: $f not built" >&2; exit 1; }
done
[ -r "$BEAR" ] || { echo "run-scaleout-bench: $BEAR missing: sh deploy/fetch-meshes.sh" >&2; exit 1; }

TMP=$(mktemp -d)
PIDS=""
cleanup() {
  for p in $PIDS; do kill -TERM "$p" 2>/dev/null || true; done
  for p in $PIDS; do wait "$p" 2>/dev/null || true; done
  rm -rf "$TMP"
}
trap cleanup EXIT

# The torus, R = 0.6, r = 0.25, NU x NV quads split in two: 2 NU NV faces.
NU=${TORUS%x*}
NV=${TORUS#*x}
MESH="$TMP/torus-$TORUS.off"
sh "$ROOT/deploy/gen-torus.sh" "$NU" "$NV" "$MESH"
FACES=$((2 * NU * NV))

# start NAME WORKERS [FLAGS...]: a server on free ports; sets PORT.
start() {
  name=$1 workers=$2
  shift 2
  ports="$TMP/$name.ports"
  rm -f "$ports"
  "$SERVER" --listen=127.0.0.1:0 --metrics_listen= --port_file="$ports" --workers="$workers" \
    --log_level=warn "$@" >"$TMP/$name.log" 2>&1 &
  PIDS="$PIDS $!"
  for _ in $(seq 1 300); do
    if [ -s "$ports" ] && grep -q '^grpc=' "$ports"; then
      PORT=$(sed -n 's/^grpc=//p' "$ports")
      return 0
    fi
    sleep 0.1
  done
  echo "run-scaleout-bench: server $name did not start" >&2
  cat "$TMP/$name.log" >&2
  exit 1
}
stop_all() {
  for p in $PIDS; do kill -TERM "$p" 2>/dev/null || true; done
  for p in $PIDS; do wait "$p" 2>/dev/null || true; done
  PIDS=""
}

# median FILE: the median of the numbers in FILE, one per line.
median() { sort -g "$1" | awk '{ a[NR] = $1 } END { print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2 }'; }

# bench NAME REFERENCE ARGS...: RUNS runs of isoslice ARGS --out OUT; prints
# the median wall time and the median extraction time (the stats' seconds
# total: in process, or on the server, the slowest shard's), in seconds.
# Every OUT must equal REFERENCE.
bench() {
  name=$1 ref=$2
  shift 2
  : >"$TMP/$name.times"
  : >"$TMP/$name.extraction"
  for _ in $(seq 1 "$RUNS"); do
    t0=$(date +%s.%N)
    "$CLI" "$@" --out "$TMP/$name.obj" --stats "$TMP/$name.json" --quiet
    t1=$(date +%s.%N)
    awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.6f\n", b - a }' >>"$TMP/$name.times"
    sed -n 's/^ *"total": \([0-9.e+-]*\).*/\1/p' "$TMP/$name.json" >>"$TMP/$name.extraction"
    if ! cmp -s "$TMP/$name.obj" "$ref"; then
      echo "run-scaleout-bench: $name: output differs from $ref" >&2
      exit 1
    fi
  done
  echo "$(median "$TMP/$name.times") $(median "$TMP/$name.extraction")"
}

JOB_TORUS="extract --mesh $MESH --iso=$ISO"
JOB_BEAR="extract --mesh $BEAR --normalize --iso=$ISO"
echo "run-scaleout-bench: torus $TORUS ($FACES faces), f = $FIELD, c = $ISO, $RUNS runs each" >&2

# In process, 2 threads: the references.
"$CLI" $JOB_TORUS --field "$FIELD" --threads 2 --out "$TMP/torus.ref.obj" --quiet
"$CLI" $JOB_BEAR --field "$FIELD" --threads 2 --out "$TMP/bear.ref.obj" --quiet
local_torus=$(bench local-torus "$TMP/torus.ref.obj" $JOB_TORUS --field "$FIELD" --threads 2)
local_bear=$(bench local-bear "$TMP/bear.ref.obj" $JOB_BEAR --field "$FIELD" --threads 2)

start one 2
S1="127.0.0.1:$PORT"
remote_bear=$(bench remote-bear "$TMP/bear.ref.obj" $JOB_BEAR --field "$FIELD" --server "$S1")
one_w2=$(bench one-w2 "$TMP/torus.ref.obj" $JOB_TORUS --field "$FIELD" --server "$S1")
one_w2_s2=$(bench one-w2-s2 "$TMP/torus.ref.obj" $JOB_TORUS --field "$FIELD" --server "$S1" --shards 2)
stop_all

start a 1
A="127.0.0.1:$PORT"
start b 1
B="127.0.0.1:$PORT"
two_w1=$(bench two-w1 "$TMP/torus.ref.obj" $JOB_TORUS --field "$FIELD" --server "$A,$B" --shards 2)
stop_all

start a 2
A="127.0.0.1:$PORT"
start b 2
B="127.0.0.1:$PORT"
two_w2=$(bench two-w2 "$TMP/torus.ref.obj" $JOB_TORUS --field "$FIELD" --server "$A,$B" --shards 2)
stop_all

# What separate machines would see: one thread, shards one after the other
# (the second waits for the job cap), so each shard's time is its own work.
start seq 1 --max_concurrent_jobs=1
S1="127.0.0.1:$PORT"
seq_one=$(bench seq-one "$TMP/torus.ref.obj" $JOB_TORUS --field "$FIELD" --server "$S1")
seq_s2=$(bench seq-s2 "$TMP/torus.ref.obj" $JOB_TORUS --field "$FIELD" --server "$S1" --shards 2)
stop_all

ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", a / b }'; }
sec() { awk -v s="$1" 'BEGIN { printf "%.2f", s }'; }
wall() { echo "${1% *}"; }
extraction() { echo "${1#* }"; }
# row LABEL THREADS FIGURES: a row of the sharding table.
row() {
  echo "| $1 | $2 | $(sec "$(wall "$3")") | $(ratio "$(wall "$one_w2")" "$(wall "$3")") |" \
    "$(sec "$(extraction "$3")") | $(ratio "$(extraction "$one_w2")" "$(extraction "$3")") |"
}
cat <<EOF

Sharded job: torus $TORUS, $FACES faces, f = $FIELD, c = $ISO; medians of $RUNS runs;
end to end = wall time of the CLI (read, job, write); extraction = the server's
compute time (the slowest shard's); load average $(cut -d' ' -f1-3 /proc/loadavg) at the end.

| setup | threads in all | end to end s | speedup | extraction s | speedup |
|-------|---------------:|-------------:|--------:|-------------:|--------:|
$(row "1 replica, --workers=2, one job" 2 "$one_w2")
$(row "1 replica, --workers=2, --shards 2" 2 "$one_w2_s2")
$(row "2 replicas, --workers=1 each, --shards 2" 2 "$two_w1")
$(row "2 replicas, --workers=2 each, --shards 2" 4 "$two_w2")

Each shard's own work (what 2 separate machines would see): 1 replica, --workers=1,
--max_concurrent_jobs=1, so that the 2 shards run one after the other

| job | extraction s | speedup |
|-----|-------------:|--------:|
| one job | $(sec "$(extraction "$seq_one")") | 1.00 |
| the slower of 2 shards | $(sec "$(extraction "$seq_s2")") | $(ratio "$(extraction "$seq_one")" "$(extraction "$seq_s2")") |

End to end, in process (--threads 2) against over loopback (1 replica, --workers=2)

| mesh | faces | in process s | over loopback s | loopback / in process | extraction in process s | on the server s |
|------|------:|-------------:|----------------:|----------------------:|------------------------:|----------------:|
| bear.off | $(awk 'NR == 2 { print $2; exit }' "$BEAR") | $(sec "$(wall "$local_bear")") | $(sec "$(wall "$remote_bear")") | $(ratio "$(wall "$remote_bear")" "$(wall "$local_bear")") | $(sec "$(extraction "$local_bear")") | $(sec "$(extraction "$remote_bear")") |
| torus $TORUS | $FACES | $(sec "$(wall "$local_torus")") | $(sec "$(wall "$one_w2")") | $(ratio "$(wall "$one_w2")" "$(wall "$local_torus")") | $(sec "$(extraction "$local_torus")") | $(sec "$(extraction "$one_w2")") |

Every output above is byte-identical to the in-process one.
EOF
