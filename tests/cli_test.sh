#!/usr/bin/env bash
# End-to-end checks of the isoslice CLI: bad input gives exit 2 and one
# "isoslice: error:" line; a good run writes the documented OBJ and stats;
# the OBJ does not depend on the thread count.
#
# Usage: bash tests/cli_test.sh BIN_DIR [TEST_DATA_DIR]
set -u

if [ $# -lt 1 ]; then
  echo "usage: $0 BIN_DIR [TEST_DATA_DIR]" >&2
  exit 2
fi
BIN="$1/isoslice"
DATA="${2:-}"
. "$(dirname "$0")/test_lib.sh"
require_executables cli_test "$BIN"

TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

# ---- Inputs ----------------------------------------------------------------

# A UV sphere of radius 1: 16 rings, 32 segments.
uv_sphere_obj 16 32 1 0 >"$TMP/sphere.obj"

printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n' >"$TMP/index_out_of_range.obj"
printf 'v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n' >"$TMP/nan.obj"
printf 'v 0 0 zero\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$TMP/malformed.obj"
printf 'OFF\n3 1 0\n0 0 0\n1 0 0\n' >"$TMP/truncated.off"
printf 'not a mesh\n' >"$TMP/mesh.xyz"

SPHERE="$TMP/sphere.obj"
GOOD=(--mesh "$SPHERE" --field z --iso 0.5 --out "$TMP/good.obj")

# ---- Bad input ---------------------------------------------------------------

expect_bad_input "no arguments" "command"
expect_bad_input "unknown subcommand" "unknown command" frobnicate
expect_bad_input "unknown top-level option" "unknown option" --frobnicate
expect_bad_input "unknown flag" "unknown flag '--bogus'" extract "${GOOD[@]}" --bogus 1
expect_bad_input "missing --out" "missing --out" extract --mesh "$SPHERE" --field z --iso 0
expect_bad_input "missing --mesh" "missing --mesh" extract --field z --iso 0 --out "$TMP/x.obj"
expect_bad_input "missing --field" "missing --field" extract --mesh "$SPHERE" --iso 0 --out "$TMP/x.obj"
expect_bad_input "missing --iso" "missing --iso" extract --mesh "$SPHERE" --field z --out "$TMP/x.obj"
expect_bad_input "flag without value" "--out needs a value" extract --mesh "$SPHERE" --field z --iso 0 --out
expect_bad_input "flag followed by flag" "--mesh needs a value" extract --mesh --field z --iso 0 --out "$TMP/x.obj"
expect_bad_input "repeated flag" "more than once" extract "${GOOD[@]}" --iso 1
expect_bad_input "bad number in --iso" "'abc' is not a finite number" extract --mesh "$SPHERE" --field z --iso 0.5,abc --out "$TMP/x.obj"
expect_bad_input "empty item in --iso" "empty value" extract --mesh "$SPHERE" --field z --iso 1,,2 --out "$TMP/x.obj"
expect_bad_input "NaN in --iso" "not a finite number" extract --mesh "$SPHERE" --field z --iso nan --out "$TMP/x.obj"
expect_bad_input "trailing junk in --iso" "not a finite number" extract --mesh "$SPHERE" --field z --iso 0.5x --out "$TMP/x.obj"
expect_bad_input "non-integer --samples" "--samples" extract "${GOOD[@]}" --samples ten
expect_bad_input "negative --samples" "--samples" extract "${GOOD[@]}" --samples -3
expect_bad_input "bad --threads" "--threads" extract "${GOOD[@]}" --threads 1.5
expect_bad_input "bad --tolerance" "--tolerance" extract "${GOOD[@]}" --tolerance -1
expect_bad_input "bad --method" "--method" extract "${GOOD[@]}" --method cubic
expect_bad_input "zero --plm-subdivisions" "--plm-subdivisions" extract "${GOOD[@]}" --method plm --plm-subdivisions 0
expect_bad_input "--samples with plm" "--samples applies" extract "${GOOD[@]}" --method plm --samples 4
expect_bad_input "--plm-subdivisions with power" "needs --method plm" extract "${GOOD[@]}" --plm-subdivisions 4
expect_bad_input "value given to a switch" "takes no value" extract "${GOOD[@]}" --quiet=yes
expect_bad_input "stray argument" "unexpected argument" extract "${GOOD[@]}" extra
expect_bad_input "missing mesh file" "nonexistent" extract --mesh "$TMP/nonexistent.obj" --field z --iso 0 --out "$TMP/x.obj"
expect_bad_input "unsupported mesh format" "" extract --mesh "$TMP/mesh.xyz" --field z --iso 0 --out "$TMP/x.obj"
expect_bad_input "malformed mesh" "" extract --mesh "$TMP/malformed.obj" --field z --iso 0 --out "$TMP/x.obj"
expect_bad_input "truncated mesh" "" extract --mesh "$TMP/truncated.off" --field z --iso 0 --out "$TMP/x.obj"
expect_bad_input "index out of range" "9|range" extract --mesh "$TMP/index_out_of_range.obj" --field z --iso 0 --out "$TMP/x.obj"
expect_bad_input "NaN coordinates" "nan|finite|number" extract --mesh "$TMP/nan.obj" --field z --iso 0 --out "$TMP/x.obj"
expect_bad_input "bad expression" "position" extract --mesh "$SPHERE" --field 'sin(x' --iso 0 --out "$TMP/x.obj"
expect_bad_input "bad expression operator" "position" extract --mesh "$SPHERE" --field 'x + * y' --iso 0 --out "$TMP/x.obj"
expect_bad_input "misspelt builtin" "isoslice functions" extract --mesh "$SPHERE" --field toruss --iso 0 --out "$TMP/x.obj"
expect_bad_input "output directory missing" "does not exist" extract --mesh "$SPHERE" --field z --iso 0 --out "$TMP/no/such/dir/x.obj"
expect_bad_input "unexpected argument to functions" "unexpected argument" functions extra

# Every file in the shared test data either works or is rejected cleanly:
# exit 0 or 2, at most one stderr line, never a crash.
if [ -n "$DATA" ] && [ -d "$DATA" ]; then
  for mesh in "$DATA"/*.obj "$DATA"/*.off "$DATA"/*.ply "$DATA"/*.stl; do
    [ -f "$mesh" ] || continue
    run extract --mesh "$mesh" --field 'x + 2*y - z' --iso 0.25 --out "$TMP/data.obj" --quiet
    lines=$(wc -l <"$TMP/stderr")
    if { [ "$rc" -eq 0 ] || [ "$rc" -eq 2 ]; } && [ "$lines" -le 1 ]; then
      pass "test data $(basename "$mesh") (exit $rc)"
    else
      fail "test data $(basename "$mesh")" "exit $rc, $lines stderr lines" \
        "stderr: $(head -c 400 "$TMP/stderr")"
    fi
  done
fi

# ---- Help and listings -------------------------------------------------------

expect_ok "--help" --help && check "--help mentions extract" grep -q "isoslice extract" "$TMP/stdout"
expect_ok "extract --help" extract --help &&
  check "extract --help documents --normalize" grep -q -- "--normalize" "$TMP/stdout"
expect_ok "--version" --version && check "--version format" grep -Eq '^isoslice [0-9]' "$TMP/stdout"
expect_ok "functions" functions && check "functions lists torus" grep -q '^torus ' "$TMP/stdout"

# ---- A plane section of the sphere: known answer -------------------------------

# z = 0.5 cuts the sphere in one circle; z is linear, so every output point
# lies on the plane to within the refinement tolerance.
if expect_ok "extract z=0.5 on a sphere" extract --mesh "$SPHERE" --field z --iso 0.5 \
  --out "$TMP/plane.obj" --stats "$TMP/plane.json"; then
  check "summary printed" grep -q "polylines" "$TMP/stdout"
  check "OBJ has group iso_0" grep -qx "o iso_0" "$TMP/plane.obj"
  check "OBJ has the isovalue comment" grep -qx "# isovalue 0 = 0.5" "$TMP/plane.obj"
  check "OBJ has v lines" grep -q "^v " "$TMP/plane.obj"
  check "OBJ has one l line" test "$(grep -c '^l ' "$TMP/plane.obj")" -eq 1
  check "the polyline is closed (first index repeated)" \
    awk '/^l / { if ($2 != $NF || NF < 5) bad = 1; n++ } END { exit (n == 1 && !bad) ? 0 : 1 }' \
    "$TMP/plane.obj"
  check "points lie on z = 0.5" \
    awk '/^v / { d = $4 - 0.5; if (d < 0) d = -d; if (d > 1e-6) bad = 1; n++ }
         END { exit (n > 20 && !bad) ? 0 : 1 }' "$TMP/plane.obj"
  # On the faceted sphere the circle is a little inside radius sqrt(0.75).
  check "points lie near radius sqrt(0.75)" \
    awk '/^v / { r = sqrt($2 * $2 + $3 * $3); if (r > 0.8661 || r < 0.84) bad = 1 }
         END { exit bad ? 1 : 0 }' "$TMP/plane.obj"
  for key in mesh field method samples isovalues faces vertices edges crossed_faces polylines \
    closed_polylines points degenerate_faces faces_at_isovalue crossings singular_points \
    hidden_components unresolved_regions unconverged_points nan_points nan_faces \
    field_evaluations threads seconds sampling power_diagram refinement chaining total \
    e_avg e_max distance_bound per_isovalue; do
    grep -q "\"$key\": " "$TMP/plane.json" || fail "stats JSON has key $key"
  done
  check "stats JSON counts one closed polyline" grep -q '"closed_polylines": 1,' "$TMP/plane.json"
  check "stats JSON faces = 960" grep -q '"faces": 960,' "$TMP/plane.json"
  if command -v python3 >/dev/null 2>&1 && python3 -c 'import json' 2>/dev/null; then
    check "stats JSON parses" python3 -c 'import json, sys; json.load(open(sys.argv[1]))' \
      "$TMP/plane.json"
  fi
fi

# ---- A curved field: several isovalues, methods, determinism -----------------

CURVED=(--mesh "$SPHERE" --field '(x^2 + y^2 - 0.5)^3 - x^2*y^3 + z' --iso=-0.2,0,0.3)
if expect_ok "extract threads=1" extract "${CURVED[@]}" --samples 6 --threads 1 --out "$TMP/t1.obj" \
  --stats "$TMP/t1.json" --quiet; then
  check "--quiet prints nothing" test ! -s "$TMP/stdout"
  check "every isovalue has a group" \
    test "$(grep -c '^o iso_[012]$' "$TMP/t1.obj")" -eq 3
  if expect_ok "extract threads=2" extract "${CURVED[@]}" --samples 6 --threads 2 --out "$TMP/t2.obj" --quiet
  then
    check "threads 1 and 2 give byte-identical OBJ" cmp -s "$TMP/t1.obj" "$TMP/t2.obj"
  fi
  if expect_ok "extract threads=3" extract "${CURVED[@]}" --samples 6 --threads 3 --out "$TMP/t3.obj" --quiet
  then
    check "threads 1 and 3 give byte-identical OBJ" cmp -s "$TMP/t1.obj" "$TMP/t3.obj"
  fi
fi
if expect_ok "extract --method plm" extract "${CURVED[@]}" --method plm --plm-subdivisions 2 \
  --out "$TMP/plm.obj" --stats "$TMP/plm.json" --quiet; then
  check "plm stats record the method" grep -q '"method": "plm",' "$TMP/plm.json"
  if expect_ok "extract --method plm threads=1" extract "${CURVED[@]}" --method plm \
    --plm-subdivisions 2 --threads 1 --out "$TMP/plm1.obj" --quiet; then
    check "plm: threads 1 and all give byte-identical OBJ" cmp -s "$TMP/plm.obj" "$TMP/plm1.obj"
  fi
fi
expect_ok "extract --normalize with a builtin and --flag=value" extract --mesh="$SPHERE" \
  --normalize --field=torus --iso=2,3 --out="$TMP/torus.obj" --quiet

# Isovalues with no isoline still get their (empty) group.
if expect_ok "extract an isovalue outside the range" extract --mesh "$SPHERE" --field z \
  --iso 5 --out "$TMP/empty.obj" --quiet; then
  check "empty group written" grep -qx "o iso_0" "$TMP/empty.obj"
  check "no l lines" test "$(grep -c '^l ' "$TMP/empty.obj")" -eq 0
fi

# ---- Field kinds other than expressions -------------------------------------
NV=$(grep -c '^v ' "$SPHERE")
awk '/^v /{print $4}' "$SPHERE" >"$TMP/z.txt"                # f = z at every vertex
head -n $((NV - 1)) "$TMP/z.txt" >"$TMP/short.txt"
{ head -n $((NV - 1)) "$TMP/z.txt"; echo nan; } >"$TMP/nan.txt"
if expect_ok "extract --field-vertex-values" extract --mesh "$SPHERE" \
  --field-vertex-values "$TMP/z.txt" --iso 0.5 --out "$TMP/vv.obj" --quiet; then
  check "vertex values of z: one closed loop" test "$(grep -c '^l ' "$TMP/vv.obj")" -eq 1
fi
expect_bad_input "vertex values: wrong count" "$((NV - 1)).*$NV|$NV.*$((NV - 1))" extract \
  --mesh "$SPHERE" --field-vertex-values "$TMP/short.txt" --iso 0.5 --out "$TMP/x.obj"
expect_bad_input "vertex values: NaN" "nan|finite" extract --mesh "$SPHERE" \
  --field-vertex-values "$TMP/nan.txt" --iso 0.5 --out "$TMP/x.obj"
printf 'dims 0 4 4\norigin 0 0 0\nspacing 1 1 1\ndata g.raw\n' >"$TMP/zero.grid"
expect_bad_input "grid: zero dims" "dim" extract --mesh "$SPHERE" --field-grid "$TMP/zero.grid" \
  --iso 0 --out "$TMP/x.obj"
printf 'dims 4 4 4\norigin 0 0 0\nspacing 1 -1 1\ndata g.raw\n' >"$TMP/neg.grid"
expect_bad_input "grid: negative spacing" "spacing" extract --mesh "$SPHERE" \
  --field-grid "$TMP/neg.grid" --iso 0 --out "$TMP/x.obj"
expect_bad_input "geodesic: source out of range" "99999" extract --mesh "$SPHERE" \
  --field-geodesic 99999 --iso 0.5 --out "$TMP/x.obj"
if [ -n "$DATA" ]; then
  expect_bad_input "udf: empty point cloud" "empty|no point" extract --mesh "$SPHERE" \
    --field-udf "$DATA/udf_empty.xyz" --iso 0.1 --out "$TMP/x.obj"
  expect_bad_input "sdf: reference mesh fails to load" "sdf_bad_index" extract --mesh "$SPHERE" \
    --field-sdf "$DATA/sdf_bad_index.off" --iso 0 --out "$TMP/x.obj"
  if expect_ok "extract --field-udf" extract --mesh "$SPHERE" --field-udf "$DATA/udf_square.xyz" \
    --iso 0.2 --out "$TMP/udf.obj" --quiet; then
    check "udf output has polylines or an empty group" grep -qx "o iso_0" "$TMP/udf.obj"
  fi
fi
expect_bad_input "sdf: missing reference mesh" "nowhere" extract --mesh "$SPHERE" \
  --field-sdf "$TMP/nowhere.off" --iso 0 --out "$TMP/x.obj"
if expect_ok "extract --field-geodesic" extract --mesh "$SPHERE" --field-geodesic 0 --iso 0.5 \
  --out "$TMP/geo.obj" --quiet; then
  check "geodesic from one vertex: one closed loop" test "$(grep -c '^l ' "$TMP/geo.obj")" -eq 1
fi
expect_bad_input "two field flags" "both" extract --mesh "$SPHERE" --field z \
  --field-geodesic 0 --iso 0.5 --out "$TMP/x.obj"
expect_bad_input "--normalize with a spatial field" "normalize" extract --mesh "$SPHERE" \
  --normalize --field-sdf "$SPHERE" --iso 0 --out "$TMP/x.obj"

# ---- Pictures ----------------------------------------------------------------
if expect_ok "extract --png" extract --mesh "$SPHERE" --field z --iso 0.5 --out "$TMP/p.obj" \
  --png "$TMP/p.png" --view top --size 200x150 --quiet; then
  check "the picture is a PNG" sh -c "head -c 8 '$TMP/p.png' | od -An -c | grep -q 'P   N   G'"
fi
if expect_ok "render --mesh --lines" render --mesh "$SPHERE" --lines "$TMP/p.obj" --out "$TMP/r.png" \
  --view front; then
  check "render wrote a PNG" test -s "$TMP/r.png"
fi
expect_bad_input "render: unknown view" "view" render --mesh "$SPHERE" --out "$TMP/r.png" --view sideways
expect_bad_input "render: neither mesh nor slice" "mesh" render --out "$TMP/r.png"

# ---- Slicing -----------------------------------------------------------------
if expect_ok "slice one isovalue" slice --mesh "$SPHERE" --field z --iso 0.2 --out-dir "$TMP/sl1" \
  --png "$TMP/sl1.png" --quiet; then
  check "below.obj written" test -s "$TMP/sl1/below.obj"
  check "above.obj written" test -s "$TMP/sl1/above.obj"
  check "isolines.obj written" grep -qx "o iso_0" "$TMP/sl1/isolines.obj"
  check "cut.json has the minimum angle" grep -q '"min_angle_degrees"' "$TMP/sl1/cut.json"
  check "slice picture written" test -s "$TMP/sl1.png"
fi
if expect_ok "slice summary" slice --mesh "$SPHERE" --field z --iso 0.2 --out-dir "$TMP/sl2"; then
  check "slice summary names its files" grep -q "^wrote   $TMP/sl2/below.obj\$" "$TMP/stdout"
  check "slice summary has no empty 'wrote' line" sh -c "! grep -Eq '^wrote +\$' '$TMP/stdout'"
fi
if expect_ok "slice three isovalues as PLY" slice --mesh "$SPHERE" --field z --iso -0.5,0,0.5 \
  --out-dir "$TMP/sl3" --format ply --quiet; then
  check "band-0 .. band-3 written" test -s "$TMP/sl3/band-0.ply" -a -s "$TMP/sl3/band-3.ply"
  if expect_ok "render a slice folder" render --slice "$TMP/sl3" --out "$TMP/sl3.png"; then
    check "slice render wrote a PNG" test -s "$TMP/sl3.png"
  fi
fi
# The seam mesh: every band's faces in one mesh, labelled with their band.
if expect_ok "slice --seam-mesh (OBJ)" slice --mesh "$SPHERE" --field z --iso 0.2 --out-dir "$TMP/seam1" \
  --seam-mesh --quiet; then
  faces_below=$(grep -c '^f ' "$TMP/seam1/below.obj")
  faces_above=$(grep -c '^f ' "$TMP/seam1/above.obj")
  check "seam mesh has every band's faces" \
    test "$(grep -c '^f ' "$TMP/seam1/seam-mesh.obj")" -eq $((faces_below + faces_above))
  check "seam mesh groups band_0 then band_1" \
    test "$(grep '^g ' "$TMP/seam1/seam-mesh.obj" | tr '\n' ' ')" = "g band_0 g band_1 "
  check "seam mesh labels: below's faces then above's" \
    test "$(uniq -c "$TMP/seam1/seam-mesh-bands.txt" | awk '{printf "%s:%s ", $2, $1}')" = \
    "0:$faces_below 1:$faces_above "
  verts_below=$(grep -c '^v ' "$TMP/seam1/below.obj")
  verts_above=$(grep -c '^v ' "$TMP/seam1/above.obj")
  check "seam vertices duplicated (one copy per band)" \
    test "$(grep -c '^v ' "$TMP/seam1/seam-mesh.obj")" -eq $((verts_below + verts_above))
fi
if expect_ok "slice --seam-mesh (PLY, three isovalues)" slice --mesh "$SPHERE" --field z \
  --iso -0.5,0,0.5 --out-dir "$TMP/seam3" --format ply --seam-mesh --quiet; then
  check "PLY seam mesh has a face property band" grep -aq '^property int band$' "$TMP/seam3/seam-mesh.ply"
  ply_faces=$(grep -a '^element face ' "$TMP/seam3/seam-mesh.ply" | awk '{print $3}')
  check "one band label per PLY face" test "$(wc -l < "$TMP/seam3/seam-mesh-bands.txt")" -eq "$ply_faces"
  check "labels are the bands 0..3 in order" \
    test "$(uniq "$TMP/seam3/seam-mesh-bands.txt" | tr '\n' ' ')" = "0 1 2 3 "
fi
expect_bad_input "--seam-mesh is for slice" "seam-mesh" extract --mesh "$SPHERE" --field z --iso 0 \
  --out "$TMP/x.obj" --seam-mesh
expect_bad_input "slice needs --out-dir" "out-dir" slice --mesh "$SPHERE" --field z --iso 0 \
  --out "$TMP/x.obj"
expect_bad_input "slice: bad --format" "format" slice --mesh "$SPHERE" --field z --iso 0 \
  --out-dir "$TMP/sl4" --format stl

echo
summary
