#!/bin/sh
# Writes the benchmark torus as OFF: R = 0.6, r = 0.25, NU x NV quads split
# in two, so 2 NU NV faces and NU NV vertices.
# Usage: sh deploy/gen-torus.sh NU NV OUT.off
set -eu
[ $# -eq 3 ] || { echo "usage: gen-torus.sh NU NV OUT.off" >&2; exit 2; }
awk -v nu="$1" -v nv="$2" 'BEGIN {
  pi = atan2(0, -1); R = 0.6; r = 0.25
  printf "OFF\n%d %d 0\n", nu * nv, 2 * nu * nv
  for (i = 0; i < nu; i++) {
    u = 2 * pi * i / nu
    for (j = 0; j < nv; j++) {
      v = 2 * pi * j / nv
      printf "%.17g %.17g %.17g\n", (R + r * cos(v)) * cos(u), (R + r * cos(v)) * sin(u), r * sin(v)
    }
  }
  for (i = 0; i < nu; i++)
    for (j = 0; j < nv; j++) {
      a = i * nv + j; b = ((i + 1) % nu) * nv + j
      c = ((i + 1) % nu) * nv + (j + 1) % nv; d = i * nv + (j + 1) % nv
      printf "3 %d %d %d\n3 %d %d %d\n", a, b, c, a, c, d
    }
}' >"$3"
