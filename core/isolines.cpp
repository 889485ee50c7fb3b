#include "core/isolines.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cassert>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>

#include "core/bits.h"
#include "core/edge_table.h"
#include "core/errors.h"
#include "core/parallel.h"
#include "core/plm.h"
#include "core/power_diagram.h"
#include "core/shards.h"

namespace isoslice {

const char* phase_name(IsolinePhase phase) {
  switch (phase) {
    case IsolinePhase::sampling: return "sampling";
    case IsolinePhase::crossings: return "crossings";
    case IsolinePhase::power_diagram: return "power_diagram";
    case IsolinePhase::refinement: return "refinement";
    case IsolinePhase::chaining: return "chaining";
    case IsolinePhase::done: return "done";
  }
  return "unknown";
}

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

constexpr uint32_t kNone = kNoFace;
constexpr size_t kEvalBatch = 1024;
// Points per parallel task of the loops over curve points (refinement,
// crossings), which run once per Newton step: a few thousand points are
// less work than waking a helper thread and waiting for it (tens of
// microseconds per loop on a virtual machine; bear's refinement took longer
// on two threads than on one), so they stay on the calling thread. A
// multiple of kEvalBatch, so that the field still sees the same batches.
constexpr size_t kPointChunk = 8 * kEvalBatch;
static_assert(kPointChunk % kEvalBatch == 0);
constexpr size_t kProbeGroup = 4;  // faces per group bound of the loop search

// Local orthonormal frame of a face: origin at corner 0, x along edge 0.
struct FaceFrame {
  Vec3 origin, ex, ey, normal;
  Vec3 corners[3];
  Vec2 to2d(Vec3 p) const {
    Vec3 d = p - origin;
    return {dot(d, ex), dot(d, ey)};
  }
  Vec3 to3d(Vec2 q) const { return origin + q.x * ex + q.y * ey; }
  Vec3 tangential(Vec3 g) const { return g - dot(g, normal) * normal; }
};

FaceFrame face_frame(const TriangleMesh& mesh, size_t f) {
  FaceFrame fr;
  for (int k = 0; k < 3; ++k) fr.corners[k] = mesh.vertex(mesh.corner(f, k));
  fr.origin = fr.corners[0];
  Vec3 e0 = fr.corners[1] - fr.corners[0];
  fr.ex = (1.0 / norm(e0)) * e0;
  Vec3 n = cross(e0, fr.corners[2] - fr.corners[0]);
  fr.normal = (1.0 / norm(n)) * n;
  fr.ey = cross(fr.normal, fr.ex);
  return fr;
}

// Closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision
// Detection, 5.1.5), used to keep refined points inside their face.
Vec3 closest_point_on_triangle(Vec3 p, Vec3 a, Vec3 b, Vec3 c) {
  Vec3 ab = b - a, ac = c - a, ap = p - a;
  double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return a;
  Vec3 bp = p - b;
  double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return b;
  double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + (d1 / (d1 - d3)) * ab;
  Vec3 cp = p - c;
  double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return c;
  double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + (d2 / (d2 - d6)) * ac;
  double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  double denom = 1.0 / (va + vb + vc);
  return a + (vb * denom) * ab + (vc * denom) * ac;
}

bool inside_triangle_2d(Vec2 p, Vec2 a, Vec2 b, Vec2 c, double eps) {
  double area = cross(b - a, c - a);
  double w0 = cross(b - p, c - p) / area, w1 = cross(c - p, a - p) / area,
         w2 = cross(a - p, b - p) / area;
  return w0 > eps && w1 > eps && w2 > eps;
}

int sign_of(double s, double zero_tol) {
  if (s > zero_tol) return 1;
  if (s < -zero_tol) return -1;
  return 0;
}

// Parameter of uniform sample j of n along an edge.
double uniform_t(int j, int n) { return double(j + 1) / double(n + 1); }

// A gradient kept in single precision. Finite values beyond float's range
// saturate, so a steep but finite gradient (near a cusp) stays finite.
struct Vec3f {
  float x = 0, y = 0, z = 0;
};
float to_float(double d) {
  constexpr double kMax = std::numeric_limits<float>::max();
  return static_cast<float>(std::isfinite(d) ? std::clamp(d, -kMax, kMax) : d);
}
Vec3f to_vec3f(Vec3 v) { return {to_float(v.x), to_float(v.y), to_float(v.z)}; }
Vec3 to_vec3(Vec3f v) { return {v.x, v.y, v.z}; }

// Everything one extraction shares across its phases and isovalues.
struct Extraction {
  const TriangleMesh& mesh;
  const Field& field;
  const IsolineOptions& opts;
  EdgeTable et;
  ParallelOptions par;
  std::atomic<size_t> evaluations{0};
  double distance_target = 0;  // refinement stops within this distance (model units)

  // Samples. Sample id v < nv is vertex v. The Steiner samples of active
  // edges (those of faces whose range holds an isovalue; no other edge is
  // looked at again) follow: per_edge each, in edge order, t = (j + 1) /
  // (per_edge + 1). Samples the hidden-crossing search adds are appended to
  // them (room for a few is reserved), and their edges list all their
  // samples in t order (extra_*). Gradients are kept in single precision:
  // they only set site weights and slopes, never a point's position, and
  // that saves 12 bytes a sample.
  size_t nv = 0;
  int per_edge = 0;
  std::vector<double> vertex_value, steiner_value;
  std::vector<Vec3f> vertex_grad, steiner_grad;
  RankedBits active_edges;
  std::vector<uint32_t> extra_edges;    // edges with added samples, increasing
  std::vector<uint32_t> extra_offset;   // CSR over extra_edges into extra_ids, extra_t
  std::vector<uint32_t> extra_ids;
  std::vector<double> extra_t;

  Extraction(const TriangleMesh& m, const Field& f, const IsolineOptions& o)
      : mesh(m), field(f), opts(o) {}

  // Shard: only faces in [face_begin, face_end) get curve pieces, and only
  // their edges are sampled. edge_in_range is empty when every face is in.
  size_t face_begin = 0, face_end = 0;
  std::vector<uint8_t> edge_in_range;
  bool face_in_range(size_t f) const { return f >= face_begin && f < face_end; }
  bool edge_ok(size_t e) const { return edge_in_range.empty() || edge_in_range[e]; }

  // Face edges. Once the active edges are known, only faces with one keep theirs
  // (other faces have no samples or crossings on their edges): a bit per
  // face, and three edge ids per such face, instead of 3 F ids.
  RankedBits face_has_active_edge, used_vertices;
  std::vector<uint32_t> active_faces;       // the faces with an active edge, increasing
  std::vector<uint32_t> active_face_edges;  // 3 per such face
  uint32_t face_edge(size_t f, int k) const {
    if (!et.face_edges.empty()) return et.face_edges[3 * f + k];
    if (!face_has_active_edge.test(f)) return kNone;
    return active_face_edges[3 * size_t{face_has_active_edge.rank(f)} + k];
  }
  bool vertex_used(size_t v) const { return used_vertices.test(v); }
  // Edges with a NaN sample or vertex, increasing (usually none).
  std::vector<uint32_t> nan_edges;
  bool edge_nan(uint32_t e) const {
    return !nan_edges.empty() && std::binary_search(nan_edges.begin(), nan_edges.end(), e);
  }

  double value(uint32_t id) const {
    if (id >= nv) return steiner_value[id - nv];
    assert(!value_kept.size() || value_kept.test(id));
    return vertex_value[value_kept.size() ? value_kept.rank(id) : id];
  }
  // After compact_vertex_values: vertex_value holds only these vertices'
  // values, by rank (empty: every vertex keeps its value).
  RankedBits value_kept;
  Vec3 grad(uint32_t id) const {
    if (id >= nv) return to_vec3(steiner_grad[id - nv]);
    assert(!grad_kept.size() || grad_kept.test(id));
    return to_vec3(grad_kept.size() ? vertex_grad[grad_kept.rank(id)] : vertex_grad[id]);
  }
  // After compact_vertex_gradients: vertex_grad holds only these vertices'
  // gradients, by rank, and probe_candidate marks the faces the hidden-loop
  // search may probe (empty: every vertex keeps its gradient).
  RankedBits grad_kept, probe_candidate;
  // Index into extra_edges, or -1.
  int extra_index(uint32_t e) const {
    if (extra_edges.empty()) return -1;
    auto it = std::lower_bound(extra_edges.begin(), extra_edges.end(), e);
    return it != extra_edges.end() && *it == e ? static_cast<int>(it - extra_edges.begin()) : -1;
  }
  // Edge e's interior samples in increasing t: looked up once per edge.
  struct EdgeSamples {
    uint32_t first = 0;             // uniform samples: ids first, first + 1, ...
    int count = 0;
    const uint32_t* ids = nullptr;  // an edge with added samples: their ids
    const double* t = nullptr;      // and parameters
    int per_edge = 0;
    uint32_t id(int j) const { return ids ? ids[j] : first + j; }
    double param(int j) const { return t ? t[j] : uniform_t(j, per_edge); }
  };
  EdgeSamples samples(uint32_t e) const {
    EdgeSamples s;
    s.per_edge = per_edge;
    if (e == kNone) return s;  // a face edge without samples (see face_edge)
    if (const int x = extra_index(e); x >= 0) {
      s.count = static_cast<int>(extra_offset[x + 1] - extra_offset[x]);
      s.ids = &extra_ids[extra_offset[x]];
      s.t = &extra_t[extra_offset[x]];
    } else if (active_edges.test(e)) {
      s.count = per_edge;
      s.first = static_cast<uint32_t>(nv + size_t{active_edges.rank(e)} * per_edge);
    }
    return s;
  }
  int edge_sample_count(uint32_t e) const { return samples(e).count; }
  uint32_t edge_sample(uint32_t e, int j) const { return samples(e).id(j); }
  double sample_t(uint32_t e, int j) const { return samples(e).param(j); }
  void release_samples() {
    for (auto* v : {&vertex_value, &steiner_value}) std::vector<double>().swap(*v);
    for (auto* g : {&vertex_grad, &steiner_grad}) std::vector<Vec3f>().swap(*g);
    for (auto* u : {&extra_edges, &extra_offset, &extra_ids, &active_faces, &active_face_edges, &nan_edges,
                    &active_edge_face})
      std::vector<uint32_t>().swap(*u);
    for (auto* b : {&active_edges, &face_has_active_edge, &used_vertices, &grad_kept, &probe_candidate, &value_kept})
      b->release();
    std::vector<double>().swap(extra_t);
    std::vector<Edge>().swap(active_edge_ends);
  }
  // Once the samples are taken, power needs the active edges only: their
  // ends and faces by rank replace the mesh-wide table (compact_edges).
  size_t num_edges = 0;
  bool compact = false;  // compact_edges and the vertex compactions apply
  bool edges_compact = false;
  std::vector<Edge> active_edge_ends;
  std::vector<uint32_t> active_edge_face;
  // The face passed as context for points on edge e (its first face).
  uint32_t edge_face(uint32_t e) const {
    return edges_compact ? active_edge_face[active_edges.rank(e)] : et.edge_face(e);
  }
  Edge edge(size_t e) const { return edges_compact ? active_edge_ends[active_edges.rank(e)] : et.edge(mesh, e); }
  Vec3 edge_point(uint32_t e, double t) const {
    const Edge ed = edge(e);
    return lerp(mesh.vertex(ed.v0), mesh.vertex(ed.v1), t);
  }

  // Evaluates the field at many points, kEvalBatch per field call, `chunk`
  // (a multiple of kEvalBatch) per parallel task.
  void evaluate(std::span<const Vec3> pts, std::span<const uint32_t> faces,
                std::span<double> values, std::span<Vec3> grads, size_t chunk = kEvalBatch) {
    ParallelOptions p = par;
    p.grain = chunk;
    parallel_for(
        pts.size(),
        [&](size_t b, size_t e) {
          for (; b < e; b += kEvalBatch) {
            const size_t n = std::min(kEvalBatch, e - b);
            field.evaluate(pts.subspan(b, n), faces.empty() ? faces : faces.subspan(b, n),
                           values.subspan(b, n), grads.subspan(b, n));
          }
        },
        p);
    evaluations += pts.size();
  }

  void report(IsolinePhase phase, size_t done, size_t total) {
    if (opts.progress) opts.progress(phase, done, total);
  }
};

// A point to be moved onto f = c inside its face (Eq. 6).
struct RefinePoint {
  Vec3 p;
  uint32_t face;
};

// Moves every point onto f = c along the tangential gradient, staying in its
// face, until |f - c| <= tolerance. Steps that do not reduce |f - c| are
// halved. Returns the number of points that missed the tolerance.
size_t refine_points(Extraction& ex, std::vector<RefinePoint>& pts, double c) {
  const size_t n = pts.size();
  if (n == 0) return 0;
  const double tol = ex.opts.refine_tolerance;
  // Newton converges quadratically, so aiming 1000x below the tolerance
  // costs about one more step and leaves vertices far inside it.
  const double target = 1e-3 * tol;
  std::vector<Vec3> pos(n);
  std::vector<uint32_t> faces(n);
  std::vector<double> s(n), step(n, 1.0);
  std::vector<Vec3> g(n);
  for (size_t i = 0; i < n; ++i) {
    pos[i] = pts[i].p;
    faces[i] = pts[i].face;
  }
  // The per-point work runs in the evaluation's parallel tasks, batch by
  // batch (the batches of Extraction::evaluate).
  ParallelOptions par = ex.par;
  par.grain = kPointChunk;
  auto for_batches = [&](size_t count, const std::function<void(size_t, size_t)>& body) {
    parallel_for(
        count,
        [&](size_t b, size_t e) {
          for (; b < e; b += kEvalBatch) body(b, std::min(e, b + kEvalBatch));
        },
        par);
    ex.evaluations += count;
  };
  auto evaluate_in = [&](size_t b, size_t e, std::span<const Vec3> at, std::span<const uint32_t> in,
                         std::span<double> vals, std::span<Vec3> grads) {
    ex.field.evaluate(at.subspan(b, e - b), in.subspan(b, e - b), vals.subspan(b, e - b),
                      grads.subspan(b, e - b));
  };
  // Unit normal of each point's face, once rather than every iteration.
  std::vector<Vec3> normal(n);
  for_batches(n, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      const uint32_t f = faces[i];
      Vec3 a = ex.mesh.vertex(ex.mesh.corner(f, 0)), bb = ex.mesh.vertex(ex.mesh.corner(f, 1)),
           cc = ex.mesh.vertex(ex.mesh.corner(f, 2));
      Vec3 nrm = cross(bb - a, cc - a);
      normal[i] = (1.0 / norm(nrm)) * nrm;
    }
    evaluate_in(b, e, pos, faces, s, g);
    for (size_t i = b; i < e; ++i) s[i] -= c;
  });
  // Every point takes at least one Newton step: it is cheap, and a point
  // that starts just inside the tolerance ends far below it.
  std::vector<uint32_t> active;
  for (size_t i = 0; i < n; ++i)
    if (s[i] != 0) active.push_back(static_cast<uint32_t>(i));
  std::vector<Vec3> apos;
  std::vector<uint32_t> aface;
  std::vector<double> aval;
  std::vector<Vec3> agrad;
  std::vector<uint8_t> again;
  for (int it = 0; it < 4 * ex.opts.max_refine_iterations && !active.empty(); ++it) {
    const size_t na = active.size();
    apos.resize(na), aface.resize(na), aval.resize(na), agrad.resize(na), again.resize(na);
    for_batches(na, [&](size_t b, size_t e) {
      for (size_t k = b; k < e; ++k) {
        uint32_t i = active[k];
        const uint32_t f = faces[i];
        Vec3 a = ex.mesh.vertex(ex.mesh.corner(f, 0)), bb = ex.mesh.vertex(ex.mesh.corner(f, 1)),
             cc = ex.mesh.vertex(ex.mesh.corner(f, 2));
        const Vec3 nrm = normal[i];
        Vec3 t = g[i] - dot(g[i], nrm) * nrm;
        double t2 = norm2(t);
        Vec3 q = pos[i];
        if (t2 > 0 && std::isfinite(t2)) q = pos[i] - (step[i] * s[i] / t2) * t;
        apos[k] = closest_point_on_triangle(q, a, bb, cc);
        aface[k] = f;
      }
      evaluate_in(b, e, apos, aface, aval, agrad);
      for (size_t k = b; k < e; ++k) {
        uint32_t i = active[k];
        double sv = aval[k] - c;
        if (std::isfinite(sv) && (std::abs(sv) < std::abs(s[i]) || sv == 0)) {
          pos[i] = apos[k];
          s[i] = sv;
          g[i] = agrad[k];
          step[i] = 1.0;
          // Near a vanishing gradient a tiny |f - c| can still be far from the
          // curve, so the first-order distance must be small too.
          double gn = norm(g[i]);
          bool far = gn > 0 && std::abs(sv) > ex.distance_target * gn;
          again[k] = std::abs(sv) > target || far;
        } else {
          step[i] *= 0.5;
          again[k] = step[i] > 1e-8;
        }
      }
    });
    size_t kept = 0;
    for (size_t k = 0; k < na; ++k)
      if (again[k]) active[kept++] = active[k];
    active.resize(kept);
  }
  size_t missed = 0;
  for (size_t i = 0; i < n; ++i) {
    pts[i].p = pos[i];
    if (!(std::abs(s[i]) <= tol)) ++missed;
  }
  return missed;
}

// One boundary item of a face, in counter-clockwise order.
struct BoundaryItem {
  Vec3 pos;
  int sign = 0;              // of f - c; 0 at the isovalue
  uint32_t sample = kNone;   // sample id, or kNone for a crossing
  uint32_t crossing = kNone; // crossing id (edge crossing, or vertex at c)
  uint32_t site = kNone;     // boundary index among nonzero samples
  int side = -1;             // local edge of a Steiner sample, -1 for a corner
  double t = 0;              // parameter along that local edge
};

// A boundary event: where the curve meets the face boundary.
struct Event {
  uint32_t crossing;
  bool start;   // + before, - after in ccw order: a piece starts here
  uint32_t gap; // between nonzero sites gap and gap+1
};

// Per-isovalue crossing tables.
struct IsoCrossings {
  std::vector<uint32_t> vertices_at_c;         // increasing; the i-th is crossing i
  std::vector<uint32_t> edge_crossing_edge;    // edge of each edge crossing, increasing
  std::vector<uint32_t> edge_crossing_ids;     // crossing ids, increasing t per edge
  std::vector<Crossing> crossings;             // local to this isovalue

  // Crossing id of vertex v, or kNone if v is not at c.
  uint32_t vertex_crossing(uint32_t v) const {
    auto it = std::lower_bound(vertices_at_c.begin(), vertices_at_c.end(), v);
    return it != vertices_at_c.end() && *it == v ? static_cast<uint32_t>(it - vertices_at_c.begin()) : kNone;
  }
  // Edge e's crossings are edge_crossing_ids[first, last). Crossed edges are
  // few, so a search beats a table over every edge.
  std::pair<uint32_t, uint32_t> edge_crossings(uint32_t e) const {
    auto r = std::equal_range(edge_crossing_edge.begin(), edge_crossing_edge.end(), e);
    return {static_cast<uint32_t>(r.first - edge_crossing_edge.begin()),
            static_cast<uint32_t>(r.second - edge_crossing_edge.begin())};
  }
};


// ---------------------------------------------------------------------------
// Sampling (step 1): f at every vertex and at per_edge Steiner points per edge.

// Parameter u in (0, 1) where the cubic Hermite interpolant of a segment
// (values fa, fb; slopes da, db scaled to the segment) turns, and the
// interpolant's value there.
double hermite_turning_point(double fa, double fb, double da, double db, double& value) {
  // Root in (0, 1) of the interpolant's derivative a u^2 + b u + c.
  double qa = 6 * (fa - fb) + 3 * (da + db), qb = -6 * (fa - fb) - 4 * da - 2 * db, qc = da;
  double u = 0.5;
  if (std::abs(qa) > 1e-300) {
    double disc = qb * qb - 4 * qa * qc;
    if (disc >= 0) {
      double sq = std::sqrt(disc);
      double u1 = (-qb - sq) / (2 * qa), u2 = (-qb + sq) / (2 * qa);
      u = (u1 > 0 && u1 < 1) ? u1 : u2;
    }
  } else if (std::abs(qb) > 1e-300) {
    u = -qc / qb;
  }
  if (!(u > 1e-6 && u < 1 - 1e-6)) u = 0.5;
  double u2 = u * u, u3 = u2 * u;
  value = (2 * u3 - 3 * u2 + 1) * fa + (u3 - 2 * u2 + u) * da + (-2 * u3 + 3 * u2) * fb +
          (u3 - u2) * db;
  return u;
}

// The ends of the edges for which `marked` holds.
template <class Marked>
RankedBits ends_of_marked_edges(const Extraction& ex, Marked marked) {
  RankedBits ends;
  ends.assign(ex.nv);
  for (size_t e = 0; e < ex.num_edges; ++e)
    if (marked(e)) {
      const Edge edg = ex.edge(e);
      ends.set(edg.v0), ends.set(edg.v1);
    }
  return ends;
}

// How many of face f's corners are in `bits`.
int corners_in(const RankedBits& bits, const TriangleMesh& mesh, size_t f) {
  return bits.test(mesh.corner(f, 0)) + bits.test(mesh.corner(f, 1)) + bits.test(mesh.corner(f, 2));
}

// The faces in [begin, end) with an edge for which `marked` holds, with
// their edge ids (3 a face) when the table keeps none. Such a face has two
// corners on that edge (`ends`, from ends_of_marked_edges), so only faces
// with two corners there are looked up.
template <class Marked>
void faces_with_marked_edge(const Extraction& ex, size_t begin, size_t end, Marked marked, const RankedBits& ends,
                            std::vector<uint32_t>& faces, std::vector<uint32_t>* face_edges) {
  for (size_t f = begin; f < end; ++f) {
    if (ex.et.degenerate[f] || corners_in(ends, ex.mesh, f) < 2) continue;
    uint32_t ids[3];
    bool any = false;
    for (int k = 0; k < 3; ++k) any |= marked(ids[k] = ex.et.face_edge(ex.mesh, f, k));
    if (!any) continue;
    faces.push_back(static_cast<uint32_t>(f));
    if (face_edges) face_edges->insert(face_edges->end(), ids, ids + 3);
  }
}

// Once the active edges are known: the edges of faces with an active edge
// (the table keeps none for power). PLM samples every edge, so it keeps
// the whole table.
void keep_active_face_edges(Extraction& ex) {
  const size_t nf = ex.mesh.num_faces();
  if (ex.opts.method == IsolineMethod::plm) return;
  auto active = [&](uint32_t e) { return ex.active_edges.test(e); };
  faces_with_marked_edge(ex, 0, nf, active, ends_of_marked_edges(ex, active), ex.active_faces,
                         &ex.active_face_edges);
  ex.face_has_active_edge.assign(nf);
  for (uint32_t f : ex.active_faces) ex.face_has_active_edge.set(f);
  ex.face_has_active_edge.count();
}

// Power, once the samples are taken: the active edges' ends and faces
// replace the edge table, whose other edges are not looked at again.
void compact_edges(Extraction& ex) {
  ex.active_edge_ends.reserve(ex.active_edges.members());
  ex.active_edge_face.reserve(ex.active_edges.members());
  for (size_t e = ex.active_edges.next(0); e < ex.num_edges; e = ex.active_edges.next(e + 1)) {
    ex.active_edge_ends.push_back(ex.edge(e));
    ex.active_edge_face.push_back(ex.edge_face(static_cast<uint32_t>(e)));
  }
  ex.edges_compact = true;
  std::vector<uint32_t>().swap(ex.et.edge_corner);
  std::vector<uint32_t>().swap(ex.et.first_edge);
}

// The Lipschitz prefilter of the hidden-loop search: f cannot reach c
// inside face f if every corner is farther from c than reach * edge *
// |grad f|. Maxima of squares, one root each: sqrt is monotone and
// correctly rounded, so this equals the max of the norms.
bool prefilter_rules_out(const Extraction& ex, size_t f, double c) {
  double gap = INFINITY, slope2 = 0, edge2 = 0;
  for (int k = 0; k < 3; ++k) {
    uint32_t v = ex.mesh.corner(f, k);
    gap = std::min(gap, std::abs(ex.value(v) - c));
    slope2 = std::max(slope2, norm2(ex.grad(v)));
    edge2 = std::max(edge2, norm2(ex.mesh.vertex(ex.mesh.corner(f, (k + 1) % 3)) - ex.mesh.vertex(v)));
  }
  return gap > ex.opts.hidden_search_reach * std::sqrt(edge2) * std::sqrt(slope2);
}

// Marks face f's corners.
void set_corners(RankedBits& bits, const TriangleMesh& mesh, size_t f) {
  for (int k = 0; k < 3; ++k) bits.set(mesh.corner(f, k));
}

// Keeps the entries of a per-vertex array for the members only, in order;
// `kept` becomes the (counted) set, so that rank() finds them.
template <class T>
void keep_members(std::vector<T>& per_vertex, RankedBits& members, RankedBits& kept) {
  members.count();
  std::vector<T> out;
  out.reserve(members.members());
  for (size_t v = members.next(0); v < per_vertex.size(); v = members.next(v + 1)) out.push_back(per_vertex[v]);
  per_vertex = std::move(out);
  kept = std::move(members);
}

// Power, right after pass 1: vertex gradients are read again only at the
// corners of faces with an edge whose range holds an isovalue (`hit`; the
// crossed faces, and the ends of every edge that gets samples, are among
// them) and of faces the hidden-loop search may probe, those the prefilter
// keeps for some isovalue. Only those keep theirs, before pass 2 adds its
// samples. A face with a hit edge has two corners on it (`hit_ends`), so
// the faces with two corners there are kept: a superset, found without edge
// ids. With the search over every face (reach 0), or over every edge (no
// samples: add_hidden_crossing_samples), all are kept.
void compact_vertex_gradients(Extraction& ex, std::span<const double> isovalues, const RankedBits& hit_ends) {
  const bool search_loops = ex.opts.find_hidden_components;
  if (search_loops && (!(ex.opts.hidden_search_reach > 0) || ex.per_edge == 0)) return;
  const size_t nf = ex.mesh.num_faces();
  RankedBits keep;
  keep.assign(ex.nv);
  if (search_loops) ex.probe_candidate.assign(nf);
  for (size_t f = ex.face_begin; f < ex.face_end; ++f) {
    if (ex.et.degenerate[f]) continue;
    if (corners_in(hit_ends, ex.mesh, f) >= 2) set_corners(keep, ex.mesh, f);
    if (!search_loops) continue;
    bool candidate = false;
    for (double c : isovalues) candidate |= !prefilter_rules_out(ex, f, c);
    if (!candidate) continue;
    ex.probe_candidate.set(f);
    set_corners(keep, ex.mesh, f);
  }
  keep_members(ex.vertex_grad, keep, ex.grad_kept);
}

// Power, before the isovalues, once the vertex gradients are compacted:
// vertex values are read again only at the corners of faces with an active
// edge (every face that can be crossed, lie at an isovalue, or hold a vertex
// at one) and of the faces the hidden-loop search may probe. Every other
// face has all its samples on one side of every isovalue, and the face
// classification skips it before reading a value. A shard keeps every
// value: it lists the vertices at an isovalue of the whole mesh.
void compact_vertex_values(Extraction& ex) {
  const size_t nf = ex.mesh.num_faces();
  if (!ex.grad_kept.size() || ex.face_begin > 0 || ex.face_end < nf) return;
  RankedBits keep;
  keep.assign(ex.nv);
  for (uint32_t f : ex.active_faces) set_corners(keep, ex.mesh, f);
  if (ex.probe_candidate.size())
    for (size_t f = ex.probe_candidate.next(0); f < nf; f = ex.probe_candidate.next(f + 1))
      set_corners(keep, ex.mesh, f);
  keep_members(ex.vertex_value, keep, ex.value_kept);
}

// Samples f in two passes so that memory stays proportional to the curve,
// not to the mesh. Pass 1 evaluates every Steiner point in small per-thread
// batches and keeps only each edge's value range (and whether f turns
// toward an isovalue between two samples). A face is active if the range of
// its edges contains an isovalue; pass 2 evaluates and stores the samples of
// the edges of active faces. Inactive edges keep no samples: no isovalue
// lies within their range, so they carry no crossing.
void sample_field(Extraction& ex, std::span<const double> isovalues, size_t& nan_points) {
  const size_t ne = ex.num_edges;
  const int n = ex.per_edge;
  const double ztol = ex.opts.zero_tolerance;
  const bool look_for_dips = ex.opts.method == IsolineMethod::power && ex.opts.find_hidden_components;
  std::vector<double> sorted(isovalues.begin(), isovalues.end());
  std::sort(sorted.begin(), sorted.end());
  auto contains_isovalue = [&](double lo, double hi) {
    auto it = std::lower_bound(sorted.begin(), sorted.end(), lo - ztol);
    return it != sorted.end() && *it <= hi + ztol;
  };

  // No edge lookups until the active faces are found: the vertex index of
  // the edge table goes for the sampling's peak, and is rebuilt after it.
  std::vector<uint32_t>().swap(ex.et.first_edge);
  ex.vertex_value.resize(ex.nv);
  ex.vertex_grad.resize(ex.nv);
  std::atomic<size_t> nan_count{0};
  ParallelOptions p = ex.par;
  p.grain = kEvalBatch;
  parallel_for(
      ex.nv,
      [&](size_t b, size_t e) {
        std::vector<Vec3> pts(e - b), grads(e - b);
        std::vector<uint32_t> faces(e - b);
        for (size_t v = b; v < e; ++v) {
          pts[v - b] = ex.mesh.vertex(v);
          faces[v - b] = ex.et.vertex_face[v];
        }
        std::span<double> vals = std::span<double>(ex.vertex_value).subspan(b, e - b);
        ex.field.evaluate(pts, faces, vals, grads);
        size_t bad = 0;
        for (size_t v = b; v < e; ++v) {
          ex.vertex_grad[v] = to_vec3f(grads[v - b]);
          bad += ex.et.vertex_face[v] != kNone && !std::isfinite(ex.vertex_value[v]);
        }
        nan_count += bad;
      },
      p);
  // vertex_face was the vertices' evaluation context: a bit per vertex in
  // use is all that is read from here on.
  ex.used_vertices.assign(ex.nv);
  for (size_t v = 0; v < ex.nv; ++v)
    if (ex.et.vertex_face[v] != kNone) ex.used_vertices.set(v);
  std::vector<uint32_t>().swap(ex.et.vertex_face);

  // Pass 1.
  // The range of f along edge e holds an isovalue (edge_hit), or e has a
  // NaN sample or vertex (edge_has_nan). A face's edges share corners, so
  // their ranges overlap and the face's range holds an isovalue exactly
  // when one of its edges' does: a bit per edge suffices.
  // Bits, set without atomics: chunks of whole 64-edge words each.
  RankedBits edge_hit, edge_has_nan;
  edge_hit.assign(ne);
  edge_has_nan.assign(ne);
  const size_t edges_per_chunk = (std::max<size_t>(1, kEvalBatch / std::max(1, n)) + 63) / 64 * 64;
  std::vector<double> uniform(n);
  for (int j = 0; j < n; ++j) uniform[j] = uniform_t(j, n);
  p.grain = edges_per_chunk;
  if (n > 0) {
    parallel_for(
        ne,
        [&](size_t b, size_t e) {
          // Per-thread buffers, reused across chunks and calls: allocating and
          // zeroing them for every 1K points cost a quarter of the evaluation.
          struct Buffers {
            std::vector<Vec3> pts, grads;
            std::vector<uint32_t> faces;
            std::vector<double> vals;
            std::vector<Edge> edges;  // the chunk's, read from the mesh once
          };
          thread_local Buffers buf;
          const size_t m = (e - b) * n;
          if (buf.pts.size() < m) {
            buf.pts.resize(m), buf.grads.resize(m), buf.faces.resize(m), buf.vals.resize(m);
          }
          if (buf.edges.size() < e - b) buf.edges.resize(e - b);
          std::span<Vec3> pts(buf.pts.data(), m), grads(buf.grads.data(), m);
          std::span<uint32_t> faces(buf.faces.data(), m);
          std::span<double> vals(buf.vals.data(), m);
          size_t used = 0;
          for (size_t ed = b; ed < e; ++ed) {
            const Edge edg = buf.edges[ed - b] = ex.edge(ed);
            const Vec3 a = ex.mesh.vertex(edg.v0), c1 = ex.mesh.vertex(edg.v1);
            const uint32_t face = ex.edge_face(ed);
            for (int j = 0; j < n; ++j) {
              size_t id = (ed - b) * n + j;
              pts[id] = lerp(a, c1, uniform[j]);  // as edge_point
              faces[id] = face;
            }
            used += ex.edge_ok(ed);
          }
          if (used == e - b) {
            ex.field.evaluate(pts, faces, vals, grads);
          } else if (used > 0) {
            // A shard: evaluate only its edges' samples.
            std::vector<Vec3> sp, sg;
            std::vector<uint32_t> sf;
            std::vector<double> sv;
            for (size_t ed = b; ed < e; ++ed)
              if (ex.edge_ok(ed))
                for (int j = 0; j < n; ++j) {
                  sp.push_back(pts[(ed - b) * n + j]);
                  sf.push_back(faces[(ed - b) * n + j]);
                }
            sv.resize(sp.size());
            sg.resize(sp.size());
            ex.field.evaluate(sp, sf, sv, sg);
            size_t k = 0;
            for (size_t ed = b; ed < e; ++ed)
              if (ex.edge_ok(ed))
                for (int j = 0; j < n; ++j, ++k) {
                  vals[(ed - b) * n + j] = sv[k];
                  grads[(ed - b) * n + j] = sg[k];
                }
          }
          size_t bad = 0;
          for (size_t ed = b; ed < e; ++ed) {
            if (!ex.edge_ok(ed)) {  // outside the shard: never active
              continue;
            }
            const Edge edg = buf.edges[ed - b];
            const Vec3 dir = ex.mesh.vertex(edg.v1) - ex.mesh.vertex(edg.v0);
            const double h = 1.0 / (n + 1);
            const double f0 = ex.vertex_value[edg.v0], f1 = ex.vertex_value[edg.v1];
            double l = std::min(f0, f1), u = std::max(f0, f1);
            // Both ends explicitly: min and max pass a NaN second argument over.
            bool nan_edge = !std::isfinite(f0) || !std::isfinite(f1);
            double fa = f0, da = dot(to_vec3(ex.vertex_grad[edg.v0]), dir) * h;
            const double d1 = dot(to_vec3(ex.vertex_grad[edg.v1]), dir) * h;
            for (int j = 0; j <= n; ++j) {
              const size_t id = (ed - b) * n + j;
              double fb = j < n ? vals[id] : f1;
              double db = j < n ? dot(grads[id], dir) * h : d1;
              if (j < n && !std::isfinite(fb)) {
                ++bad;
                nan_edge = true;
              }
              l = std::min(l, fb), u = std::max(u, fb);
              if (look_for_dips && da * db < 0 && std::isfinite(da + db)) {
                // f turns between the samples: widen the range by the
                // estimated turning value, twice over, so a dip that
                // reaches an isovalue keeps its faces active.
                double turn;
                hermite_turning_point(fa, fb, da, db, turn);
                double near = da < 0 ? std::min(fa, fb) : std::max(fa, fb);
                double reach = turn + (turn - near);
                if (std::isfinite(reach)) l = std::min(l, reach), u = std::max(u, reach);
              }
              fa = fb, da = db;
            }
            if (contains_isovalue(l, u)) edge_hit.set(ed);
            if (nan_edge) edge_has_nan.set(ed);
          }
          nan_count += bad;
        },
        p);
  } else {
    for (size_t ed = 0; ed < ne; ++ed) {
      const Edge edg = ex.edge(ed);
      if (!ex.edge_ok(ed)) continue;
      const double l = std::min(ex.value(edg.v0), ex.value(edg.v1));
      const double u = std::max(ex.value(edg.v0), ex.value(edg.v1));
      const bool nan_edge = !std::isfinite(ex.value(edg.v0)) || !std::isfinite(ex.value(edg.v1));
      if (contains_isovalue(l, u)) edge_hit.set(ed);
      if (nan_edge) edge_has_nan.set(ed);
    }
  }
  nan_points = nan_count.load();
  // A shard samples only its own edges.
  size_t sampled_edges = ne;
  if (!ex.edge_in_range.empty())
    sampled_edges = static_cast<size_t>(std::count(ex.edge_in_range.begin(), ex.edge_in_range.end(), 1));
  ex.evaluations += ex.nv + sampled_edges * n;

  // Active edges: those of faces whose range holds an isovalue. PLM keeps
  // every edge, since its interior grid can hold loops the edges miss.
  ex.active_edges.assign(ne);
  auto activate = [&](size_t e) { ex.active_edges.set(e); };
  if (ex.opts.method == IsolineMethod::plm) {
    for (size_t e = 0; e < ne; ++e)
      if (ex.edge_ok(e)) activate(e);
  } else {
    auto marked = [&](size_t e) { return edge_hit.test(e) || edge_has_nan.test(e); };
    const RankedBits hit_ends = ends_of_marked_edges(ex, marked);
    // A large mesh without the edge list (the cut's) keeps only the
    // gradients read again (IsolineOptions::compact_from_faces).
    if (ex.compact) compact_vertex_gradients(ex, isovalues, hit_ends);
    ex.et.index_by_vertex(ex.mesh);  // power keeps no face edges
    std::vector<uint32_t> hit_faces, hit_face_edges;
    faces_with_marked_edge(ex, ex.face_begin, ex.face_end, marked, hit_ends, hit_faces, &hit_face_edges);
    for (uint32_t e : hit_face_edges) activate(e);
  }
  for (size_t e = edge_has_nan.next(0); e < ne; e = edge_has_nan.next(e + 1))
    ex.nan_edges.push_back(static_cast<uint32_t>(e));
  edge_hit.release();
  edge_has_nan.release();
  ex.active_edges.count();

  keep_active_face_edges(ex);  // before the samples are kept: that is the phase's peak

  // Pass 2: the active edges' samples again, kept.
  const size_t kept = size_t{ex.active_edges.members()} * n;
  // Room for the hidden-crossing samples, so that adding them rarely moves
  // the arrays.
  ex.steiner_value.reserve(kept + kept / 256 + 64);
  ex.steiner_grad.reserve(kept + kept / 256 + 64);
  ex.steiner_value.resize(kept);
  ex.steiner_grad.resize(kept);
  parallel_for(
      ne,
      [&](size_t b, size_t e) {
        const size_t first = size_t{ex.active_edges.rank(b)} * n, last = size_t{ex.active_edges.rank(e)} * n;
        if (first == last) return;
        std::vector<Vec3> pts(last - first), grads(last - first);
        std::vector<uint32_t> faces(last - first);
        size_t id = 0;
        for (size_t ed = b; ed < e; ++ed) {
          if (!ex.active_edges.test(ed)) continue;
          const uint32_t edge = static_cast<uint32_t>(ed), face = ex.edge_face(edge);
          for (int j = 0; j < n; ++j, ++id) {
            pts[id] = ex.edge_point(edge, uniform_t(j, n));
            faces[id] = face;
          }
        }
        ex.field.evaluate(pts, faces, std::span<double>(ex.steiner_value).subspan(first, last - first),
                          grads);
        for (size_t i = 0; i < grads.size(); ++i) ex.steiner_grad[first + i] = to_vec3f(grads[i]);
      },
      p);
  if (ex.opts.method != IsolineMethod::plm) ex.evaluations += kept;
}

// Finds isoline crossings that the uniform samples step over: where f along
// an edge turns between two samples (its derivative changes sign), the
// extremum is estimated from the cubic Hermite interpolant of the two
// samples' values and slopes, evaluated, and added as a sample when some
// isovalue separates it from both neighbours. Two rounds catch a second dip
// inside the first. Returns the number of samples added.
size_t add_hidden_crossing_samples(Extraction& ex, std::span<const double> isovalues) {
  const size_t ne = ex.num_edges;
  size_t added_total = 0;
  for (int round = 0; round < 2; ++round) {
    struct Candidate {
      uint32_t edge;
      int after;  // insert after interior index `after` (-1: after v0)
      double t;
      // Bracket of the turning point: parameters, values and slopes (per unit t).
      double ta, tb, fa, fb, da, db;
      bool done = false;
    };
    std::vector<Candidate> cands;
    // Inactive edges have no isovalue in their range (without samples every
    // edge is looked at).
    auto next_edge = [&](size_t e) { return ex.per_edge > 0 ? ex.active_edges.next(e) : e; };
    for (uint32_t e = static_cast<uint32_t>(next_edge(0)); e < ne; e = static_cast<uint32_t>(next_edge(e + 1))) {
      const int n = ex.edge_sample_count(e);
      if (!ex.edge_ok(e)) continue;
      const Edge ed = ex.edge(e);
      const Vec3 dir = ex.mesh.vertex(ed.v1) - ex.mesh.vertex(ed.v0);
      auto id_at = [&](int k) { return k == 0 ? ed.v0 : (k == n + 1 ? ed.v1 : ex.edge_sample(e, k - 1)); };
      auto t_at = [&](int k) { return k == 0 ? 0.0 : (k == n + 1 ? 1.0 : ex.sample_t(e, k - 1)); };
      for (int k = 0; k <= n; ++k) {
        uint32_t ia = id_at(k), ib = id_at(k + 1);
        double fa = ex.value(ia), fb = ex.value(ib);
        double da = dot(ex.grad(ia), dir), db = dot(ex.grad(ib), dir);
        if (!(std::isfinite(fa) && std::isfinite(fb) && std::isfinite(da) && std::isfinite(db)))
          continue;
        if (!(da * db < 0)) continue;
        // Some isovalue between the endpoints' side and the turning side?
        bool relevant = false;
        for (double c : isovalues) {
          int sa = sign_of(fa - c, 0), sb = sign_of(fb - c, 0);
          if (sa == sb && sa != 0 && ((sa > 0) == (da < 0))) relevant = true;
        }
        if (!relevant) continue;
        cands.push_back({e, k - 1, 0.0, t_at(k), t_at(k + 1), fa, fb, da, db});
      }
    }
    if (cands.empty()) break;
    // Zoom in on each turning point: the Hermite estimate of the bracket,
    // safeguarded by bisection, narrowed by the sign of the slope there,
    // until a sample lies across an isovalue or the bracket closes. A thin
    // dip (the tip of a cusp grazing an edge) needs several steps.
    std::vector<double> vals(cands.size());
    std::vector<Vec3> grads(cands.size());
    std::vector<uint32_t> active(cands.size());
    std::iota(active.begin(), active.end(), 0u);
    std::vector<Vec3> pts;
    std::vector<uint32_t> faces;
    std::vector<double> v1;
    std::vector<Vec3> g1;
    for (int it = 0; it < 40 && !active.empty(); ++it) {
      pts.resize(active.size());
      faces.resize(active.size());
      for (size_t q = 0; q < active.size(); ++q) {
        Candidate& cd = cands[active[q]];
        const double h = cd.tb - cd.ta;
        double turn;
        double u = hermite_turning_point(cd.fa, cd.fb, cd.da * h, cd.db * h, turn);
        if (it % 3 == 2 || !(u > 0.02 && u < 0.98)) u = 0.5;  // guarantee progress
        cd.t = cd.ta + u * h;
        pts[q] = ex.edge_point(cd.edge, cd.t);
        faces[q] = ex.edge_face(cd.edge);
      }
      v1.resize(active.size());
      g1.resize(active.size());
      ex.evaluate(pts, faces, v1, g1);
      std::vector<uint32_t> next;
      for (size_t q = 0; q < active.size(); ++q) {
        const uint32_t i = active[q];
        Candidate& cd = cands[i];
        vals[i] = v1[q];
        grads[i] = g1[q];
        if (!std::isfinite(v1[q])) continue;
        bool crossed = false;
        for (double c : isovalues)
          if (sign_of(cd.fa - c, 0) != 0 && sign_of(v1[q] - c, 0) != sign_of(cd.fa - c, 0) &&
              sign_of(cd.fb - c, 0) == sign_of(cd.fa - c, 0))
            crossed = true;
        if (crossed) {
          cd.done = true;
          continue;
        }
        const Edge ed = ex.edge(cd.edge);
        double d = dot(g1[q], ex.mesh.vertex(ed.v1) - ex.mesh.vertex(ed.v0));
        if (!std::isfinite(d)) continue;
        if ((d < 0) == (cd.da < 0)) cd.ta = cd.t, cd.fa = v1[q], cd.da = d;
        else cd.tb = cd.t, cd.fb = v1[q], cd.db = d;
        if (cd.tb - cd.ta > 1e-13) next.push_back(i);
      }
      active.swap(next);
    }
    // Keep the samples that lie across an isovalue. They are stored after
    // all others, and their edges get their sample lists in t order.
    std::vector<uint32_t> edges_with_added;
    for (const Candidate& cd : cands)
      if (cd.done && (edges_with_added.empty() || edges_with_added.back() != cd.edge))
        edges_with_added.push_back(cd.edge);
    if (edges_with_added.empty()) break;
    std::vector<uint32_t> new_edges;
    std::set_union(ex.extra_edges.begin(), ex.extra_edges.end(), edges_with_added.begin(),
                   edges_with_added.end(), std::back_inserter(new_edges));
    std::vector<uint32_t> new_offset{0}, new_ids;
    std::vector<double> new_t;
    size_t ci = 0;
    for (uint32_t e : new_edges) {
      while (ci < cands.size() && cands[ci].edge < e) ++ci;
      // Candidates are in (edge, after) order; merge them in.
      auto emit_candidates_after = [&](int after) {
        for (; ci < cands.size() && cands[ci].edge == e && cands[ci].after == after; ++ci) {
          if (!cands[ci].done) continue;
          new_ids.push_back(static_cast<uint32_t>(ex.nv + ex.steiner_value.size()));
          new_t.push_back(cands[ci].t);
          ex.steiner_value.push_back(vals[ci]);
          ex.steiner_grad.push_back(to_vec3f(grads[ci]));
          ++added_total;
        }
      };
      emit_candidates_after(-1);
      for (int j = 0; j < ex.edge_sample_count(e); ++j) {
        new_ids.push_back(ex.edge_sample(e, j));
        new_t.push_back(ex.sample_t(e, j));
        emit_candidates_after(j);
      }
      new_offset.push_back(static_cast<uint32_t>(new_ids.size()));
    }
    ex.extra_edges.swap(new_edges);
    ex.extra_offset.swap(new_offset);
    ex.extra_ids.swap(new_ids);
    ex.extra_t.swap(new_t);
  }
  return added_total;
}

// ---------------------------------------------------------------------------
// Canonical crossings (step 2): one per sign change along an edge, one per
// vertex at the isovalue.

struct Bracket {
  uint32_t edge;
  double ta, tb, sa, sb;  // sa, sb of opposite signs
};

IsoCrossings find_crossings(Extraction& ex, double c) {
  IsoCrossings out;
  const double ztol = ex.opts.zero_tolerance;
  const size_t ne = ex.num_edges;

  for (size_t v = 0; v < ex.nv; ++v) {
    if (!ex.vertex_used(v)) continue;
    // A vertex at c is a corner of faces with an active edge: kept.
    if (ex.value_kept.size() && !ex.value_kept.test(v)) continue;
    double s = ex.value(v) - c;
    if (std::isfinite(s) && sign_of(s, ztol) == 0) {
      out.vertices_at_c.push_back(static_cast<uint32_t>(v));
      Crossing cr;
      cr.position = ex.mesh.vertex(v);
      cr.edge = kNone;
      cr.vertex = static_cast<uint32_t>(v);
      out.crossings.push_back(cr);
    }
  }
  // Brackets between consecutive nonzero samples of opposite sign, listed
  // per chunk of edges and joined in edge order.
  constexpr size_t kEdgeChunk = 4096;
  std::vector<std::vector<Bracket>> chunk_brackets((ne + kEdgeChunk - 1) / kEdgeChunk);
  parallel_for(
      ne,
      [&](size_t b, size_t end) {
        std::vector<Bracket>& out_b = chunk_brackets[b / kEdgeChunk];
        for (size_t e = b; e < end; ++e) {
          if (ex.edge_nan(static_cast<uint32_t>(e)) || !ex.edge_ok(e)) continue;
          // An inactive edge has no isovalue in its range, so no sign change
          // (vertices at c are crossings of their own, above).
          if (!ex.active_edges.test(e)) continue;
          const Edge ed = ex.edge(e);
          double last_t = 0, last_s = 0;
          int last_sign = 0;
          auto visit = [&](double t, double s) {
            int sg = sign_of(s, ztol);
            if (sg == 0) return;
            if (last_sign != 0 && sg != last_sign) {
              out_b.push_back({static_cast<uint32_t>(e), last_t, t, last_s, s});
            }
            last_t = t, last_s = s, last_sign = sg;
          };
          visit(0.0, ex.value(ed.v0) - c);
          const uint32_t edge = static_cast<uint32_t>(e);
          const Extraction::EdgeSamples es = ex.samples(edge);
          for (int j = 0; j < es.count; ++j) visit(es.param(j), ex.value(es.id(j)) - c);
          visit(1.0, ex.value(ed.v1) - c);
        }
      },
      ParallelOptions{ex.par.pool, ex.par.max_threads, kEdgeChunk, ex.par.cancel});
  std::vector<Bracket> brackets;
  for (const std::vector<Bracket>& cb : chunk_brackets) brackets.insert(brackets.end(), cb.begin(), cb.end());

  const size_t nb = brackets.size();
  std::vector<double> t(nb);
  for (size_t i = 0; i < nb; ++i) {
    const Bracket& b = brackets[i];
    t[i] = b.ta + (b.tb - b.ta) * (b.sa / (b.sa - b.sb));  // regula falsi start
  }
  if (ex.opts.method == IsolineMethod::power && nb > 0) {
    // Safeguarded Newton along the edge, all brackets in one batch per step.
    const double root_tol = std::max(ztol, 1e-3 * ex.opts.refine_tolerance);
    std::vector<uint32_t> active(nb);
    std::iota(active.begin(), active.end(), 0u);
    std::vector<Vec3> pts;
    std::vector<uint32_t> faces;
    std::vector<double> vals;
    std::vector<Vec3> grads;
    std::vector<double> best_s(nb, INFINITY), best_t(t);
    for (int it = 0; it < 60 && !active.empty(); ++it) {
      pts.resize(active.size());
      faces.resize(active.size());
      for (size_t k = 0; k < active.size(); ++k) {
        const Bracket& b = brackets[active[k]];
        pts[k] = ex.edge_point(b.edge, t[active[k]]);
        faces[k] = ex.edge_face(b.edge);
      }
      vals.resize(active.size());
      grads.resize(active.size());
      ex.evaluate(pts, faces, vals, grads, kPointChunk);
      std::vector<uint32_t> next;
      for (size_t k = 0; k < active.size(); ++k) {
        uint32_t i = active[k];
        Bracket& b = brackets[i];
        double s = vals[k] - c;
        if (!std::isfinite(s)) {
          best_t[i] = 0.5 * (b.ta + b.tb);
          continue;
        }
        if (std::abs(s) < best_s[i]) best_s[i] = std::abs(s), best_t[i] = t[i];
        if (std::abs(s) <= root_tol) continue;
        if ((s > 0) == (b.sa > 0)) b.ta = t[i], b.sa = s;
        else b.tb = t[i], b.sb = s;
        if (b.tb - b.ta <= 1e-15) continue;
        const Edge ed = ex.edge(b.edge);
        double d = dot(grads[k], ex.mesh.vertex(ed.v1) - ex.mesh.vertex(ed.v0));
        double tn = t[i] - s / d;
        double lo = std::min(b.ta, b.tb), hi = std::max(b.ta, b.tb);
        if (!(tn > lo && tn < hi)) tn = 0.5 * (lo + hi);
        t[i] = tn;
        next.push_back(i);
      }
      active.swap(next);
    }
    t = best_t;
  }
  out.edge_crossing_ids.resize(nb);
  out.edge_crossing_edge.resize(nb);
  for (size_t i = 0; i < nb; ++i) {
    Crossing cr;
    cr.edge = brackets[i].edge;
    cr.t = t[i];
    cr.position = ex.edge_point(cr.edge, cr.t);
    out.edge_crossing_ids[i] = static_cast<uint32_t>(out.crossings.size());
    out.edge_crossing_edge[i] = cr.edge;
    out.crossings.push_back(cr);
  }
  return out;
}

// ---------------------------------------------------------------------------
// Per-face curves (steps 3 and 4 of the paper: power diagram, then pairing
// with the canonical crossings).

struct FaceWork {
  std::vector<BoundaryItem> items;
  std::vector<uint32_t> site_item;  // item index of each nonzero site
  std::vector<uint32_t> item_gap;   // gap of each item (last site at or before)
  std::vector<Event> events;
  std::vector<int32_t> gap_event;   // event index per gap or -1
  // Scratch, kept across faces.
  std::vector<uint32_t> candidate;  // build_boundary: crossing item per gap
  std::vector<Vec2> pos2;
  std::vector<double> radius, site_dd, site_gt;
  struct SignSites {
    std::vector<double> x, y, s;  // 2D position and |f - c| of the sites of one sign
  } sign_sites[2];
  // power_face: its sites, diagram and the hull-edge mapping.
  std::vector<PowerSite> sites, scaled;
  PowerWorkspace power;
  PowerChains chains;
  std::vector<int> chain_of_entry, chain_of_exit, chain_begin, chain_end, hull_events;
  std::vector<std::pair<int, int>> pairs;
};

// Builds the ccw boundary of face f: corners, Steiner samples and crossings.
void build_boundary(const Extraction& ex, const IsoCrossings& cr, size_t f, double c,
                    FaceWork& w) {
  const double ztol = ex.opts.zero_tolerance;
  w.items.clear();
  for (int k = 0; k < 3; ++k) {
    uint32_t v = ex.mesh.corner(f, k);
    BoundaryItem corner;
    corner.pos = ex.mesh.vertex(v);
    corner.sample = v;
    corner.sign = sign_of(ex.value(v) - c, ztol);
    if (corner.sign == 0) corner.crossing = cr.vertex_crossing(v);
    w.items.push_back(corner);
    uint32_t e = ex.face_edge(f, k);
    bool rev = ex.et.reversed(ex.mesh, f, k);
    const std::pair<uint32_t, uint32_t> crossed = cr.edge_crossings(e);
    const uint32_t c0 = crossed.first, c1 = crossed.second;
    const Extraction::EdgeSamples es = ex.samples(e);
    const int n = es.count;
    // Merge samples and crossings by parameter along the face's direction.
    int j = 0;
    uint32_t ci = 0, nc = c1 - c0;
    auto sample_at = [&](int jj) { return rev ? n - 1 - jj : jj; };
    auto crossing_at = [&](uint32_t k2) { return cr.edge_crossing_ids[rev ? c1 - 1 - k2 : c0 + k2]; };
    auto face_t = [&](double t) { return rev ? 1.0 - t : t; };
    while (j < n || ci < nc) {
      bool take_sample;
      if (j >= n) take_sample = false;
      else if (ci >= nc) take_sample = true;
      else {
        // Compared in the edge's own parameter, ties mirrored when the face
        // runs against the edge: both faces of an edge see its samples and
        // crossings in one order (1 - t would round two close ones together).
        const double ts = es.param(sample_at(j)), tc = cr.crossings[crossing_at(ci)].t;
        take_sample = rev ? ts > tc : ts <= tc;
      }
      BoundaryItem it;
      if (take_sample) {
        int jj = sample_at(j++);
        it.side = k;
        it.t = face_t(es.param(jj));
        it.sample = es.id(jj);
        it.pos = ex.edge_point(e, es.param(jj));
        it.sign = sign_of(ex.value(it.sample) - c, ztol);
      } else {
        it.crossing = crossing_at(ci++);
        it.pos = cr.crossings[it.crossing].position;
      }
      w.items.push_back(it);
    }
  }
  // Sites and gaps.
  w.site_item.clear();
  for (uint32_t i = 0; i < w.items.size(); ++i) {
    BoundaryItem& it = w.items[i];
    if (it.sample != kNone && it.sign != 0) {
      it.site = static_cast<uint32_t>(w.site_item.size());
      w.site_item.push_back(i);
    }
  }
  const uint32_t m = static_cast<uint32_t>(w.site_item.size());
  w.events.clear();
  w.gap_event.clear();
  // Every boundary sample within zero_tolerance of c (or none at all): no
  // gap between sites to hold a crossing, so no event. Gaps are site
  // indices, and m - 1 would wrap to kNone below.
  if (m == 0) return;
  w.item_gap.assign(w.items.size(), 0);
  uint32_t gap = m - 1;
  for (uint32_t i = 0; i < w.items.size(); ++i) {
    if (w.items[i].site != kNone) gap = w.items[i].site;
    w.item_gap[i] = gap;
  }
  // One event per gap whose sites differ in sign.
  w.gap_event.assign(m, -1);
  std::vector<uint32_t>& candidate = w.candidate;
  candidate.assign(m, kNone);
  for (uint32_t i = 0; i < w.items.size(); ++i) {
    const BoundaryItem& it = w.items[i];
    if (it.crossing == kNone) continue;
    uint32_t g = w.item_gap[i];
    bool edge_crossing = it.sample == kNone;
    if (candidate[g] == kNone || (edge_crossing && w.items[candidate[g]].sample != kNone))
      candidate[g] = i;
  }
  for (uint32_t g = 0; g < m; ++g) {
    int a = w.items[w.site_item[g]].sign, b = w.items[w.site_item[(g + 1) % m]].sign;
    if (a == b || candidate[g] == kNone) continue;
    w.gap_event[g] = static_cast<int32_t>(w.events.size());
    w.events.push_back({w.items[candidate[g]].crossing, a > 0, g});
  }
}

// Pairs each start event with the next end event in ccw order. Used when the
// power diagram cannot be used; the pieces get their geometry from refinement.
void pair_adjacent(const FaceWork& w, std::vector<std::pair<int, int>>& pairs) {
  const size_t n = w.events.size();
  for (size_t i = 0; i < n; ++i) {
    if (!w.events[i].start) continue;
    size_t j = (i + 1) % n;
    if (!w.events[j].start) pairs.emplace_back(static_cast<int>(i), static_cast<int>(j));
  }
}

struct FaceResult {
  std::vector<CurvePiece> pieces;
  size_t interior_loops = 0;
  double triangulation_seconds = 0;  // in CGAL (PowerChains::triangulation_seconds)
};

// Radius (estimated distance to the isoline) of every boundary site, from
// its sample's |f - c| and tangential gradient (Eq. 4).
void site_radii(const Extraction& ex, const FaceFrame& fr, FaceWork& w, double c,
                std::span<const Vec2> pos2, std::vector<double>& radius) {
  const size_t m = w.site_item.size();
  // The sites of each sign as flat arrays, in site order, so that the
  // nearest-opposite search below is a tight loop over the other sign only.
  auto& side = w.sign_sites;  // [0]: positive, [1]: negative
  for (auto& sd : side) sd.x.clear(), sd.y.clear(), sd.s.clear();
  for (size_t i = 0; i < m; ++i) {
    const BoundaryItem& it = w.items[w.site_item[i]];
    auto& sd = side[it.sign > 0 ? 0 : 1];
    sd.x.push_back(pos2[i].x), sd.y.push_back(pos2[i].y);
    sd.s.push_back(std::abs(ex.value(it.sample) - c));
  }
  radius.resize(m);
  // The tangential gradient norms first, in a loop of their own: the
  // gradients are spread over three edges' samples, and their cache misses
  // then overlap instead of waiting behind the search below.
  std::vector<double>& gt = w.site_gt;
  gt.resize(m);
  for (size_t i = 0; i < m; ++i)
    gt[i] = norm(fr.tangential(ex.grad(w.items[w.site_item[i]].sample)));
  std::vector<double>& dd = w.site_dd;
  dd.resize(std::max(side[0].x.size(), side[1].x.size()));
  size_t next[2] = {0, 0};
  for (size_t i = 0; i < m; ++i) {
    const BoundaryItem& it = w.items[w.site_item[i]];
    const int own = it.sign > 0 ? 0 : 1;
    const double s = side[own].s[next[own]++];
    const auto& opp = side[1 - own];
    // The isoline separates opposite-sign sites, so the nearest one bounds the
    // distance from above (the first of equally near ones, as in site order).
    // Two passes: a branch-free minimum, then its first index.
    const size_t no = opp.x.size();
    double d_opp = INFINITY, s_opp = 0;
    const double x = pos2[i].x, y = pos2[i].y;
    for (size_t j = 0; j < no; ++j) {
      const double dx = opp.x[j] - x, dy = opp.y[j] - y;
      dd[j] = dx * dx + dy * dy;
      d_opp = std::min(d_opp, dd[j]);
    }
    for (size_t j = 0; j < no; ++j)
      if (dd[j] == d_opp) {
        s_opp = opp.s[j];
        break;
      }
    d_opp = std::sqrt(d_opp);
    double r = s / gt[i];
    if (!std::isfinite(r) || !(gt[i] > 0)) {
      // Vanishing gradient: secant estimate toward the nearest opposite site.
      r = std::isfinite(d_opp) ? d_opp * s / (s + s_opp) : 0;
    }
    radius[i] = std::min(r, d_opp);
  }
}

// A sample inside a face whose sign differs from the face's boundary: the
// seed of a loop that no edge sample sees.
struct HiddenSite {
  Vec3 position;
  double s;  // f - c
  Vec3 gradient;
};

// Searches face f, whose boundary samples all have sign `boundary_sign`, for
// points of the opposite sign: a sub-triangle is ruled out when interval
// arithmetic over its bounding box excludes c, otherwise its centroid is
// sampled and, if that does not settle it, it is split in four, down to
// `depth` levels. `undecided` is set when some part could not be decided
// (depth exhausted, or a bound that does not tighten).
void search_hidden_loop(const Extraction& ex, uint32_t f, double c, int boundary_sign, Vec3 a,
                        Vec3 b, Vec3 d, int depth, double parent_width,
                        std::vector<HiddenSite>& found, bool& undecided) {
  if (found.size() >= 8 || undecided) return;
  Box3 box{{std::min({a.x, b.x, d.x}), std::min({a.y, b.y, d.y}), std::min({a.z, b.z, d.z})},
           {std::max({a.x, b.x, d.x}), std::max({a.y, b.y, d.y}), std::max({a.z, b.z, d.z})}};
  std::optional<Interval> range = ex.field.range(box);
  if (range && !(std::isfinite(range->lo) && std::isfinite(range->hi))) range.reset();
  if (!range) return;  // no bound: nothing to search with (see the header)
  if (!range->contains(c)) return;
  Vec3 centroid = (1.0 / 3.0) * (a + b + d);
  double v;
  Vec3 g;
  ex.field.evaluate(std::span<const Vec3>(&centroid, 1), std::span<const uint32_t>(&f, 1),
                    std::span<double>(&v, 1), std::span<Vec3>(&g, 1));
  const int sg = sign_of(v - c, ex.opts.zero_tolerance);
  if (sg != 0 && sg != boundary_sign && std::isfinite(v)) {
    found.push_back({centroid, v - c, g});
    return;
  }
  // A bound that does not tighten on a part half the size cannot decide.
  const double width = range->hi - range->lo;
  if (depth == 0 || width > 0.75 * parent_width) {
    undecided = true;
    return;
  }
  Vec3 ab = 0.5 * (a + b), bd = 0.5 * (b + d), da = 0.5 * (d + a);
  search_hidden_loop(ex, f, c, boundary_sign, a, ab, da, depth - 1, width, found, undecided);
  search_hidden_loop(ex, f, c, boundary_sign, ab, b, bd, depth - 1, width, found, undecided);
  search_hidden_loop(ex, f, c, boundary_sign, da, bd, d, depth - 1, width, found, undecided);
  search_hidden_loop(ex, f, c, boundary_sign, ab, bd, da, depth - 1, width, found, undecided);
}

void power_face(const Extraction& ex, const IsoCrossings& cr, size_t f, double c, uint32_t iso,
                std::span<const HiddenSite> hidden, FaceWork& w, FaceResult& out) {
  build_boundary(ex, cr, f, c, w);
  out.pieces.clear();
  out.triangulation_seconds = 0;
  if (w.events.empty() && hidden.empty()) return;
  const FaceFrame fr = face_frame(ex.mesh, f);
  const uint32_t m = static_cast<uint32_t>(w.site_item.size());
  std::vector<Vec2>& pos2 = w.pos2;
  pos2.resize(m);
  // Steiner samples are bulged outward by a negligible parabola so that all
  // boundary sites are strictly convex: with exact predicates, rounding would
  // otherwise put some just inside the hull and break the hull-gap mapping.
  const Vec2 c2[3] = {fr.to2d(fr.corners[0]), fr.to2d(fr.corners[1]), fr.to2d(fr.corners[2])};
  for (uint32_t i = 0; i < m; ++i) {
    const BoundaryItem& it = w.items[w.site_item[i]];
    pos2[i] = fr.to2d(it.pos);
    if (it.side >= 0) {
      Vec2 d = c2[(it.side + 1) % 3] - c2[it.side];
      Vec2 outward{d.y, -d.x};  // the triangle is ccw, so the right side is outside
      pos2[i] = pos2[i] + (1e-9 * it.t * (1 - it.t)) * outward;
    }
  }
  std::vector<double>& radius = w.radius;
  site_radii(ex, fr, w, c, pos2, radius);
  std::vector<PowerSite>& sites = w.sites;
  sites.resize(m);
  for (uint32_t i = 0; i < m; ++i)
    sites[i] = {pos2[i], radius[i] * radius[i], static_cast<int8_t>(w.items[w.site_item[i]].sign), i};
  // A hidden loop gets a grid of interior samples around it as well, so that
  // its diagram chain runs close to the loop rather than out at the corners.
  std::vector<HiddenSite> around;
  if (!hidden.empty()) {
    constexpr int kGrid = 12;
    std::vector<Vec3> pts;
    for (int i = 1; i < kGrid; ++i)
      for (int j = 1; i + j < kGrid; ++j)
        pts.push_back(fr.corners[0] + (double(i) / kGrid) * (fr.corners[1] - fr.corners[0]) +
                      (double(j) / kGrid) * (fr.corners[2] - fr.corners[0]));
    std::vector<double> vals(pts.size());
    std::vector<Vec3> grads(pts.size());
    std::vector<uint32_t> faces(pts.size(), static_cast<uint32_t>(f));
    ex.field.evaluate(pts, faces, vals, grads);
    for (size_t q = 0; q < pts.size(); ++q)
      if (std::isfinite(vals[q]) && sign_of(vals[q] - c, ex.opts.zero_tolerance) != 0)
        around.push_back({pts[q], vals[q] - c, grads[q]});
    around.insert(around.end(), hidden.begin(), hidden.end());
  }
  // An interior site at p with f - c = s: its weight is the estimated
  // squared distance to the isoline, capped by the nearest opposite site.
  auto interior_site = [&](Vec3 p, double s, Vec3 gradient) {
    PowerSite site;
    site.position = fr.to2d(p);
    site.sign = static_cast<int8_t>(s > 0 ? 1 : -1);
    double d_opp = INFINITY;
    for (const PowerSite& o : sites)
      if (o.sign != site.sign) d_opp = std::min(d_opp, norm(o.position - site.position));
    double r = std::abs(s) / norm(fr.tangential(gradient));
    if (!std::isfinite(r)) r = 0.5 * d_opp;
    site.weight = std::pow(std::min(r, d_opp), 2);
    return site;
  };
  for (const HiddenSite& h : around) sites.push_back(interior_site(h.position, h.s, h.gradient));
  // With several pieces in one face the pairing of crossings can be
  // ambiguous (two branches close together, as near a cusp), and a hidden
  // site loses the sign it carries. There, the weights are shrunk toward a
  // plain Voronoi diagram until no site is hidden, and the diagram's claim
  // that same-sign regions connect along its chords is tested by sampling f;
  // every contradicting sample becomes an interior site.
  const bool ambiguous = w.events.size() >= 4;
  // With one piece the pairing is fixed, and every other boundary site away
  // from the crossings only adds diagram vertices that thinning would drop:
  // leave those out (the two sites around each crossing always stay, so
  // every crossing keeps a hull edge of its own).
  const bool stride = w.events.size() == 2 && hidden.empty() && ex.opts.site_stride > 1;
  std::vector<uint8_t> keep;
  if (stride) {
    keep.assign(sites.size(), 1);
    for (uint32_t i = 0; i < m; ++i) keep[i] = i % ex.opts.site_stride == 0;
    for (const Event& e : w.events) keep[e.gap] = keep[(e.gap + 1) % m] = 1;
  }
  double weight_scale = 1.0;
  // Only the chord test of ambiguous faces reads the same-sign chords.
  PowerChainOptions pco;
  pco.same_sign_chords = ambiguous;
  PowerChains& pc = w.chains;
  std::vector<PowerSite>& scaled = w.scaled;
  auto diagram = [&](std::span<const PowerSite> of) {
    power_bisector_chains(of, pco, w.power, pc);
    out.triangulation_seconds += pc.triangulation_seconds;
  };
  auto build = [&]() {
    if (!stride && weight_scale == 1.0) {
      diagram(sites);  // the common case: no copy
    } else {
      scaled.clear();
      for (size_t i = 0; i < sites.size(); ++i)
        if (i >= keep.size() || keep[i]) scaled.push_back(sites[i]);
      for (PowerSite& st : scaled) st.weight *= weight_scale;
      diagram(scaled);
    }
    while (ambiguous && (pc.hidden_sites > 0 || !pc.ok) && weight_scale > 0) {
      weight_scale = weight_scale > 0.01 ? weight_scale * 0.25 : 0.0;
      scaled = sites;
      for (PowerSite& st : scaled) st.weight *= weight_scale;
      diagram(scaled);
    }
  };
  // A region of one sign can join two boundary intervals through a channel
  // thinner than the sample spacing (a cusp tip crossing a face): its
  // samples then sit in separate power cells and the diagram pairs the
  // crossings the other way. For every two intervals of one sign, f is
  // sampled on the segment between their deepest sites; if it keeps that
  // sign all along, the probes become interior sites, which join the cells.
  if (ambiguous && w.events.size() <= 8) {
    const size_t ne = w.events.size();
    std::vector<uint32_t> deepest(ne);  // per interval after event k
    for (size_t k = 0; k < ne; ++k) {
      const uint32_t first = (w.events[k].gap + 1) % m, last = w.events[(k + 1) % ne].gap;
      uint32_t best = first;
      for (uint32_t i = first;; i = (i + 1) % m) {
        if (sites[i].weight > sites[best].weight) best = i;
        if (i == last) break;
      }
      deepest[k] = best;
    }
    constexpr int kPerSegment = 15;
    std::vector<Vec3> probe;
    std::vector<std::pair<uint32_t, uint32_t>> segment_of;
    for (size_t a = 0; a < ne; ++a)
      for (size_t b = a + 2; b < ne; b += 2) {  // intervals alternate in sign
        segment_of.push_back({deepest[a], deepest[b]});
        const Vec2 pa = sites[deepest[a]].position, pb = sites[deepest[b]].position;
        for (int q = 1; q <= kPerSegment; ++q)
          probe.push_back(fr.to3d(pa + (double(q) / (kPerSegment + 1)) * (pb - pa)));
      }
    if (!probe.empty()) {
      std::vector<double> pv(probe.size());
      std::vector<Vec3> pg(probe.size());
      std::vector<uint32_t> pf(probe.size(), static_cast<uint32_t>(f));
      ex.field.evaluate(probe, pf, pv, pg);
      for (size_t k = 0; k < segment_of.size(); ++k) {
        const int sg = sites[segment_of[k].first].sign;
        bool joined = true;
        for (int q = 0; q < kPerSegment && joined; ++q) {
          const double sv = pv[k * kPerSegment + q] - c;
          joined = std::isfinite(sv) && sign_of(sv, ex.opts.zero_tolerance) == sg;
        }
        if (!joined) continue;
        for (int q = 0; q < kPerSegment; ++q) {
          const size_t i = k * kPerSegment + q;
          sites.push_back(interior_site(probe[i], pv[i] - c, pg[i]));
        }
      }
    }
  }
  build();
  if (ambiguous) {
    for (int round = 0; round < 4 && pc.ok; ++round) {
      std::vector<Vec3> probe;
      std::vector<int8_t> probe_sign;
      constexpr int kPerChord = 15;
      for (auto [a, b] : pc.same_sign_chords) {
        for (int q = 1; q <= kPerChord; ++q) {
          double t = double(q) / (kPerChord + 1);
          probe.push_back(fr.to3d(sites[a].position + t * (sites[b].position - sites[a].position)));
          probe_sign.push_back(sites[a].sign);
        }
      }
      if (probe.empty()) break;
      std::vector<double> pv(probe.size());
      std::vector<Vec3> pg(probe.size());
      std::vector<uint32_t> pf(probe.size(), static_cast<uint32_t>(f));
      ex.field.evaluate(probe, pf, pv, pg);
      bool added = false;
      for (size_t q = 0; q < probe.size(); ++q) {
        double sv = pv[q] - c;
        int sg = sign_of(sv, ex.opts.zero_tolerance);
        if (sg == 0 || sg == probe_sign[q] || !std::isfinite(sv)) continue;
        sites.push_back(interior_site(probe[q], sv, pg[q]));
        added = true;
        q = (q / kPerChord + 1) * kPerChord - 1;  // one contradiction per chord
      }
      if (!added) break;
      build();
    }
  }

  auto piece_between = [&](int s_ev, int e_ev) {
    CurvePiece p;
    p.face = static_cast<uint32_t>(f);
    p.iso = iso;
    p.begin = w.events[s_ev].crossing;
    p.end = w.events[e_ev].crossing;
    return p;
  };
  const Vec2 t0 = fr.to2d(fr.corners[0]), t1 = fr.to2d(fr.corners[1]), t2 = fr.to2d(fr.corners[2]);
  // Power vertices crowd near the boundary sites; points closer together
  // than a fraction of the face add refinement work but no accuracy, so they
  // are thinned (the tolerance mode adds points where the curve needs them).
  const double min_spacing = ex.opts.min_point_spacing *
                             std::max({norm(t1 - t0), norm(t2 - t1), norm(t0 - t2)});
  auto add_interior = [&](CurvePiece& p, std::span<const Vec2> pts) {
    bool have_last = false;
    Vec2 last{};
    if (p.begin != kNone) {
      last = fr.to2d(cr.crossings[p.begin].position);
      have_last = true;
    }
    p.interior.reserve(pts.size());
    for (Vec2 q : pts) {
      if (!inside_triangle_2d(q, t0, t1, t2, 1e-9)) continue;
      if (have_last && norm(q - last) < min_spacing) continue;
      p.interior.push_back(fr.to3d(q));
      last = q;
      have_last = true;
    }
    if (p.end != kNone && !p.interior.empty() &&
        norm(fr.to2d(p.interior.back()) - fr.to2d(cr.crossings[p.end].position)) < min_spacing)
      p.interior.pop_back();
  };

  bool ok = pc.ok;
  if (ok) {
    // Map every hull edge to the events in its span of gaps.
    std::vector<int>& chain_of_entry = w.chain_of_entry;
    std::vector<int>& chain_of_exit = w.chain_of_exit;
    chain_of_entry.assign(m, -1), chain_of_exit.assign(m, -1);
    for (size_t k = 0; k < pc.chains.size(); ++k) {
      const PowerChain& ch = pc.chains[k];
      if (ch.closed) continue;
      // Interior sites can reach the diagram's hull when few boundary sites
      // do: such a chain has no boundary gap to map to.
      if (ch.entry_first >= m || ch.exit_first >= m) {
        ok = false;
        break;
      }
      chain_of_entry[ch.entry_first] = static_cast<int>(k);
      chain_of_exit[ch.exit_first] = static_cast<int>(k);
    }
    std::vector<int>& chain_begin = w.chain_begin;
    std::vector<int>& chain_end = w.chain_end;
    chain_begin.assign(pc.chains.size(), -1), chain_end.assign(pc.chains.size(), -1);
    std::vector<std::pair<int, int>>& pairs = w.pairs;
    pairs.clear();
    size_t covered = 0, used = 0;
    for (auto [a, b] : pc.hull_edges) {
      if (!ok || a >= m || b >= m) { ok = false; break; }
      std::vector<int>& evs = w.hull_events;
      evs.clear();
      for (uint32_t g = a; g != b; g = (g + 1) % m) {
        ++covered;
        if (w.gap_event[g] >= 0) evs.push_back(w.gap_event[g]);
        if (covered > m) break;
      }
      size_t first = 0;
      if (chain_of_entry[a] >= 0 && sites[a].sign > 0 && sites[b].sign < 0) {
        if (evs.empty() || !w.events[evs[0]].start) { ok = false; break; }
        chain_begin[chain_of_entry[a]] = evs[0];
        first = 1;
      } else if (chain_of_exit[a] >= 0 && sites[a].sign < 0 && sites[b].sign > 0) {
        if (evs.empty() || w.events[evs[0]].start) { ok = false; break; }
        chain_end[chain_of_exit[a]] = evs[0];
        first = 1;
      }
      if ((evs.size() - first) % 2 != 0) { ok = false; break; }
      for (size_t i = first; i + 1 < evs.size(); i += 2) {
        int e0 = evs[i], e1 = evs[i + 1];
        if (w.events[e0].start == w.events[e1].start) { ok = false; break; }
        if (w.events[e0].start) pairs.emplace_back(e0, e1);
        else pairs.emplace_back(e1, e0);
      }
      used += evs.size();
    }
    if (ok && (covered != m || used != w.events.size())) ok = false;
    for (size_t k = 0; ok && k < pc.chains.size(); ++k)
      if (!pc.chains[k].closed && (chain_begin[k] < 0 || chain_end[k] < 0)) ok = false;
    if (ok) {
      for (size_t k = 0; k < pc.chains.size(); ++k) {
        const PowerChain& ch = pc.chains[k];
        if (ch.closed) {
          CurvePiece p;
          p.face = static_cast<uint32_t>(f);
          p.iso = iso;
          add_interior(p, pc.chain_points(ch));
          if (p.interior.size() >= 3) {
            out.pieces.push_back(std::move(p));
            ++out.interior_loops;
          }
          continue;
        }
        CurvePiece p = piece_between(chain_begin[k], chain_end[k]);
        add_interior(p, pc.chain_points(ch));
        out.pieces.push_back(std::move(p));
      }
      for (auto [s, e] : pairs) out.pieces.push_back(piece_between(s, e));
    }
  }
  if (!ok) {
    out.pieces.clear();
    std::vector<std::pair<int, int>> pairs;
    pair_adjacent(w, pairs);
    for (auto [s, e] : pairs) out.pieces.push_back(piece_between(s, e));
  }
  // A piece with no interior point gets its midpoint, which refinement moves
  // onto the curve.
  for (CurvePiece& p : out.pieces) {
    if (!p.interior.empty() || p.begin == kNone) continue;
    Vec3 mid = 0.5 * (cr.crossings[p.begin].position + cr.crossings[p.end].position);
    p.interior.push_back(mid);
  }
}

// The PLM baseline in the same frame: marching triangles on the K-grid,
// chains mapped onto the canonical crossings by the gap they enter.
void plm_face(const Extraction& ex, const IsoCrossings& cr, size_t f, double c, uint32_t iso,
              std::span<const double> interior_values, FaceWork& w, FaceResult& out) {
  build_boundary(ex, cr, f, c, w);
  out.pieces.clear();
  const int k = ex.opts.plm_subdivisions;
  std::vector<double> boundary;
  std::vector<uint32_t> node_gap;
  boundary.reserve(3 * k);
  for (uint32_t i = 0; i < w.items.size(); ++i) {
    if (w.items[i].sample == kNone) continue;
    boundary.push_back(ex.value(w.items[i].sample) - c);
    node_gap.push_back(w.item_gap[i]);
  }
  std::vector<double> interior(interior_values.begin(), interior_values.end());
  for (double& v : interior) v -= c;
  Vec3 corners[3];
  for (int i = 0; i < 3; ++i) corners[i] = ex.mesh.vertex(ex.mesh.corner(f, i));
  std::vector<PlmChain> chains =
      plm_face_chains(k, boundary, interior, corners, ex.opts.zero_tolerance);
  bool ok = true;
  std::vector<uint8_t> used(w.events.size(), 0);
  for (const PlmChain& ch : chains) {
    CurvePiece p;
    p.face = static_cast<uint32_t>(f);
    p.iso = iso;
    p.interior = ch.interior;
    if (!ch.closed) {
      int eb = w.gap_event[node_gap[ch.entry]], ee = w.gap_event[node_gap[ch.exit]];
      if (eb < 0 || ee < 0 || used[eb] || used[ee] || !w.events[eb].start || w.events[ee].start) {
        ok = false;
        break;
      }
      used[eb] = used[ee] = 1;
      p.begin = w.events[eb].crossing;
      p.end = w.events[ee].crossing;
    } else if (p.interior.size() < 3) {
      continue;
    } else {
      ++out.interior_loops;
    }
    out.pieces.push_back(std::move(p));
  }
  for (uint8_t u : used) ok = ok && u;
  if (!ok) {
    out.pieces.clear();
    std::vector<std::pair<int, int>> pairs;
    pair_adjacent(w, pairs);
    for (auto [s, e] : pairs) {
      CurvePiece p;
      p.face = static_cast<uint32_t>(f);
      p.iso = iso;
      p.begin = w.events[s].crossing;
      p.end = w.events[e].crossing;
      out.pieces.push_back(std::move(p));
    }
  }
}

// ---------------------------------------------------------------------------
// Whole-piece geometry passes.

// All points of a piece in order, crossings included.
std::vector<Vec3> piece_points(const CurvePiece& p, const std::vector<Crossing>& crossings) {
  std::vector<Vec3> pts;
  pts.reserve(p.interior.size() + 2);
  if (p.begin != kNone) pts.push_back(crossings[p.begin].position);
  pts.insert(pts.end(), p.interior.begin(), p.interior.end());
  if (p.end != kNone) pts.push_back(crossings[p.end].position);
  return pts;
}

// Drops interior points that refinement pushed onto the face boundary (the
// curve meets the boundary only at crossings) and points that coincide with
// their predecessor; both would fold the polyline back on itself.
void clean_piece(const TriangleMesh& mesh, const std::vector<Crossing>& crossings,
                 CurvePiece& p) {
  const FaceFrame fr = face_frame(mesh, p.face);
  const Vec2 t0 = fr.to2d(fr.corners[0]), t1 = fr.to2d(fr.corners[1]), t2 = fr.to2d(fr.corners[2]);
  const double h = std::max({norm(t1 - t0), norm(t2 - t1), norm(t0 - t2)});
  const double min_gap = 1e-6 * h;
  std::vector<Vec3>& pts = p.interior;  // filtered in place
  size_t kept = 0;
  bool has_prev = p.begin != kNone;
  Vec3 prev = has_prev ? crossings[p.begin].position : Vec3{};
  for (size_t i = 0; i < pts.size(); ++i) {
    const Vec3 q = pts[i];
    if (!inside_triangle_2d(fr.to2d(q), t0, t1, t2, 1e-9)) continue;
    if (has_prev && norm(q - prev) <= min_gap) continue;
    pts[kept++] = q;
    prev = q;
    has_prev = true;
  }
  if (p.end != kNone)
    while (kept > 0 && norm(pts[kept - 1] - crossings[p.end].position) <= min_gap) --kept;
  pts.resize(kept);
}

// Refinement moves each point on its own, so two neighbours can swap their
// order along the curve, and the polyline then runs back a little and on
// again (a needle for any cut along it). Before corners are placed a smooth
// piece never turns back, so a point where the polyline reverses (its two
// segments point against each other) is dropped, until none is left.
void remove_fold_backs(const std::vector<Crossing>& crossings, CurvePiece& p) {
  const bool open = p.begin != kNone;
  std::vector<Vec3>& pts = p.interior;  // filtered in place: the write index trails i
  for (bool changed = true; changed && pts.size() >= 1;) {
    changed = false;
    size_t kept = 0;
    const size_t n = pts.size();
    for (size_t i = 0; i < n; ++i) {
      const bool first = kept == 0, last = i + 1 == n;
      const Vec3 q = pts[i];
      if ((first || last) && !open) {  // a closed loop keeps its ends
        pts[kept++] = q;
        continue;
      }
      const Vec3 before = first ? crossings[p.begin].position : pts[kept - 1];
      const Vec3 after = last ? crossings[p.end].position : pts[i + 1];
      if (dot(q - before, after - q) < 0) {
        changed = true;
        continue;
      }
      pts[kept++] = q;
    }
    pts.resize(kept);
  }
}

// Refines every interior point of every piece onto f = c (Eq. 6).
size_t refine_pieces(Extraction& ex, std::vector<CurvePiece>& pieces,
                     const std::vector<Crossing>& crossings, double c) {
  std::vector<RefinePoint> pts;
  for (const CurvePiece& p : pieces)
    if (p.face != kNone)
      for (Vec3 q : p.interior) pts.push_back({q, p.face});
  size_t missed = refine_points(ex, pts, c);
  size_t k = 0;
  for (CurvePiece& p : pieces)
    if (p.face != kNone)
      for (Vec3& q : p.interior) q = pts[k++].p;
  for (CurvePiece& p : pieces)
    if (p.face != kNone) {
      clean_piece(ex.mesh, crossings, p);
      remove_fold_backs(crossings, p);
    }
  return missed;
}

// Intersection of the lines {x : (x - a) . na = 0} and {x : (x - b) . nb = 0}
// in the 2D frame; false if they are parallel.
bool tangent_intersection(Vec2 a, Vec2 na, Vec2 b, Vec2 nb, Vec2& x) {
  double det = na.x * nb.y - na.y * nb.x;
  double scale = norm(na) * norm(nb);
  if (!(std::abs(det) > 1e-14 * scale)) return false;
  double ra = dot(na, a), rb = dot(nb, b);
  x = {(ra * nb.y - rb * na.y) / det, (na.x * rb - nb.x * ra) / det};
  return true;
}

// The result of placing one corner.
struct CornerPlacement {
  bool found = false;      // a point on f = c between the two branches
  bool singular = false;   // the branches keep their angle up to the point
  Vec3 corner;
  std::vector<Vec3> branch_a, branch_b;  // points approaching it, outermost first
};

// Places a corner of the curve in face f exactly (Eq. 7): the corner lies
// on the tangents of both its branches. Branch points a and b are moved
// toward the tangent intersection and projected back onto f = c until the
// intersection stops moving. On a smooth curve the same iteration converges
// to an ordinary curve point, which is kept but not counted as singular.
CornerPlacement place_corner(Extraction& ex, uint32_t f, double c, Vec3 a3, Vec3 b3,
                             double cos_limit) {
  CornerPlacement out;
  const FaceFrame fr = face_frame(ex.mesh, f);
  const Vec2 t0 = fr.to2d(fr.corners[0]), t1 = fr.to2d(fr.corners[1]), t2 = fr.to2d(fr.corners[2]);
  const double scale = std::max({norm(t1 - t0), norm(t2 - t1), norm(t0 - t2)});
  auto normal2 = [&](Vec3 p, double& s) {
    double v;
    Vec3 g;
    ex.field.evaluate(std::span<const Vec3>(&p, 1), std::span<const uint32_t>(&f, 1),
                      std::span<double>(&v, 1), std::span<Vec3>(&g, 1));
    ex.evaluations += 1;
    s = v - c;
    Vec3 t = fr.tangential(g);
    return Vec2{dot(t, fr.ex), dot(t, fr.ey)};
  };
  double sa, sb;
  Vec2 a = fr.to2d(a3), b = fr.to2d(b3);
  Vec2 na = normal2(a3, sa), nb = normal2(b3, sb);
  const Vec2 na0 = na, nb0 = nb;
  Vec2 x;
  if (!tangent_intersection(a, na, b, nb, x) || !inside_triangle_2d(x, t0, t1, t2, -1e-12))
    return out;
  const double lambda = 0.3;
  const double tol = ex.opts.refine_tolerance;
  bool converged = false;
  // Normals of the last branch points still clearly apart from the corner:
  // at the corner itself both branches may round onto one side.
  Vec2 na_far = na, nb_far = nb;
  for (int it = 0; it < 60; ++it) {
    std::vector<RefinePoint> pts = {{fr.to3d(x + lambda * (a - x)), f},
                                    {fr.to3d(x + lambda * (b - x)), f}};
    refine_points(ex, pts, c);
    Vec2 a_new = fr.to2d(pts[0].p), b_new = fr.to2d(pts[1].p);
    Vec2 na_new = normal2(pts[0].p, sa), nb_new = normal2(pts[1].p, sb);
    if (!(std::abs(sa) <= tol && std::abs(sb) <= tol)) break;
    Vec2 xn;
    if (!tangent_intersection(a_new, na_new, b_new, nb_new, xn) ||
        !inside_triangle_2d(xn, t0, t1, t2, -1e-12))
      break;
    a = a_new, b = b_new, na = na_new, nb = nb_new;
    if (out.branch_a.size() < 12) {
      out.branch_a.push_back(pts[0].p);
      out.branch_b.push_back(pts[1].p);
    }
    double moved = norm(xn - x);
    x = xn;
    if (norm(a - x) >= 1e-6 * scale && norm(b - x) >= 1e-6 * scale) na_far = na, nb_far = nb;
    if (moved <= 1e-14 * scale || norm(a - x) <= 1e-11 * scale) {
      converged = true;
      break;
    }
  }
  // Where the gradient vanishes at the corner (a singular point of f, as
  // at the heart's tips) the tangents converge slowly; the corner is then the
  // critical point of f near the estimate, found by Newton's method on the
  // tangential gradient with a Hessian from differences of exact gradients.
  const double g_branch = std::min(norm(na0), norm(nb0));
  bool critical = false;
  double s_dummy;
  Vec2 gx = normal2(fr.to3d(x), s_dummy);
  if (norm(gx) < 0.05 * g_branch) {
    Vec2 y = x;
    const double hstep = 1e-6 * scale;
    bool ok = false;
    // A degenerate critical point (the heart's lower tip, where f vanishes
    // to third order) makes Newton converge only linearly: allow for that.
    for (int it = 0; it < 80; ++it) {
      double s0;
      Vec2 g0 = normal2(fr.to3d(y), s0);
      Vec2 gxp = normal2(fr.to3d(y + Vec2{hstep, 0}), s0), gxm = normal2(fr.to3d(y - Vec2{hstep, 0}), s0);
      Vec2 gyp = normal2(fr.to3d(y + Vec2{0, hstep}), s0), gym = normal2(fr.to3d(y - Vec2{0, hstep}), s0);
      double hxx = (gxp.x - gxm.x) / (2 * hstep), hxy = (gyp.x - gym.x) / (2 * hstep);
      double hyx = (gxp.y - gxm.y) / (2 * hstep), hyy = (gyp.y - gym.y) / (2 * hstep);
      double det = hxx * hyy - hxy * hyx;
      if (!(std::abs(det) > 0) || !std::isfinite(det)) break;
      Vec2 d{-(hyy * g0.x - hxy * g0.y) / det, -(-hyx * g0.x + hxx * g0.y) / det};
      y = y + d;
      if (!inside_triangle_2d(y, t0, t1, t2, -1e-12) || norm(y - x) > 0.5 * scale) break;
      if (norm(d) <= 1e-10 * scale) {
        ok = true;
        break;
      }
    }
    double sy;
    normal2(fr.to3d(y), sy);
    if (ok && std::abs(sy) <= 100 * tol) {
      x = y;
      converged = true;
      critical = true;
    }
  }
  // An estimate whose branch points did not close in is not trusted: near a
  // vanishing gradient |f - c| is small far from the curve.
  converged = converged || std::max(norm(a - x), norm(b - x)) <= 1e-7 * scale;
  if (!converged) return out;
  double sx;
  normal2(fr.to3d(x), sx);
  if (!(std::abs(sx) <= 100 * tol)) return out;
  out.found = true;
  out.corner = fr.to3d(x);
  // Still a sharp angle between the branch tangents this close: a corner.
  // Tangents are the normals rotated by the same quarter turn, so the angle
  // between normals is the angle between tangents.
  double dn = dot(na_far, nb_far) / (norm(na_far) * norm(nb_far));
  out.singular = critical || dn < cos_limit;
  // Branch points are kept only where refinement pinned them down: near a
  // vanishing gradient a small |f - c| leaves them far from the curve.
  auto pinned = [&](std::vector<Vec3>& pts) {
    std::vector<Vec3> kept;
    for (Vec3 q : pts) {
      double sq;
      Vec2 gq = normal2(q, sq);
      if (std::abs(sq) <= 1e-9 * scale * norm(gq)) kept.push_back(q);
    }
    pts.swap(kept);
  };
  pinned(out.branch_a);
  pinned(out.branch_b);
  return out;
}

// Finds segments across which the curve's tangent turns sharply (a corner,
// a cusp, or a bend the vertices do not resolve) and inserts the point where
// the branch tangents meet, with the branch points that led there. Returns
// the number of true corners placed.
size_t place_singular_points(Extraction& ex, std::vector<CurvePiece>& pieces,
                             const std::vector<Crossing>& crossings, double c) {
  const double cos_limit = std::cos(ex.opts.corner_angle_degrees * M_PI / 180.0);
  // Gradients at every point of every face piece, in one batch.
  std::vector<Vec3> pts;
  std::vector<uint32_t> faces;
  std::vector<size_t> first(pieces.size() + 1, 0);
  for (size_t pi = 0; pi < pieces.size(); ++pi) {
    const CurvePiece& p = pieces[pi];
    if (p.face != kNone && p.begin != kNone) {
      pts.push_back(crossings[p.begin].position);
      pts.insert(pts.end(), p.interior.begin(), p.interior.end());
      pts.push_back(crossings[p.end].position);
      faces.resize(pts.size(), p.face);
    }
    first[pi + 1] = pts.size();
  }
  std::vector<double> vals(pts.size());
  std::vector<Vec3> grads(pts.size());
  ex.evaluate(pts, faces, vals, grads, kPointChunk);

  struct Candidate {
    uint32_t piece, segment;
  };
  std::vector<Candidate> cands;
  for (uint32_t pi = 0; pi < pieces.size(); ++pi) {
    if (first[pi + 1] == first[pi]) continue;
    const FaceFrame fr = face_frame(ex.mesh, pieces[pi].face);
    for (size_t j = first[pi]; j + 1 < first[pi + 1]; ++j) {
      Vec3 ga = fr.tangential(grads[j]), gb = fr.tangential(grads[j + 1]);
      double d = dot(ga, gb), n2 = norm(ga) * norm(gb);
      bool sharp = std::isfinite(d) && n2 > 0 && std::isfinite(n2) && d < cos_limit * n2;
      if (sharp) cands.push_back({pi, static_cast<uint32_t>(j - first[pi])});
    }
  }
  std::vector<CornerPlacement> placed(cands.size());
  ParallelOptions p = ex.par;
  p.grain = 1;
  parallel_for(
      cands.size(),
      [&](size_t b, size_t e) {
        for (size_t k = b; k < e; ++k) {
          const CurvePiece& pc = pieces[cands[k].piece];
          size_t j = first[cands[k].piece] + cands[k].segment;
          placed[k] = place_corner(ex, pc.face, c, pts[j], pts[j + 1], cos_limit);
        }
      },
      p);
  // Insert back to front so segment indices stay valid. Segment j runs from
  // piece point j to j+1, i.e. the insertion goes before interior index j.
  size_t singular = 0;
  for (size_t k = cands.size(); k-- > 0;) {
    const CornerPlacement& cp = placed[k];
    if (!cp.found) continue;
    CurvePiece& pc = pieces[cands[k].piece];
    // The branch points close in on the corner geometrically; those nearer
    // than 1% of the face to the corner or to each other add no accuracy
    // (each branch is smooth up to the corner) but crowd the polyline and
    // give a cut needle triangles, so only the spread-out ones stay.
    const FaceFrame fr = face_frame(ex.mesh, pc.face);
    const double min_separation =
        1e-2 * std::max({norm(fr.corners[1] - fr.corners[0]), norm(fr.corners[2] - fr.corners[1]),
                         norm(fr.corners[0] - fr.corners[2])});
    auto spread = [&](auto begin, auto end) {  // outermost first
      std::vector<Vec3> kept;
      for (auto it = begin; it != end; ++it)
        if (norm(*it - cp.corner) >= min_separation &&
            (kept.empty() || norm(*it - kept.back()) >= min_separation))
          kept.push_back(*it);
      return kept;
    };
    std::vector<Vec3> ins = spread(cp.branch_a.begin(), cp.branch_a.end());
    ins.push_back(cp.corner);
    const std::vector<Vec3> b_side = spread(cp.branch_b.begin(), cp.branch_b.end());
    ins.insert(ins.end(), b_side.rbegin(), b_side.rend());
    pc.interior.insert(pc.interior.begin() + cands[k].segment, ins.begin(), ins.end());
    singular += cp.singular;
  }
  for (CurvePiece& pc : pieces)
    if (pc.face != kNone) clean_piece(ex.mesh, crossings, pc);
  return singular;
}

// Distance from a point on a segment to the isoline, bounded two ways: the
// first-order estimate |f - c| / |grad_t f|, and the distance to the nearer
// segment end, which lies on the isoline. The second keeps the bound finite
// where the gradient vanishes (singular points), where the first explodes.
double distance_bound_at(double abs_s, double grad_norm, double end_distance) {
  double first_order = grad_norm > 0 ? abs_s / grad_norm : INFINITY;
  if (!std::isfinite(first_order)) first_order = INFINITY;
  return std::min(first_order, end_distance);
}

// Segment sample points used for error statistics and the tolerance mode.
struct SegmentSamples {
  std::vector<double> end_distance;  // distance to the nearer segment end
  std::vector<Vec3> points;
  std::vector<uint32_t> faces;
  std::vector<double> values;
  std::vector<Vec3> grads;
};

// Throws LimitExceeded if `points` exceeds opts.max_points (0 = no cap).
void check_point_cap(const IsolineOptions& opts, size_t points, const char* stage) {
  if (opts.max_points > 0 && points > opts.max_points)
    throw LimitExceeded(std::string(stage) + " makes " + std::to_string(points) +
                            " curve points, over the cap of " + std::to_string(opts.max_points),
                        "max_points");
}

// Tolerance mode: bisects segments until the first-order distance estimate
// |f - c| / |grad_t f| at every sample point of every segment is <= tol.
// `points_before`: curve points made so far, for the point cap.
void enforce_tolerance(Extraction& ex, std::vector<CurvePiece>& pieces,
                       const std::vector<Crossing>& crossings, double c, size_t points_before) {
  const double tol = ex.opts.tolerance;
  const int k = std::max(2, ex.opts.error_samples_per_segment);
  size_t points = points_before;
  for (const CurvePiece& p : pieces) points += p.interior.size();
  for (int round = 0; round < ex.opts.max_tolerance_rounds; ++round) {
    if (ex.par.cancel && ex.par.cancel->load()) throw Cancelled();
    SegmentSamples ss;
    std::vector<std::pair<uint32_t, uint32_t>> seg;  // (piece, segment index)
    std::vector<Vec3> seg_mid;
    for (uint32_t pi = 0; pi < pieces.size(); ++pi) {
      const CurvePiece& p = pieces[pi];
      if (p.face == kNone) continue;
      std::vector<Vec3> pts = piece_points(p, crossings);
      size_t nseg = p.begin == kNone ? pts.size() : pts.size() - 1;
      for (size_t j = 0; j < nseg; ++j) {
        Vec3 a = pts[j], b = pts[(j + 1) % pts.size()];
        seg_mid.push_back(0.5 * (a + b));
        const double len = norm(b - a);
        for (int i = 1; i < k; ++i) {
          ss.points.push_back(lerp(a, b, double(i) / k));
          ss.faces.push_back(p.face);
          ss.end_distance.push_back(len * std::min(i, k - i) / k);
        }
        seg.emplace_back(pi, static_cast<uint32_t>(j));
      }
    }
    ss.values.resize(ss.points.size());
    ss.grads.resize(ss.points.size());
    ex.evaluate(ss.points, ss.faces, ss.values, ss.grads);
    std::vector<uint8_t> split(seg.size(), 0);
    size_t nsplit = 0;
    for (size_t sgi = 0; sgi < seg.size(); ++sgi) {
      const CurvePiece& p = pieces[seg[sgi].first];
      FaceFrame fr = face_frame(ex.mesh, p.face);
      for (int i = 1; i < k; ++i) {
        size_t q = sgi * (k - 1) + (i - 1);
        double d = distance_bound_at(std::abs(ss.values[q] - c),
                                     norm(fr.tangential(ss.grads[q])), ss.end_distance[q]);
        if (!(d <= tol)) {
          split[sgi] = 1;
          ++nsplit;
          break;
        }
      }
    }
    if (nsplit == 0) return;
    // Refused before the points are made, not after.
    check_point_cap(ex.opts, points + nsplit, "the tolerance mode");
    points += nsplit;
    std::vector<RefinePoint> mids;
    std::vector<size_t> mid_seg;
    for (size_t sgi = 0; sgi < seg.size(); ++sgi) {
      if (!split[sgi]) continue;
      mids.push_back({seg_mid[sgi], pieces[seg[sgi].first].face});
      mid_seg.push_back(sgi);
    }
    refine_points(ex, mids, c);
    // Segment j of a piece sits between points j and j+1 of piece_points,
    // i.e. before interior index j (j + 1 for loops, which lack the begin
    // point). Each piece's interior is rebuilt once with its midpoints
    // merged in: inserting them one by one costs the square of its length.
    std::vector<Vec3> merged;
    for (size_t r = 0; r < mids.size();) {
      const uint32_t pi = seg[mid_seg[r]].first;
      CurvePiece& p = pieces[pi];
      merged.clear();
      merged.reserve(p.interior.size() + mids.size() - r);
      size_t next = 0;  // interior points copied so far
      for (; r < mids.size() && seg[mid_seg[r]].first == pi; ++r) {
        const size_t j = seg[mid_seg[r]].second;
        const size_t pos = std::min(p.begin == kNone ? j + 1 : j, p.interior.size());
        merged.insert(merged.end(), p.interior.begin() + next, p.interior.begin() + pos);
        next = pos;
        merged.push_back(mids[r].p);
      }
      merged.insert(merged.end(), p.interior.begin() + next, p.interior.end());
      p.interior.swap(merged);
    }
  }
}

// Edges lying entirely at the isovalue between f > c and f < c become pieces
// along the edge, oriented like the face on their positive side.
void zero_edge_pieces(const Extraction& ex, const IsoCrossings& cr, double c, uint32_t iso,
                      std::vector<CurvePiece>& out) {
  const double ztol = ex.opts.zero_tolerance;
  if (cr.vertices_at_c.size() < 2) return;  // an edge at c has both ends at c
  std::vector<uint32_t> at_c;
  // An edge at c has an isovalue in its range, so it is active.
  for (uint32_t e = static_cast<uint32_t>(ex.active_edges.next(0)); e < ex.num_edges;
       e = static_cast<uint32_t>(ex.active_edges.next(e + 1))) {
    const Edge ed = ex.edge(e);
    if (ex.edge_nan(e) || cr.vertex_crossing(ed.v0) == kNone || cr.vertex_crossing(ed.v1) == kNone)
      continue;
    if (!ex.face_in_range(ex.edge_face(e))) continue;  // another shard's edge
    bool all_zero = true;
    for (int j = 0; j < ex.edge_sample_count(e) && all_zero; ++j)
      all_zero = sign_of(ex.value(ex.edge_sample(e, j)) - c, ztol) == 0;
    if (all_zero) at_c.push_back(e);
  }
  // Only these edges need all their faces.
  const EdgeFaces faces_at_c = ex.et.face_edges.empty()
                                    ? edge_faces(ex.active_face_edges, ex.active_faces, at_c)
                                    : edge_faces(ex.et, at_c);
  for (size_t i = 0; i < at_c.size(); ++i) {
    const uint32_t e = at_c[i];
    int seen_pos = 0, seen_neg = 0;
    int first_side = 0;
    uint32_t from = 0, to = 0;
    const size_t nfaces = faces_at_c.count(i);
    for (uint32_t q = faces_at_c.offsets[i]; q < faces_at_c.offsets[i + 1]; ++q) {
      uint32_t f = faces_at_c.faces[q];
      int k = 0;
      while (ex.face_edge(f, k) != e) ++k;
      // Side sign: the opposite corner, else the samples of the next edges.
      uint32_t opp = ex.mesh.corner(f, (k + 2) % 3);
      int side = sign_of(ex.value(opp) - c, ztol);
      for (int kk = 1; kk <= 2 && side == 0; ++kk) {
        uint32_t e2 = ex.face_edge(f, (k + kk) % 3);
        for (int j = 0; j < ex.edge_sample_count(e2) && side == 0; ++j)
          side = sign_of(ex.value(ex.edge_sample(e2, j)) - c, ztol);
      }
      if (side > 0) ++seen_pos;
      if (side < 0) ++seen_neg;
      if (side != 0 && first_side == 0) {
        first_side = side;
        uint32_t a = ex.mesh.corner(f, k), b = ex.mesh.corner(f, (k + 1) % 3);
        from = side > 0 ? a : b;
        to = side > 0 ? b : a;
      }
    }
    bool boundary = nfaces == 1;
    if (first_side == 0 || !((seen_pos && seen_neg) || boundary)) continue;
    CurvePiece p;
    p.face = kNone;
    p.iso = iso;
    p.begin = cr.vertex_crossing(from);
    p.end = cr.vertex_crossing(to);
    p.edge = e;
    out.push_back(std::move(p));
  }
}

// E_avg, E_max and the distance bound over points along every segment.
// The points go through in batches of a whole number of evaluation chunks,
// so memory stays small and every point is evaluated exactly as in one batch.
void error_statistics(Extraction& ex, const IsolineResult& r, IsolineStats& st) {
  const int k = std::max(1, ex.opts.error_samples_per_segment);
  constexpr size_t kBatch = 64 * kEvalBatch;
  SegmentSamples ss;
  std::vector<uint32_t> iso_of;
  double sum = 0, emax = 0, dmax = 0;
  size_t counted = 0;
  uint32_t frame_face = kNone;  // consecutive samples share faces: reuse the frame
  FaceFrame frame{};
  auto flush = [&] {
    ss.values.resize(ss.points.size());
    ss.grads.resize(ss.points.size());
    ex.evaluate(ss.points, ss.faces, ss.values, ss.grads);
    for (size_t i = 0; i < ss.points.size(); ++i) {
      double e = std::abs(ss.values[i] - r.isovalues[iso_of[i]]);
      if (!std::isfinite(e)) continue;
      sum += e;
      emax = std::max(emax, e);
      ++counted;
      Vec3 g = ss.grads[i];
      if (ss.faces[i] != kNone) {
        if (ss.faces[i] != frame_face) frame = face_frame(ex.mesh, frame_face = ss.faces[i]);
        g = frame.tangential(g);
      }
      dmax = std::max(dmax, distance_bound_at(e, norm(g), ss.end_distance[i]));
    }
    ss.points.clear();
    ss.faces.clear();
    ss.end_distance.clear();
    iso_of.clear();
  };
  auto add = [&](Vec3 p, uint32_t face, double end_distance, uint32_t iso) {
    ss.points.push_back(p);
    ss.faces.push_back(face);
    ss.end_distance.push_back(end_distance);
    iso_of.push_back(iso);
    if (ss.points.size() == kBatch) flush();
  };
  for (const Polyline& pl : r.polylines) {
    const size_t n = pl.points.size();
    const size_t nseg = pl.closed ? n : (n == 0 ? 0 : n - 1);
    for (size_t j = 0; j < nseg; ++j) {
      Vec3 a = pl.points[j], b = pl.points[(j + 1) % n];
      const double len = norm(b - a);
      for (int i = 0; i < k; ++i)
        add(lerp(a, b, double(i) / k), pl.faces[j], len * std::min(i, k - i) / k, pl.iso);
    }
    if (!pl.closed && n > 0) add(pl.points.back(), pl.faces.empty() ? kNone : pl.faces.back(), 0, pl.iso);
  }
  if (!ss.points.empty()) flush();
  st.e_avg = counted ? sum / counted : 0;
  st.e_max = emax;
  st.distance_bound = dmax;
}

void check_options(const IsolineOptions& o, std::span<const double> isovalues) {
  if (isovalues.empty()) throw InvalidInput("isovalues: at least one is required");
  for (size_t i = 0; i < isovalues.size(); ++i)
    if (!std::isfinite(isovalues[i]))
      throw InvalidInput("isovalue " + std::to_string(i) + " is not finite");
  if (o.face_begin > o.face_end)
    throw InvalidInput("face range: begin " + std::to_string(o.face_begin) + " is after end " +
                       std::to_string(o.face_end));
  if (o.samples < 0 || o.samples > kMaxSamples)
    throw InvalidInput("samples: " + std::to_string(o.samples) + " is outside [0, " +
                       std::to_string(kMaxSamples) + "]");
  if (o.method == IsolineMethod::plm &&
      (o.plm_subdivisions < 1 || o.plm_subdivisions > kMaxPlmSubdivisions))
    throw InvalidInput("plm_subdivisions: " + std::to_string(o.plm_subdivisions) +
                       " is outside [1, " + std::to_string(kMaxPlmSubdivisions) + "]");
  if (!(o.refine_tolerance > 0)) throw InvalidInput("refine_tolerance must be positive");
  if (!(o.tolerance >= 0) || !std::isfinite(o.tolerance))
    throw InvalidInput("tolerance must be a finite number >= 0");
  if (!(o.zero_tolerance >= 0)) throw InvalidInput("zero_tolerance must be >= 0");
}

}  // namespace

IsolineResult extract_isolines(const TriangleMesh& mesh, const Field& field,
                               std::span<const double> isovalues, const IsolineOptions& opts) {
  const auto t_start = Clock::now();
  check_options(opts, isovalues);
  validate_mesh(mesh);
  check_coordinate_range(mesh);

  IsolineResult result;
  result.isovalues.assign(isovalues.begin(), isovalues.end());
  IsolineStats& st = result.stats;
  size_t points_made = 0;  // crossings and interior curve points, for opts.max_points
  Extraction ex(mesh, field, opts);
  ex.par.pool = opts.pool;
  ex.par.max_threads = opts.threads;
  ex.par.cancel = opts.cancel;
  ThreadPool& pool = opts.pool ? *opts.pool : default_thread_pool();
  st.threads = opts.threads == 0 ? pool.size() : std::min<unsigned>(opts.threads, pool.size() + 1);

  ex.nv = mesh.num_vertices();
  {
    Box3 box = bounding_box(mesh);
    ex.distance_target = 1e-12 * std::max(norm(box.hi - box.lo), 1e-300);
  }
  ex.per_edge = opts.method == IsolineMethod::plm ? opts.plm_subdivisions - 1 : opts.samples;

  auto t0 = Clock::now();
  // Power looks up the edges of the few faces that need them; PLM samples
  // every edge, so it keeps them all.
  EdgeTableOptions table_options;
  table_options.face_edges = opts.method == IsolineMethod::plm;
  ex.et = build_edge_table(mesh, table_options);
  st.faces = mesh.num_faces();
  st.vertices = ex.nv;
  st.edges = ex.num_edges = ex.et.num_edges();
  ex.compact = opts.method == IsolineMethod::power && !opts.edge_list && mesh.num_faces() >= opts.compact_from_faces;
  st.degenerate_faces = ex.et.num_degenerate;
  ex.face_begin = std::min(opts.face_begin, mesh.num_faces());
  ex.face_end = std::min(opts.face_end, mesh.num_faces());
  if (ex.face_begin > 0 || ex.face_end < mesh.num_faces()) {
    ex.edge_in_range.assign(ex.num_edges, 0);
    for (size_t f = ex.face_begin; f < ex.face_end; ++f)
      if (!ex.et.degenerate[f])
        for (int k = 0; k < 3; ++k) ex.edge_in_range[ex.et.face_edge(mesh, f, k)] = 1;
  }
  st.seconds.topology = seconds_since(t0);
  t0 = Clock::now();
  ex.report(IsolinePhase::sampling, 0, 1);
  // NaN samples disable their edges and faces.
  std::vector<uint8_t> face_nan;  // empty without NaN
  sample_field(ex, isovalues, st.nan_points);
  if (opts.method == IsolineMethod::power && opts.find_hidden_components)
    st.hidden_components += add_hidden_crossing_samples(ex, isovalues);
  if (st.nan_points) {
    face_nan.assign(mesh.num_faces(), 0);
    for (size_t f = ex.face_begin; f < ex.face_end; ++f) {
      if (ex.et.degenerate[f]) continue;
      for (int k = 0; k < 3; ++k)
        if (const uint32_t e = ex.face_edge(f, k); e != kNone && ex.edge_nan(e)) face_nan[f] = 1;
      if (face_nan[f]) st.nan_faces.push_back(static_cast<uint32_t>(f));
    }
  }

  // Likewise, only the active edges are looked at again.
  if (ex.compact) {
    compact_edges(ex);
    compact_vertex_values(ex);
  }

  // PLM: values at the interior grid nodes of every face, once.
  std::vector<double> plm_interior;
  const size_t plm_per_face =
      opts.method == IsolineMethod::plm ? plm_interior_node_count(opts.plm_subdivisions) : 0;
  if (plm_per_face > 0) {
    std::vector<Vec3> pts(mesh.num_faces() * plm_per_face);
    std::vector<uint32_t> faces(pts.size());
    parallel_for(
        mesh.num_faces(),
        [&](size_t b, size_t e) {
          std::vector<Vec3> nodes;
          for (size_t f = b; f < e; ++f) {
            Vec3 corners[3];
            for (int i = 0; i < 3; ++i) corners[i] = mesh.vertex(mesh.corner(f, i));
            plm_interior_nodes(opts.plm_subdivisions, corners, nodes);
            std::copy(nodes.begin(), nodes.end(), pts.begin() + f * plm_per_face);
            std::fill_n(faces.begin() + f * plm_per_face, plm_per_face, static_cast<uint32_t>(f));
          }
        },
        ex.par);
    plm_interior.resize(pts.size());
    std::vector<Vec3> grads(pts.size());
    ex.evaluate(pts, faces, plm_interior, grads);
  }
  st.seconds.sampling = seconds_since(t0);

  for (uint32_t iso = 0; iso < isovalues.size(); ++iso) {
    const double c = isovalues[iso];
    t0 = Clock::now();
    ex.report(IsolinePhase::crossings, iso, isovalues.size());
    IsoCrossings cr = find_crossings(ex, c);
    st.seconds.crossings += seconds_since(t0);

    // Candidate faces: both signs among the boundary samples. Each chunk
    // lists its faces by kind, in order; the lists join in chunk order.
    t0 = Clock::now();
    struct FaceKinds {
      std::vector<uint32_t> crossed;  // both signs
      std::vector<uint32_t> probe;    // one sign, may hide a loop
      size_t at_isovalue = 0;         // entirely at c
    };
    constexpr size_t kKindChunk = 1024;
    std::vector<FaceKinds> kinds((mesh.num_faces() + kKindChunk - 1) / kKindChunk);
    const bool search_loops = opts.method == IsolineMethod::power && opts.find_hidden_components;
    const double ztol = opts.zero_tolerance;
    parallel_for(
        mesh.num_faces(),
        [&](size_t b, size_t e) {
          FaceKinds& kf = kinds[b / kKindChunk];
          for (size_t f = b; f < e; ++f) {
            if (ex.et.degenerate[f] || (!face_nan.empty() && face_nan[f]) || !ex.face_in_range(f))
              continue;
            bool pos = false, neg = false;
            if (ex.face_has_active_edge.size() && !ex.face_has_active_edge.test(f)) {
              // No edge's range holds an isovalue: the whole boundary has
              // its first corner's sign, which is not 0. Such a face can
              // only be a probe, and where there are probe candidates only
              // they keep their values (compact_vertex_values).
              if (!search_loops || (ex.probe_candidate.size() && !ex.probe_candidate.test(f))) continue;
              const int sg = sign_of(ex.value(mesh.corner(f, 0)) - c, ztol);
              pos = sg > 0, neg = sg < 0;
            } else {
              for (int k = 0; k < 3; ++k) {
                int sg = sign_of(ex.value(mesh.corner(f, k)) - c, ztol);
                pos |= sg > 0, neg |= sg < 0;
                const Extraction::EdgeSamples es = ex.samples(ex.face_edge(f, k));
                for (int j = 0; j < es.count; ++j) {
                  sg = sign_of(ex.value(es.id(j)) - c, ztol);
                  pos |= sg > 0, neg |= sg < 0;
                }
              }
            }
            // PLM sees the interior grid nodes too, so loops inside a face count.
            for (size_t q = 0; q < plm_per_face; ++q) {
              int sg = sign_of(plm_interior[f * plm_per_face + q] - c, ztol);
              pos |= sg > 0, neg |= sg < 0;
            }
            if (pos && neg) {
              kf.crossed.push_back(static_cast<uint32_t>(f));
              continue;
            }
            if (!pos && !neg) {
              ++kf.at_isovalue;
              continue;
            }
            if (!search_loops) continue;
            // Faces whose boundary has one sign but whose interval range
            // holds c may hide a loop: they are searched (probe) unless this
            // Lipschitz prefilter rules them out: f cannot reach c inside the
            // face if every corner is farther from c than
            // reach * edge * |grad f|.
            if (opts.hidden_search_reach > 0) {
              // Only candidates' corners may have kept their gradients.
              if (ex.probe_candidate.size() && !ex.probe_candidate.test(f)) continue;
              if (prefilter_rules_out(ex, f, c)) continue;
            }
            kf.probe.push_back(static_cast<uint32_t>(f));
          }
        },
        ParallelOptions{opts.pool, opts.threads, kKindChunk, opts.cancel});
    std::vector<uint32_t> crossed, probe;
    for (const FaceKinds& kf : kinds) {
      crossed.insert(crossed.end(), kf.crossed.begin(), kf.crossed.end());
      probe.insert(probe.end(), kf.probe.begin(), kf.probe.end());
      st.faces_at_isovalue += kf.at_isovalue;
    }
    kinds.clear();
    std::vector<std::vector<HiddenSite>> probe_sites(probe.size());
    std::vector<uint8_t> probe_unresolved(probe.size(), 0);
    parallel_for(
        probe.size(),
        [&](size_t b, size_t e) {
          // Consecutive probes are mostly neighbours: one bound over the box
          // of a few of them rules them all out at once when it excludes c
          // (it encloses f over each face's box as well, so nothing it rules
          // out could hold a loop); otherwise each face is searched.
          auto group_excludes_c = [&](size_t gb, size_t ge) {
            Box3 box{{INFINITY, INFINITY, INFINITY}, {-INFINITY, -INFINITY, -INFINITY}};
            for (size_t i = gb; i < ge; ++i)
              for (int k = 0; k < 3; ++k) {
                const Vec3 p = mesh.vertex(mesh.corner(probe[i], k));
                box.lo = {std::min(box.lo.x, p.x), std::min(box.lo.y, p.y), std::min(box.lo.z, p.z)};
                box.hi = {std::max(box.hi.x, p.x), std::max(box.hi.y, p.y), std::max(box.hi.z, p.z)};
              }
            std::optional<Interval> r = ex.field.range(box);
            return r && std::isfinite(r->lo) && std::isfinite(r->hi) && !r->contains(c);
          };
          for (size_t i = b; i < e; ++i) {
            if ((i - b) % kProbeGroup == 0) {
              const size_t ge = std::min(e, i + kProbeGroup);
              if (ge - i > 1 && group_excludes_c(i, ge)) {
                i = ge - 1;
                continue;
              }
            }
            const uint32_t f = probe[i];
            Vec3 corner[3];
            for (int k = 0; k < 3; ++k) corner[k] = mesh.vertex(mesh.corner(f, k));
            int boundary_sign = 0;
            for (int k = 0; k < 3 && boundary_sign == 0; ++k)
              boundary_sign = sign_of(ex.value(mesh.corner(f, k)) - c, ztol);
            if (boundary_sign == 0) continue;
            bool undecided = false;
            search_hidden_loop(ex, f, c, boundary_sign, corner[0], corner[1], corner[2],
                               opts.hidden_search_depth, INFINITY, probe_sites[i], undecided);
            probe_unresolved[i] = undecided && probe_sites[i].empty();
          }
        },
        ParallelOptions{opts.pool, opts.threads, 16, opts.cancel});
    // Crossed faces and faces with a hidden loop, in face order.
    std::vector<uint32_t> cand;
    std::vector<int32_t> cand_probe;  // index into probe_sites, or -1
    for (size_t ci = 0, pi = 0; ci < crossed.size() || pi < probe.size();) {
      if (pi < probe.size() && probe_sites[pi].empty()) {
        ++pi;
      } else if (pi == probe.size() || (ci < crossed.size() && crossed[ci] < probe[pi])) {
        cand.push_back(crossed[ci++]);
        cand_probe.push_back(-1);
      } else {
        cand.push_back(probe[pi]);
        cand_probe.push_back(static_cast<int32_t>(pi++));
      }
    }
    for (uint8_t u : probe_unresolved) st.unresolved_regions += u;
    std::vector<FaceResult> face_results(cand.size());
    ex.report(IsolinePhase::power_diagram, 0, cand.size());
    parallel_for(
        cand.size(),
        [&](size_t b, size_t e) {
          // Per thread, kept across chunks and jobs (a chunk's first faces
          // would otherwise allocate all of it again): it only grows to the
          // largest face's boundary. No chunk runs inside another.
          thread_local FaceWork w;
          for (size_t i = b; i < e; ++i) {
            uint32_t f = cand[i];
            if (opts.method == IsolineMethod::plm) {
              plm_face(ex, cr, f, c, iso,
                       std::span<const double>(plm_interior).subspan(f * plm_per_face, plm_per_face),
                       w, face_results[i]);
            } else {
              std::span<const HiddenSite> hidden;
              if (cand_probe[i] >= 0) hidden = probe_sites[cand_probe[i]];
              power_face(ex, cr, f, c, iso, hidden, w, face_results[i]);
            }
          }
        },
        ParallelOptions{opts.pool, opts.threads, 16, opts.cancel});
    std::vector<CurvePiece> pieces;
    points_made += cr.crossings.size();
    const size_t iso_points_start = points_made;  // this isovalue's interior points come after
    for (FaceResult& fr : face_results) {
      if (!fr.pieces.empty()) ++st.crossed_faces;
      if (opts.method == IsolineMethod::power) st.hidden_components += fr.interior_loops;
      st.seconds.triangulation_cpu += fr.triangulation_seconds;
      for (CurvePiece& p : fr.pieces) {
        points_made += p.interior.size();
        pieces.push_back(std::move(p));
      }
    }
    face_results.clear();
    check_point_cap(opts, points_made, "the extraction");
    st.seconds.power_diagram += seconds_since(t0);

    t0 = Clock::now();
    ex.report(IsolinePhase::refinement, iso, isovalues.size());
    if (opts.method == IsolineMethod::power) {
      st.unconverged_points += refine_pieces(ex, pieces, cr.crossings, c);
      if (opts.singular_points) st.singular_points += place_singular_points(ex, pieces, cr.crossings, c);
      if (opts.tolerance > 0) enforce_tolerance(ex, pieces, cr.crossings, c, iso_points_start);
      // Refinement and corner placement add points too.
      points_made = iso_points_start;
      for (const CurvePiece& p : pieces) points_made += p.interior.size();
    }
    st.seconds.refinement += seconds_since(t0);

    t0 = Clock::now();
    ex.report(IsolinePhase::chaining, iso, isovalues.size());
    zero_edge_pieces(ex, cr, c, iso, pieces);
    // Move to global crossing ids.
    const uint32_t base = static_cast<uint32_t>(result.crossings.size());
    for (CurvePiece& p : pieces) {
      if (p.begin != kNone) p.begin += base;
      if (p.end != kNone) p.end += base;
    }
    for (const Crossing& x : cr.crossings) {
      result.crossings.push_back(x);
      result.crossing_iso.push_back(iso);
    }
    const size_t first_piece = result.pieces.size();
    for (CurvePiece& p : pieces) result.pieces.push_back(std::move(p));
    chain_pieces(result.pieces, first_piece, result.pieces.size(), result.crossings, iso,
                 result.polylines);
    if (!opts.keep_pieces) std::vector<CurvePiece>().swap(result.pieces);
    st.seconds.chaining += seconds_since(t0);
  }
  // The extraction's arrays go before the result's edge list is written
  // and before the error statistics, which would add to their peak.
  ex.release_samples();
  std::vector<uint8_t>().swap(ex.edge_in_range);
  std::vector<uint8_t>().swap(face_nan);
  std::vector<double>().swap(plm_interior);
  if (opts.edge_list) result.edges = ex.et.edge_list(mesh);
  ex.et = EdgeTable();
  st.crossings = result.crossings.size();
  st.polylines = result.polylines.size();
  for (const Polyline& pl : result.polylines) {
    st.closed_polylines += pl.closed;
    st.points += pl.points.size();
  }
  st.seconds.total = seconds_since(t_start);
  // Error statistics are measurement, not part of the extraction's time.
  error_statistics(ex, result, st);
  st.field_evaluations = ex.evaluations.load();
  ex.report(IsolinePhase::done, 1, 1);
  return result;
}

}  // namespace isoslice
