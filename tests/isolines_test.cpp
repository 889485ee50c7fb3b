// Known answers and invariants of the power-diagram isoline extraction.
#include "core/isolines.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>

#include "core/edge_table.h"
#include "core/errors.h"
#include "core/fields/builtins.h"
#include "core/fields/expression.h"
#include "core/fields/vertex_values.h"
#include "core/parallel.h"
#include "core/shapes.h"

namespace isoslice {
namespace {

IsolineResult run(const TriangleMesh& mesh, const std::string& expr, std::vector<double> isos,
                  IsolineOptions opts = {}) {
  auto field = make_expression_field(expr);
  return extract_isolines(mesh, *field, isos, opts);
}

double max_abs_error(const IsolineResult& r, const std::string& expr) {
  ExpressionField f(expr);
  double e = 0;
  for (const Polyline& pl : r.polylines)
    for (Vec3 p : pl.points) {
      double v;
      Vec3 g;
      f.evaluate({&p, 1}, {}, {&v, 1}, {&g, 1});
      e = std::max(e, std::abs(v - r.isovalues[pl.iso]));
    }
  return e;
}

TEST(Isolines, PlaneCutOfSphereIsOneClosedCircle) {
  TriangleMesh sphere = make_icosphere(4);
  const double c = 0.3;
  IsolineResult r = run(sphere, "z", {c});
  ASSERT_EQ(r.polylines.size(), 1u);
  EXPECT_TRUE(r.polylines[0].closed);
  // The mesh is inscribed in the unit sphere: radius between the chord
  // approximation and the exact sqrt(1 - c^2).
  const double exact = std::sqrt(1 - c * c);
  for (Vec3 p : r.polylines[0].points) {
    EXPECT_NEAR(p.z, c, 1e-12);
    double rad = std::hypot(p.x, p.y);
    EXPECT_LE(rad, exact + 1e-9);
    EXPECT_GE(rad, exact * 0.99);
  }
  EXPECT_LT(r.stats.e_max, 1e-9);  // z is linear: chords are exact
}

TEST(Isolines, SphereFunctionOnPlaneGivesCircleOfKnownRadius) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 16, 16);
  const double radius = 0.61;
  IsolineOptions opts;
  opts.tolerance = 1e-5;
  IsolineResult r = run(grid, "x^2 + y^2 + z^2", {radius * radius}, opts);
  ASSERT_EQ(r.polylines.size(), 1u);
  EXPECT_TRUE(r.polylines[0].closed);
  for (Vec3 p : r.polylines[0].points) EXPECT_NEAR(std::hypot(p.x, p.y), radius, 1e-6);
  EXPECT_LE(r.stats.distance_bound, 1e-5 * 1.01);
  // Curved inside triangles: more points than crossings.
  EXPECT_GT(r.polylines[0].points.size(), r.stats.crossings);
}

TEST(Isolines, OrientationHasPositiveSideOnTheLeft) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 10, 10);
  IsolineResult r = run(grid, "x^2 + y^2", {0.25});
  ASSERT_EQ(r.polylines.size(), 1u);
  // f > c outside the circle: walking with the outside on the left seen
  // from +z is clockwise, so the signed area is negative.
  const auto& pts = r.polylines[0].points;
  double area = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    const Vec3 a = pts[i], b = pts[(i + 1) % pts.size()];
    area += a.x * b.y - b.x * a.y;
  }
  EXPECT_LT(area, 0);
  EXPECT_NEAR(std::abs(area) / 2, M_PI * 0.25, 2e-3);
}

TEST(Isolines, TorusAndEllipsoidComponentCounts) {
  TriangleMesh sphere = make_icosphere(4);
  // A plane through the origin cuts the sphere in one circle; the ellipsoid
  // function's level set inside the unit sphere is one closed curve per cap.
  IsolineResult ell = run(sphere, "x^4 + y^4 + z^4", {0.6});
  size_t closed = 0;
  for (const auto& pl : ell.polylines) closed += pl.closed;
  EXPECT_EQ(ell.polylines.size(), 6u);  // one loop around each of the six axis directions
  EXPECT_EQ(closed, 6u);
  // A torus cut by the plane x = 0 gives two circles; by z = 0 gives two too.
  TriangleMesh torus = make_torus(1.0, 0.3, 64, 24);
  IsolineResult tx = run(torus, "x", {0.0});
  EXPECT_EQ(tx.polylines.size(), 2u);
  for (const auto& pl : tx.polylines) EXPECT_TRUE(pl.closed);
  IsolineResult tz = run(torus, "z", {0.05});
  EXPECT_EQ(tz.polylines.size(), 2u);
}

TEST(Isolines, CurvesAreClosedOnClosedMeshes) {
  TriangleMesh sphere = make_icosphere(3);
  for (const char* fn : {"bean", "klein", "quatrefoil", "mobius", "conic"}) {
    IsolineResult r = run(sphere, fn, {0.01, 0.2});
    EXPECT_FALSE(r.polylines.empty()) << fn;
    for (const auto& pl : r.polylines) EXPECT_TRUE(pl.closed) << fn;
  }
}

TEST(Isolines, EveryCrossingIsUsedExactlyTwiceOnManifoldEdges) {
  TriangleMesh torus = make_torus(1.0, 0.4, 40, 20);
  IsolineResult r = run(torus, "bean", {0.0, 0.5});
  std::vector<int> begins(r.crossings.size(), 0), ends(r.crossings.size(), 0);
  for (const CurvePiece& p : r.pieces) {
    if (p.begin == kNoFace) continue;
    ++begins[p.begin];
    ++ends[p.end];
  }
  for (size_t i = 0; i < r.crossings.size(); ++i) {
    EXPECT_EQ(begins[i], 1) << "crossing " << i;
    EXPECT_EQ(ends[i], 1) << "crossing " << i;
  }
}

TEST(Isolines, OutputIsIdenticalForOneAndTwoThreads) {
  TriangleMesh sphere = make_icosphere(4);
  IsolineOptions one, two;
  one.threads = 1;
  two.threads = 2;
  ThreadPool pool(2);
  two.pool = &pool;
  IsolineResult a = run(sphere, "klein", {0.0, 0.3}, one);
  IsolineResult b = run(sphere, "klein", {0.0, 0.3}, two);
  ASSERT_EQ(a.polylines.size(), b.polylines.size());
  for (size_t i = 0; i < a.polylines.size(); ++i) {
    ASSERT_EQ(a.polylines[i].points.size(), b.polylines[i].points.size());
    for (size_t j = 0; j < a.polylines[i].points.size(); ++j)
      EXPECT_TRUE(a.polylines[i].points[j] == b.polylines[i].points[j]);
  }
}

TEST(Isolines, VertexExactlyOnIsovalueGivesOneCrossing) {
  // Grid vertex (0, 0) lies exactly on x = 0; the line passes through it.
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 4, 4);
  IsolineResult r = run(grid, "x", {0.0});
  ASSERT_EQ(r.polylines.size(), 1u);
  EXPECT_FALSE(r.polylines[0].closed);
  std::set<std::tuple<double, double>> seen;
  for (Vec3 p : r.polylines[0].points) {
    EXPECT_NEAR(p.x, 0, 1e-12);
    EXPECT_TRUE(seen.insert({p.x, p.y}).second) << "duplicate point " << p.y;
  }
  size_t vertex_crossings = 0;
  for (const Crossing& c : r.crossings) vertex_crossings += c.edge == kNoFace;
  EXPECT_EQ(vertex_crossings, 5u);
}

TEST(Isolines, FaceEntirelyAtIsovalueIsCounted) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 3, 3);
  IsolineResult r = run(grid, "z", {0.0});
  EXPECT_EQ(r.stats.faces_at_isovalue, grid.num_faces());
  EXPECT_TRUE(r.polylines.empty());
}

TEST(Isolines, OpenMeshGivesOpenPolylinesEndingOnTheBoundary) {
  TriangleMesh cone = make_open_cone(1.0, 32, 8);
  IsolineResult r = run(cone, "x", {0.1});
  ASSERT_EQ(r.polylines.size(), 1u);
  EXPECT_FALSE(r.polylines[0].closed);
  EXPECT_NEAR(r.polylines[0].points.front().z, 0, 1e-12);
  EXPECT_NEAR(r.polylines[0].points.back().z, 0, 1e-12);
}

TEST(Isolines, NonManifoldEdgeEndsPolylines) {
  // Three triangles sharing the edge (0,1) along the y axis.
  TriangleMesh m;
  m.positions = {0, 0, 0, 0, 1, 0, 1, 0.5, 0, -1, 0.5, 0, 0, 0.5, 1};
  m.triangles = {0, 1, 2, 1, 0, 3, 0, 1, 4};
  IsolineResult r = run(m, "y", {0.25});
  EXPECT_EQ(r.pieces.size(), 3u);
  EXPECT_EQ(r.polylines.size(), 3u);
  for (const auto& pl : r.polylines) EXPECT_FALSE(pl.closed);
}

TEST(Isolines, DegenerateFacesAreSkippedAndCounted) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 4, 4);
  const uint32_t nv = static_cast<uint32_t>(grid.num_vertices());
  grid.positions.insert(grid.positions.end(), {0, 0, 0, 1, 1, 0, 2, 2, 0});
  grid.triangles.insert(grid.triangles.end(), {nv, nv + 1, nv + 2, 0, 0, 1});
  IsolineResult r = run(grid, "x", {0.1});
  EXPECT_EQ(r.stats.degenerate_faces, 2u);
  EXPECT_EQ(r.polylines.size(), 1u);
}

TEST(Isolines, StarCuspsLandOnTheAnalyticCorners) {
  // x^(2/3) + y^(2/3) = c has cusps at (+-c^1.5, 0) and (0, +-c^1.5).
  TriangleMesh grid = make_grid(-1.013, -0.987, 1.021, 1.007, 24, 24);
  const double c = 0.8, r = std::pow(c, 1.5);
  IsolineResult res = run(grid, "star", {c});
  ASSERT_EQ(res.polylines.size(), 1u);
  std::vector<Vec3> cusps = {{r, 0, 0}, {-r, 0, 0}, {0, r, 0}, {0, -r, 0}};
  for (Vec3 q : cusps) {
    double best = INFINITY;
    for (Vec3 p : res.polylines[0].points) best = std::min(best, norm(p - q));
    EXPECT_LT(best, 1e-6) << "cusp at " << q.x << "," << q.y;
  }
  EXPECT_GE(res.stats.singular_points, 4u);
}

TEST(Isolines, HeartCornersLandOnTheAnalyticPoints) {
  // (x^2+y^2-1)^3 - x^2 y^3 = 0 has singular points at (0, 1) and (0, -1).
  TriangleMesh grid = make_grid(-1.51, -1.49, 1.53, 1.47, 30, 30);
  IsolineResult res = run(grid, "heart", {0.0});
  ASSERT_EQ(res.polylines.size(), 1u);
  EXPECT_TRUE(res.polylines[0].closed);
  auto nearest = [&](Vec3 q) {
    double best = INFINITY;
    for (Vec3 p : res.polylines[0].points) best = std::min(best, norm(p - q));
    return best;
  };
  EXPECT_LT(nearest({0, 1, 0}), 1e-6);
  EXPECT_LT(nearest({0, -1, 0}), 1e-6);
  EXPECT_GE(res.stats.singular_points, 2u);
}

TEST(Isolines, SeveralIsovaluesShareOneSampling) {
  TriangleMesh sphere = make_icosphere(3);
  IsolineOptions opts;
  IsolineResult one = run(sphere, "z", {0.2}, opts);
  IsolineResult three = run(sphere, "z", {-0.5, 0.2, 0.5}, opts);
  EXPECT_EQ(three.polylines.size(), 3u);
  // The middle isovalue's polyline equals the single run's.
  const Polyline* mid = nullptr;
  for (const auto& pl : three.polylines)
    if (pl.iso == 1) mid = &pl;
  ASSERT_NE(mid, nullptr);
  ASSERT_EQ(mid->points.size(), one.polylines[0].points.size());
  for (size_t i = 0; i < mid->points.size(); ++i) EXPECT_TRUE(mid->points[i] == one.polylines[0].points[i]);
}

TEST(Isolines, TriangulationTimeIsReportedForPowerOnly) {
  TriangleMesh sphere = make_icosphere(3);
  IsolineOptions opts;
  opts.threads = 1;
  IsolineResult power = run(sphere, "z", {0.2}, opts);
  ASSERT_GT(power.stats.crossed_faces, 0u);
  EXPECT_GT(power.stats.seconds.triangulation_cpu, 0);
  // One thread: CGAL's time lies inside the power-diagram phase.
  EXPECT_LE(power.stats.seconds.triangulation_cpu, power.stats.seconds.power_diagram);
  opts.method = IsolineMethod::plm;
  IsolineResult plm = run(sphere, "z", {0.2}, opts);
  EXPECT_EQ(plm.stats.seconds.triangulation_cpu, 0);
}

TEST(Isolines, RefinedPointsLieOnTheIsoline) {
  TriangleMesh sphere = make_icosphere(3);
  for (const char* fn : {"torus", "bean", "klein", "conic", "quatrefoil"}) {
    const BuiltinFunction* b = find_builtin(fn);
    ASSERT_NE(b, nullptr);
    IsolineResult r = run(sphere, fn, {0.5});
    EXPECT_LT(max_abs_error(r, b->expression), 1e-6) << fn;
  }
}

TEST(Isolines, BadInputThrowsInvalidInput) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 2, 2);
  ExpressionField f("x");
  EXPECT_THROW(extract_isolines(grid, f, std::vector<double>{}), InvalidInput);
  EXPECT_THROW(extract_isolines(grid, f, std::vector<double>{NAN}), InvalidInput);
  TriangleMesh bad = grid;
  bad.triangles[4] = 999;
  EXPECT_THROW(extract_isolines(bad, f, std::vector<double>{0.0}), InvalidInput);
  IsolineOptions opts;
  opts.samples = -1;
  EXPECT_THROW(extract_isolines(grid, f, std::vector<double>{0.0}, opts), InvalidInput);
}

TEST(Isolines, NanFieldSkipsOnlyAffectedFaces) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 8, 8);
  // log(x + 0.75) is NaN for x < -0.75; the isoline x = 0.25 is unaffected.
  IsolineResult r = run(grid, "log(x + 0.75) + 0*y", {std::log(1.0)});
  EXPECT_GT(r.stats.nan_points, 0u);
  EXPECT_FALSE(r.stats.nan_faces.empty());
  ASSERT_EQ(r.polylines.size(), 1u);
  for (Vec3 p : r.polylines[0].points) EXPECT_NEAR(p.x, 0.25, 1e-9);
}

TEST(Isolines, CancelFlagStopsExtraction) {
  TriangleMesh sphere = make_icosphere(3);
  std::atomic<bool> cancel{true};
  IsolineOptions opts;
  opts.cancel = &cancel;
  ExpressionField f("z");
  EXPECT_THROW(extract_isolines(sphere, f, std::vector<double>{0.0}, opts), Cancelled);
}

}  // namespace
}  // namespace isoslice

namespace isoslice {
namespace {

TEST(Isolines, LoopInsideOneTriangleIsFound) {
  // A circle of radius 0.2 strictly inside one big triangle: no edge sample
  // sees it; the interval search does.
  TriangleMesh tri;
  tri.positions = {-1, -1, 0, 2, -1, 0, -1, 2, 0};
  tri.triangles = {0, 1, 2};
  IsolineOptions opts;
  opts.tolerance = 1e-4;
  IsolineResult r = run(tri, "x^2 + y^2", {0.04}, opts);
  ASSERT_EQ(r.polylines.size(), 1u);
  EXPECT_TRUE(r.polylines[0].closed);
  EXPECT_GE(r.stats.hidden_components, 1u);
  EXPECT_GE(r.polylines[0].points.size(), 8u);
  for (Vec3 p : r.polylines[0].points) EXPECT_NEAR(std::hypot(p.x, p.y), 0.2, 1e-6);
  EXPECT_LE(r.stats.distance_bound, 1e-4 * 1.01);
  // Without the search the loop is invisible.
  opts.find_hidden_components = false;
  EXPECT_TRUE(run(tri, "x^2 + y^2", {0.04}, opts).polylines.empty());
}

TEST(Isolines, CurveLeavingAndReenteringOneEdgeBetweenSamplesIsFound) {
  // The parabola y = 20 (x - 0.013)^2 - 0.001 dips below the edge y = 0 of
  // the triangle between two Steiner samples (spacing 1/11).
  TriangleMesh tri;
  tri.positions = {-0.5, 0, 0, 0.5, 0, 0, 0, 0.5, 0, 0, -0.5, 0};
  tri.triangles = {0, 1, 2, 1, 0, 3};
  IsolineResult r = run(tri, "y - 20*(x - 0.013)^2", {-0.001});
  ASSERT_EQ(r.polylines.size(), 1u);
  // Two crossings on the shared edge, one piece in the lower triangle.
  size_t on_edge = 0;
  for (const Crossing& c : r.crossings) on_edge += std::abs(c.position.y) < 1e-12;
  EXPECT_EQ(on_edge, 2u);
}

}  // namespace
}  // namespace isoslice

namespace isoslice {
namespace {

TEST(Isolines, HeartAndStarSingularPointsLandOnTheAnalyticPointsForManyGrids) {
  // The known answers over grids of several sizes and offsets, so that the
  // singular points fall at different places in their faces. On the 30 x 30
  // unshifted grid a star cusp's tip crosses a face diagonal through a
  // channel thinner than the samples' spacing; it must still come out as one
  // closed curve, not a cut-off loop.
  auto heart = make_expression_field("heart");
  auto star = make_expression_field("star");
  const double c = 0.8, r = std::pow(c, 1.5);
  auto nearest = [](const Polyline& pl, Vec3 q) {
    double best = INFINITY;
    for (Vec3 p : pl.points) best = std::min(best, norm(p - q));
    return best;
  };
  for (int n : {16, 20, 24, 30, 40}) {
    for (double off : {0.0, 0.013, 0.031}) {
      TriangleMesh grid = make_grid(-1.51 + off, -1.49 - off / 2, 1.53, 1.47, n, n);
      IsolineResult h = extract_isolines(grid, *heart, std::vector<double>{0.0});
      ASSERT_EQ(h.polylines.size(), 1u) << n << " " << off;
      EXPECT_LT(nearest(h.polylines[0], {0, 1, 0}), 1e-6) << n << " " << off;
      EXPECT_LT(nearest(h.polylines[0], {0, -1, 0}), 1e-6) << n << " " << off;
      IsolineResult s = extract_isolines(grid, *star, std::vector<double>{c});
      ASSERT_EQ(s.polylines.size(), 1u) << "star " << n << " " << off;
      EXPECT_TRUE(s.polylines[0].closed) << "star " << n << " " << off;
      for (Vec3 q : std::vector<Vec3>{{r, 0, 0}, {-r, 0, 0}, {0, r, 0}, {0, -r, 0}})
        EXPECT_LT(nearest(s.polylines[0], q), 1e-6) << "star " << n << " " << off << " cusp " << q.x << "," << q.y;
      EXPECT_GE(s.stats.singular_points, 4u) << "star " << n << " " << off;
    }
  }
}

}  // namespace
}  // namespace isoslice

namespace isoslice {
namespace {

// Without the edge list the extraction keeps only the active edges and the
// gradients of the vertices it may read again (compact_edges,
// compact_vertex_gradients): the result must not change.
void expect_same_without_edge_list(const TriangleMesh& mesh, const std::string& expr, std::vector<double> isos,
                                   IsolineOptions opts, const std::string& label) {
  SCOPED_TRACE(label);
  opts.edge_list = true;
  const IsolineResult full = run(mesh, expr, isos, opts);
  opts.edge_list = false;
  opts.compact_from_faces = 0;  // however small the mesh
  const IsolineResult compact = run(mesh, expr, isos, opts);
  EXPECT_EQ(full.edges.size(), full.stats.edges);
  EXPECT_TRUE(compact.edges.empty());
  ASSERT_EQ(full.crossings.size(), compact.crossings.size());
  for (size_t i = 0; i < full.crossings.size(); ++i) {
    EXPECT_TRUE(full.crossings[i].position == compact.crossings[i].position) << "crossing " << i;
    EXPECT_EQ(full.crossings[i].edge, compact.crossings[i].edge);
    EXPECT_EQ(full.crossings[i].vertex, compact.crossings[i].vertex);
    EXPECT_EQ(full.crossings[i].t, compact.crossings[i].t);
  }
  ASSERT_EQ(full.pieces.size(), compact.pieces.size());
  for (size_t i = 0; i < full.pieces.size(); ++i) {
    EXPECT_EQ(full.pieces[i].face, compact.pieces[i].face);
    EXPECT_EQ(full.pieces[i].begin, compact.pieces[i].begin);
    EXPECT_EQ(full.pieces[i].end, compact.pieces[i].end);
    EXPECT_EQ(full.pieces[i].edge, compact.pieces[i].edge);
    EXPECT_TRUE(full.pieces[i].interior == compact.pieces[i].interior) << "piece " << i;
  }
  ASSERT_EQ(full.polylines.size(), compact.polylines.size());
  for (size_t i = 0; i < full.polylines.size(); ++i) {
    EXPECT_EQ(full.polylines[i].closed, compact.polylines[i].closed);
    EXPECT_TRUE(full.polylines[i].points == compact.polylines[i].points) << "polyline " << i;
    EXPECT_EQ(full.polylines[i].faces, compact.polylines[i].faces);
  }
  EXPECT_EQ(full.stats.crossed_faces, compact.stats.crossed_faces);
  EXPECT_EQ(full.stats.hidden_components, compact.stats.hidden_components);
  EXPECT_EQ(full.stats.faces_at_isovalue, compact.stats.faces_at_isovalue);
  EXPECT_EQ(full.stats.nan_faces, compact.stats.nan_faces);
  EXPECT_EQ(full.stats.field_evaluations, compact.stats.field_evaluations);
  EXPECT_EQ(full.stats.e_max, compact.stats.e_max);
  // Without the pieces, too: the same polylines and counts.
  opts.keep_pieces = false;
  const IsolineResult bare = run(mesh, expr, isos, opts);
  EXPECT_TRUE(bare.pieces.empty());
  ASSERT_EQ(full.polylines.size(), bare.polylines.size());
  for (size_t i = 0; i < full.polylines.size(); ++i)
    EXPECT_TRUE(full.polylines[i].points == bare.polylines[i].points) << "polyline " << i;
  EXPECT_EQ(full.stats.crossings, bare.stats.crossings);
  EXPECT_EQ(full.stats.e_max, bare.stats.e_max);
}

TEST(Isolines, WithoutTheEdgeListTheResultIsTheSame) {
  const TriangleMesh sphere = make_icosphere(4);
  expect_same_without_edge_list(sphere, "klein", {0.0, 0.3}, {}, "klein on a sphere");
  IsolineOptions full_search;
  full_search.hidden_search_reach = 0;  // every face may be probed: all gradients kept
  expect_same_without_edge_list(sphere, "klein", {0.0, 0.3}, full_search, "full hidden search");
  IsolineOptions no_search;
  no_search.find_hidden_components = false;
  expect_same_without_edge_list(sphere, "klein", {0.0, 0.3}, no_search, "no hidden search");
  IsolineOptions shard;
  shard.face_begin = sphere.num_faces() / 3;
  shard.face_end = 2 * sphere.num_faces() / 3;
  expect_same_without_edge_list(sphere, "x + 0.5*y*z", {0.0, 0.2}, shard, "a shard");
  IsolineOptions no_samples;
  no_samples.samples = 0;
  expect_same_without_edge_list(sphere, "x + 0.5*y*z", {0.0, 0.2}, no_samples, "vertices only");

  expect_same_without_edge_list(make_grid(-1, -1, 1, 1, 4, 4), "x", {0.0}, {}, "vertices at c");
  expect_same_without_edge_list(make_grid(-1, -1, 1, 1, 4, 4), "x*y", {0.0}, {}, "edges at c");
  expect_same_without_edge_list(make_grid(-1, -1, 1, 1, 3, 3), "z", {0.0}, {}, "faces at c");
  expect_same_without_edge_list(make_grid(-1, -1, 1, 1, 8, 8), "log(x + 0.75) + 0*y", {0.0}, {}, "NaN");

  TriangleMesh tri;
  tri.positions = {-1, -1, 0, 2, -1, 0, -1, 2, 0};
  tri.triangles = {0, 1, 2};
  expect_same_without_edge_list(tri, "x^2 + y^2", {0.04}, {}, "a loop inside one face");
  TriangleMesh two;
  two.positions = {-0.5, 0, 0, 0.5, 0, 0, 0, 0.5, 0, 0, -0.5, 0};
  two.triangles = {0, 1, 2, 1, 0, 3};
  expect_same_without_edge_list(two, "y - 20*(x - 0.013)^2", {-0.001}, {}, "a dip between samples");
  IsolineOptions plm;
  plm.method = IsolineMethod::plm;
  plm.plm_subdivisions = 3;
  expect_same_without_edge_list(sphere, "klein", {0.0}, plm, "PLM");
}

// A face whose power diagram has an interior site on its hull (few boundary
// sites, sin(1/x) oscillating inside): its open chains have no boundary
// index (kInteriorSite), which was used as an index (a write at 0xFFFFFFFF,
// SIGSEGV). Such a diagram is now set aside for the plain pairing.
TEST(Isolines, InteriorSiteOnTheHullDoesNotIndexBySentinel) {
  TriangleMesh tri;
  tri.positions = {1.2486024450854956, -1.3077530733495681, 123456.789,
                   0.24146628134304216, -0.96082265483414631, 1.222987789613335,
                   -1.1363687910045845, 0.24902588852224072, 0.5};
  tri.triangles = {0, 1, 2};
  for (double reach : {4.0, 0.0}) {  // hidden search auto, full
    IsolineOptions opts;
    opts.hidden_search_reach = reach;
    opts.threads = 1;
    IsolineResult one = run(tri, "sin(1/x)", {0, -1}, opts);
    opts.threads = 2;
    IsolineResult two = run(tri, "sin(1/x)", {0, -1}, opts);
    ASSERT_FALSE(one.polylines.empty());
    ASSERT_EQ(one.polylines.size(), two.polylines.size());
    for (size_t k = 0; k < one.polylines.size(); ++k) {
      EXPECT_EQ(one.polylines[k].points.size(), two.polylines[k].points.size());
      for (const Polyline& pl : {one.polylines[k]})
        for (uint32_t f : pl.faces) EXPECT_EQ(f, 0u);
    }
  }
}

TEST(Isolines, BothFacesOfAnEdgeOrderACrossingAtASampleAlike) {
  // core_fuzz: a dip sample 2.6e-11 from a corner of edge 0-5 and the
  // crossing next to it compared equal as 1 - t in the face that runs
  // against the edge, which put the crossing on the wrong side of the
  // sample there: that face paired neither dip crossing, and the loop around
  // them stayed open on this closed octahedron.
  TriangleMesh m;
  m.positions = {1, 0.0035400390625, 0, -1, 0, 0, 0, 0, 0, 0, -1, 0, 0, 0, 100000000, 0.0009765625, 0, -1};
  m.triangles = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  VertexValuesField field(m, {1, -1, 0.5, 6.875e17, 0, 0}, {}, {});
  IsolineOptions opts;
  opts.samples = 6;
  IsolineResult r = extract_isolines(m, field, std::vector<double>{-0.5}, opts);
  ASSERT_EQ(r.stats.degenerate_faces, 0u);
  ASSERT_FALSE(r.polylines.empty());
  for (const Polyline& p : r.polylines) EXPECT_TRUE(p.closed) << p.points.size() << " points";
}

TEST(Isolines, PlmFaceWithEveryBoundarySampleAtTheIsovalueMakesNoPiece) {
  // core_fuzz: with every boundary sample at c, build_boundary has no sites
  // and no item gaps, and plm_face indexed the empty gap table (found by the
  // fuzz build's bounds checks; the sanitizer step runs this test with them).
  TriangleMesh m;
  m.positions = {-1, -1, -1, 1, -1, -1, 1, 1, 0.00390625};
  m.triangles = {2, 0, 2, 1, 0, 0, 2, 1, 2, 0, 1, 0, 1, 0, 2};
  const double c = 3.2626953125000003e+30;
  VertexValuesOptions linear;
  linear.interpolation = VertexValuesOptions::Interpolation::linear;
  VertexValuesField field(m, {c, c, c}, {}, linear);
  IsolineOptions opts;
  opts.method = IsolineMethod::plm;
  opts.plm_subdivisions = 12;
  opts.hidden_search_reach = 0;
  opts.tolerance = 0.1 * norm(bounding_box(m).hi - bounding_box(m).lo);
  opts.keep_pieces = opts.edge_list = true;
  IsolineResult r = extract_isolines(m, field, std::vector<double>{c}, opts);
  EXPECT_TRUE(r.polylines.empty());
  EXPECT_TRUE(r.pieces.empty());
}

TEST(Isolines, PointCapStopsTheToleranceModeBeforeItMakesThePoints) {
  TriangleMesh tri;
  tri.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  tri.triangles = {0, 1, 2};
  IsolineOptions opts;
  opts.tolerance = 1e-10;  // about 33000 points in the one face
  opts.max_points = 1000;
  try {
    run(tri, "x^2+y", {0.3}, opts);
    FAIL() << "no LimitExceeded";
  } catch (const LimitExceeded& e) {
    EXPECT_EQ(e.cap(), "max_points");
    EXPECT_NE(std::string(e.what()).find("tolerance mode"), std::string::npos) << e.what();
  }
  // Without the cap the same job makes them all, each on the curve.
  opts.max_points = 0;
  IsolineResult r = run(tri, "x^2+y", {0.3}, opts);
  ASSERT_EQ(r.polylines.size(), 1u);
  EXPECT_GT(r.polylines[0].points.size(), 10000u);
  EXPECT_LT(max_abs_error(r, "x^2+y"), 1e-9);
}

}  // namespace
}  // namespace isoslice
