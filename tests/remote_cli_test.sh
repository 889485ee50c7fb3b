#!/usr/bin/env bash
# End-to-end checks of the CLI's network mode against real isoslice-server
# processes on ephemeral 127.0.0.1 ports: extract and slice with --server
# write byte-identical files to local mode for every field kind; mesh upload
# and reuse by id; health; functions; errors keep their exit codes and the
# server's messages; a token-protected and a TLS server; round_robin over
# two replicas, sharded jobs over them (--shards) writing the files of one
# job, and a killed replica's calls retried on the other; SIGTERM
# ends each server with exit 0.
#
# Usage: bash tests/remote_cli_test.sh BIN_DIR [TEST_DATA_DIR]
set -u

if [ $# -lt 1 ]; then
  echo "usage: $0 BIN_DIR [TEST_DATA_DIR]" >&2
  exit 2
fi
BIN="$1/isoslice"
SERVER_BIN="$1/isoslice-server"
DATA="${2:-$(dirname "$0")/data}"
. "$(dirname "$0")/test_lib.sh"
require_executables remote_cli_test "$BIN" "$SERVER_BIN"

TMP=$(mktemp -d)
cleanup() {
  stop_spawned_servers 5 KILL
  rm -rf "$TMP"
}
trap cleanup EXIT

# The stats JSON without its timings and thread count, which differ per run.
untimed() {
  awk '/"seconds": \{/ { skip = 1; next } skip && /\}/ { skip = 0; next } !skip && !/"threads": /' "$1"
}

# start_server NAME [FLAGS...]: starts isoslice-server on ephemeral ports;
# sets ${NAME}_PID, ${NAME}_PORT and ${NAME}_METRICS.
start_server() {
  local name=$1
  shift
  local ports="$TMP/$name.ports"
  : >"$TMP/$name.log"
  spawn_server remote_cli_test "$SERVER_BIN" "$TMP/$name.log" "$ports" 100 --listen=127.0.0.1:0 "$@"
  printf -v "${name}_PID" '%s' "$SPAWNED_PID"
  printf -v "${name}_PORT" '%s' "$(port_in "$ports" grpc)"
  printf -v "${name}_METRICS" '%s' "$(port_in "$ports" metrics)"
}

# stop_server NAME: SIGTERM, then the server must exit 0 within 30 s.
stop_server() {
  local name=$1
  local pid_var="${name}_PID"
  local pid=${!pid_var}
  kill -TERM "$pid"
  local waited=0
  while kill -0 "$pid" 2>/dev/null && [ $waited -lt 300 ]; do
    sleep 0.1
    waited=$((waited + 1))
  done
  if kill -0 "$pid" 2>/dev/null; then
    fail "server $name exits on SIGTERM" "still running after 30 s"
    kill -KILL "$pid"
    return
  fi
  wait "$pid"
  local code=$?
  if [ "$code" -eq 0 ]; then pass "server $name exits 0 on SIGTERM"; else
    fail "server $name exits 0 on SIGTERM" "exit code $code" "log: $(tail -n 3 "$TMP/$name.log")"
  fi
}

# ---- Inputs ------------------------------------------------------------------

uv_sphere_obj 16 32 1 0 >"$TMP/sphere.obj"        # 960 faces
uv_sphere_obj 10 20 0.8 0.6 >"$TMP/ref.obj"       # reference mesh for the SDF
SPHERE="$TMP/sphere.obj"

# Per-vertex values: z (linear in space) and x*y + z^2 (curved).
awk '/^v /{print $4}' "$SPHERE" >"$TMP/z.txt"
awk 'BEGIN { print "# x*y + z^2 per vertex" } /^v /{ printf "%.15g\n", $2 * $3 + $4 * $4 }' "$SPHERE" \
  >"$TMP/curved.txt"
# A 9^3 grid over [-1.2, 1.2]^3 of x^2 + y^2 + 0.5 z (float32, x fastest).
cat >"$TMP/ball.grid" <<'EOF'
# x^2 + y^2 + 0.5 z
dims 9 9 9
origin -1.2 -1.2 -1.2
spacing 0.3 0.3 0.3
data ball.raw
EOF
perl -e 'for $k (0..8) { for $j (0..8) { for $i (0..8) {
  ($x, $y, $z) = (-1.2 + 0.3 * $i, -1.2 + 0.3 * $j, -1.2 + 0.3 * $k);
  print pack("f<", $x * $x + $y * $y + 0.5 * $z) } } }' >"$TMP/ball.raw"
# Points on a tilted circle, for the distance to a point cloud.
awk 'BEGIN { pi = atan2(0, -1); for (i = 0; i < 24; i++) { t = 2 * pi * i / 24
  printf "%.12f %.12f %.12f\n", cos(t), sin(t), 0.3 * cos(t) } }' >"$TMP/circle.xyz"
# Geodesic sources: a vertex and a point inside face 500 (exact method), two
# vertices (the heat method takes vertices only).
printf 'v 7\nf 500 0.2 0.3 0.5\n' >"$TMP/sources.txt"
printf '# two vertices\nv 7\nv 300\n' >"$TMP/vertex-sources.txt"

# ---- A server -------------------------------------------------------------------

start_server main
S="127.0.0.1:$main_PORT"

expect_ok "health is SERVING" health --server "$S" && check "health prints SERVING" grep -qx SERVING "$TMP/stdout"
expect_ok "health of isoslice.v1.Isoslice" health --server "$S" --service isoslice.v1.Isoslice
expect_error "health of an unknown service" 1 "unknown|not" health --server "$S" --service no.such.Service
expect_error "health without --server" 2 "--server" health

if expect_ok "functions --server" functions --server "$S"; then
  cp "$TMP/stdout" "$TMP/functions.remote"
  run functions
  check "functions over the network = local" cmp -s "$TMP/functions.remote" "$TMP/stdout"
fi

# ---- Identical results for every field kind ------------------------------------

# same NAME ARGS...: extract and slice, locally and over the network; every
# output file must be byte-identical (stats and cut.json up to timings).
same() {
  local name=$1
  shift
  local l="$TMP/$name.local" r="$TMP/$name.remote"
  mkdir -p "$l" "$r"
  if ! expect_ok "$name: extract locally" extract "$@" --out "$l/lines.obj" --stats "$l/stats.json" \
    --png "$l/lines.png" --size 160x120 --quiet; then return; fi
  if expect_ok "$name: extract --server" extract "$@" --out "$r/lines.obj" --stats "$r/stats.json" \
    --png "$r/lines.png" --size 160x120 --server "$S" --quiet; then
    check "$name: polylines identical" cmp -s "$l/lines.obj" "$r/lines.obj"
    check "$name: picture identical" cmp -s "$l/lines.png" "$r/lines.png"
    check "$name: stats identical but for timings" cmp -s <(untimed "$l/stats.json") <(untimed "$r/stats.json")
  fi
  if ! expect_ok "$name: slice locally" slice "$@" --out-dir "$l/slice" --quiet; then return; fi
  if expect_ok "$name: slice --server" slice "$@" --out-dir "$r/slice" --server "$S" --quiet; then
    local f ok=1
    for f in "$l"/slice/*; do
      case "$f" in */cut.json) continue ;; esac
      cmp -s "$f" "$r/slice/$(basename "$f")" || { ok=0; echo "       differs: $(basename "$f")"; }
    done
    check "$name: slice files identical ($(ls "$l/slice" | tr '\n' ' '))" test "$ok" -eq 1
    check "$name: same slice files" test "$(ls "$l/slice")" = "$(ls "$r/slice")"
    check "$name: cut.json identical but for timings" \
      cmp -s <(grep -v seconds "$l/slice/cut.json") <(grep -v seconds "$r/slice/cut.json")
  fi
}

same expression --mesh "$SPHERE" --field '(x^2 + y^2 - 0.5)^3 - x^2*y^3 + z' --iso=-0.2,0,0.3
same builtin --mesh "$SPHERE" --normalize --field torus --iso 2,3
same plm --mesh "$SPHERE" --field 'x*y + z' --iso 0.1 --method plm --plm-subdivisions 3
same options --mesh "$SPHERE" --field 'sin(3*x) + z' --iso 0.2 --samples 4 --tolerance 0.01 \
  --hidden-search full
same vertex-linear --mesh "$SPHERE" --field-vertex-values "$TMP/z.txt" --interpolation linear --iso 0.5
same vertex-cubic --mesh "$SPHERE" --field-vertex-values "$TMP/curved.txt" --iso 0.3,0.6
same grid --mesh "$SPHERE" --field-grid "$TMP/ball.grid" --iso 0.6
same grid-linear --mesh "$SPHERE" --field-grid "$TMP/ball.grid" --interpolation linear --iso 0.6
same sdf --mesh "$SPHERE" --field-sdf "$TMP/ref.obj" --iso 0,0.1
same sdf-unsigned --mesh "$SPHERE" --field-sdf "$TMP/ref.obj" --unsigned --iso 0.2
same udf --mesh "$SPHERE" --field-udf "$TMP/circle.xyz" --iso 0.25
same udf-ply-points --mesh "$SPHERE" --field-udf "$DATA/udf_square.xyz" --iso 0.8
same geodesic-exact --mesh "$SPHERE" --field-geodesic 0,100 --iso 0.5,1.2
same geodesic-file --mesh "$SPHERE" --field-geodesic "$TMP/sources.txt" --geodesic exact --iso 0.7
same geodesic-heat --mesh "$SPHERE" --field-geodesic "$TMP/vertex-sources.txt" --geodesic heat --iso 0.7
same geodesic-normalized --mesh "$SPHERE" --normalize --field-geodesic 3 --iso 1

# Slice formats and a slice picture.
for fmt in ply off; do
  if expect_ok "slice --format $fmt locally" slice --mesh "$SPHERE" --field z --iso=-0.5,0.5 \
    --out-dir "$TMP/fmt-$fmt.local" --format $fmt --seam-mesh --png "$TMP/fmt-$fmt.local.png" --size 120x90 --quiet &&
    expect_ok "slice --format $fmt --server" slice --mesh "$SPHERE" --field z --iso=-0.5,0.5 \
      --out-dir "$TMP/fmt-$fmt.remote" --format $fmt --seam-mesh --png "$TMP/fmt-$fmt.remote.png" --size 120x90 \
      --server "$S" --quiet; then
    check "slice --format $fmt: bands identical" cmp -s "$TMP/fmt-$fmt.local/band-1.$fmt" \
      "$TMP/fmt-$fmt.remote/band-1.$fmt"
    check "slice --format $fmt: seam mesh identical" cmp -s "$TMP/fmt-$fmt.local/seam-mesh.$fmt" \
      "$TMP/fmt-$fmt.remote/seam-mesh.$fmt"
    check "slice --format $fmt: seam labels identical" cmp -s "$TMP/fmt-$fmt.local/seam-mesh-bands.txt" \
      "$TMP/fmt-$fmt.remote/seam-mesh-bands.txt"
    check "slice --format $fmt: picture identical" cmp -s "$TMP/fmt-$fmt.local.png" "$TMP/fmt-$fmt.remote.png"
  fi
done

# The summary says where the job ran and what crossed the wire.
if expect_ok "extract --server prints a summary" extract --mesh "$SPHERE" --field z --iso 0 \
  --out "$TMP/summary.obj" --server "$S" --request-id remote-cli-test-42; then
  check "summary names the server and the request id" grep -q "^server  $S, request remote-cli-test-42:" \
    "$TMP/stdout"
  check "summary counts the wire traffic" grep -Eq 'sent [0-9]+ messages \([0-9]+ bytes\), received' "$TMP/stdout"
  check "the server logged the request id" grep -q 'request_id="remote-cli-test-42"' "$TMP/main.log"
fi

# ---- Mesh upload and reuse by id ----------------------------------------------------

ID=none
if expect_ok "extract --upload" extract --mesh "$SPHERE" --upload --field-vertex-values "$TMP/curved.txt" \
  --iso 0.3 --out "$TMP/upload.obj" --server "$S"; then
  ID=$(sed -n 's/^upload  mesh id \([0-9a-f]*\).*/\1/p' "$TMP/stdout")
  check "upload prints a 64-digit mesh id" test "${#ID}" -eq 64
  run extract --mesh "$SPHERE" --field-vertex-values "$TMP/curved.txt" --iso 0.3 --out "$TMP/upload.local.obj" --quiet
  check "upload run = local run" cmp -s "$TMP/upload.obj" "$TMP/upload.local.obj"
  if expect_ok "extract --mesh-id" extract --mesh-id "$ID" --field-vertex-values "$TMP/curved.txt" \
    --iso 0.3 --out "$TMP/byid.obj" --server "$S" --quiet; then
    check "--mesh-id gives identical polylines" cmp -s "$TMP/byid.obj" "$TMP/upload.local.obj"
  fi
  run extract --mesh "$SPHERE" --field 'x + y*z' --iso 0.1 --out "$TMP/pic.local.obj" --png "$TMP/pic.local.png" \
    --size 160x120 --view top --quiet
  if expect_ok "extract --mesh-id --png (drawn by the server)" extract --mesh-id "$ID" --field 'x + y*z' \
    --iso 0.1 --out "$TMP/pic.remote.obj" --png "$TMP/pic.remote.png" --size 160x120 --view top \
    --server "$S" --quiet; then
    check "--mesh-id: polylines identical" cmp -s "$TMP/pic.local.obj" "$TMP/pic.remote.obj"
    check "--mesh-id: server's picture identical" cmp -s "$TMP/pic.local.png" "$TMP/pic.remote.png"
  fi
  if expect_ok "slice --mesh-id" slice --mesh-id "$ID" --field-geodesic 0 --iso 0.8 \
    --out-dir "$TMP/byid-slice" --server "$S" --quiet; then
    run slice --mesh "$SPHERE" --field-geodesic 0 --iso 0.8 --out-dir "$TMP/byid-slice.local" --quiet
    check "slice --mesh-id: bands identical" cmp -s "$TMP/byid-slice/above.obj" "$TMP/byid-slice.local/above.obj"
  fi
  if expect_ok "a second upload of the same mesh" extract --mesh "$SPHERE" --upload --field z --iso 0 \
    --out "$TMP/upload2.obj" --server "$S"; then
    check "it has the same id, already cached" grep -q "mesh id $ID (already cached" "$TMP/stdout"
  fi
fi
expect_error "unknown mesh id" 2 "mesh" extract --mesh-id "$(printf '0%.0s' $(seq 64))" --field z --iso 0 \
  --out "$TMP/x.obj" --server "$S"

# ---- Errors ---------------------------------------------------------------------------

expect_error "bad expression: exit 2 with the server's message" 2 "position" extract --mesh "$SPHERE" \
  --field 'sin(x' --iso 0 --out "$TMP/x.obj" --server "$S"
expect_error "vertex values: wrong count" 2 "$(grep -c '^v ' "$SPHERE")" extract --mesh-id "$ID" \
  --field-vertex-values "$DATA/vertex_values_square.txt" --iso 0 --out "$TMP/x.obj" --server "$S"
expect_error "geodesic source out of range" 2 "99999" extract --mesh "$SPHERE" --field-geodesic 99999 \
  --iso 0.5 --out "$TMP/x.obj" --server "$S"
expect_error "bad local data file" 2 "nan|finite" extract --mesh "$SPHERE" --field-udf "$DATA/udf_nan.xyz" \
  --iso 0.1 --out "$TMP/x.obj" --server "$S"
expect_error "--threads with --server" 2 "threads" extract --mesh "$SPHERE" --field z --iso 0 \
  --out "$TMP/x.obj" --threads 2 --server "$S"
expect_error "--mesh-id without --server" 2 "needs --server" extract --mesh-id abc --field z --iso 0 \
  --out "$TMP/x.obj"
expect_error "--mesh and --mesh-id" 2 "both" extract --mesh "$SPHERE" --mesh-id abc --field z --iso 0 \
  --out "$TMP/x.obj" --server "$S"
expect_error "bad server list" 2 "server" extract --mesh "$SPHERE" --field z --iso 0 --out "$TMP/x.obj" \
  --server "127.0.0.1:$main_PORT,"
expect_ok "a good job after the bad ones" extract --mesh "$SPHERE" --field z --iso 0.25 --out "$TMP/after.obj" \
  --server "$S" --quiet

expect_error "a deadline too short for the job" 1 "deadline exceeded" extract --mesh "$SPHERE" \
  --field-geodesic 0 --iso 0.5 --out "$TMP/x.obj" --server "$S" --deadline 0.002

# Nobody listening: UNAVAILABLE after the retries, said plainly, exit 1.
expect_error "unreachable server" 1 "cannot reach server at 127.0.0.1:1" extract --mesh "$SPHERE" \
  --field z --iso 0 --out "$TMP/x.obj" --server 127.0.0.1:1
expect_error "health of an unreachable server" 1 "cannot reach" health --server 127.0.0.1:1

# A progress bar on a terminal (script(1) gives the CLI a pseudo-terminal).
if command -v script >/dev/null 2>&1; then
  script -qec "'$BIN' extract --mesh '$SPHERE' --field-geodesic 0 --iso 0.5 --out '$TMP/tty.obj' --server '$S'" \
    /dev/null >"$TMP/tty.out" 2>&1 </dev/null
  check "a progress bar on a terminal" grep -aq '\] *[0-9]*%' "$TMP/tty.out"
  run extract --mesh "$SPHERE" --field-geodesic 0 --iso 0.5 --out "$TMP/notty.obj" --server "$S"
  check "no progress bar without a terminal" test "$rc" -eq 0 -a ! -s "$TMP/stderr"
fi

# ---- A token-protected server ----------------------------------------------------------

echo "s3cret-token" >"$TMP/token"
start_server auth --auth_token=s3cret-token
A="127.0.0.1:$auth_PORT"
expect_error "no token: refused" 1 "UNAUTHENTICATED" extract --mesh "$SPHERE" --field z --iso 0 \
  --out "$TMP/x.obj" --server "$A"
expect_error "wrong token: refused" 1 "UNAUTHENTICATED" extract --mesh "$SPHERE" --field z --iso 0 \
  --out "$TMP/x.obj" --server "$A" --token nope
expect_ok "--token" extract --mesh "$SPHERE" --field z --iso 0 --out "$TMP/tok.obj" --server "$A" \
  --token s3cret-token --quiet
expect_ok "--token-file" extract --mesh "$SPHERE" --field z --iso 0 --out "$TMP/tokf.obj" --server "$A" \
  --token-file "$TMP/token" --quiet
expect_ok "health needs no token" health --server "$A"
stop_server auth

# ---- A server with small caps ------------------------------------------------------------

start_server small --max_faces=100
expect_error "over a server's cap: RESOURCE_EXHAUSTED" 1 "RESOURCE_EXHAUSTED.*faces|faces.*RESOURCE_EXHAUSTED" \
  extract --mesh "$SPHERE" --field z --iso 0 --out "$TMP/x.obj" --server "127.0.0.1:$small_PORT"
stop_server small

# ---- TLS and mutual TLS ---------------------------------------------------------------------

if command -v openssl >/dev/null 2>&1; then
  (
    cd "$TMP" &&
      openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 2 -subj /CN=test-ca &&
      openssl req -newkey rsa:2048 -nodes -keyout server.key -out server.csr -subj /CN=localhost &&
      printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\n' >san.ext &&
      openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem -days 2 \
        -extfile san.ext &&
      openssl req -newkey rsa:2048 -nodes -keyout client.key -out client.csr -subj /CN=client &&
      openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out client.pem -days 2
  ) >"$TMP/openssl.log" 2>&1
  if [ -s "$TMP/client.pem" ]; then
    start_server tls --tls_cert="$TMP/server.pem" --tls_key="$TMP/server.key" --tls_client_ca="$TMP/ca.pem"
    T="127.0.0.1:$tls_PORT"
    if expect_ok "mutual TLS" extract --mesh "$SPHERE" --field z --iso 0.5 --out "$TMP/tls.obj" \
      --server "$T" --tls-ca "$TMP/ca.pem" --tls-cert "$TMP/client.pem" --tls-key "$TMP/client.key" --quiet
    then
      run extract --mesh "$SPHERE" --field z --iso 0.5 --out "$TMP/tls.local.obj" --quiet
      check "mutual TLS: result identical" cmp -s "$TMP/tls.obj" "$TMP/tls.local.obj"
    fi
    expect_ok "health over mutual TLS" health --server "$T" --tls-ca "$TMP/ca.pem" \
      --tls-cert "$TMP/client.pem" --tls-key "$TMP/client.key"
    expect_error "mutual TLS without a client certificate" 1 "server at|cannot reach" health --server "$T" \
      --tls-ca "$TMP/ca.pem"
    expect_error "plaintext against a TLS server" 1 "cannot reach" health --server "$T"
    expect_error "--tls-cert without --tls-key" 2 "together" health --server "$T" --tls-cert "$TMP/client.pem"
    stop_server tls
  else
    echo "skip TLS checks: openssl could not make certificates"
  fi
fi

# ---- Two replicas: round_robin and failover -------------------------------------------------
# (How evenly one process spreads many calls is client_test's; a CLI run is
# one job.)

start_server r1
start_server r2
R="127.0.0.1:$r1_PORT,127.0.0.1:$r2_PORT"
ok=1
for i in 1 2 3 4; do
  run extract --mesh "$SPHERE" --field z --iso 0.$i --out "$TMP/rr$i.obj" --server "$R" --quiet
  [ "$rc" -eq 0 ] || ok=0
done
check "jobs over a list of two replicas succeed" test "$ok" -eq 1
expect_ok "health over a list of two replicas" health --server "$R"

# ---- Sharded jobs over the two replicas ------------------------------------------------------

# The stats of a sharded job differ from one job's also in field_evaluations
# (the shards both sample the edges they share) and e_avg (the shards' mean,
# weighted by their points).
unsharded() { untimed "$1" | grep -Ev '"(field_evaluations|e_avg)": '; }

# sharded NAME ARGS...: extract --shards 3 over both replicas writes the
# local run's polylines and picture byte for byte, and its stats.
sharded() {
  local name=$1
  shift
  local l="$TMP/$name.shard-local" r="$TMP/$name.sharded"
  mkdir -p "$l" "$r"
  if ! expect_ok "$name: extract locally" extract "$@" --out "$l/lines.obj" --stats "$l/stats.json" \
    --png "$l/lines.png" --size 160x120 --quiet; then return; fi
  if expect_ok "$name: extract --shards 3 over 2 replicas" extract "$@" --out "$r/lines.obj" \
    --stats "$r/stats.json" --png "$r/lines.png" --size 160x120 --server "$R" --shards 3 --quiet; then
    check "$name: sharded polylines identical" cmp -s "$l/lines.obj" "$r/lines.obj"
    check "$name: sharded picture identical" cmp -s "$l/lines.png" "$r/lines.png"
    check "$name: sharded stats identical but for timings" cmp -s <(unsharded "$l/stats.json") \
      <(unsharded "$r/stats.json")
  fi
}
sharded shard-expression --mesh "$SPHERE" --field '(x^2 + y^2 - 0.5)^3 - x^2*y^3 + z' --iso=-0.2,0,0.3
sharded shard-at-vertices --mesh "$SPHERE" --field 'x*y + z' --iso=-0.4,0,0.4
sharded shard-builtin --mesh "$SPHERE" --normalize --field torus --iso 2,3
sharded shard-plm --mesh "$SPHERE" --field 'x*y + z' --iso 0.1 --method plm --plm-subdivisions 3
sharded shard-vertex-values --mesh "$SPHERE" --field-vertex-values "$TMP/curved.txt" --iso 0.3,0.6
sharded shard-geodesic --mesh "$SPHERE" --field-geodesic 0,100 --iso 0.5,1.2
sharded shard-sdf --mesh "$SPHERE" --field-sdf "$TMP/ref.obj" --iso 0,0.1

if expect_ok "extract --shards 4 prints where the shards ran" extract --mesh "$SPHERE" --field z \
  --iso=-0.3,0.3 --out "$TMP/shards4.obj" --server "$R" --shards 4; then
  check "summary: 4 shards on the 2 replicas" grep -Eq '^shards  4 on 2 replicas \(' "$TMP/stdout"
  run extract --mesh "$SPHERE" --field z --iso=-0.3,0.3 --out "$TMP/shards4.local.obj" --quiet
  check "--shards 4 = local" cmp -s "$TMP/shards4.obj" "$TMP/shards4.local.obj"
fi
expect_ok "--shards 1 runs locally" extract --mesh "$SPHERE" --field z --iso 0 --out "$TMP/s1.obj" \
  --shards 1 --quiet
expect_error "--shards 2 without --server" 2 "--shards.*--server" extract --mesh "$SPHERE" --field z \
  --iso 0 --out "$TMP/x.obj" --shards 2
expect_error "--shards 0" 2 "--shards" extract --mesh "$SPHERE" --field z --iso 0 --out "$TMP/x.obj" \
  --server "$R" --shards 0
expect_error "slice --shards 2" 2 "not sharded" slice --mesh "$SPHERE" --field z --iso 0 \
  --out-dir "$TMP/x.slice" --server "$R" --shards 2
expect_error "--shards 2 with --mesh-id" 2 "--shards.*--mesh" extract --mesh-id "$ID" --field z --iso 0 \
  --out "$TMP/x.obj" --server "$R" --shards 2
expect_error "--shards 2 with --upload" 2 "--upload" extract --mesh "$SPHERE" --upload --field z \
  --iso 0 --out "$TMP/x.obj" --server "$R" --shards 2

stop_pid "$r1_PID" 5 KILL
ok=1
for i in 1 2 3 4; do
  run extract --mesh "$SPHERE" --field z --iso 0.$i --out "$TMP/fo$i.obj" --server "$R" --quiet
  { [ "$rc" -eq 0 ] && cmp -s "$TMP/fo$i.obj" "$TMP/rr$i.obj"; } || ok=0
done
check "first replica killed: every job still succeeds, on the second, same results" test "$ok" -eq 1
check "the second replica ran them" test "$(grep -c 'level=info job ' "$TMP/r2.log")" -ge 4
stop_server r2

# ---- The end ------------------------------------------------------------------------------

stop_server main

echo
summary
