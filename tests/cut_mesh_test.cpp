// Invariants of cutting a mesh along its isolines: area, band membership,
// conformity, topology, attributes and robustness.
#include "core/cut_mesh.h"
#include "core/parallel.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <set>
#include <tuple>

#include "core/errors.h"
#include "core/fields/builtins.h"
#include "core/fields/expression.h"
#include "core/fields/vertex_values.h"
#include "core/isolines.h"
#include "core/shapes.h"

namespace isoslice {
namespace {

struct Sliced {
  IsolineResult iso;
  CutResult cut;
};

Sliced slice(const TriangleMesh& mesh, const std::string& expr, std::vector<double> isos,
             CutOptions opts = {}) {
  auto field = make_expression_field(expr);
  Sliced s;
  s.iso = extract_isolines(mesh, *field, isos);
  s.cut = cut_mesh(mesh, s.iso, *field, opts);
  return s;
}

using Point = std::tuple<double, double, double>;
Point key(Vec3 p) { return {p.x, p.y, p.z}; }
using Segment = std::pair<Point, Point>;
Segment segment(Vec3 a, Vec3 b) {
  Point pa = key(a), pb = key(b);
  return pa < pb ? Segment{pa, pb} : Segment{pb, pa};
}

/// Undirected edge -> number of faces, by vertex id.
std::map<std::pair<uint32_t, uint32_t>, int> edge_counts(const TriangleMesh& m) {
  std::map<std::pair<uint32_t, uint32_t>, int> count;
  for (size_t f = 0; f < m.num_faces(); ++f)
    for (int k = 0; k < 3; ++k) {
      uint32_t a = m.corner(f, k), b = m.corner(f, (k + 1) % 3);
      ++count[{std::min(a, b), std::max(a, b)}];
    }
  return count;
}

/// Boundary edges (one face) as position segments.
std::multiset<Segment> boundary(const TriangleMesh& m) {
  std::multiset<Segment> out;
  for (auto [e, n] : edge_counts(m))
    if (n == 1) out.insert(segment(m.vertex(e.first), m.vertex(e.second)));
  return out;
}

TEST(CutMesh, AreasOfAllBandsSumToTheInputArea) {
  TriangleMesh torus = make_torus(1, 0.4, 48, 24);
  Sliced s = slice(torus, "sin(3*x) + cos(2*y) + z", {-0.5, 0.2, 0.9});
  ASSERT_EQ(s.cut.bands.size(), 4u);
  double sum = 0;
  for (const TriangleMesh& b : s.cut.bands) sum += surface_area(b);
  EXPECT_NEAR(sum, surface_area(torus), 1e-10 * surface_area(torus));
  EXPECT_NEAR(s.cut.stats.area_out, s.cut.stats.area_in, 1e-10 * s.cut.stats.area_in);
  EXPECT_GT(s.cut.stats.cut_faces, 0u);
  EXPECT_GT(s.cut.stats.faces_out, torus.num_faces());
  EXPECT_GT(s.cut.stats.min_angle_degrees, 0);
  EXPECT_EQ(s.cut.stats.skipped_faces, 0u);
}

size_t thin_triangles(const CutResult& cut, double degrees) {
  size_t n = 0;
  for (const TriangleMesh& m : cut.bands)
    for (size_t t = 0; t < m.num_faces(); ++t) {
      Vec3 p[3] = {m.vertex(m.corner(t, 0)), m.vertex(m.corner(t, 1)), m.vertex(m.corner(t, 2))};
      for (int k = 0; k < 3; ++k) {
        Vec3 u = p[(k + 1) % 3] - p[k], v = p[(k + 2) % 3] - p[k];
        if (std::atan2(norm(cross(u, v)), dot(u, v)) * 180 / M_PI < degrees) {
          ++n;
          break;
        }
      }
    }
  return n;
}

TEST(CutMesh, SteinerPointsReduceThinTrianglesAndKeepTheArea) {
  TriangleMesh torus = make_torus(1, 0.4, 32, 16);
  CutOptions plain;
  plain.min_angle_degrees = 0;
  Sliced a = slice(torus, "sin(3*x) + cos(2*y) + z", {0.2}, plain);
  Sliced b = slice(torus, "sin(3*x) + cos(2*y) + z", {0.2});
  EXPECT_EQ(a.cut.stats.steiner_points, 0u);
  EXPECT_GT(b.cut.stats.steiner_points, 0u);
  EXPECT_LT(thin_triangles(b.cut, 5), thin_triangles(a.cut, 5));
  EXPECT_GE(b.cut.stats.min_angle_degrees, a.cut.stats.min_angle_degrees - 1e-12);
  EXPECT_NEAR(b.cut.stats.area_out, b.cut.stats.area_in, 1e-10 * b.cut.stats.area_in);
  EXPECT_EQ(boundary(b.cut.bands[0]), boundary(b.cut.bands[1]));
}

// Tens of thousands of curve points in one face (a fine tolerance): the
// cut's triangulation took cubic time in them before (82 s for 3841 points;
// 36865 would run for hours). The bands must still tile the face exactly,
// with the curve as their common boundary.
TEST(CutMesh, OneFaceWithThousandsOfCurvePointsIsCutExactly) {
  TriangleMesh tri;
  tri.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  tri.triangles = {0, 1, 2};
  auto field = make_expression_field("x^2+y");
  IsolineOptions io;
  io.tolerance = 1e-12;
  Sliced s;
  s.iso = extract_isolines(tri, *field, std::vector<double>{0.3}, io);
  ASSERT_EQ(s.iso.polylines.size(), 1u);
  ASSERT_GT(s.iso.polylines[0].points.size(), 30000u);
  s.cut = cut_mesh(tri, s.iso, *field);
  ASSERT_EQ(s.cut.bands.size(), 2u);
  EXPECT_EQ(s.cut.stats.skipped_faces, 0u);
  EXPECT_EQ(s.cut.stats.band_mismatches, 0u);
  EXPECT_NEAR(s.cut.stats.area_out, 0.5, 1e-12);
  // The seam: boundary edges of the two bands other than the triangle's
  // own sides are the same segments, one per curve segment.
  auto inner = [](const TriangleMesh& m) {
    std::multiset<Segment> out;
    for (const Segment& sg : boundary(m)) {
      auto on_side = [](const Point& p) { return std::get<1>(p) == 0 || std::get<0>(p) == 0 ||
                                                 std::abs(std::get<0>(p) + std::get<1>(p) - 1) < 1e-15; };
      if (!(on_side(sg.first) && on_side(sg.second))) out.insert(sg);
    }
    return out;
  };
  const auto below = inner(s.cut.bands[0]), above = inner(s.cut.bands[1]);
  EXPECT_EQ(below, above);
  EXPECT_GE(below.size(), s.iso.polylines[0].points.size() - 3);
}

// Cubic vertex values, iso 0, hidden search auto, 6 samples per edge: the
// CLI's slice --field-vertex-values on `positions` / `corners`.
Sliced slice_vertex_values(std::vector<double> positions, std::vector<uint32_t> corners,
                           std::vector<double> values) {
  TriangleMesh m;
  m.positions = std::move(positions);
  m.triangles = std::move(corners);
  VertexValuesField field(m, std::move(values), {}, {});
  IsolineOptions io;
  io.samples = 6;
  io.keep_pieces = io.edge_list = true;
  Sliced s;
  s.iso = extract_isolines(m, field, std::vector<double>{0}, io);
  s.cut = cut_mesh(m, s.iso, field);
  return s;
}

TEST(CutMesh, CrossingsWithinRoundingOfASharpCornerKeepTheFaceWhole) {
  // core_fuzz: face (4 1 3) is a needle 939 long and 1 wide; two crossings
  // lie 0.03 and 8e-12 from its sharp corner, the second rounds to just
  // beyond the corner's other edge, the boundary constraints crossed, and the
  // outside leaked into the face: 0.0052 of its area was in no band.
  Sliced s = slice_vertex_values(
      {1, 0, 0, -1, 0.34375, 0, 0, 6.2500000000000005e-32, 314.94140625, 938.720703125, 3.662109375,
       0.02734375, 0, 0, 0, -0.00390625, -0.00025012207031249999, 0},
      {0, 0, 0, 2, 0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1}, {9375, 0, 0, 0, 0, 0});
  EXPECT_GE(s.cut.stats.reference_frame_faces, 1u);
  EXPECT_EQ(s.cut.stats.skipped_faces, 0u);
  EXPECT_NEAR(s.cut.stats.area_out, s.cut.stats.area_in, 1e-12 * s.cut.stats.area_in);
}

TEST(CutMesh, CrossingsAtCornersOfExtremeValuesKeepTheFaceWhole) {
  // core_fuzz: values from 4e-3 to 3.7e26 put crossings within 1e-15 of
  // corners; face (3 1 5) lost 63,000 of its 588,000 area units.
  Sliced s = slice_vertex_values(
      {1, 0, 0, -1, 0, 0.02734375, 6.298828125, 0.3173828125, 94.23828125, 0.09423828125, 0.0318603515625,
       9.43603515625, 0.3173828125, 94.23828125, -1, 125000, 125, 156.25},
      {1, 2, 5, 3, 1, 5, 0, 3, 5, 0, 0, 0, 0, 2, 0, 0, 2, 0, 0, 4, 0, 0, 2, 0},
      {0.00390625, 0.0062377929687500002, 3.6621093750000004e+26, 0, 0, 0});
  EXPECT_GE(s.cut.stats.reference_frame_faces, 1u);
  EXPECT_EQ(s.cut.stats.skipped_faces, 0u);
  EXPECT_NEAR(s.cut.stats.area_out, s.cut.stats.area_in, 1e-12 * s.cut.stats.area_in);
}

TEST(CutMesh, PiecesThatFoldOverEachOtherStopTheCutQuickly) {
  // core_fuzz: sin(5x) swings 17 times across one triangle, 8 samples per
  // edge resolve none of it, and the tolerance mode's 31,000 points fold
  // over each other: the cut made 11 million meeting points (50 s, 3.6 GB).
  TriangleMesh tri;
  tri.positions = {0, 0.03125, 18.85986328125, 21.97265625, 0, 0.0078125, 0, 1, 0};
  tri.triangles = {0, 1, 2};
  auto field = make_expression_field("sin((5*x))");
  IsolineOptions io;
  io.samples = 8;
  io.tolerance = 1e-3 * norm(bounding_box(tri).hi - bounding_box(tri).lo);
  io.keep_pieces = io.edge_list = true;
  IsolineResult iso = extract_isolines(tri, *field, std::vector<double>{0, 0.5}, io);
  ASSERT_GT(iso.stats.points, 20000u);
  try {
    cut_mesh(tri, iso, *field);
    FAIL() << "the cut accepted pieces that meet millions of times";
  } catch (const LimitExceeded& e) {
    EXPECT_NE(std::string(e.what()).find("face 0"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("samples"), std::string::npos) << e.what();
  }
}

TEST(CutMesh, EveryOutputFaceLiesInItsBand) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 20, 20);
  const std::string expr = "x^2 + y^2 + 0.3*sin(5*x)";
  const std::vector<double> isos = {0.6, 0.1, 0.3};  // unsorted on purpose
  Sliced s = slice(grid, expr, isos);
  ExpressionField f(expr);
  std::vector<double> sorted = isos;
  std::sort(sorted.begin(), sorted.end());
  ASSERT_EQ(s.cut.bands.size(), 4u);
  EXPECT_EQ(s.cut.sorted_isovalues, sorted);
  EXPECT_EQ(s.cut.stats.band_mismatches, 0u);
  const double tol = 1e-4;
  for (size_t b = 0; b < s.cut.bands.size(); ++b) {
    const TriangleMesh& m = s.cut.bands[b];
    EXPECT_GT(m.num_faces(), 0u) << "band " << b;
    const double lo = b == 0 ? -1e300 : sorted[b - 1];
    const double hi = b == sorted.size() ? 1e300 : sorted[b];
    for (size_t t = 0; t < m.num_faces(); ++t) {
      Vec3 c = (1.0 / 3) * (m.vertex(m.corner(t, 0)) + m.vertex(m.corner(t, 1)) + m.vertex(m.corner(t, 2)));
      double v;
      Vec3 g;
      f.evaluate({&c, 1}, {}, {&v, 1}, {&g, 1});
      EXPECT_GE(v, lo - tol) << "band " << b << " face " << t;
      EXPECT_LE(v, hi + tol) << "band " << b << " face " << t;
    }
  }
}

TEST(CutMesh, BandsOfAClosedMeshMeetEdgeForEdgeAlongTheIsoline) {
  TriangleMesh sphere = make_icosphere(3);
  Sliced s = slice(sphere, "z", {0.3});
  ASSERT_EQ(s.cut.bands.size(), 2u);
  const std::multiset<Segment> below = boundary(s.cut.bands[0]);
  const std::multiset<Segment> above = boundary(s.cut.bands[1]);
  ASSERT_FALSE(below.empty());
  EXPECT_EQ(below, above);
  // Each boundary edge appears exactly once on each side.
  EXPECT_EQ(std::set<Segment>(below.begin(), below.end()).size(), below.size());
  // The seam is exactly the isoline's segments.
  std::multiset<Segment> line;
  for (const Polyline& pl : s.iso.polylines) {
    const size_t n = pl.points.size();
    for (size_t i = 0; i + 1 < n + (pl.closed ? 1 : 0); ++i)
      line.insert(segment(pl.points[i], pl.points[(i + 1) % n]));
  }
  EXPECT_EQ(below, line);
  for (const TriangleMesh& b : s.cut.bands)
    for (auto [e, n] : edge_counts(b)) EXPECT_LE(n, 2);
}

TEST(CutMesh, SphereCutAtTheEquatorGivesTwoDisks) {
  TriangleMesh sphere = make_icosphere(3);  // has vertices exactly at z = 0
  Sliced s = slice(sphere, "z", {0.0});
  ASSERT_EQ(s.cut.bands.size(), 2u);
  for (const TriangleMesh& m : s.cut.bands) {
    auto count = edge_counts(m);
    size_t boundary_edges = 0;
    std::map<uint32_t, int> boundary_degree;
    for (auto [e, n] : count) {
      ASSERT_LE(n, 2);
      if (n == 1) {
        ++boundary_edges;
        ++boundary_degree[e.first];
        ++boundary_degree[e.second];
      }
    }
    const long chi = long(m.num_vertices()) - long(count.size()) + long(m.num_faces());
    EXPECT_EQ(chi, 1);
    EXPECT_GT(boundary_edges, 0u);
    for (auto [v, d] : boundary_degree) EXPECT_EQ(d, 2) << "boundary vertex " << v;
    // Walking the boundary from one vertex visits every boundary vertex: one loop.
    std::multimap<uint32_t, uint32_t> adj;
    for (auto [e, n] : count)
      if (n == 1) adj.insert({e.first, e.second}), adj.insert({e.second, e.first});
    uint32_t start = boundary_degree.begin()->first, prev = start, cur = adj.find(start)->second;
    size_t steps = 1;
    while (cur != start && steps <= boundary_edges) {
      auto [lo, hi] = adj.equal_range(cur);
      uint32_t next = lo->second == prev ? std::next(lo)->second : lo->second;
      prev = cur;
      cur = next;
      ++steps;
    }
    EXPECT_EQ(steps, boundary_edges);
  }
  for (size_t t = 0; t < s.cut.bands[0].num_faces(); ++t)
    for (int k = 0; k < 3; ++k) EXPECT_LE(s.cut.bands[0].vertex(s.cut.bands[0].corner(t, k)).z, 1e-12);
  for (size_t t = 0; t < s.cut.bands[1].num_faces(); ++t)
    for (int k = 0; k < 3; ++k) EXPECT_GE(s.cut.bands[1].vertex(s.cut.bands[1].corner(t, k)).z, -1e-12);
}

TEST(CutMesh, SeveralIsovaluesGiveOneMoreBandThanIsovalues) {
  TriangleMesh sphere = make_icosphere(3);
  CutOptions opts;
  opts.seam_mesh = true;
  Sliced s = slice(sphere, "z", {-0.6, -0.2, 0.2, 0.6}, opts);
  ASSERT_EQ(s.cut.bands.size(), 5u);
  size_t faces = 0, verts = 0;
  for (const TriangleMesh& b : s.cut.bands) {
    EXPECT_GT(b.num_faces(), 0u);
    faces += b.num_faces();
    verts += b.num_vertices();
  }
  EXPECT_EQ(s.cut.seam_mesh.num_faces(), faces);
  EXPECT_EQ(s.cut.seam_mesh.num_vertices(), verts);
  ASSERT_EQ(s.cut.seam_face_band.size(), faces);
  // Middle bands are annuli: two boundary loops, chi = 0.
  for (size_t b = 1; b + 1 < s.cut.bands.size(); ++b) {
    const TriangleMesh& m = s.cut.bands[b];
    const long chi = long(m.num_vertices()) - long(edge_counts(m).size()) + long(m.num_faces());
    EXPECT_EQ(chi, 0) << "band " << b;
  }
}

TEST(CutMesh, OutputIsIdenticalForOneAndSeveralThreads) {
  // Enough faces for many blocks, several pieces per face, Steiner points.
  TriangleMesh sphere = make_icosphere(5);
  auto field = make_expression_field("sin(7*x) * cos(5*y) + z");
  const std::vector<double> isovalues = {-0.4, 0, 0.3, 0.8};
  IsolineResult iso = extract_isolines(sphere, *field, isovalues);
  CutOptions one, many;
  one.threads = 1;
  one.seam_mesh = many.seam_mesh = true;
  ThreadPool pool(4);
  many.pool = &pool;
  CutResult a = cut_mesh(sphere, iso, *field, one), b = cut_mesh(sphere, iso, *field, many);
  ASSERT_EQ(a.bands.size(), b.bands.size());
  for (size_t k = 0; k < a.bands.size(); ++k) {
    EXPECT_EQ(a.bands[k].positions, b.bands[k].positions) << "band " << k;
    EXPECT_EQ(a.bands[k].triangles, b.bands[k].triangles) << "band " << k;
    EXPECT_EQ(a.band_original_vertex[k], b.band_original_vertex[k]) << "band " << k;
  }
  EXPECT_EQ(a.seam_face_band, b.seam_face_band);
  EXPECT_EQ(a.stats.cut_faces, b.stats.cut_faces);
  EXPECT_EQ(a.stats.steiner_points, b.stats.steiner_points);
  EXPECT_EQ(a.stats.min_angle_degrees, b.stats.min_angle_degrees);
  EXPECT_GT(a.stats.cut_faces, 1000u);
}

TEST(CutMesh, SeveralPiecesInOneFaceAreAllCut) {
  // A coarse grid and a field with tightly spaced curves: faces hold several pieces.
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 3, 3);
  Sliced s = slice(grid, "x^2 + y^2", {0.2, 0.25, 0.3, 0.35});
  std::map<uint32_t, int> per_face;
  for (const CurvePiece& p : s.iso.pieces) ++per_face[p.face];
  int most = 0;
  for (auto [f, n] : per_face) most = std::max(most, n);
  EXPECT_GE(most, 3);
  ASSERT_EQ(s.cut.bands.size(), 5u);
  double sum = 0;
  for (const TriangleMesh& b : s.cut.bands) {
    EXPECT_GT(b.num_faces(), 0u);
    sum += surface_area(b);
  }
  EXPECT_NEAR(sum, 4.0, 4e-10);
  EXPECT_EQ(s.cut.stats.band_mismatches, 0u);
}

TEST(CutMesh, LinearAttributeIsInterpolatedExactly) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 12, 12);
  grid.uvs.clear();
  grid.colors.clear();
  grid.normals.clear();
  for (size_t v = 0; v < grid.num_vertices(); ++v) {
    Vec3 p = grid.vertex(v);
    grid.uvs.insert(grid.uvs.end(), {p.x, p.y});
    grid.normals.insert(grid.normals.end(), {0, 0, 1});
    grid.colors.insert(grid.colors.end(), {0.5f, 0.25f, 1.0f, 1.0f});
  }
  Sliced s = slice(grid, "x^2 + 2*y^2", {0.3, 0.7});
  size_t new_vertices = 0;
  for (size_t b = 0; b < s.cut.bands.size(); ++b) {
    const TriangleMesh& m = s.cut.bands[b];
    ASSERT_EQ(m.uvs.size(), 2 * m.num_vertices());
    ASSERT_EQ(m.normals.size(), 3 * m.num_vertices());
    ASSERT_EQ(m.colors.size(), 4 * m.num_vertices());
    ASSERT_EQ(s.cut.band_original_vertex[b].size(), m.num_vertices());
    for (size_t v = 0; v < m.num_vertices(); ++v) {
      Vec3 p = m.vertex(v);
      EXPECT_NEAR(m.uvs[2 * v], p.x, 1e-12);
      EXPECT_NEAR(m.uvs[2 * v + 1], p.y, 1e-12);
      EXPECT_NEAR(m.normals[3 * v + 2], 1.0, 1e-12);
      EXPECT_NEAR(m.colors[4 * v + 1], 0.25f, 1e-6);
      const uint32_t o = s.cut.band_original_vertex[b][v];
      if (o == kNoFace) {
        ++new_vertices;
      } else {
        EXPECT_EQ(p, grid.vertex(o));
      }
    }
  }
  EXPECT_GT(new_vertices, 0u);
}

TEST(CutMesh, UncrossedFacesKeepTheirCorners) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 8, 8);
  Sliced s = slice(grid, "x", {0.1});
  // Every input face whose corners are all on one side appears unchanged.
  std::set<std::tuple<Point, Point, Point>> out;
  for (size_t b = 0; b < 2; ++b) {
    const TriangleMesh& m = s.cut.bands[b];
    for (size_t t = 0; t < m.num_faces(); ++t)
      out.insert({key(m.vertex(m.corner(t, 0))), key(m.vertex(m.corner(t, 1))), key(m.vertex(m.corner(t, 2)))});
  }
  for (size_t f = 0; f < grid.num_faces(); ++f) {
    Vec3 a = grid.vertex(grid.corner(f, 0)), b = grid.vertex(grid.corner(f, 1)), c = grid.vertex(grid.corner(f, 2));
    bool below = a.x < 0.1 && b.x < 0.1 && c.x < 0.1, above = a.x > 0.1 && b.x > 0.1 && c.x > 0.1;
    if (below || above) {
      EXPECT_TRUE(out.count({key(a), key(b), key(c)})) << "face " << f;
    }
  }
}

TEST(CutMesh, FaceEntirelyAtTheIsovalueGoesToOneBand) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 4, 4);
  Sliced s = slice(grid, "0*x", {0.0});
  ASSERT_EQ(s.cut.bands.size(), 2u);
  EXPECT_EQ(s.cut.bands[0].num_faces() + s.cut.bands[1].num_faces(), grid.num_faces());
  EXPECT_NEAR(s.cut.stats.area_out, 4.0, 1e-12);
}

TEST(CutMesh, CurveAlongMeshEdgesSplitsAtThoseEdges) {
  // x = 0 runs along grid lines: every crossing is a vertex, no face is split.
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 8, 8);
  Sliced s = slice(grid, "x", {0.0});
  ASSERT_EQ(s.cut.bands.size(), 2u);
  EXPECT_EQ(s.cut.stats.faces_out, grid.num_faces());
  EXPECT_EQ(s.cut.bands[0].num_faces(), grid.num_faces() / 2);
  EXPECT_EQ(s.cut.bands[1].num_faces(), grid.num_faces() / 2);
  for (size_t b = 0; b < 2; ++b) {
    const TriangleMesh& m = s.cut.bands[b];
    for (size_t v = 0; v < m.num_vertices(); ++v) {
      EXPECT_NE(s.cut.band_original_vertex[b][v], kNoFace);
      const double x = m.vertex(v).x;
      EXPECT_TRUE(b == 0 ? x <= 0 : x >= 0) << "band " << b << " vertex " << v;
    }
  }
}

TEST(CutMesh, CurveThroughAVertexUsesThatVertex) {
  // x + 2y = 0 passes through the grid vertices (0, 0), (1, -0.5) and (-1, 0.5).
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 4, 4);
  Sliced s = slice(grid, "x + 2*y", {0.0});
  size_t vertex_crossings = 0;
  for (const Crossing& c : s.iso.crossings) vertex_crossings += c.edge == kNoFace;
  EXPECT_GT(vertex_crossings, 0u);
  EXPECT_NEAR(s.cut.stats.area_out, 4.0, 1e-12);
  // Seam is the same from both sides.
  auto inner = [](const std::multiset<Segment>& all) {
    std::multiset<Segment> out;
    for (const Segment& e : all) {
      auto [ax, ay, az] = e.first;
      auto [bx, by, bz] = e.second;
      if (!((ax == bx && std::abs(ax) == 1) || (ay == by && std::abs(ay) == 1))) out.insert(e);
    }
    return out;
  };
  EXPECT_EQ(inner(boundary(s.cut.bands[0])), inner(boundary(s.cut.bands[1])));
}

TEST(CutMesh, OpenGridIsCutWithoutCracks) {
  TriangleMesh grid = make_grid(0, 0, 1, 1, 10, 10);
  Sliced s = slice(grid, "x + 0.2*sin(7*y)", {0.5});
  ASSERT_EQ(s.cut.bands.size(), 2u);
  // Seam edges = boundary edges not on the square's outline (whose edges the
  // crossings split).
  auto on_outline = [](const Segment& e) {
    auto [ax, ay, az] = e.first;
    auto [bx, by, bz] = e.second;
    return (ax == bx && (ax == 0 || ax == 1)) || (ay == by && (ay == 0 || ay == 1));
  };
  std::multiset<Segment> seam_below, seam_above;
  for (const Segment& e : boundary(s.cut.bands[0]))
    if (!on_outline(e)) seam_below.insert(e);
  for (const Segment& e : boundary(s.cut.bands[1]))
    if (!on_outline(e)) seam_above.insert(e);
  EXPECT_FALSE(seam_below.empty());
  EXPECT_EQ(seam_below, seam_above);
  EXPECT_NEAR(s.cut.stats.area_out, 1.0, 1e-10);
}

TEST(CutMesh, NonManifoldEdgeIsCutInEveryFace) {
  TriangleMesh m;
  m.positions = {0, 0, 0, 1, 0, 0, 0.5, 1, 0, 0.5, -1, 0, 0.5, 0, 1, 0.5, 0, -1};
  // Four faces share edge (0, 1); one duplicates another's corners.
  m.triangles = {0, 1, 2, 1, 0, 3, 0, 1, 4, 1, 0, 5, 0, 1, 2};
  Sliced s = slice(m, "x", {0.3});
  ASSERT_EQ(s.cut.bands.size(), 2u);
  EXPECT_NEAR(s.cut.stats.area_out, surface_area(m), 1e-12);
  EXPECT_EQ(s.cut.stats.cut_faces, m.num_faces());
  // All faces share the crossing on edge (0, 1): one vertex in each band.
  size_t at_crossing = 0;
  for (size_t v = 0; v < s.cut.bands[0].num_vertices(); ++v) {
    Vec3 p = s.cut.bands[0].vertex(v);
    if (std::abs(p.x - 0.3) < 1e-12 && p.y == 0 && p.z == 0) ++at_crossing;
  }
  EXPECT_EQ(at_crossing, 1u);
}

TEST(CutMesh, DegenerateAndEmptyInputDoNotCrash) {
  TriangleMesh m;
  m.positions = {0, 0, 0, 1, 0, 0, 2, 0, 0, 0, 1, 0};
  m.triangles = {0, 1, 2, 0, 1, 3, 0, 0, 3};
  Sliced s = slice(m, "x", {0.5});
  EXPECT_EQ(s.cut.bands.size(), 2u);
  EXPECT_NEAR(s.cut.stats.area_out, 0.5, 1e-12);
  TriangleMesh empty;
  Sliced e = slice(empty, "x", {0.5});
  EXPECT_EQ(e.cut.stats.faces_out, 0u);
}

TEST(CutMesh, FacesWhereTheFieldIsUndefinedAreDroppedAndCounted) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 8, 8);
  Sliced s = slice(grid, "log(x + 0.55)", {-0.2});
  EXPECT_GT(s.cut.stats.skipped_faces, 0u);
  EXPECT_LT(s.cut.stats.area_out, 4.0);
  EXPECT_GT(s.cut.bands[0].num_faces(), 0u);
  EXPECT_GT(s.cut.bands[1].num_faces(), 0u);
}

TEST(CutMesh, IsolinesOfAnotherMeshAreRejected) {
  TriangleMesh big = make_grid(-1, -1, 1, 1, 8, 8), small = make_grid(-1, -1, 1, 1, 2, 2);
  auto field = make_expression_field("x + 0.1*y");
  IsolineResult r = extract_isolines(big, *field, std::vector<double>{0.05});
  EXPECT_THROW(cut_mesh(small, r, *field), InvalidInput);
}

TEST(CutMesh, CancelFlagStopsTheCut) {
  TriangleMesh sphere = make_icosphere(4);
  auto field = make_expression_field("z");
  IsolineResult r = extract_isolines(sphere, *field, std::vector<double>{0.1});
  std::atomic<bool> cancel{true};
  CutOptions opts;
  opts.cancel = &cancel;
  EXPECT_THROW(cut_mesh(sphere, r, *field, opts), Cancelled);
  cancel = false;
  EXPECT_EQ(cut_mesh(sphere, r, *field, opts).bands.size(), 2u);
}

}  // namespace
}  // namespace isoslice
