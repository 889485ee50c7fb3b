"""Soak and fault driver for isoslice-server (issue 14), run by deploy/run-soak.sh.

The script starts the server; this driver talks to it and reads its
/proc/PID/status. Phases:
  1. setup: small meshes generated here (UV sphere, icosphere, torus), a
     reference result per job from the CLI's local mode, a first call each;
  2. mixed load for --minutes: well-formed jobs (streamed and by cached
     mesh id) verified against the references, cancels mid-job and short
     deadlines, malformed input, stalled Run and UploadMesh calls, slow
     clients trickling requests to the metrics port, and /metrics scrapes;
  3. hostile burst: 100 hostile calls at once (stalled Run calls, stalled
     uploads announcing large meshes, malformed calls, trickling metrics
     clients) while a well-formed small job is sent once a second, each of
     which must be answered within 2 s;
  4. end: every call of this driver is over; the server's admitted calls
     must drop to 0, a last job must succeed, the process must be alive.
Well-formed traffic goes through a small TCP relay bound to --probe-source
(127.0.0.2), hostile traffic straight from 127.0.0.1, so that a server
limiting calls per peer address can tell them apart.

Every loop is bounded by the phase's end time; stalled calls are held for
--hold seconds (longer than the server's input idle timeout) unless the
server ends them first, which is recorded with its status code.
Prints a report, writes it as JSON (--json), exits 1 if a check failed.
"""
import argparse
import collections
import hashlib
import json
import math
import os
import random
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time

# The stubs directory comes first on the command line: import after it.
if __name__ == "__main__":
    for i, a in enumerate(sys.argv):
        if a == "--stubs" and i + 1 < len(sys.argv):
            sys.path.insert(0, sys.argv[i + 1])
        elif a.startswith("--stubs="):
            sys.path.insert(0, a.split("=", 1)[1])
import grpc  # noqa: E402
from isoslice.v1 import isoslice_pb2 as pb  # noqa: E402
from isoslice.v1 import isoslice_pb2_grpc as pb_grpc  # noqa: E402

OK = grpc.StatusCode.OK
INVALID = grpc.StatusCode.INVALID_ARGUMENT


def now():
    return time.monotonic()


# ---- meshes -----------------------------------------------------------------------------


def uv_sphere(nu, nv, r):
    verts = [(0.0, 0.0, r)]
    for i in range(1, nv):
        t = math.pi * i / nv
        for j in range(nu):
            p = 2 * math.pi * j / nu
            verts.append((r * math.sin(t) * math.cos(p), r * math.sin(t) * math.sin(p), r * math.cos(t)))
    verts.append((0.0, 0.0, -r))

    def ring(i, j):
        return 1 + (i - 1) * nu + j % nu
    faces = [(0, ring(1, j), ring(1, j + 1)) for j in range(nu)]
    for i in range(1, nv - 1):
        for j in range(nu):
            a, b, c, d = ring(i, j), ring(i + 1, j), ring(i + 1, j + 1), ring(i, j + 1)
            faces += [(a, b, c), (a, c, d)]
    s = len(verts) - 1
    faces += [(ring(nv - 1, j), s, ring(nv - 1, j + 1)) for j in range(nu)]
    return verts, faces


def icosphere(level, r):
    t = (1 + 5 ** 0.5) / 2
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
             (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
             (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5),
             (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]

    def unit(v):
        n = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        return (r * v[0] / n, r * v[1] / n, r * v[2] / n)
    verts = [unit(v) for v in verts]
    for _ in range(level):
        mid = {}

        def midpoint(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                va, vb = verts[a], verts[b]
                verts.append(unit(((va[0] + vb[0]) / 2, (va[1] + vb[1]) / 2, (va[2] + vb[2]) / 2)))
                mid[key] = len(verts) - 1
            return mid[key]
        new = []
        for a, b, c in faces:
            ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return verts, faces


def torus(nu, nv, big, small):
    verts = []
    for i in range(nu):
        u = 2 * math.pi * i / nu
        for j in range(nv):
            v = 2 * math.pi * j / nv
            verts.append(((big + small * math.cos(v)) * math.cos(u), (big + small * math.cos(v)) * math.sin(u),
                          small * math.sin(v)))
    faces = []
    for i in range(nu):
        for j in range(nv):
            a = i * nv + j
            b = ((i + 1) % nu) * nv + j
            c = ((i + 1) % nu) * nv + (j + 1) % nv
            d = i * nv + (j + 1) % nv
            faces += [(a, b, c), (a, c, d)]
    return verts, faces


def write_off(path, verts, faces):
    with open(path, "w") as f:
        f.write("OFF\n%d %d 0\n" % (len(verts), len(faces)))
        for v in verts:
            f.write("%r %r %r\n" % v)
        for a, b, c in faces:
            f.write("3 %d %d %d\n" % (a, b, c))


def flat(verts, faces):
    return [c for v in verts for c in v], [i for f in faces for i in f]


def mesh_chunks(pos, idx, chunk=3000, upload=False):
    """MeshChunk messages (wrapped for Run, or for UploadMesh)."""
    wrap = (lambda m: pb.UploadInput(mesh=m)) if upload else (lambda m: pb.JobInput(mesh=m))
    out = []
    for b in range(0, len(pos), chunk):
        out.append(wrap(pb.MeshChunk(array=pb.MeshChunk.POSITIONS, offset=b, values_f64=pos[b:b + chunk])))
    for b in range(0, len(idx), chunk):
        out.append(wrap(pb.MeshChunk(array=pb.MeshChunk.INDICES, offset=b, indices=idx[b:b + chunk])))
    return out


# ---- jobs and their references ---------------------------------------------------------


class Job:
    def __init__(self, name, mesh, expression, isovalues, method="power", samples=None, plm=None):
        self.name, self.expression, self.isovalues = name, expression, isovalues
        self.method, self.samples, self.plm = method, samples, plm
        self.verts, self.faces = mesh
        self.pos, self.idx = flat(self.verts, self.faces)
        self.mesh_id = None
        self.reference = None      # per isovalue: the CLI's polylines as point lists
        self.first_answer = None   # sha256 of the first server answer's polylines
        self.lock = threading.Lock()

    def options(self):
        o = pb.ExtractOptions(method=pb.PLM if self.method == "plm" else pb.POWER)
        if self.samples is not None:
            o.samples = self.samples
        if self.plm is not None:
            o.plm_subdivisions = self.plm
        return o

    def header(self, mesh_id=None):
        h = pb.JobHeader(field=pb.FieldDescription(expression=pb.ExpressionField(expression=self.expression)),
                         isovalues=self.isovalues, options=self.options(),
                         outputs=pb.Outputs(polylines=True), mesh_name="soak-" + self.name)
        if mesh_id:
            h.mesh_id = mesh_id
        else:
            h.mesh.CopyFrom(pb.MeshInfo(num_vertices=len(self.verts), num_faces=len(self.faces)))
        return h

    def inputs(self, by_id=False):
        if by_id and self.mesh_id:
            return [pb.JobInput(header=self.header(self.mesh_id))]
        return [pb.JobInput(header=self.header())] + self.chunks

    def cli_flags(self):
        flags = ["--field", self.expression, "--iso", ",".join(repr(c) for c in self.isovalues)]
        if self.method == "plm":
            flags += ["--method", "plm"]
        if self.samples is not None:
            flags += ["--samples", str(self.samples)]
        if self.plm is not None:
            flags += ["--plm-subdivisions", str(self.plm)]
        return flags


def read_obj_by_iso(path):
    """{iso index: [point list, ...]} of the 'l' elements (closed repeat the first)."""
    verts, out, iso = [], collections.defaultdict(list), None
    for line in open(path):
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            verts.append(tuple(float(w) for w in parts[1:4]))
        elif parts[0] == "o" and parts[1].startswith("iso_"):
            iso = int(parts[1][4:])
        elif parts[0] == "l":
            out[iso].append([verts[int(i) - 1] for i in parts[1:]])
    return dict(out)


def polylines_by_iso(polylines):
    out = collections.defaultdict(list)
    for p in polylines:
        pts = [tuple(p.points[i:i + 3]) for i in range(0, len(p.points), 3)]
        if p.closed and pts:
            pts.append(pts[0])
        out[p.iso].append(pts)
    return dict(out)


def answer_digest(polylines):
    h = hashlib.sha256()
    for p in polylines:
        h.update(p.SerializeToString(deterministic=True))
    return h.hexdigest()


# ---- shared state ----------------------------------------------------------------------


class Report:
    """Counters and samples of every thread; all methods are thread-safe."""

    def __init__(self):
        self.lock = threading.Lock()
        self.counts = collections.Counter()
        self.codes = collections.defaultdict(collections.Counter)  # category -> code -> n
        self.latency = collections.defaultdict(list)               # category -> seconds
        self.failures = []                                          # (category, message)
        self.notes = []

    def count(self, key, n=1):
        with self.lock:
            self.counts[key] += n

    def code(self, category, code):
        with self.lock:
            self.codes[category][code.name if hasattr(code, "name") else str(code)] += 1

    def time(self, category, seconds):
        with self.lock:
            self.latency[category].append(seconds)

    def fail(self, category, message):
        with self.lock:
            self.failures.append((category, message))
            if sum(1 for c, _ in self.failures if c == category) <= 5:
                print("soak: FAIL [%s] %s" % (category, message), flush=True)

    def note(self, message):
        with self.lock:
            self.notes.append(message)
        print("soak: " + message, flush=True)


def percentile(values, q):
    if not values:
        return None
    v = sorted(values)
    return v[min(len(v) - 1, int(q * len(v)))]


# ---- a relay from another loopback source address --------------------------------------


class SourceRelay:
    """Listens on 127.0.0.1 and relays each connection to the target from a
    socket bound to `source` (127.0.0.2), so the server sees another peer."""

    def __init__(self, target_port, source):
        self.target_port, self.source = target_port, source
        self.lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.lsock.bind(("127.0.0.1", 0))
        self.lsock.listen(64)
        self.port = self.lsock.getsockname()[1]
        self.socks = []
        self.closed = False
        # Probe the source address once, so a failure shows here.
        s = socket.create_connection(("127.0.0.1", target_port), timeout=5, source_address=(source, 0))
        s.close()
        threading.Thread(target=self.accept_loop, daemon=True).start()

    def accept_loop(self):
        while not self.closed:
            try:
                down, _ = self.lsock.accept()
            except OSError:
                return
            try:
                up = socket.create_connection(("127.0.0.1", self.target_port), timeout=5,
                                              source_address=(self.source, 0))
                up.settimeout(None)
            except OSError:
                down.close()
                continue
            for s in (down, up):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.socks += [down, up]
            threading.Thread(target=self.pump, args=(down, up), daemon=True).start()
            threading.Thread(target=self.pump, args=(up, down), daemon=True).start()

    @staticmethod
    def pump(a, b):
        try:
            while True:
                data = a.recv(1 << 16)
                if not data:
                    break
                b.sendall(data)
        except OSError:
            pass
        try:
            b.shutdown(socket.SHUT_WR)
        except OSError:
            pass

    def close(self):
        self.closed = True
        for s in [self.lsock] + self.socks:
            try:
                s.close()
            except OSError:
                pass


# ---- the driver ------------------------------------------------------------------------


class Soak:
    def __init__(self, args):
        self.args = args
        self.rng = random.Random(args.seed)
        self.report = Report()
        self.stop = threading.Event()       # set on a crash: every loop ends
        self.target = args.grpc
        self.grpc_port = int(args.grpc.rsplit(":", 1)[1])
        self.relay = None
        self.good_target = self.target
        if args.probe_source:
            try:
                self.relay = SourceRelay(self.grpc_port, args.probe_source)
                self.good_target = "127.0.0.1:%d" % self.relay.port
            except OSError as e:
                self.report.note("no relay from %s (%s): well-formed and hostile calls share 127.0.0.1"
                                 % (args.probe_source, e))
        self.good_channel = grpc.insecure_channel(self.good_target)
        self.good = pb_grpc.IsosliceStub(self.good_channel)
        self.hostile_channels = [grpc.insecure_channel(self.target) for _ in range(max(1, args.hostile_channels))]
        self.hostile = [pb_grpc.IsosliceStub(c) for c in self.hostile_channels]
        self.raw_run = [c.stream_stream("/isoslice.v1.Isoslice/Run") for c in self.hostile_channels]
        self.rss = []            # (seconds since start, VmRSS kB)
        self.t0 = now()
        self.crashed_at = None
        self.live_stalls = []    # calls to end when a phase ends
        self.stall_lock = threading.Lock()

    def rounds(self, end, per_second=500):
        """Iterations of a load loop: until `end` (monotonic seconds) or a
        crash, and at most per_second for each second of it, so that no loop
        is unbounded in count either."""
        cap = int(max(0.0, end - now()) * per_second) + 1
        k = 0
        while k < cap and now() < end and not self.stop.is_set():
            yield k
            k += 1

    def hostile_stub(self):
        return self.rng.choice(self.hostile)

    # -- setup --

    def build_jobs(self):
        self.jobs = [
            Job("uvsphere-48x24", uv_sphere(48, 24, 0.9), "x^2+y^2+z", [0.1, 0.4]),
            Job("icosphere-3", icosphere(3, 1.0), "x^2 + 2*y^2 + 0.5*z", [-0.2, 0.3, 0.8]),
            Job("torus-40x20", torus(40, 20, 0.7, 0.25), "sin(3*x)*cos(2*y) + z", [0.0, 0.25]),
            Job("icosphere-2-plm", icosphere(2, 1.0), "x*y + z^2", [0.05, 0.2], method="plm", plm=3),
            Job("uvsphere-32x16-s4", uv_sphere(32, 16, 1.0), "x^3 - y + 0.3*z", [0.0, 0.2], samples=4),
        ]
        # A longer job to cancel mid-way: a finer sphere, many isovalues.
        self.long_job = Job("uvsphere-192x96-long", uv_sphere(192, 96, 1.0), "x^2 + 2*y^2 + 0.5*z + sin(5*x*y)",
                            [k / 20.0 for k in range(-10, 30)])
        for j in self.jobs + [self.long_job]:
            j.chunks = mesh_chunks(j.pos, j.idx)
        work = self.args.work
        for j in self.jobs:
            off = os.path.join(work, j.name + ".off")
            write_off(off, j.verts, j.faces)
            if not self.args.cli:
                continue
            obj = os.path.join(work, j.name + ".ref.obj")
            cmd = [self.args.cli, "extract", "--mesh", off] + j.cli_flags() + ["--out", obj, "--quiet"]
            r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=120)
            if r.returncode != 0:
                self.report.fail("setup", "CLI reference for %s failed: %s" % (j.name, r.stdout.decode()[-300:]))
                continue
            j.reference = read_obj_by_iso(obj)
        # Cache each mesh once, so some jobs can name it by id.
        for j in self.jobs:
            reply = self.good.UploadMesh(iter([pb.UploadInput(header=pb.UploadHeader(
                mesh=pb.MeshInfo(num_vertices=len(j.verts), num_faces=len(j.faces)), name=j.name))]
                + mesh_chunks(j.pos, j.idx, upload=True)), timeout=60)
            j.mesh_id = reply.mesh_id

    # -- well-formed jobs --

    def run_job(self, job, stub=None, timeout=60, by_id=False):
        """(code, seconds, polylines, details)."""
        stub = stub or self.good
        start = now()
        polylines, kinds = [], []
        try:
            for out in stub.Run(iter(job.inputs(by_id)), timeout=timeout):
                kind = out.WhichOneof("kind")
                kinds.append(kind)
                if kind == "polylines":
                    polylines.extend(out.polylines.polylines)
        except grpc.RpcError as e:
            return e.code(), now() - start, None, e.details()
        if not kinds or kinds[0] != "accepted" or kinds[-1] != "summary":
            return "BAD_STREAM", now() - start, None, "messages %s ... %s" % (kinds[:1], kinds[-1:])
        return OK, now() - start, polylines, ""

    def verify(self, job, polylines, category):
        """Counts a verified or a wrong result."""
        digest = answer_digest(polylines)
        with job.lock:
            if job.first_answer is None:
                job.first_answer = digest
                first = True
            else:
                first = False
        wrong = []
        if job.reference is not None:
            got = polylines_by_iso(polylines)
            if got != job.reference:
                n_got = sum(len(v) for v in got.values())
                n_ref = sum(len(v) for v in job.reference.values())
                wrong.append("differs from the CLI's local result (%d polylines, local %d)" % (n_got, n_ref))
        if not first and digest != job.first_answer:
            wrong.append("differs from the first server answer for the same request")
        if wrong:
            self.report.count("wrong_results")
            self.report.fail("wrong result", "%s (%s): %s" % (job.name, category, "; ".join(wrong)))
            path = os.path.join(self.args.work, "wrong-%s-%d.txt" % (job.name, int(now() * 1000)))
            with open(path, "w") as f:
                for p in polylines:
                    f.write(str(p) + "\n")
        else:
            self.report.count("results_verified")

    def good_job(self, category, job=None, deadline_s=60, limit_s=None):
        """One well-formed job: its code and latency recorded, its result verified."""
        job = job or self.rng.choice(self.jobs)
        by_id = self.rng.random() < 0.3
        code, seconds, polylines, details = self.run_job(job, timeout=deadline_s, by_id=by_id)
        self.report.code(category, code)
        self.report.count("jobs_sent")
        if code == OK:
            self.report.count("jobs_completed")
            self.report.time(category, seconds)
            self.verify(job, polylines, category)
            if limit_s is not None and seconds > limit_s:
                self.report.fail(category, "%s took %.2f s (limit %.1f s)" % (job.name, seconds, limit_s))
        else:
            self.report.fail(category, "%s%s: %s %s" % (job.name, " by id" if by_id else "",
                                                        getattr(code, "name", code), details))
        return code, seconds

    def normal_loop(self, end):
        for _ in self.rounds(end):
            self.good_job("well-formed")
            time.sleep(self.rng.uniform(0, 0.05))

    # -- cancels and short deadlines --

    def cancel_once(self):
        kind = self.rng.choice(["cancel-after-accepted", "cancel-while-sending", "short-deadline",
                                "short-deadline-long"])
        job = self.long_job if kind != "short-deadline" else self.rng.choice(self.jobs)
        stub = self.good
        start = now()
        if kind == "cancel-while-sending":
            gate = threading.Event()

            def gen():
                yield pb.JobInput(header=job.header())
                for k, c in enumerate(job.chunks):
                    if k == len(job.chunks) // 2:
                        gate.set()
                        time.sleep(0.2)  # mid-upload; the call is cancelled meanwhile
                    yield c
            call = stub.Run(gen(), timeout=60)
            threading.Thread(target=lambda: (gate.wait(10), call.cancel()), daemon=True).start()
        elif kind == "cancel-after-accepted":
            call = stub.Run(iter(job.inputs()), timeout=60)
        else:
            call = stub.Run(iter(job.inputs()), timeout=self.rng.uniform(0.002, 0.08))
        code = OK
        try:
            for out in call:
                if kind == "cancel-after-accepted" and out.WhichOneof("kind") == "accepted":
                    threading.Timer(self.rng.uniform(0.0, 0.3), call.cancel).start()
        except grpc.RpcError as e:
            code = e.code()
        self.report.code("cancel/deadline: " + kind, code)
        self.report.time("cancel/deadline", now() - start)
        allowed = {OK, grpc.StatusCode.CANCELLED, grpc.StatusCode.DEADLINE_EXCEEDED}
        if code not in allowed:
            self.report.fail("cancel/deadline", "%s got %s" % (kind, code.name))

    def cancel_loop(self, end):
        for _ in self.rounds(end):
            self.cancel_once()
            time.sleep(self.rng.uniform(0.05, 0.3))

    # -- malformed input --

    def malformed_cases(self):
        j = self.jobs[0]
        nv, nf = len(j.verts), len(j.faces)
        info = pb.MeshInfo(num_vertices=nv, num_faces=nf)

        def hdr(**kw):
            h = j.header()
            for k, v in kw.items():
                if k == "isovalues":
                    del h.isovalues[:]
                    h.isovalues.extend(v)
                elif k == "expression":
                    h.field.expression.expression = v
                elif k == "mesh":
                    h.mesh.CopyFrom(v)
                elif k == "samples":
                    h.options.samples = v
                else:
                    setattr(h, k, v)
            return pb.JobInput(header=h)
        pos_nan = list(j.pos)
        pos_nan[self.rng.randrange(len(pos_nan))] = float("nan")
        pos_big = list(j.pos)
        pos_big[4] = 1e31
        idx_bad = list(j.idx)
        idx_bad[self.rng.randrange(len(idx_bad))] = nv + 7
        P, I = pb.MeshChunk.POSITIONS, pb.MeshChunk.INDICES

        def mesh(pos, idx):
            return mesh_chunks(pos, idx)
        R = "run"
        cases = {
            "no header": (R, mesh(j.pos, j.idx), {INVALID}),
            "empty stream": (R, [], {INVALID}),
            "empty message": (R, [pb.JobInput()], {INVALID}),
            "two headers": (R, [hdr(), hdr()] + mesh(j.pos, j.idx), {INVALID}),
            "NaN isovalue": (R, [hdr(isovalues=[float("nan")])] + mesh(j.pos, j.idx), {INVALID}),
            "no isovalues": (R, [hdr(isovalues=[])] + mesh(j.pos, j.idx), {INVALID}),
            "bad expression": (R, [hdr(expression="x^^2 + (")] + mesh(j.pos, j.idx), {INVALID}),
            "unknown name": (R, [hdr(expression="nosuchfunction(x)")] + mesh(j.pos, j.idx), {INVALID}),
            "negative samples": (R, [hdr(samples=-5)] + mesh(j.pos, j.idx), {INVALID}),
            "no mesh sizes": (R, [hdr(mesh=pb.MeshInfo())] + mesh(j.pos, j.idx), {INVALID}),
            "faces over the cap": (R, [hdr(mesh=pb.MeshInfo(num_vertices=3, num_faces=10 ** 12))],
                                   {grpc.StatusCode.RESOURCE_EXHAUSTED}),
            "unknown mesh_id": (R, [hdr(mesh_id="0" * 64)], {grpc.StatusCode.NOT_FOUND}),
            "indices before positions": (R, [hdr()] + mesh([], j.idx) + mesh(j.pos, []), {INVALID}),
            "chunk at a wrong offset": (R, [hdr(), pb.JobInput(mesh=pb.MeshChunk(array=P, offset=6,
                                                                                 values_f64=j.pos))], {INVALID}),
            "chunks out of order": (R, [hdr()] + list(reversed(mesh(j.pos, j.idx))), {INVALID}),
            "NaN coordinate": (R, [hdr()] + mesh(pos_nan, j.idx), {INVALID}),
            "coordinate 1e31": (R, [hdr()] + mesh(pos_big, j.idx), {INVALID}),
            "index out of range": (R, [hdr()] + mesh(j.pos, idx_bad), {INVALID}),
            "mesh cut short": (R, [hdr()] + mesh(j.pos, j.idx[:len(j.idx) // 2]), {INVALID}),
            "too many positions": (R, [hdr()] + mesh(j.pos + [0.0, 0.0, 0.0], j.idx), {INVALID}),
            "values in an index chunk": (R, [hdr()] + mesh(j.pos, []) +
                                         [pb.JobInput(mesh=pb.MeshChunk(array=I, offset=0, values_f64=[1, 2, 3]))],
                                         {INVALID}),
            "unspecified array": (R, [hdr(), pb.JobInput(mesh=pb.MeshChunk(offset=0, values_f64=[1.0]))], {INVALID}),
            "data chunk, no field data": (R, [hdr()] + mesh(j.pos, j.idx) +
                                          [pb.JobInput(data=pb.DataChunk(array=pb.DataChunk.VERTEX_VALUES,
                                                                         values=[1.0]))], {INVALID}),
            "face range past the end": (R, [hdr(face_begin=nf + 5, face_end=nf + 9)] + mesh(j.pos, j.idx),
                                        {INVALID}),
            "upload without header": ("upload", mesh_chunks(j.pos, j.idx, upload=True), {INVALID}),
            "upload with NaN": ("upload", [pb.UploadInput(header=pb.UploadHeader(mesh=info))] +
                                mesh_chunks(pos_nan, j.idx, upload=True), {INVALID}),
            "upload cut short": ("upload", [pb.UploadInput(header=pb.UploadHeader(mesh=info))] +
                                 mesh_chunks(j.pos, [], upload=True), {INVALID}),
            # Random bytes as a message: not a JobInput at all, or one that
            # parses into unknown fields (then it is an empty JobInput).
            "random bytes": ("raw", None, {INVALID, grpc.StatusCode.INTERNAL}),
            "random bytes after a header": ("raw-after-header", None, {INVALID, grpc.StatusCode.INTERNAL}),
        }
        return cases

    def malformed_once(self, name, case, stub=None, raw=None, category="malformed", overload_ok=False):
        """One malformed call; its code must be the expected one (or, with
        overload_ok, RESOURCE_EXHAUSTED: a full server may refuse any call
        before reading it)."""
        kind, messages, allowed = case
        if overload_ok:
            allowed = allowed | {grpc.StatusCode.RESOURCE_EXHAUSTED}
        start = now()
        code, details = OK, ""
        try:
            if kind == "run":
                for _ in (stub or self.hostile_stub()).Run(iter(messages), timeout=30):
                    pass
            elif kind == "upload":
                (stub or self.hostile_stub()).UploadMesh(iter(messages), timeout=30)
            else:
                blobs = [bytes(self.rng.getrandbits(8) for _ in range(self.rng.randrange(1, 400)))
                         for _ in range(self.rng.randrange(1, 4))]
                if kind == "raw-after-header":
                    blobs = [pb.JobInput(header=self.jobs[0].header()).SerializeToString()] + blobs
                for _ in (raw or self.rng.choice(self.raw_run))(iter(blobs), timeout=30):
                    pass
        except grpc.RpcError as e:
            code, details = e.code(), e.details()
        self.report.code(category, code)
        self.report.code("%s case: %s" % (category, name), code)
        self.report.time(category, now() - start)
        self.report.count("malformed_sent")
        if code not in allowed:
            self.report.fail(category, "%s: got %s (%s), expected %s"
                             % (name, code.name, details, "/".join(sorted(c.name for c in allowed))))

    def malformed_loop(self, end):
        cases = self.malformed_cases()
        names = sorted(cases)
        k = 0
        for _ in self.rounds(end):
            name = names[k % len(names)]
            if k % len(names) == 0:
                cases = self.malformed_cases()  # new random positions for NaN and bad indices
            self.malformed_once(name, cases[name])
            k += 1
            time.sleep(self.rng.uniform(0.02, 0.1))

    # -- stalled calls --

    def stall(self, kind, hold_s, category, big=False):
        """A Run call that sends its header and nothing more, or an upload
        that does the same; held for hold_s unless the server ends it."""
        stub = self.hostile_stub()
        release = threading.Event()
        j = self.jobs[1]
        if big:  # announces a large mesh: reserves input bytes at admission
            info = pb.MeshInfo(num_vertices=5_000_000, num_faces=10_000_000)
        else:
            info = pb.MeshInfo(num_vertices=len(j.verts), num_faces=len(j.faces))

        def gen():
            if kind == "run":
                h = j.header()
                h.mesh.CopyFrom(info)
                yield pb.JobInput(header=h)
            else:
                yield pb.UploadInput(header=pb.UploadHeader(mesh=info, name="soak-stalled"))
            release.wait(hold_s + 30)  # then half-closes, if the call is still there

        start = now()
        if kind == "run":
            call = stub.Run(gen(), timeout=hold_s + 60)
        else:
            call = stub.UploadMesh.future(gen(), timeout=hold_s + 60)
        entry = {"kind": kind, "start": start, "call": call, "release": release, "ended": None, "code": None}
        with self.stall_lock:
            self.live_stalls.append(entry)
        done = threading.Event()

        def wait_end():
            try:
                if kind == "run":
                    for _ in call:
                        pass
                    entry["code"] = OK
                else:
                    call.result()
                    entry["code"] = OK
            except grpc.RpcError as e:
                entry["code"] = e.code()
            except grpc.FutureCancelledError:
                entry["code"] = grpc.StatusCode.CANCELLED
            entry["ended"] = now()
            done.set()
        threading.Thread(target=wait_end, daemon=True).start()
        ended_by_server = done.wait(hold_s)
        if not ended_by_server:
            call.cancel()
            done.wait(10)
        release.set()
        with self.stall_lock:
            self.live_stalls.remove(entry)
        held = (entry["ended"] or now()) - start
        if ended_by_server and held < 1.0:
            self.report.code(category + ": refused at once", entry["code"])
        elif ended_by_server:
            self.report.code(category + ": ended by the server", entry["code"])
            self.report.time(category + ": ended by the server after", held)
        else:
            self.report.count(category + ": still open after %.0f s, cancelled by the client" % hold_s)
        return ended_by_server, entry["code"], held

    def stall_loop(self, end, kind, hold_s):
        # Only whole holds: one cut short by the phase's end would not show
        # whether the server ends stalled calls.
        for _ in self.rounds(end - hold_s):
            self.stall(kind, hold_s, "stalled " + kind)

    # -- slow metrics clients --

    def trickler(self):
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.settimeout(2)
        s.connect(("127.0.0.1", self.args.metrics))
        s.setblocking(False)
        s.send(b"GET /metrics HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
        return s

    def trickle_loop(self, end, n, category):
        """n connections, one byte a second each; reopened when the server
        closes them (counted)."""
        socks = []
        for _ in self.rounds(end):
            while len(socks) < n:
                try:
                    socks.append(self.trickler())
                    self.report.count(category + ": opened")
                except OSError:
                    self.report.count(category + ": connect failed")
                    break
            for s in list(socks):
                try:
                    s.send(b"a")
                    try:
                        data = s.recv(4096)
                        if data == b"":
                            raise OSError("closed")
                    except BlockingIOError:
                        pass
                except OSError:
                    socks.remove(s)
                    s.close()
                    self.report.count(category + ": closed by the server")
            time.sleep(min(1.0, max(0.0, end - now())))
        for s in socks:
            s.close()

    def scrape(self, path="/metrics", timeout=2.0):
        """(status or None, body, seconds) of a GET on a fresh connection,
        everything within `timeout`."""
        start = now()
        deadline = start + timeout
        try:
            s = socket.create_connection(("127.0.0.1", self.args.metrics), timeout=timeout)
        except OSError as e:
            return None, str(e), now() - start
        data = b""
        try:
            s.sendall(("GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n" % path).encode())
            while now() < deadline:
                s.settimeout(max(0.01, deadline - now()))
                try:
                    part = s.recv(65536)
                except socket.timeout:
                    break
                if not part:
                    break
                data += part
        except OSError as e:
            return None, str(e), now() - start
        finally:
            s.close()
        head, _, body = data.partition(b"\r\n\r\n")
        try:
            status = int(head.split(b" ", 2)[1])
        except (IndexError, ValueError):
            return None, "no answer within %.1f s" % timeout, now() - start
        if now() > deadline:
            return None, "not complete within %.1f s" % timeout, now() - start
        return status, body.decode("utf-8", "replace"), now() - start

    def scrape_check(self, category):
        for path, needle in (("/metrics", "isoslice_inflight_jobs"), ("/healthz", "SERVING")):
            status, body, seconds = self.scrape(path)
            self.report.time(category, seconds)
            self.report.count(category + ": scrapes")
            if status != 200 or needle not in body:
                self.report.fail(category, "GET %s: %s %s after %.2f s" % (path, status, body[:80], seconds))

    def scrape_loop(self, end, category):
        for _ in self.rounds(end):
            self.scrape_check(category)
            time.sleep(min(2.0, max(0.0, end - now())))

    def metric(self, text, name):
        for line in text.splitlines():
            if line.startswith(name + " "):
                return float(line.split()[1])
        return None

    # -- the process --

    def proc_state(self):
        """'alive', or why not."""
        try:
            with open("/proc/%d/stat" % self.args.pid) as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
        except OSError:
            return "gone"
        return "exited (zombie)" if state in ("Z", "X") else "alive"

    def rss_kb(self):
        try:
            with open("/proc/%d/status" % self.args.pid) as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        return int(line.split()[1])
        except OSError:
            return None
        return None

    def watch_loop(self, end):
        for _ in self.rounds(end):
            state = self.proc_state()
            if state != "alive":
                self.crashed_at = now() - self.t0
                self.report.fail("crash", "the server process is %s at %.1f s" % (state, self.crashed_at))
                self.stop.set()
                return
            kb = self.rss_kb()
            if kb is not None:
                self.rss.append((now() - self.t0, kb))
            self.stop.wait(self.args.rss_interval)

    # -- phases --

    def run_threads(self, targets):
        threads = [threading.Thread(target=f, args=a, daemon=True) for f, a in targets]
        for t in threads:
            t.start()
        return threads

    def mixed_phase(self, seconds):
        end = now() + seconds
        hold = self.args.hold
        targets = [(self.normal_loop, (end,)) for _ in range(self.args.normal_threads)]
        targets += [(self.cancel_loop, (end,)), (self.malformed_loop, (end,)),
                    (self.trickle_loop, (end, self.args.slow_metrics, "slow metrics clients")),
                    (self.scrape_loop, (end, "metrics scrape"))]
        targets += [(self.stall_loop, (end, "run", hold)) for _ in range(self.args.stalled_runs)]
        targets += [(self.stall_loop, (end, "upload", hold)) for _ in range(self.args.stalled_uploads)]
        threads = self.run_threads(targets)
        last = now()
        while any(t.is_alive() for t in threads):
            for t in threads:
                t.join(timeout=1.0)
            if now() - last >= 10:
                last = now()
                c = self.report.counts
                print("soak: %4.0f s: %d jobs completed, %d verified, %d wrong, %d failures, RSS %s kB"
                      % (now() - self.t0, c["jobs_completed"], c["results_verified"], c["wrong_results"],
                         len(self.report.failures), self.rss[-1][1] if self.rss else "?"), flush=True)
            if now() > end + hold + 60:
                self.report.fail("driver", "mixed-phase threads still running %.0f s after its end"
                                 % (now() - end))
                break

    def burst_phase(self):
        """100 hostile calls at once; a well-formed probe job every second."""
        a = self.args
        hold = a.hold
        n_run, n_upload, n_bad, n_slow = a.burst_runs, a.burst_uploads, a.burst_malformed, a.burst_slow_metrics
        print("soak: hostile burst: %d stalled Run, %d stalled uploads (5M vertices/10M faces announced), "
              "%d malformed, %d trickling metrics clients" % (n_run, n_upload, n_bad, n_slow), flush=True)
        results = {"runs": [], "uploads": []}
        rlock = threading.Lock()

        def stalled(kind):
            r = self.stall(kind, hold, "burst: stalled " + kind, big=(kind == "upload"))
            with rlock:
                results["runs" if kind == "run" else "uploads"].append(r)
        cases = self.malformed_cases()
        names = sorted(cases)
        burst_end = now() + hold
        targets = [(stalled, ("run",)) for _ in range(n_run)]
        targets += [(stalled, ("upload",)) for _ in range(n_upload)]
        targets += [(self.malformed_once, (names[k % len(names)], cases[names[k % len(names)]], None, None,
                                           "burst: malformed", True)) for k in range(n_bad)]
        targets += [(self.trickle_loop, (min(burst_end, now() + 30), 1, "burst: slow metrics clients"))
                    for _ in range(n_slow)]
        probe_end = min(burst_end, now() + 0.5 + a.burst_probe_seconds)
        targets += [(self.scrape_loop, (probe_end, "burst: metrics scrape"))]
        start = now()
        threads = self.run_threads(targets)
        time.sleep(0.5)
        probes = []
        first = None
        while now() < probe_end and not self.stop.is_set():
            code, seconds = self.good_job("burst probe", job=self.jobs[0], deadline_s=10, limit_s=2.0)
            probes.append((code, seconds))
            if first is None:
                first = (code, seconds)
            time.sleep(max(0.0, 1.0 - seconds))
        for t in threads:
            t.join(timeout=max(1.0, burst_end + 30 - now()))
        return {"seconds": now() - start, "probes": probes, "first_probe": first,
                "stalled_runs": results["runs"], "stalled_uploads": results["uploads"]}

    def end_phase(self):
        """No call of ours is left: the server's admitted calls must drop to 0."""
        with self.stall_lock:
            for e in self.live_stalls:
                e["call"].cancel()
                e["release"].set()
        gauges = {}
        deadline = now() + 15
        while now() < deadline:
            status, body, _ = self.scrape(timeout=5)
            if status == 200:
                gauges = {k: self.metric(body, k) for k in ("isoslice_inflight_jobs", "isoslice_inflight_uploads",
                                                            "isoslice_inflight_bytes", "isoslice_busy_workers")}
                if all(v == 0 for v in gauges.values()):
                    break
            time.sleep(0.5)
        if not gauges or any(v != 0 for v in gauges.values()):
            self.report.fail("end", "15 s after the last call the server still holds %s" % gauges)
        code, seconds = self.good_job("final job", deadline_s=30, limit_s=2.0)
        return gauges

    # -- the report --

    def rss_growth(self, from_s, to_s):
        """Least-squares slope of VmRSS over [from_s, to_s] (the mixed phase
        after its warm-up), as % per hour of the RSS at from_s."""
        pts = [(t, kb) for t, kb in self.rss if from_s <= t <= to_s]
        if len(pts) < 3:
            return None
        mt = statistics.fmean(t for t, _ in pts)
        mk = statistics.fmean(kb for _, kb in pts)
        var = sum((t - mt) ** 2 for t, _ in pts)
        if var == 0:
            return None
        slope = sum((t - mt) * (kb - mk) for t, kb in pts) / var  # kB per second
        base = pts[0][1]
        return {"samples": len(pts), "from_s": pts[0][0], "to_s": pts[-1][0], "rss_at_warmup_kb": base,
                "rss_end_kb": pts[-1][1], "rss_max_kb": max(kb for _, kb in pts),
                "slope_kb_per_hour": slope * 3600, "growth_pct_per_hour": 100.0 * slope * 3600 / base}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stubs", required=True, help="directory of the generated isoslice/v1 stubs")
    ap.add_argument("--grpc", required=True, help="HOST:PORT of the server")
    ap.add_argument("--metrics", type=int, required=True, help="its metrics port")
    ap.add_argument("--pid", type=int, required=True, help="its process id")
    ap.add_argument("--cli", default="", help="the isoslice CLI, for reference results (local mode)")
    ap.add_argument("--work", required=True)
    ap.add_argument("--minutes", type=float, default=30)
    ap.add_argument("--idle-timeout", type=float, default=0,
                    help="the server's --input_idle_timeout_seconds; 0 = it has no such flag")
    ap.add_argument("--hold", type=float, default=0,
                    help="how long stalled calls hold (default: idle timeout + 10 s, or 40 s)")
    ap.add_argument("--normal-threads", type=int, default=2)
    ap.add_argument("--stalled-runs", type=int, default=2)
    ap.add_argument("--stalled-uploads", type=int, default=1)
    ap.add_argument("--slow-metrics", type=int, default=8)
    ap.add_argument("--burst-runs", type=int, default=30)
    ap.add_argument("--burst-uploads", type=int, default=20)
    ap.add_argument("--burst-malformed", type=int, default=25)
    ap.add_argument("--burst-slow-metrics", type=int, default=25)
    ap.add_argument("--burst-probe-seconds", type=float, default=15)
    ap.add_argument("--hostile-channels", type=int, default=4, help="connections the hostile calls share")
    ap.add_argument("--probe-source", default="127.0.0.2", help="source address of well-formed calls ('' = 127.0.0.1)")
    ap.add_argument("--rss-interval", type=float, default=3)
    ap.add_argument("--warmup", type=float, default=0, help="seconds before RSS growth is measured "
                                                             "(default: a fifth of the mixed phase, at most 120)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    if args.hold <= 0:
        args.hold = args.idle_timeout + 10 if args.idle_timeout > 0 else 40
    mixed_s = args.minutes * 60
    warmup = args.warmup if args.warmup > 0 else min(120.0, mixed_s / 5)

    # SIGTERM from run-soak.sh: exit through SystemExit, so that a running
    # CLI child is killed by subprocess.run.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    soak = Soak(args)
    rep = soak.report
    watcher = threading.Thread(target=soak.watch_loop, args=(now() + 10 * 24 * 3600,), daemon=True)
    watcher.start()
    print("soak: setup (meshes, CLI references, uploads)", flush=True)
    try:
        soak.build_jobs()
    except Exception as e:  # noqa: BLE001 - a setup failure is reported like the rest
        rep.fail("setup", "%s: %s" % (type(e).__name__, e))
    setup_s = now() - soak.t0
    for j in soak.jobs if hasattr(soak, "jobs") else []:
        soak.good_job("warm-up", job=j)
    t_mixed = now() - soak.t0
    print("soak: mixed load for %.1f min (stalled calls held %.0f s)" % (args.minutes, args.hold), flush=True)
    if not soak.stop.is_set() and hasattr(soak, "jobs"):
        soak.mixed_phase(mixed_s)
    t_mixed_end = now() - soak.t0
    burst = None
    if not soak.stop.is_set() and hasattr(soak, "jobs"):
        burst = soak.burst_phase()
    gauges = None
    if not soak.stop.is_set() and hasattr(soak, "jobs"):
        gauges = soak.end_phase()
    state = soak.proc_state()
    if state != "alive" and not any(c == "crash" for c, _ in rep.failures):
        rep.fail("crash", "the server process is %s at the end" % state)
    soak.stop.set()
    growth = soak.rss_growth(t_mixed + warmup, t_mixed_end)

    # Idle timeout of stalled calls: does the server end them?
    still_open = sum(n for key, n in rep.counts.items() if "still open after" in key)
    if still_open:
        msg = ("%d stalled calls were still open after %.0f s (held past the idle timeout) and were cancelled "
               "by the client" % (still_open, args.hold))
        if args.idle_timeout > 0:
            rep.fail("idle timeout", msg)
        else:
            rep.note("REPORT (not a failure: the server has no --input_idle_timeout_seconds yet): " + msg)

    # ---- print ----
    def lat(cat):
        v = rep.latency.get(cat, [])
        if not v:
            return "none"
        return "n=%d median %.1f ms, p99 %.1f ms, worst %.1f ms" % (
            len(v), 1000 * statistics.median(v), 1000 * percentile(v, 0.99), 1000 * max(v))
    c = rep.counts
    lines = ["", "==== soak report ====",
             "server pid %d, %s; setup %.1f s, mixed phase %.1f min, total %.1f s"
             % (args.pid, state, setup_s, args.minutes, now() - soak.t0),
             "well-formed jobs: %d sent, %d completed, %d results verified, %d wrong results"
             % (c["jobs_sent"], c["jobs_completed"], c["results_verified"], c["wrong_results"])]
    for cat in ("warm-up", "well-formed", "burst probe", "final job"):
        codes = rep.codes.get(cat, {})
        bad = {k: v for k, v in codes.items() if k != "OK"}
        lines.append("  %-12s codes %s%s; latency %s" % (cat + ":", dict(codes),
                                                          "  NON-OK: %s" % bad if bad else "", lat(cat)))
    for cat in sorted(rep.codes):
        if cat.startswith(("cancel", "malformed", "burst: malformed", "stalled", "burst: stalled")) and \
                " case: " not in cat:
            lines.append("  %-50s %s" % (cat + ":", dict(rep.codes[cat])))
    cases = sorted(cat for cat in rep.codes if cat.startswith("malformed case: "))
    if cases:
        lines.append("  malformed input, code per case (mixed phase):")
        row = []
        for cat in cases:
            row.append("%s=%s" % (cat[len("malformed case: "):],
                                  "+".join("%sx%d" % (k, v) for k, v in sorted(rep.codes[cat].items()))))
        for k in range(0, len(row), 3):
            lines.append("    " + "; ".join(row[k:k + 3]))
    for cat in sorted(rep.latency):
        if "ended by the server after" in cat:
            v = rep.latency[cat]
            lines.append("  %-50s min %.1f s, median %.1f s, max %.1f s" % (cat + ":", min(v), statistics.median(v),
                                                                         max(v)))
    for key in sorted(c):
        if key.startswith(("stalled", "burst: stalled", "slow metrics", "burst: slow", "metrics scrape",
                           "burst: metrics")):
            lines.append("  %-50s %d" % (key + ":", c[key]))
    lines.append("  metrics scrapes: %s; during the burst: %s" % (lat("metrics scrape"), lat("burst: metrics scrape")))
    if burst:
        fp = burst["first_probe"]
        worst = max((s for _, s in burst["probes"]), default=None)
        over = sum(1 for code, s in burst["probes"] if code != OK or s > 2.0)
        lines.append("hostile burst: %.1f s, %d probe jobs; first probe %s in %.3f s; worst %.3f s; %d not OK "
                     "within 2 s" % (burst["seconds"], len(burst["probes"]),
                                     getattr(fp[0], "name", fp[0]) if fp else "-", fp[1] if fp else float("nan"),
                                     worst if worst is not None else float("nan"), over))
    if soak.rss:
        lines.append("RSS: start %d kB, max %d kB, end %d kB (%d samples every %.0f s)"
                     % (soak.rss[0][1], max(k for _, k in soak.rss), soak.rss[-1][1], len(soak.rss),
                        args.rss_interval))
        step = max(1, len(soak.rss) // 12)
        series = soak.rss[::step] + ([soak.rss[-1]] if (len(soak.rss) - 1) % step else [])
        lines.append("  over time (s: MB): " + ", ".join("%.0f: %.1f" % (t, kb / 1024.0) for t, kb in series))
    if growth:
        lines.append("RSS growth in the mixed phase after %.0f s of warm-up: %+.2f %% per hour (%+.0f kB/h, "
                     "least squares over %.0f s, %d samples, from %d kB)"
                     % (warmup, growth["growth_pct_per_hour"], growth["slope_kb_per_hour"],
                        growth["to_s"] - growth["from_s"], growth["samples"], growth["rss_at_warmup_kb"]))
        if growth["to_s"] - growth["from_s"] < 600:
            lines.append("  (a window under 10 min: the figure includes the allocator's warm-up; indicative only)")
    else:
        lines.append("RSS growth: not enough samples after the warm-up")
    if gauges is not None:
        lines.append("after the last call: %s" % gauges)
    for n in rep.notes:
        lines.append("note: " + n)
    by_cat = collections.Counter(cat for cat, _ in rep.failures)
    lines.append("failures: %d%s" % (len(rep.failures), " " + str(dict(by_cat)) if by_cat else ""))
    ordered = sorted(rep.failures, key=lambda f: f[0] != "crash")  # a crash first
    same = collections.Counter((cat, msg.replace(" by id:", ":")) for cat, msg in ordered)
    for (cat, msg), n in list(same.items())[:40]:
        lines.append("  FAIL [%s] %s%s" % (cat, msg, " (x%d)" % n if n > 1 else ""))
    lines.append("RESULT: %s" % ("PASS" if not rep.failures else "FAIL"))
    print("\n".join(lines), flush=True)
    if args.json:
        out = {"counts": dict(c), "codes": {k: dict(v) for k, v in rep.codes.items()},
               "latency_seconds": {k: {"n": len(v), "median": statistics.median(v), "max": max(v)}
                                   for k, v in rep.latency.items() if v},
               "rss_kb": soak.rss, "rss_growth": growth, "gauges_at_end": gauges, "server": state,
               "burst": None if not burst else {
                   "seconds": burst["seconds"],
                   "probes": [[getattr(k, "name", k), s] for k, s in burst["probes"]]},
               "failures": rep.failures, "notes": rep.notes, "pass": not rep.failures}
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    if soak.relay:
        soak.relay.close()
    sys.exit(1 if rep.failures else 0)


if __name__ == "__main__":
    main()
