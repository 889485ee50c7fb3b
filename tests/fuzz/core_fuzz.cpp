// libFuzzer target for the core algorithms (core/isolines.h extract_isolines,
// core/cut_mesh.h cut_mesh) on small structured inputs, the way the CLI's
// local mode calls them (client/cli/main.cpp run_local, run_slice).
//
// The input decodes (tests/fuzz/core_input.h) into a mesh of 3-12 vertices
// and 1-16 faces (degenerate faces, duplicate vertices, coordinates from
// 1e-30 to a few 1e30 allowed), a field (an expression over x, y, z with
// + - * / sin cos sqrt pow abs ^ and constants, or per-vertex values, cubic
// or linear), 1-3 isovalues and the options: hidden search off/auto/full,
// a tolerance (at least 1e-6 of the mesh's size), normalize, the power or
// PLM method with at most 12 samples per edge, and cut on/off.
//
// Checked (abort on violation), besides crashes and sanitizer reports:
//  - InvalidInput only for a coordinate beyond +-1e30 (the decoder makes
//    every other input valid); no other exception;
//  - the result (polylines, crossings, pieces, stats) is bit-identical for
//    1 thread and for 2 threads of a ThreadPool, and so are the cut's bands;
//  - on a closed, consistently oriented 2-manifold with no degenerate face,
//    no NaN sample, no face at an isovalue and no crossing at a vertex,
//    every polyline is closed; every output point is finite;
//  - the cut's bands have the input mesh's total area (relative 1e-6, plus
//    the rounding of points far from the origin, see area_rounding) when no
//    face was dropped for NaN and none failed;
//  - the cut refuses (LimitExceeded: pieces folding over each other) with 1
//    thread exactly when it does with 2.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <numeric>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "core/cut_mesh.h"
#include "core/errors.h"
#include "core/isolines.h"
#include "core/mesh.h"
#include "core/parallel.h"
#include "tests/fuzz/core_input.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

using isoslice::CutResult;
using isoslice::IsolineResult;
using isoslice::TriangleMesh;
using isoslice::Vec3;
using isoslice::fuzz::CoreInput;
using isoslice::fuzz::same_bits;

constexpr const char* kTarget = "core_fuzz";

const CoreInput* g_input = nullptr;

[[noreturn]] void fail(const char* fmt, const std::string& detail) {
  std::fprintf(stderr, "core_fuzz input: %s\n", g_input ? g_input->describe().c_str() : "?");
  isoslice::fuzz::fail(kTarget, fmt, detail.c_str());
}

bool same_vec(Vec3 a, Vec3 b) { return same_bits(a.x, b.x) && same_bits(a.y, b.y) && same_bits(a.z, b.z); }

bool same_points(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (!same_vec(a[i], b[i])) return false;
  return true;
}

bool same_mesh(const TriangleMesh& a, const TriangleMesh& b) {
  auto same = [](const std::vector<double>& x, const std::vector<double>& y) {
    if (x.size() != y.size()) return false;
    for (size_t i = 0; i < x.size(); ++i)
      if (!same_bits(x[i], y[i])) return false;
    return true;
  };
  return same(a.positions, b.positions) && a.triangles == b.triangles && same(a.normals, b.normals) &&
         same(a.uvs, b.uvs) && a.colors.size() == b.colors.size() &&
         std::equal(a.colors.begin(), a.colors.end(), b.colors.begin(),
                    [](float x, float y) { return same_bits(x, y); });
}

// The first difference between two results, or "".
std::string result_difference(const IsolineResult& a, const IsolineResult& b) {
  if (a.polylines.size() != b.polylines.size()) return "number of polylines";
  for (size_t i = 0; i < a.polylines.size(); ++i) {
    const isoslice::Polyline &p = a.polylines[i], &q = b.polylines[i];
    if (p.iso != q.iso || p.closed != q.closed || p.faces != q.faces || !same_points(p.points, q.points))
      return "polyline " + std::to_string(i);
  }
  if (a.crossings.size() != b.crossings.size() || a.crossing_iso != b.crossing_iso) return "crossings";
  for (size_t i = 0; i < a.crossings.size(); ++i) {
    const isoslice::Crossing &c = a.crossings[i], &d = b.crossings[i];
    if (c.edge != d.edge || c.vertex != d.vertex || !same_bits(c.t, d.t) || !same_vec(c.position, d.position))
      return "crossing " + std::to_string(i);
  }
  if (a.pieces.size() != b.pieces.size()) return "number of pieces";
  for (size_t i = 0; i < a.pieces.size(); ++i) {
    const isoslice::CurvePiece &p = a.pieces[i], &q = b.pieces[i];
    if (p.face != q.face || p.iso != q.iso || p.begin != q.begin || p.end != q.end || p.edge != q.edge ||
        !same_points(p.interior, q.interior))
      return "piece " + std::to_string(i);
  }
  if (a.edges.size() != b.edges.size()) return "edges";
  for (size_t i = 0; i < a.edges.size(); ++i)
    if (a.edges[i].v0 != b.edges[i].v0 || a.edges[i].v1 != b.edges[i].v1) return "edge " + std::to_string(i);
  const isoslice::IsolineStats &s = a.stats, &t = b.stats;
  const size_t sa[] = {s.faces, s.vertices, s.edges, s.degenerate_faces, s.nan_points, s.crossed_faces,
                       s.faces_at_isovalue, s.crossings, s.polylines, s.closed_polylines, s.points,
                       s.singular_points, s.hidden_components, s.unresolved_regions, s.unconverged_points,
                       s.field_evaluations};
  const size_t ta[] = {t.faces, t.vertices, t.edges, t.degenerate_faces, t.nan_points, t.crossed_faces,
                       t.faces_at_isovalue, t.crossings, t.polylines, t.closed_polylines, t.points,
                       t.singular_points, t.hidden_components, t.unresolved_regions, t.unconverged_points,
                       t.field_evaluations};
  for (size_t i = 0; i < std::size(sa); ++i)
    if (sa[i] != ta[i]) return "stats counter " + std::to_string(i);
  if (s.nan_faces != t.nan_faces) return "stats.nan_faces";
  if (!same_bits(s.e_avg, t.e_avg) || !same_bits(s.e_max, t.e_max) || !same_bits(s.distance_bound, t.distance_bound))
    return "stats e_avg/e_max/distance_bound";
  return "";
}

// A closed, consistently oriented 2-manifold: no repeated corner, every
// directed edge once and its reverse once, and the faces around each used
// vertex form one fan.
bool closed_manifold(const TriangleMesh& m) {
  std::map<std::pair<uint32_t, uint32_t>, int> directed;
  for (size_t f = 0; f < m.num_faces(); ++f) {
    const uint32_t a = m.corner(f, 0), b = m.corner(f, 1), c = m.corner(f, 2);
    if (a == b || b == c || a == c) return false;
    for (auto e : {std::pair{a, b}, std::pair{b, c}, std::pair{c, a}})
      if (++directed[e] > 1) return false;
  }
  for (const auto& [e, n] : directed)
    if (!directed.count({e.second, e.first})) return false;
  // One fan per vertex: the link edges (b, c) of the faces at v join into
  // one connected cycle.
  for (uint32_t v = 0; v < m.num_vertices(); ++v) {
    std::map<uint32_t, uint32_t> parent;
    auto find = [&](uint32_t x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    size_t link_edges = 0;
    for (size_t f = 0; f < m.num_faces(); ++f)
      for (int k = 0; k < 3; ++k)
        if (m.corner(f, k) == v) {
          const uint32_t b = m.corner(f, (k + 1) % 3), c = m.corner(f, (k + 2) % 3);
          if (!parent.count(b)) parent[b] = b;
          if (!parent.count(c)) parent[c] = c;
          parent[find(b)] = find(c);
          ++link_edges;
        }
    if (link_edges == 0) continue;  // an unused vertex
    std::set<uint32_t> roots;
    for (auto& [x, p] : parent) roots.insert(find(x));
    if (roots.size() != 1 || parent.size() != link_edges) return false;
  }
  return true;
}

// What rounding may change in the area of face f's pieces: their points are
// off by some ulps of the coordinates, so a piece's area by about ulps of
// (largest coordinate magnitude) x (longest edge); with a wide margin.
double area_rounding(const TriangleMesh& m, size_t f) {
  const Vec3 a = m.vertex(m.corner(f, 0)), b = m.vertex(m.corner(f, 1)), c = m.vertex(m.corner(f, 2));
  const double edge = std::sqrt(std::max({isoslice::norm2(b - a), isoslice::norm2(c - b), isoslice::norm2(a - c)}));
  double coord = 0;
  for (const Vec3& p : {a, b, c}) coord = std::max({coord, std::abs(p.x), std::abs(p.y), std::abs(p.z)});
  return 1e-10 * coord * edge;
}

isoslice::ThreadPool& two_threads() {
  static isoslice::ThreadPool pool(2);
  return pool;
}

void check(const CoreInput& in) {
  TriangleMesh mesh = in.mesh;
  if (in.normalize) isoslice::normalize_to_unit_cube(mesh);
  bool beyond_cap = false;
  for (double c : mesh.positions) beyond_cap |= std::abs(c) > isoslice::kMaxGeometricCoordinate;

  std::unique_ptr<isoslice::Field> field;
  try {
    field = in.make_field(mesh);
  } catch (const isoslice::InvalidInput& e) {
    fail("the decoded field was rejected: %s", e.what());
  }

  isoslice::IsolineOptions opts = in.options(mesh);
  opts.threads = 1;
  IsolineResult one;
  try {
    one = isoslice::extract_isolines(mesh, *field, in.isovalues, opts);
  } catch (const isoslice::InvalidInput& e) {
    if (beyond_cap) return;  // the documented refusal
    fail("extract_isolines refused a valid input: %s", e.what());
  }
  if (beyond_cap) fail("%s", "extract_isolines accepted a coordinate beyond 1e30");
  opts.threads = 2;
  opts.pool = &two_threads();
  const IsolineResult two = isoslice::extract_isolines(mesh, *field, in.isovalues, opts);
  if (const std::string d = result_difference(one, two); !d.empty())
    fail("1 and 2 threads give different results: %s", d);

  for (const isoslice::Polyline& p : one.polylines)
    for (const Vec3& q : p.points)
      if (!isoslice::is_finite(q)) fail("%s", "a polyline point is not finite");
  const isoslice::IsolineStats& st = one.stats;
  const bool vertex_crossing = std::any_of(one.crossings.begin(), one.crossings.end(),
                                           [](const isoslice::Crossing& c) { return c.edge == isoslice::kNoFace; });
  if (st.degenerate_faces == 0 && st.nan_points == 0 && st.faces_at_isovalue == 0 && !vertex_crossing &&
      closed_manifold(mesh))
    for (size_t i = 0; i < one.polylines.size(); ++i)
      if (!one.polylines[i].closed)
        fail("polyline %s is open on a closed manifold mesh", std::to_string(i) + " of " +
                                                                  std::to_string(one.polylines.size()));

  if (!in.cut) return;
  isoslice::CutOptions cut_opts;
  cut_opts.threads = 1;
  CutResult c1;
  try {
    c1 = isoslice::cut_mesh(mesh, one, *field, cut_opts);
  } catch (const isoslice::LimitExceeded&) {
    // The documented refusal of pieces that fold over each other (a field
    // the samples do not resolve); 2 threads must refuse too.
    cut_opts.threads = 2;
    cut_opts.pool = &two_threads();
    try {
      isoslice::cut_mesh(mesh, one, *field, cut_opts);
    } catch (const isoslice::LimitExceeded&) {
      return;
    }
    fail("%s", "the cut refuses with 1 thread but not with 2");
  }
  cut_opts.threads = 2;
  cut_opts.pool = &two_threads();
  const CutResult c2 = isoslice::cut_mesh(mesh, one, *field, cut_opts);
  if (c1.bands.size() != c2.bands.size()) fail("%s", "the cut gives different band counts for 1 and 2 threads");
  for (size_t b = 0; b < c1.bands.size(); ++b)
    if (!same_mesh(c1.bands[b], c2.bands[b]) || c1.band_original_vertex[b] != c2.band_original_vertex[b])
      fail("the cut's band %s differs for 1 and 2 threads", std::to_string(b));
  if (c1.stats.faces_in != mesh.num_faces()) fail("%s", "the cut counts a wrong number of input faces");
  // The cut drops faces by design only where a value is NaN (the zero-area
  // faces it drops have no area to lose).
  if (st.nan_points == 0 && c1.stats.failed_faces == 0) {
    const double area_in = isoslice::surface_area(mesh);
    double area_out = 0, slack = 0;
    for (const TriangleMesh& band : c1.bands) area_out += isoslice::surface_area(band);
    for (size_t f = 0; f < mesh.num_faces(); ++f) slack += area_rounding(mesh, f);
    if (!(std::abs(area_out - area_in) <= 1e-6 * area_in + slack)) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "%.17g in, %.17g out (%zu faces skipped)", area_in, area_out,
                    c1.stats.skipped_faces);
      fail("the cut changes the area: %s", buf);
    }
  }
}

}  // namespace

// CORE_FUZZ_PRINT=1: print every input in the CLI's terms before running it
// (to read a reproducer: build-fuzz/bin/core_fuzz FILE).
static bool g_print = false;

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  g_print = std::getenv("CORE_FUZZ_PRINT") != nullptr;
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const CoreInput in = CoreInput::decode(data, size);
  if (g_print) std::fprintf(stderr, "core_fuzz input: %s\n", in.describe().c_str());
  g_input = &in;
  try {
    check(in);
  } catch (const std::exception& e) {
    fail("exception escaped: %s", e.what());
  }
  g_input = nullptr;
  return 0;
}
