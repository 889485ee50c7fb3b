// Geodesic distance field: known answers on flat and spherical meshes,
// gradients, several sources, thread safety, bad input, and an end-to-end
// isoline.
#include "core/fields/geodesic.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <random>
#include <thread>

#include "core/edge_table.h"
#include "core/errors.h"
#include "core/isolines.h"
#include "core/mesh_io.h"
#include "core/shapes.h"

namespace isoslice {
namespace {

using Method = GeodesicOptions::Method;

// The heat method's stated accuracy against the exact polyhedral distance:
// kHeatRelative of the distance plus kHeatEdges edge lengths (its smoothing
// is largest near sources and on ridges). Measured on the test meshes below:
// up to 5.3% on the flat grid, 4% on the sphere.
constexpr double kHeatRelative = 0.06;
constexpr double kHeatEdges = 1.5;

GeodesicOptions with(Method m) {
  GeodesicOptions o;
  o.method = m;
  return o;
}

uint32_t nearest_vertex(const TriangleMesh& mesh, Vec3 p) {
  uint32_t best = 0;
  for (uint32_t v = 0; v < mesh.num_vertices(); ++v)
    if (norm(mesh.vertex(v) - p) < norm(mesh.vertex(best) - p)) best = v;
  return best;
}

// Query points with their face: every vertex (with one incident face), every
// edge midpoint and random interior points of every face.
struct Queries {
  std::vector<Vec3> points;
  std::vector<uint32_t> faces;
  std::vector<int> kind;  // 0 vertex, 1 edge, 2 interior
};

Queries make_queries(const TriangleMesh& mesh, int interior_per_face, uint32_t seed = 1) {
  Queries q;
  EdgeTable et = build_edge_table(mesh);
  for (uint32_t v = 0; v < mesh.num_vertices(); ++v)
    if (et.vertex_face[v] != kNoFace) {
      q.points.push_back(mesh.vertex(v));
      q.faces.push_back(et.vertex_face[v]);
      q.kind.push_back(0);
    }
  for (uint32_t e = 0; e < et.num_edges(); ++e) {
    q.points.push_back(lerp(mesh.vertex(et.edge(mesh, e).v0), mesh.vertex(et.edge(mesh, e).v1), 0.37));
    q.faces.push_back(et.edge_face(e));
    q.kind.push_back(1);
  }
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.02, 0.98);
  for (uint32_t f = 0; f < mesh.num_faces(); ++f)
    for (int i = 0; i < interior_per_face; ++i) {
      double a = u(rng), b = u(rng);
      if (a + b > 1) a = 1 - a, b = 1 - b;
      const Vec3 p0 = mesh.vertex(mesh.corner(f, 0)), p1 = mesh.vertex(mesh.corner(f, 1)),
                 p2 = mesh.vertex(mesh.corner(f, 2));
      q.points.push_back(p0 + a * (p1 - p0) + b * (p2 - p0));
      q.faces.push_back(f);
      q.kind.push_back(2);
    }
  return q;
}

struct Eval {
  std::vector<double> values;
  std::vector<Vec3> gradients;
};

Eval evaluate(const Field& field, const Queries& q) {
  Eval e;
  e.values.resize(q.points.size());
  e.gradients.resize(q.points.size());
  field.evaluate(q.points, q.faces, e.values, e.gradients);
  return e;
}

TEST(GeodesicField, FlatGridExactEqualsEuclideanWithRadialGradient) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 12, 12);
  const uint32_t center = nearest_vertex(grid, {0, 0, 0});
  GeodesicDistanceField field(grid, {GeodesicSource::at_vertex(center)});
  const Vec3 s = grid.vertex(center);
  Queries q = make_queries(grid, 4);
  Eval e = evaluate(field, q);
  double worst = 0, worst_grad = 0;
  for (size_t i = 0; i < q.points.size(); ++i) {
    const Vec3 r = q.points[i] - s;
    worst = std::max(worst, std::abs(e.values[i] - norm(r)));
    if (norm(r) < 1e-12) continue;
    if (q.kind[i] == 0) continue;  // a vertex: checked below for unit length only
    const Vec3 g = e.gradients[i];
    EXPECT_NEAR(norm(g), 1, 1e-12) << i;
    EXPECT_EQ(g.z, 0) << i;
    worst_grad = std::max(worst_grad, norm(g - (1 / norm(r)) * r));
  }
  EXPECT_LT(worst, 1e-9);
  EXPECT_LT(worst_grad, 1e-9);
  for (size_t i = 0; i < q.points.size(); ++i)
    if (q.kind[i] == 0 && norm(q.points[i] - s) > 0) {
      EXPECT_NEAR(norm(e.gradients[i]), 1, 1e-12);
      EXPECT_GT(dot(e.gradients[i], q.points[i] - s), 0);  // away from the source
    }
  // Only vertex queries (where the distance is not differentiable) use the
  // fallback direction; every edge and interior point is unfolded.
  size_t vertex_queries = 0;
  for (int k : q.kind) vertex_queries += k == 0;
  EXPECT_EQ(field.gradient_fallbacks(), vertex_queries);
  std::printf("flat exact: max |d - euclid| = %.3g, max gradient error = %.3g\n", worst,
              worst_grad);
}

TEST(GeodesicField, SurfacePointSourceOnFlatGrid) {
  TriangleMesh grid = make_grid(0, 0, 1, 1, 7, 5);
  const uint32_t f = 23;
  const Vec3 b{0.2, 0.3, 0.5};
  const Vec3 s = b.x * grid.vertex(grid.corner(f, 0)) + b.y * grid.vertex(grid.corner(f, 1)) +
                 b.z * grid.vertex(grid.corner(f, 2));
  GeodesicDistanceField field(grid, {GeodesicSource::on_face(f, b)});
  Queries q = make_queries(grid, 3);
  Eval e = evaluate(field, q);
  for (size_t i = 0; i < q.points.size(); ++i) {
    const Vec3 r = q.points[i] - s;
    EXPECT_NEAR(e.values[i], norm(r), 1e-9) << i;
    if (q.kind[i] != 0) {
      EXPECT_LT(norm(e.gradients[i] - (1 / norm(r)) * r), 1e-9) << i;
    }
  }
  // At the source itself: 0 with a zero gradient.
  double v;
  Vec3 g;
  field.evaluate({&s, 1}, {&f, 1}, {&v, 1}, {&g, 1});
  EXPECT_NEAR(v, 0, 1e-12);
  EXPECT_LT(norm(g), 1e-12);
}

// The heat method on a uniform right-triangle grid, within its stated
// accuracy (kHeatRelative, kHeatEdges).
TEST(GeodesicField, FlatGridHeatIsCloseToEuclidean) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 40, 40);
  const uint32_t center = nearest_vertex(grid, {0, 0, 0});
  const double h = 2.0 / 40;
  using Interp = GeodesicOptions::Interpolation;
  for (auto [idt, interp] : {std::pair{true, Interp::cubic}, std::pair{false, Interp::cubic},
                             std::pair{true, Interp::linear}}) {
    GeodesicOptions o = with(Method::heat);
    o.heat_intrinsic_delaunay = idt;
    o.heat_interpolation = interp;
    GeodesicDistanceField field(grid, {GeodesicSource::at_vertex(center)}, o);
    Queries q = make_queries(grid, 1);
    Eval e = evaluate(field, q);
    double worst = 0, worst_rel = 0;
    for (size_t i = 0; i < q.points.size(); ++i) {
      const double r = norm(q.points[i]);
      const double err = std::abs(e.values[i] - r);
      worst = std::max(worst, err);
      if (r > 0.25) worst_rel = std::max(worst_rel, err / r);
      EXPECT_LT(err, kHeatRelative * r + kHeatEdges * h) << i;
    }
    std::printf("flat heat (%s, %s): max |d - euclid| = %.3g, max relative (r > 0.25) = %.3g\n",
                idt ? "intrinsic Delaunay" : "direct", interp == Interp::cubic ? "cubic" : "linear",
                worst, worst_rel);
    // The interpolant passes through the vertex distances.
    for (size_t i = 0; i < q.points.size(); ++i)
      if (q.kind[i] == 0) {
        const uint32_t v = nearest_vertex(grid, q.points[i]);
        EXPECT_NEAR(e.values[i], field.vertex_distances()[v], 1e-12);
      }
  }
}

// The mesh is inscribed in the unit sphere; its geodesics are shorter than
// great circles by the chord effect, O(h^2) relative: for icosphere(4) (edge
// ~0.077) the polyhedral distance is between 0.995 and 1.0 times the
// great-circle distance, plus rounding. The exact method must land in that
// band; the heat method within kHeatRelative (away from the source).
TEST(GeodesicField, SphereMatchesGreatCircleDistance) {
  TriangleMesh sphere = make_icosphere(4);
  const uint32_t src = 0;
  const Vec3 s = sphere.vertex(src);
  Queries q = make_queries(sphere, 1);
  for (Method m : {Method::exact, Method::heat}) {
    GeodesicDistanceField field(sphere, {GeodesicSource::at_vertex(src)}, with(m));
    Eval e = evaluate(field, q);
    double lo = 1e9, hi = 0, worst_dir = 0;
    for (size_t i = 0; i < q.points.size(); ++i) {
      const Vec3 p = q.points[i];
      const double gc = std::acos(std::clamp(dot(p, s) / norm(p), -1.0, 1.0));
      if (gc < 0.3 || gc > M_PI - 0.3) continue;  // near source / antipode: ratio noisy
      lo = std::min(lo, e.values[i] / gc);
      hi = std::max(hi, e.values[i] / gc);
      if (m == Method::exact && q.kind[i] != 0) {
        // The gradient is tangent to the great circle through s and p.
        Vec3 n = cross(s, p);
        n = (1 / norm(n)) * n;
        const Vec3 t = cross(n, (1 / norm(p)) * p);
        worst_dir = std::max(worst_dir, norm(e.gradients[i] - t));
        EXPECT_NEAR(norm(e.gradients[i]), 1, 1e-12);
      }
    }
    std::printf("sphere %s: d / great-circle in [%.5f, %.5f], gradient direction error %.3g\n",
                m == Method::exact ? "exact" : "heat", lo, hi, worst_dir);
    if (m == Method::exact) {
      EXPECT_GT(lo, 0.995);
      EXPECT_LT(hi, 1.0 + 1e-9);
      EXPECT_LT(worst_dir, 0.1);  // faceted surface: path direction vs great circle
    } else {
      EXPECT_GT(lo, 1 - kHeatRelative);
      EXPECT_LT(hi, 1 + kHeatRelative);
    }
  }
}

TEST(GeodesicField, SeveralSourcesGiveTheMinimum) {
  TriangleMesh sphere = make_icosphere(3);
  std::vector<GeodesicSource> vertex_sources;
  for (uint32_t v : {0u, 17u, 400u}) vertex_sources.push_back(GeodesicSource::at_vertex(v));
  std::vector<GeodesicSource> all = vertex_sources;
  all.push_back(GeodesicSource::on_face(100, {0.1, 0.6, 0.3}));
  Queries q = make_queries(sphere, 2);
  auto min_of_singles = [&](const std::vector<GeodesicSource>& srcs) {
    std::vector<double> mins(q.points.size(), 1e300);
    for (const GeodesicSource& s : srcs) {
      Eval es = evaluate(GeodesicDistanceField(sphere, {s}), q);
      for (size_t i = 0; i < mins.size(); ++i) mins[i] = std::min(mins[i], es.values[i]);
    }
    return mins;
  };
  // Exact: one tree over all sources gives the minimum of the single-source
  // distances.
  const std::vector<double> mins = min_of_singles(all);
  Eval ej = evaluate(GeodesicDistanceField(sphere, all), q);
  for (size_t i = 0; i < mins.size(); ++i) EXPECT_NEAR(ej.values[i], mins[i], 1e-9) << i;
  // Heat (vertex sources only): one joint solve is not exactly the minimum
  // of separate solves (the heat method smooths the ridges where the
  // sources' regions meet); compare with the exact minimum within the heat
  // method's stated accuracy.
  const std::vector<double> vmins = min_of_singles(vertex_sources);
  Eval eh = evaluate(GeodesicDistanceField(sphere, vertex_sources, with(Method::heat)), q);
  double worst = 0;
  for (size_t i = 0; i < vmins.size(); ++i) {
    worst = std::max(worst, std::abs(eh.values[i] - vmins[i]));
    EXPECT_NEAR(eh.values[i], vmins[i], kHeatRelative * vmins[i] + kHeatEdges * 0.15) << i;
  }
  std::printf("3 sources heat vs exact minimum: max error %.3g\n", worst);
}

TEST(GeodesicField, FailedHeatSolveGivesTheExactDistances) {
  // field_io_fuzz: on an octahedron with sources at the three corners of one
  // face, CGAL's heat solve returns DBL_MAX at every vertex, the sources
  // included (both with and without intrinsic Delaunay).
  TriangleMesh octahedron;
  octahedron.positions = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
  octahedron.triangles = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  std::vector<GeodesicSource> corners;
  for (uint32_t v : {1u, 4u, 3u}) corners.push_back(GeodesicSource::at_vertex(v));
  GeodesicDistanceField exact(octahedron, corners);
  for (bool intrinsic : {true, false}) {
    GeodesicOptions opts = with(Method::heat);
    opts.heat_intrinsic_delaunay = intrinsic;
    GeodesicDistanceField heat(octahedron, corners, opts);
    EXPECT_EQ(heat.build_info().heat_exact_fallbacks, 1u);
    const std::vector<double>& dh = heat.vertex_distances();
    const std::vector<double>& de = exact.vertex_distances();
    ASSERT_EQ(dh.size(), de.size());
    for (size_t v = 0; v < dh.size(); ++v) EXPECT_NEAR(dh[v], de[v], 1e-12) << v;
    for (const GeodesicSource& s : corners) EXPECT_EQ(dh[s.vertex], 0);
  }
  // Two of those sources: the heat solve holds, no fallback.
  GeodesicDistanceField two(octahedron, {GeodesicSource::at_vertex(1), GeodesicSource::at_vertex(4)},
                            with(Method::heat));
  EXPECT_EQ(two.build_info().heat_exact_fallbacks, 0u);
  EXPECT_EQ(two.vertex_distances()[1], 0);
}

TEST(GeodesicField, ConcurrentEvaluationIsIdentical) {
  TriangleMesh sphere = make_icosphere(4);
  for (Method m : {Method::exact, Method::heat}) {
    GeodesicDistanceField field(sphere,
                                {GeodesicSource::at_vertex(5), GeodesicSource::at_vertex(2000)},
                                with(m));
    Queries q = make_queries(sphere, 3);
    Eval ref = evaluate(field, q);
    Eval a, b;
    std::thread ta([&] { for (int r = 0; r < 2; ++r) a = evaluate(field, q); });
    std::thread tb([&] { for (int r = 0; r < 2; ++r) b = evaluate(field, q); });
    ta.join();
    tb.join();
    for (size_t i = 0; i < q.points.size(); ++i) {
      ASSERT_EQ(a.values[i], ref.values[i]) << i;
      ASSERT_EQ(b.values[i], ref.values[i]) << i;
      ASSERT_TRUE(a.gradients[i] == ref.gradients[i]) << i;
      ASSERT_TRUE(b.gradients[i] == ref.gradients[i]) << i;
    }
  }
}

TEST(GeodesicField, NoFaceContextGivesNaNAndUnreachableGivesInfinity) {
  TriangleMesh two = make_grid(0, 0, 1, 1, 2, 2);
  TriangleMesh other = make_grid(3, 0, 4, 1, 2, 2);
  const uint32_t offset = uint32_t(two.num_vertices()), foff = uint32_t(two.num_faces());
  two.positions.insert(two.positions.end(), other.positions.begin(), other.positions.end());
  for (uint32_t v : other.triangles) two.triangles.push_back(v + offset);
  GeodesicDistanceField field(two, {GeodesicSource::at_vertex(0)});
  std::vector<Vec3> pts = {{0.5, 0.5, 0}, {3.5, 0.5, 0}, {0.5, 0.5, 0}};
  std::vector<uint32_t> faces = {1, foff + 1, kNoFace};
  std::vector<double> v(3);
  std::vector<Vec3> g(3);
  field.evaluate(pts, faces, v, g);
  EXPECT_NEAR(v[0], std::sqrt(0.5), 1e-12);
  EXPECT_TRUE(std::isinf(v[1]));
  EXPECT_TRUE(std::isnan(v[2]));
  field.evaluate(pts, {}, v, g);
  EXPECT_TRUE(std::isnan(v[0]));
  EXPECT_TRUE(std::isinf(field.vertex_distances()[offset]));
  EXPECT_THROW(field.evaluate(pts, faces, std::span<double>(v).first(2), g), InvalidInput);
  // The heat method refuses a disconnected mesh.
  EXPECT_THROW(GeodesicDistanceField(two, {GeodesicSource::at_vertex(0)}, with(Method::heat)),
               InvalidInput);
}

TEST(GeodesicField, RangeOnlyForHeatCubic) {
  TriangleMesh sphere = make_icosphere(3);
  const Box3 box{{-1.1, -1.1, -1.1}, {1.1, 1.1, 1.1}};
  EXPECT_FALSE(GeodesicDistanceField(sphere, {GeodesicSource::at_vertex(3)}).range(box));
  GeodesicDistanceField heat(sphere, {GeodesicSource::at_vertex(3)}, with(Method::heat));
  Queries q = make_queries(sphere, 2);
  Eval e = evaluate(heat, q);
  auto r = heat.range(box);
  ASSERT_TRUE(r.has_value());
  for (double v : e.values) EXPECT_TRUE(r->contains(v)) << v;
}

void expect_invalid(const std::function<void()>& fn, const std::string& part) {
  try {
    fn();
    ADD_FAILURE() << "no InvalidInput; expected a message containing '" << part << "'";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

TEST(GeodesicField, BadInputThrowsInvalidInput) {
  TriangleMesh grid = make_grid(0, 0, 1, 1, 4, 4);  // 25 vertices, 32 faces
  using S = GeodesicSource;
  expect_invalid([&] { GeodesicDistanceField(grid, {}); }, "no sources");
  expect_invalid([&] { GeodesicDistanceField(grid, {S::at_vertex(1), S::at_vertex(99999)}); },
                 "geodesic source 1: vertex 99999 of 25");
  expect_invalid([&] { GeodesicDistanceField(grid, {S::on_face(32, {1, 0, 0})}); },
                 "geodesic source 0: face 32 of 32");
  expect_invalid([&] { GeodesicDistanceField(grid, {S::on_face(3, {0.5, 0.6, 0.1})}); },
                 "must be >= 0 and sum to 1");
  expect_invalid([&] { GeodesicDistanceField(grid, {S::on_face(3, {1.2, -0.2, 0})}); },
                 "must be >= 0 and sum to 1");
  expect_invalid([&] { GeodesicDistanceField(grid, {S::on_face(3, {NAN, 0.5, 0.5})}); },
                 "must be >= 0 and sum to 1");
  expect_invalid(
      [&] { GeodesicDistanceField(grid, {S::on_face(3, {0.2, 0.3, 0.5})}, with(Method::heat)); },
      "vertex sources only");
  {
    TriangleMesh m = grid;
    m.positions.insert(m.positions.end(), {5, 5, 5});  // isolated vertex 25
    expect_invalid([&] { GeodesicDistanceField(m, {S::at_vertex(25)}); }, "lies on no face");
    GeodesicDistanceField ok(m, {S::at_vertex(0)});  // an isolated vertex elsewhere is fine
    EXPECT_TRUE(std::isinf(ok.vertex_distances()[25]));
  }
  {
    TriangleMesh m = grid;
    std::swap(m.triangles[0], m.triangles[1]);  // flip face 0
    expect_invalid([&] { GeodesicDistanceField(m, {S::at_vertex(0)}); }, "opposite orientations");
  }
  {
    TriangleMesh m = grid;
    m.triangles[2] = m.triangles[1];
    expect_invalid([&] { GeodesicDistanceField(m, {S::at_vertex(0)}); }, "repeats a vertex");
  }
  {
    TriangleMesh m;
    m.positions = {0, 0, 0, 1, 0, 0, 2, 0, 0, 0, 1, 0};
    m.triangles = {0, 1, 2, 0, 1, 3};
    expect_invalid([&] { GeodesicDistanceField(m, {S::at_vertex(0)}); }, "zero area");
  }
  {
    TriangleMesh m;
    expect_invalid([&] { GeodesicDistanceField(m, {S::at_vertex(0)}); }, "no faces");
    m.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    m.triangles = {0, 1, 7};
    expect_invalid([&] { GeodesicDistanceField(m, {S::at_vertex(0)}); }, "vertex 7");
  }
  const std::string data = ISOSLICE_TEST_DATA;
  expect_invalid(
      [&] { GeodesicDistanceField(read_mesh(data + "/nonmanifold_edge.off"), {S::at_vertex(0)}); },
      "more than two faces");
  expect_invalid(
      [&] { GeodesicDistanceField(read_mesh(data + "/nonmanifold_fan.obj"), {S::at_vertex(0)}); },
      "non-manifold");
}

TEST(GeodesicField, ParsesSourceLists) {
  auto s = parse_geodesic_sources("12,57,300");
  ASSERT_EQ(s.size(), 3u);
  EXPECT_EQ(s[0].kind, GeodesicSource::Kind::vertex);
  EXPECT_EQ(s[1].vertex, 57u);
  EXPECT_EQ(s[2].vertex, 300u);
  s = parse_geodesic_sources(
      "# sources\n"
      "v 4\n"
      "\n"
      "f 10 0.25 0.25 0.5   # a face point\n"
      "  7 8, 9\r\n");
  ASSERT_EQ(s.size(), 5u);
  EXPECT_EQ(s[0].vertex, 4u);
  EXPECT_EQ(s[1].kind, GeodesicSource::Kind::surface_point);
  EXPECT_EQ(s[1].face, 10u);
  EXPECT_EQ(s[1].barycentric.z, 0.5);
  EXPECT_EQ(s[4].vertex, 9u);
  expect_invalid([] { parse_geodesic_sources(""); }, "no source");
  expect_invalid([] { parse_geodesic_sources("# nothing\n\n"); }, "no source");
  expect_invalid([] { parse_geodesic_sources("v 1\nx 1\n"); }, "line 2: expected");
  expect_invalid([] { parse_geodesic_sources("v -1"); }, "not a vertex id");
  expect_invalid([] { parse_geodesic_sources("1,2,a"); }, "'a' is not a vertex id");
  expect_invalid([] { parse_geodesic_sources("4294967295"); }, "not a vertex id");
  expect_invalid([] { parse_geodesic_sources("f 1 0.5 0.5"); }, "expected");
  expect_invalid([] { parse_geodesic_sources("f 1 0.5 nan 0.5"); }, "not a finite number");
  expect_invalid([] { parse_geodesic_sources("v 1.5"); }, "not a vertex id");
}

TEST(GeodesicField, IsolineOnGridIsACircle) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 16, 16);
  const uint32_t center = nearest_vertex(grid, {0, 0, 0});
  ASSERT_EQ(norm(grid.vertex(center)), 0);
  for (int variant = 0; variant < 3; ++variant) {
    const Method m = variant == 0 ? Method::exact : Method::heat;
    GeodesicOptions o = with(m);
    if (variant == 2) o.heat_interpolation = GeodesicOptions::Interpolation::linear;
    GeodesicDistanceField field(grid, {GeodesicSource::at_vertex(center)}, o);
    IsolineOptions opts;
    if (m == Method::exact) opts.tolerance = 1e-7;
    IsolineResult r = extract_isolines(grid, field, std::vector<double>{0.5}, opts);
    ASSERT_EQ(r.polylines.size(), 1u);
    EXPECT_TRUE(r.polylines[0].closed);
    double worst = 0;
    for (Vec3 p : r.polylines[0].points) worst = std::max(worst, std::abs(norm(p) - 0.5));
    std::printf("isoline c = 0.5 (%s): %zu points, max |r - 0.5| = %.3g\n",
                field.description().c_str(), r.polylines[0].points.size(), worst);
    // Heat: within its stated accuracy at r = 0.5 (measured 0.037).
    EXPECT_LT(worst, m == Method::exact ? 1e-6 : kHeatRelative * 0.5 + 0.02);
    if (m == Method::exact) {
      EXPECT_GT(r.polylines[0].points.size(), r.stats.crossings);
    }
  }
}

// Timings on a real mesh (skipped if data/meshes is not fetched).
TEST(GeodesicField, ElephantTimings) {
  const std::string path = std::string(ISOSLICE_TEST_DATA) + "/../../data/meshes/elephant.off";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " missing";
  TriangleMesh mesh = read_mesh(path);
  Queries q = make_queries(mesh, 10);
  for (int nsrc : {1, 3}) {
    std::vector<GeodesicSource> srcs;
    for (int i = 0; i < nsrc; ++i)
      srcs.push_back(GeodesicSource::at_vertex(uint32_t(i * (mesh.num_vertices() / 3))));
    for (Method m : {Method::exact, Method::heat}) {
      GeodesicDistanceField field(mesh, srcs, with(m));
      auto t0 = std::chrono::steady_clock::now();
      Eval e = evaluate(field, q);
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::printf(
          "elephant %zu V %zu F, %d source(s), %s: mesh %.3f s, %s %.3f s, %zu queries %.3f s "
          "(%.0f queries/s), gradient fallbacks %zu\n",
          mesh.num_vertices(), mesh.num_faces(), nsrc, m == Method::exact ? "exact" : "heat",
          field.build_info().mesh_seconds, m == Method::exact ? "sequence tree" : "heat solve",
          field.build_info().solve_seconds, q.points.size(), s, q.points.size() / s,
          field.gradient_fallbacks());
      for (double v : e.values) ASSERT_TRUE(std::isfinite(v));
      // Two threads on halves of the batch (queries are lock-free).
      t0 = std::chrono::steady_clock::now();
      const size_t half = q.points.size() / 2;
      Eval par;
      par.values.resize(q.points.size());
      par.gradients.resize(q.points.size());
      auto run = [&](size_t b, size_t n) {
        field.evaluate(std::span(q.points).subspan(b, n), std::span(q.faces).subspan(b, n),
                       std::span(par.values).subspan(b, n),
                       std::span(par.gradients).subspan(b, n));
      };
      std::thread t1(run, 0, half), t2(run, half, q.points.size() - half);
      t1.join();
      t2.join();
      const double s2 = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      EXPECT_EQ(par.values, e.values);
      // End to end: ten isovalues across the range.
      double dmax = 0;
      for (double d : field.vertex_distances()) dmax = std::max(dmax, d);
      std::vector<double> isos;
      for (int k = 1; k <= 10; ++k) isos.push_back(dmax * k / 11);
      IsolineResult r = extract_isolines(mesh, field, isos);
      std::printf("  2 threads: %.3f s (%.0f queries/s); extract_isolines (10 values): total %.3f s, "
                  "sampling %.3f s, crossings %.3f s, power diagram %.3f s, refinement %.3f s, %zu evaluations, %zu polylines, "
                  "e_max %.2g, %u threads\n",
                  s2, q.points.size() / s2, r.stats.seconds.total, r.stats.seconds.sampling, r.stats.seconds.crossings, r.stats.seconds.power_diagram,
                  r.stats.seconds.refinement, r.stats.field_evaluations, r.stats.polylines,
                  r.stats.e_max, r.stats.threads);
    }
  }
}

}  // namespace
}  // namespace isoslice
