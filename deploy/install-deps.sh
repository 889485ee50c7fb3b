#!/bin/sh
# Installs every Debian 12 package isoslice needs to build, test and run.
# Works on a bare minimal system: as root it calls apt-get directly,
# otherwise through sudo. Idempotent; safe to run on every invocation.
set -eu

PACKAGES="
  ca-certificates git build-essential cmake ninja-build pkg-config
  clang libclang-rt-dev
  libcgal-dev libgmp-dev libmpfr-dev libboost-dev libeigen3-dev
  libspdlog-dev libfmt-dev libabsl-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libcairo2-dev
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc libcpp-httplib-dev
  python3 python3-grpcio python3-protobuf
  libcgal-demo
"

missing=""
for p in $PACKAGES; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done
[ -z "$missing" ] && exit 0

if [ "$(id -u)" -eq 0 ]; then
  SUDO=""
elif command -v sudo >/dev/null 2>&1; then
  SUDO="sudo"
else
  echo "install-deps: missing packages:$missing; need root or sudo to install them" >&2
  exit 1
fi

echo "install-deps: installing:$missing"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
# shellcheck disable=SC2086
$SUDO apt-get install -y -q --no-install-recommends $missing
