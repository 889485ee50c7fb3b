// The private context of the isoline extraction (core/isolines.h): what its
// stages in core/isolines/ share. Not part of the public API; the stages'
// own tests reach it (tests/isolines_stages_test.cpp). The stages' entry
// points are declared in core/isolines/stages.h.
//
// Notation, in every stage:
//  - ex: the Extraction, one per call: mesh, field, options and the samples.
//  - c: the isovalue; s = f - c at a point, of sign sign_of(s, zero_tolerance).
//  - Sample id: v < nv is mesh vertex v; the Steiner samples of the active
//    edges follow (Extraction::samples).
//  - Active edge: one whose range of f holds an isovalue (or that has a NaN
//    sample). No other edge is looked at once the samples are taken.
//  - Crossing: a point of f = c on an edge, or a vertex at c, computed once
//    and shared by index by every face of the edge (IsoCrossings).
//  - Site: a boundary sample with s != 0, a weighted point of the face's power
//    diagram. Gap g: the boundary between site g and site g + 1, ccw.
//  - Event: a crossing where the curve enters or leaves the face, one per gap
//    whose sites differ in sign.
//  - Piece: the curve inside one face, from crossing to crossing (CurvePiece).
#pragma once

#include <algorithm>
#include <atomic>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "core/bits.h"
#include "core/edge_table.h"
#include "core/errors.h"
#include "core/isolines.h"
#include "core/parallel.h"
#include "core/power_diagram.h"

namespace isoslice::isolines_detail {

inline constexpr uint32_t kNone = kNoFace;
inline constexpr size_t kEvalBatch = 1024;
// Points per parallel task of the loops over curve points (refinement,
// crossings), which run once per Newton step: a few thousand points are
// less work than waking a helper thread and waiting for it (tens of
// microseconds per loop on a virtual machine; bear's refinement took longer
// on two threads than on one), so they stay on the calling thread. A
// multiple of kEvalBatch, so that the field still sees the same batches.
inline constexpr size_t kPointChunk = 8 * kEvalBatch;
static_assert(kPointChunk % kEvalBatch == 0);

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

inline FaceFrame face_frame(const TriangleMesh& mesh, size_t f) {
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

inline bool inside_triangle_2d(Vec2 p, Vec2 a, Vec2 b, Vec2 c, double eps) {
  double area = cross(b - a, c - a);
  double w0 = cross(b - p, c - p) / area, w1 = cross(c - p, a - p) / area,
         w2 = cross(a - p, b - p) / area;
  return w0 > eps && w1 > eps && w2 > eps;
}

inline int sign_of(double s, double zero_tol) {
  if (s > zero_tol) return 1;
  if (s < -zero_tol) return -1;
  return 0;
}

// Parameter of uniform sample j of n along an edge.
inline double uniform_t(int j, int n) { return double(j + 1) / double(n + 1); }

// A gradient kept in single precision. Finite values beyond float's range
// saturate, so a steep but finite gradient (near a cusp) stays finite.
struct Vec3f {
  float x = 0, y = 0, z = 0;
};
inline float to_float(double d) {
  constexpr double kMax = std::numeric_limits<float>::max();
  return static_cast<float>(std::isfinite(d) ? std::clamp(d, -kMax, kMax) : d);
}
inline Vec3f to_vec3f(Vec3 v) { return {to_float(v.x), to_float(v.y), to_float(v.z)}; }
inline Vec3 to_vec3(Vec3f v) { return {v.x, v.y, v.z}; }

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

// Scratch of the per-face stages (build_boundary, power_face, plm_face),
// one per thread, reused from face to face.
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

// The pieces of one face.
struct FaceResult {
  std::vector<CurvePiece> pieces;
  size_t interior_loops = 0;
  double triangulation_seconds = 0;  // in CGAL (PowerChains::triangulation_seconds)
};

// A sample inside a face whose sign differs from the face's boundary: the
// seed of a loop that no edge sample sees.
struct HiddenSite {
  Vec3 position;
  double s;  // f - c
  Vec3 gradient;
};

// Segment sample points used for error statistics and the tolerance mode.
struct SegmentSamples {
  std::vector<double> end_distance;  // distance to the nearer segment end
  std::vector<Vec3> points;
  std::vector<uint32_t> faces;
  std::vector<double> values;
  std::vector<Vec3> grads;
};

// ---------------------------------------------------------------------------
// Helpers of the inner loops, kept inline.

// Parameter u in (0, 1) where the cubic Hermite interpolant of a segment
// (values fa, fb; slopes da, db scaled to the segment) turns, and the
// interpolant's value there.
inline double hermite_turning_point(double fa, double fb, double da, double db, double& value) {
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

// The Lipschitz prefilter of the hidden-loop search: f cannot reach c
// inside face f if every corner is farther from c than reach * edge *
// |grad f|. Maxima of squares, one root each: sqrt is monotone and
// correctly rounded, so this equals the max of the norms.
inline bool prefilter_rules_out(const Extraction& ex, size_t f, double c) {
  double gap = INFINITY, slope2 = 0, edge2 = 0;
  for (int k = 0; k < 3; ++k) {
    uint32_t v = ex.mesh.corner(f, k);
    gap = std::min(gap, std::abs(ex.value(v) - c));
    slope2 = std::max(slope2, norm2(ex.grad(v)));
    edge2 = std::max(edge2, norm2(ex.mesh.vertex(ex.mesh.corner(f, (k + 1) % 3)) - ex.mesh.vertex(v)));
  }
  return gap > ex.opts.hidden_search_reach * std::sqrt(edge2) * std::sqrt(slope2);
}

// Distance from a point on a segment to the isoline, bounded two ways: the
// first-order estimate |f - c| / |grad_t f|, and the distance to the nearer
// segment end, which lies on the isoline. The second keeps the bound finite
// where the gradient vanishes (singular points), where the first explodes.
inline double distance_bound_at(double abs_s, double grad_norm, double end_distance) {
  double first_order = grad_norm > 0 ? abs_s / grad_norm : INFINITY;
  if (!std::isfinite(first_order)) first_order = INFINITY;
  return std::min(first_order, end_distance);
}

// Throws LimitExceeded if `points` exceeds opts.max_points (0 = no cap).
inline void check_point_cap(const IsolineOptions& opts, size_t points, const char* stage) {
  if (opts.max_points > 0 && points > opts.max_points)
    throw LimitExceeded(std::string(stage) + " makes " + std::to_string(points) +
                            " curve points, over the cap of " + std::to_string(opts.max_points),
                        "max_points");
}

}  // namespace isoslice::isolines_detail
