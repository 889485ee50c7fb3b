#!/bin/sh
# Proves a refactor or speed change left the outputs alone: runs the same
# corpus through two builds of the CLI and compares every output byte for
# byte. The corpus: bear, elephant and holes (libcgal-demo, normalized) with
# seven of the paper's functions, power and PLM (42 extractions), plus cuts
# of bear, elephant-with-holes, holes and the bunny (4 slices, every band,
# the seam labels and isolines).
# Usage: sh tests/bench/compare-outputs.sh OLD_ISOSLICE NEW_ISOSLICE [MESH_DIR]
set -eu
if [ $# -lt 2 ]; then
  echo "usage: $0 OLD_ISOSLICE NEW_ISOSLICE [MESH_DIR]" >&2
  exit 2
fi
OLD=$1
NEW=$2
DATA=${3:-data/meshes}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

# untimed A B: the two stats/cut JSON files agree but for timings and threads.
UNTIMED="$TMP/untimed.py"
cat >"$UNTIMED" <<'PY'
import json, sys
def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if k != "threads" and "seconds" not in k}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v
a, b = (strip(json.load(open(f))) for f in sys.argv[1:3])
sys.exit(0 if a == b else 1)
PY

cases=0
diffs=0
# compare NAME: the files of $TMP/old/NAME and $TMP/new/NAME, minus timings.
compare() {
  cases=$((cases + 1))
  for f in $(cd "$TMP/old/$1" && ls); do
    case "$f" in
      *.json) python3 "$UNTIMED" "$TMP/old/$1/$f" "$TMP/new/$1/$f" && continue ;;
      *) cmp -s "$TMP/old/$1/$f" "$TMP/new/$1/$f" && continue ;;
    esac
    echo "DIFF $1/$f"
    diffs=$((diffs + 1))
  done
}

for mesh in bear elephant holes; do
  for fn in "ellipsoid 0.02" "torus 3" "bean 0.5" "klein 0" "conic 0" "quatrefoil 0" "mobius 0"; do
    set -- $fn
    for method in power plm; do
      name="$mesh-$1-$method"
      for side in old new; do
        bin=$OLD; [ "$side" = new ] && bin=$NEW
        mkdir -p "$TMP/$side/$name"
        "$bin" extract --mesh "$DATA/$mesh.off" --normalize --field "$1" --iso "$2" --method "$method" \
          --out "$TMP/$side/$name/lines.obj" --stats "$TMP/$side/$name/stats.json" --quiet
      done
      compare "$name"
    done
  done
done
for c in "bear torus 3" "elephant-with-holes klein 0" "holes quatrefoil 0" "bunny00 torus 2,3,4"; do
  set -- $c
  name="slice-$1-$2"
  for side in old new; do
    bin=$OLD; [ "$side" = new ] && bin=$NEW
    "$bin" slice --mesh "$DATA/$1.off" --normalize --field "$2" --iso "$3" --seam-mesh \
      --out-dir "$TMP/$side/$name" --quiet
  done
  compare "$name"
done
echo "compare-outputs: $cases cases, $diffs files differ"
[ "$diffs" -eq 0 ]
