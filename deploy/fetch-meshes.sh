#!/bin/sh
# Unpacks the real test meshes that Debian's libcgal-demo package ships
# (data/meshes/*.off inside /usr/share/doc/libcgal-dev/data.tar.gz) into a flat
# directory: DEST/bunny00.off, DEST/bear.off, DEST/elephant.off, ...
#
# Usage: deploy/fetch-meshes.sh [DEST]   (default: data/meshes in the repo root)
# Idempotent: does nothing if DEST already holds the unpacked meshes.
set -eu

ARCHIVE=/usr/share/doc/libcgal-dev/data.tar.gz
ROOT=$(CDPATH='' cd -- "$(dirname -- "$0")/.." && pwd)
DEST=${1:-"$ROOT/data/meshes"}
STAMP="$DEST/.fetch-meshes-done"

if [ -f "$STAMP" ] && [ -f "$DEST/bunny00.off" ]; then
  echo "fetch-meshes: meshes already in $DEST"
  exit 0
fi

if ! dpkg-query -W -f='${Status}' libcgal-demo 2>/dev/null | grep -q "install ok installed" ||
   [ ! -r "$ARCHIVE" ]; then
  echo "fetch-meshes: $ARCHIVE not found: the libcgal-demo package is missing;" \
       "run deploy/install-deps.sh first" >&2
  exit 1
fi

mkdir -p "$DEST"
# Extract into a private scratch directory first so that an interrupted run
# never leaves a half-filled DEST that looks complete.
TMP=$(mktemp -d "${TMPDIR:-/tmp}/fetch-meshes.XXXXXX")
trap 'rm -rf "$TMP"' EXIT INT TERM
# Only the top-level meshes: data/meshes/NAME.off (no subdirectories).
tar -xzf "$ARCHIVE" -C "$TMP" --wildcards --no-wildcards-match-slash 'data/meshes/*.off'

count=0
for f in "$TMP"/data/meshes/*.off; do
  [ -f "$f" ] || continue
  mv -f "$f" "$DEST/"
  count=$((count + 1))
done
if [ "$count" -eq 0 ]; then
  echo "fetch-meshes: no data/meshes/*.off files in $ARCHIVE" >&2
  exit 1
fi
touch "$STAMP"
echo "fetch-meshes: unpacked $count meshes into $DEST"
