#!/bin/sh
# The main job (the README's first command): installs the packages, builds the
# CLI and the server, fetches real meshes, starts isoslice-server on
# 127.0.0.1, and has the CLI slice the Stanford bunny along isolines of the
# paper's torus function over gRPC (its Table 2 setting: c = 2, 3, 4, 10
# samples per edge, mesh normalized to [-1,1]^3) with the power-diagram method
# and with two piecewise-linear baselines; it cuts the bunny into bands, checks
# that the service's files equal an in-process run byte for byte, stops the
# server with SIGTERM and prints the errors side by side.
# Works with sh or bash, as root (or with sudo) on a bare Debian 12 machine.
#
# Outputs in out/:
#   bunny-torus.obj / .json        power-diagram isolines and their stats
#   bunny-torus.png                a picture of the bunny with its isolines
#   bunny-torus-plm.obj / .json    linear interpolation on the mesh
#   bunny-torus-plm10.obj / .json  linear interpolation, edges split 10 times
#   bunny-torus-slice/             the bunny cut into bands 0..3 along the isolines
#   bunny-torus-slice.png          a picture of the bands
#   server.log                     the server's log (one line per job)
# Each step is a function; further steps go after the last one in main.
set -eu
cd "$(dirname "$0")/.."

BUILD_DIR=${BUILD_DIR:-build}
JOBS=${JOBS:-$(nproc 2>/dev/null || echo 2)}
MESH=data/meshes/bunny00.off
FIELD=torus
ISO=2,3,4
SAMPLES=10
ISOSLICE="$BUILD_DIR/bin/isoslice"
SERVER_BIN="$BUILD_DIR/bin/isoslice-server"
SERVER_PID=
SERVER=

step() { printf '\n== %s\n' "$*"; }
. deploy/proc-lib.sh

install_deps() {
  step "Installing dependencies"
  sh deploy/install-deps.sh
}

build() {
  step "Building isoslice ($BUILD_DIR)"
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release
  ninja -C "$BUILD_DIR" -j "$JOBS" isoslice isoslice-server
}

stop_server() {
  if [ -n "$SERVER_PID" ]; then
    stop_pid "$SERVER_PID" 30 || true
    SERVER_PID=
  fi
}

# Starts isoslice-server on free 127.0.0.1 ports and waits until it is healthy.
start_server() {
  step "Starting isoslice-server on 127.0.0.1"
  mkdir -p out
  rm -f out/server.ports
  "$SERVER_BIN" --listen=127.0.0.1:0 --metrics_listen=127.0.0.1:0 \
    --port_file=out/server.ports >out/server.log 2>&1 &
  SERVER_PID=$!
  trap stop_server EXIT INT TERM
  i=0
  while ! grep -q '^metrics=' out/server.ports 2>/dev/null; do
    i=$((i + 1))
    if [ "$i" -gt 300 ] || ! kill -0 "$SERVER_PID" 2>/dev/null; then
      echo "run-example: the server did not start; its log:" >&2
      cat out/server.log >&2
      exit 1
    fi
    sleep 0.1
  done
  SERVER="127.0.0.1:$(sed -n 's/^grpc=//p' out/server.ports)"
  "$ISOSLICE" health --server "$SERVER"
}

fetch_meshes() {
  step "Fetching meshes"
  sh deploy/fetch-meshes.sh
  if [ ! -f "$MESH" ]; then
    echo "run-example: $MESH is missing after deploy/fetch-meshes.sh" >&2
    exit 1
  fi
}

# run_isoslice NAME ARGS...: one extraction of the demo isolines into
# out/NAME.obj and out/NAME.json.
run_isoslice() {
  name=$1
  shift
  "$ISOSLICE" extract --mesh "$MESH" --normalize --field "$FIELD" --iso "$ISO" \
    --out "out/$name.obj" --stats "out/$name.json" --server "$SERVER" "$@"
}

extract() {
  mkdir -p out
  step "Power-diagram isolines (the paper's method): $FIELD = $ISO on $MESH"
  run_isoslice bunny-torus --samples "$SAMPLES" --png out/bunny-torus.png --up y
  step "Baseline: linear interpolation on the mesh (paper Fig. 1a)"
  run_isoslice bunny-torus-plm --method plm
  step "Baseline: linear interpolation on edges split 10 times (paper Fig. 1b)"
  run_isoslice bunny-torus-plm10 --method plm --plm-subdivisions 10
}

slice() {
  step "Cutting the bunny into bands along the curved isolines"
  "$ISOSLICE" slice --mesh "$MESH" --normalize --field "$FIELD" --iso "$ISO" \
    --out-dir out/bunny-torus-slice --png out/bunny-torus-slice.png --up y --server "$SERVER"
}

# The service computes what the CLI computes in process: same bytes.
compare_local() {
  step "Checking the service's output against an in-process run"
  "$ISOSLICE" extract --mesh "$MESH" --normalize --field "$FIELD" --iso "$ISO" \
    --samples "$SAMPLES" --out out/bunny-torus-local.obj --quiet
  if cmp -s out/bunny-torus.obj out/bunny-torus-local.obj; then
    echo "out/bunny-torus.obj (over gRPC) and out/bunny-torus-local.obj (in process) are identical"
  else
    echo "run-example: the service's polylines differ from the in-process run" >&2
    exit 1
  fi
}

metrics_and_stop() {
  step "Server metrics, then SIGTERM (drain and exit 0)"
  port=$(sed -n 's/^metrics=//p' out/server.ports)
  metrics=$(http_get "http://127.0.0.1:$port/metrics" 10) || {
    echo "run-example: the server's /metrics could not be read" >&2
    exit 1
  }
  printf '%s\n' "$metrics" | grep -E '^isoslice_(jobs_total|faces_processed_total)'
  status=0
  stop_pid "$SERVER_PID" 60 || status=$?
  SERVER_PID=
  echo "server exited with status $status; its log is out/server.log:"
  tail -n 4 out/server.log
  [ "$status" -eq 0 ]
}

# json_number FILE KEY: the value of the first member "KEY" of a stats file
# (isoslice writes one member per line, top-level counts before nested ones).
json_number() {
  sed -n "s/^ *\"$2\": \([^,]*\),\{0,1\}$/\1/p" "$1" | head -n 1
}

summary() {
  step "Summary (E_avg, E_max: mean and max |f - c| along the output segments)"
  printf '%-18s %9s %7s %8s %10s %10s %8s\n' run polylines closed points E_avg E_max seconds
  for name in bunny-torus bunny-torus-plm bunny-torus-plm10; do
    f="out/$name.json"
    printf '%-18s %9s %7s %8s %10.3g %10.3g %8.3f\n' "$name" \
      "$(json_number "$f" polylines)" "$(json_number "$f" closed_polylines)" \
      "$(json_number "$f" points)" "$(json_number "$f" e_avg)" "$(json_number "$f" e_max)" \
      "$(json_number "$f" total)"
  done
  echo
  echo "Polylines (OBJ, one 'o iso_<k>' group per isovalue), stats (JSON), the bands and"
  echo "two pictures are in out/:"
  ls -l out/bunny-torus*.obj out/bunny-torus*.json out/bunny-torus*.png
  ls out/bunny-torus-slice
}

main() {
  install_deps
  build
  fetch_meshes
  start_server
  extract
  slice
  compare_local
  metrics_and_stop
  summary
}

main "$@"
