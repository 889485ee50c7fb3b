#!/bin/bash
# A Python client, with stubs generated here from proto/ by Debian's protoc
# and grpc_python_plugin, runs an extract job against a real server and
# checks the polylines against the C++ CLI's local mode.
# Usage: python_client_test.sh BIN_DIR SOURCE_DIR
set -euo pipefail
BIN=$1
SRC=$2
PY=/usr/bin/python3   # Debian's python3-grpcio lives here, not in other interpreters
. "$SRC/tests/test_lib.sh"
WORK=$(mktemp -d)
cleanup() {
  stop_spawned_servers 30 TERM
  rm -rf "$WORK"
}
trap cleanup EXIT

protoc --proto_path="$SRC/proto" --python_out="$WORK" --grpc_out="$WORK" \
  --plugin=protoc-gen-grpc=/usr/bin/grpc_python_plugin "$SRC/proto/isoslice/v1/isoslice.proto"
touch "$WORK/isoslice/__init__.py" "$WORK/isoslice/v1/__init__.py"

# A UV sphere of radius 0.9, as OFF.
"$PY" - "$WORK/sphere.off" <<'PYEOF'
import math, sys
nu, nv = 48, 24
verts = [(0.0, 0.0, 0.9)]
for i in range(1, nv):
    t = math.pi * i / nv
    for j in range(nu):
        p = 2 * math.pi * j / nu
        verts.append((0.9 * math.sin(t) * math.cos(p), 0.9 * math.sin(t) * math.sin(p), 0.9 * math.cos(t)))
verts.append((0.0, 0.0, -0.9))
faces = []
ring = lambda i, j: 1 + (i - 1) * nu + j % nu
for j in range(nu):
    faces.append((0, ring(1, j), ring(1, j + 1)))
for i in range(1, nv - 1):
    for j in range(nu):
        a, b, c, d = ring(i, j), ring(i + 1, j), ring(i + 1, j + 1), ring(i, j + 1)
        faces += [(a, b, c), (a, c, d)]
s = len(verts) - 1
for j in range(nu):
    faces.append((ring(nv - 1, j), s, ring(nv - 1, j + 1)))
with open(sys.argv[1], "w") as f:
    f.write("OFF\n%d %d 0\n" % (len(verts), len(faces)))
    for v in verts:
        f.write("%r %r %r\n" % v)
    for a, b, c in faces:
        f.write("3 %d %d %d\n" % (a, b, c))
PYEOF

"$BIN/isoslice" extract --mesh "$WORK/sphere.off" --field 'x^2 + 2*y^2 + 0.5*z' \
  --iso 0.1,0.4 --out "$WORK/local.obj" --quiet

spawn_server "$(basename "$0")" "$BIN/isoslice-server" "$WORK/server.log" "$WORK/ports" 200 \
  --listen=127.0.0.1:0 --metrics_listen=
PORT=$(port_in "$WORK/ports" grpc)

"$PY" "$SRC/tests/python_client/extract_client.py" "$WORK" "127.0.0.1:$PORT" \
  "$WORK/sphere.off" "$WORK/local.obj"
