"""A second-language client of isoslice.v1, written from the .proto alone.

Usage: extract_client.py STUB_DIR HOST:PORT MESH.off LOCAL_LINES.obj

Streams the mesh in MeshChunk messages, runs an extract job with an
expression field, and checks the polylines it gets back:
  - the stream has JobAccepted first and JobSummary last;
  - every point lies on its isoline (|f(p) - c| small, f evaluated here);
  - the polylines equal, number for number, the ones the C++ CLI wrote in
    local mode (LOCAL_LINES.obj);
  - ListFunctions lists the paper's built-ins.
Exits non-zero with a message on the first failed check.
"""
import math
import sys

sys.path.insert(0, sys.argv[1])
import grpc  # noqa: E402
from isoslice.v1 import isoslice_pb2 as pb  # noqa: E402
from isoslice.v1 import isoslice_pb2_grpc as pb_grpc  # noqa: E402

EXPRESSION = "x^2 + 2*y^2 + 0.5*z"
ISOVALUES = [0.1, 0.4]


def field(x, y, z):
    return x * x + 2 * y * y + 0.5 * z


def fail(message):
    print("python client: FAIL: " + message, file=sys.stderr)
    sys.exit(1)


def read_off(path):
    words = open(path).read().split()
    if words[0] != "OFF":
        fail(path + " is not an OFF file")
    nv, nf = int(words[1]), int(words[2])
    pos = [float(w) for w in words[4:4 + 3 * nv]]
    rest = words[4 + 3 * nv:]
    tris = []
    for f in range(nf):
        k = int(rest[4 * f])
        if k != 3:
            fail("only triangles expected")
        tris += [int(rest[4 * f + 1]), int(rest[4 * f + 2]), int(rest[4 * f + 3])]
    return pos, tris


def read_obj_polylines(path):
    """Point lists of the 'l' elements, in file order (closed repeat the first)."""
    verts, lines = [], []
    for line in open(path):
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            verts.append(tuple(float(w) for w in parts[1:4]))
        elif parts[0] == "l":
            lines.append([verts[int(i) - 1] for i in parts[1:]])
    return lines


def job_inputs(pos, tris, chunk=3000):
    header = pb.JobHeader(
        mesh=pb.MeshInfo(num_vertices=len(pos) // 3, num_faces=len(tris) // 3),
        field=pb.FieldDescription(expression=pb.ExpressionField(expression=EXPRESSION)),
        isovalues=ISOVALUES,
        outputs=pb.Outputs(polylines=True),
        mesh_name="python-client-mesh",
    )
    yield pb.JobInput(header=header)
    for begin in range(0, len(pos), chunk):
        yield pb.JobInput(mesh=pb.MeshChunk(array=pb.MeshChunk.POSITIONS, offset=begin,
                                            values_f64=pos[begin:begin + chunk]))
    for begin in range(0, len(tris), chunk):
        yield pb.JobInput(mesh=pb.MeshChunk(array=pb.MeshChunk.INDICES, offset=begin,
                                            indices=tris[begin:begin + chunk]))


def main():
    target, mesh_path, local_obj = sys.argv[2], sys.argv[3], sys.argv[4]
    pos, tris = read_off(mesh_path)
    channel = grpc.insecure_channel(target)
    stub = pb_grpc.IsosliceStub(channel)

    kinds, polylines, summary = [], [], None
    for out in stub.Run(job_inputs(pos, tris), timeout=120):
        kind = out.WhichOneof("kind")
        kinds.append(kind)
        if kind == "polylines":
            polylines.extend(out.polylines.polylines)
        elif kind == "summary":
            summary = out.summary
    if not kinds or kinds[0] != "accepted":
        fail("first message is %r, expected 'accepted'" % (kinds[:1],))
    if kinds[-1] != "summary" or summary is None:
        fail("last message is %r, expected 'summary'" % (kinds[-1:],))
    if summary.polylines != len(polylines) or not polylines:
        fail("summary counts %d polylines, stream carried %d" % (summary.polylines, len(polylines)))

    worst = 0.0
    for p in polylines:
        if p.iso >= len(ISOVALUES) or len(p.points) % 3:
            fail("malformed polyline")
        c = ISOVALUES[p.iso]
        for i in range(0, len(p.points), 3):
            worst = max(worst, abs(field(*p.points[i:i + 3]) - c))
    if worst > 1e-5:
        fail("a point is %.3g off its isoline" % worst)

    local = read_obj_polylines(local_obj)
    if len(local) != len(polylines):
        fail("%d polylines over the network, %d in local mode" % (len(polylines), len(local)))
    for k, (p, q) in enumerate(zip(polylines, local)):
        pts = [tuple(p.points[i:i + 3]) for i in range(0, len(p.points), 3)]
        if p.closed:
            pts.append(pts[0])
        if pts != q:
            fail("polyline %d differs from local mode" % k)

    names = {f.name for f in stub.ListFunctions(pb.ListFunctionsRequest(), timeout=30).functions}
    for needed in ("torus", "ellipsoid", "bean"):
        if needed not in names:
            fail("ListFunctions lacks %r" % needed)

    print("python client: ok: %d polylines, max |f - c| %.2g, identical to local mode, %d functions"
          % (len(polylines), worst, len(names)))


if __name__ == "__main__":
    main()
