#!/bin/sh
# The main job (the README's first command): installs the packages, builds the
# CLI, fetches real meshes, slices the Stanford bunny along isolines of the
# paper's torus function (its Table 2 setting: c = 2, 3, 4, 10 samples per
# edge, mesh normalized to [-1,1]^3) with the power-diagram method and with two
# piecewise-linear baselines, and prints their errors side by side.
# Works with sh or bash, as root (or with sudo) on a bare Debian 12 machine.
#
# Outputs in out/:
#   bunny-torus.obj / .json        power-diagram isolines and their stats
#   bunny-torus.png                a picture of the bunny with its isolines
#   bunny-torus-plm.obj / .json    linear interpolation on the mesh
#   bunny-torus-plm10.obj / .json  linear interpolation, edges split 10 times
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

step() { printf '\n== %s\n' "$*"; }

install_deps() {
  step "Installing dependencies"
  sh deploy/install-deps.sh
}

build() {
  step "Building isoslice ($BUILD_DIR)"
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release
  ninja -C "$BUILD_DIR" -j "$JOBS" isoslice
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
    --out "out/$name.obj" --stats "out/$name.json" "$@"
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
  echo "Polylines (OBJ, one 'o iso_<k>' group per isovalue), stats (JSON) and a picture are in out/:"
  ls -l out/bunny-torus*.obj out/bunny-torus*.json out/bunny-torus.png
}

main() {
  install_deps
  build
  fetch_meshes
  extract
  summary
}

main "$@"
