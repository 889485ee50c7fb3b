// Known answers and invariants of the (signed) distance to a reference mesh.
#include "core/fields/mesh_distance.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <random>

#include "core/errors.h"
#include "core/isolines.h"
#include "core/mesh_io.h"
#include "core/shapes.h"
#include "tests/support/test_support.h"

namespace isoslice {
namespace {

std::string data_path(const std::string& name) { return std::string(ISOSLICE_TEST_DATA) + "/" + name; }
std::string mesh_path(const std::string& name) {
  return std::string(ISOSLICE_TEST_DATA) + "/../../data/meshes/" + name;
}
bool exists(const std::string& path) { return std::ifstream(path).good(); }

/// Upper bound of the Hausdorff distance between an inscribed sphere mesh
/// (vertices on the sphere of `radius` around the origin) and the sphere:
/// radius minus the smallest distance of a face plane from the centre.
double chordal_error(const TriangleMesh& m, double radius) {
  double min_plane = radius;
  for (size_t f = 0; f < m.num_faces(); ++f) {
    Vec3 n = face_area_vector(m, f);
    min_plane = std::min(min_plane, std::abs(dot(n, m.vertex(m.corner(f, 0)))) / norm(n));
  }
  return radius - min_plane;
}

struct Sample {
  double value;
  Vec3 gradient;
};
Sample eval(const Field& f, Vec3 p) {
  Sample s;
  f.evaluate({&p, 1}, {}, {&s.value, 1}, {&s.gradient, 1});
  return s;
}

std::vector<Vec3> random_points(size_t n, double half, uint32_t seed) {
  return test::random_points(test::cube(half), n, seed);
}

/// The mesh without the faces for which `drop` is true.
template <class Pred>
TriangleMesh without_faces(const TriangleMesh& m, Pred drop, std::vector<Vec3>* dropped_centroids) {
  TriangleMesh out;
  out.positions = m.positions;
  for (size_t f = 0; f < m.num_faces(); ++f) {
    Vec3 c = (1.0 / 3) * (m.vertex(m.corner(f, 0)) + m.vertex(m.corner(f, 1)) + m.vertex(m.corner(f, 2)));
    if (drop(f, c)) {
      if (dropped_centroids) dropped_centroids->push_back(c);
      continue;
    }
    for (int k = 0; k < 3; ++k) out.triangles.push_back(m.corner(f, k));
  }
  return out;
}

TEST(MeshDistance, IcosphereSdfMatchesSphereDistanceWithinChordalError) {
  const TriangleMesh sphere = make_icosphere(4);
  const double h = chordal_error(sphere, 1.0);
  ASSERT_GT(h, 0);
  ASSERT_LT(h, 0.01);
  MeshDistanceField sdf(sphere);
  EXPECT_TRUE(sdf.closed());
  EXPECT_EQ(sdf.num_faces(), sphere.num_faces());
  size_t inside = 0, outside = 0;
  for (Vec3 p : random_points(4000, 2.0, 1)) {
    const double exact = norm(p) - 1;
    const Sample s = eval(sdf, p);
    EXPECT_NEAR(s.value, exact, h + 1e-12) << p.x << " " << p.y << " " << p.z;
    if (std::abs(exact) > 2 * h) {
      EXPECT_EQ(s.value < 0, exact < 0) << p.x << " " << p.y << " " << p.z;
      (exact < 0 ? inside : outside)++;
    }
  }
  EXPECT_GT(inside, 150u);  // the ball is 6.5% of the cube
  EXPECT_GT(outside, 300u);
}

TEST(MeshDistance, GradientIsUnitAndPointsOutward) {
  MeshDistanceField sdf(make_icosphere(4));
  for (Vec3 p : random_points(2000, 2.0, 2)) {
    const double r = norm(p);
    if (std::abs(r - 1) < 0.05 || r < 0.05) continue;
    const Sample s = eval(sdf, p);
    EXPECT_NEAR(norm(s.gradient), 1.0, 1e-12);
    // The gradient of |p| - 1 is p / |p|, outside and inside alike.
    EXPECT_GT(dot(s.gradient, (1 / r) * p), 0.99) << r;
  }
}

TEST(MeshDistance, SignStaysCorrectAwayFromHolesInOpenMesh) {
  const TriangleMesh sphere = make_icosphere(4);
  const double h = chordal_error(sphere, 1.0);
  // A small hole (the faces around one vertex) and a large one (the cap z > 0.8).
  std::vector<Vec3> small_hole, cap;
  TriangleMesh small = without_faces(
      sphere, [&](size_t f, Vec3) { return sphere.corner(f, 0) == 0 || sphere.corner(f, 1) == 0 || sphere.corner(f, 2) == 0; },
      &small_hole);
  TriangleMesh capped = without_faces(sphere, [](size_t, Vec3 c) { return c.z > 0.8; }, &cap);
  ASSERT_EQ(small_hole.size(), 5u);
  ASSERT_GT(cap.size(), 50u);
  for (auto* test : {&small, &capped}) {
    const std::vector<Vec3>& removed = test == &small ? small_hole : cap;
    MeshDistanceField sdf(*test);
    EXPECT_FALSE(sdf.closed());
    size_t checked = 0;
    for (Vec3 p : random_points(3000, 1.6, 3)) {
      const double exact = norm(p) - 1;
      if (std::abs(exact) < 2 * h) continue;
      double hole_distance = 1e9;
      for (Vec3 c : removed) hole_distance = std::min(hole_distance, norm(p - c));
      if (hole_distance < 0.3) continue;
      ++checked;
      EXPECT_EQ(eval(sdf, p).value < 0, exact < 0)
          << (test == &small ? "small hole " : "cap ") << p.x << " " << p.y << " " << p.z
          << " w=" << sdf.winding_number(p);
    }
    EXPECT_GT(checked, 1000u);
  }
}

TEST(MeshDistance, FastWindingNumberMatchesExactSum) {
  // Open mesh, so that the winding number takes fractional values too.
  const TriangleMesh sphere = make_icosphere(4);
  TriangleMesh open = without_faces(sphere, [](size_t, Vec3 c) { return c.z > 0.6; }, nullptr);
  for (int order = 0; order <= 2; ++order) {
    MeshDistanceOptions opts;
    opts.winding_order = order;
    MeshDistanceField sdf(open, opts);
    double worst = 0;
    for (Vec3 p : random_points(500, 1.5, 4))
      worst = std::max(worst, std::abs(sdf.winding_number(p) - sdf.winding_number_exact(p)));
    std::printf("winding number, beta 2, order %d: max |fast - exact| = %.2e\n", order, worst);
    EXPECT_LT(worst, order == 2 ? 1e-2 : 0.1);
  }
  // The error falls with beta: (1/beta)^(order + 2) or so.
  MeshDistanceOptions precise;
  precise.winding_beta = 4;
  MeshDistanceField fine(open, precise);
  double worst = 0;
  for (Vec3 p : random_points(500, 1.5, 4))
    worst = std::max(worst, std::abs(fine.winding_number(p) - fine.winding_number_exact(p)));
  std::printf("winding number, beta 4, order 2: max |fast - exact| = %.2e\n", worst);
  EXPECT_LT(worst, 1e-3);
  // Exact mode agrees with the brute-force sum to rounding.
  MeshDistanceOptions exact_opts;
  exact_opts.winding_beta = std::numeric_limits<double>::infinity();
  MeshDistanceField exact(open, exact_opts);
  for (Vec3 p : random_points(50, 1.5, 5))
    EXPECT_EQ(exact.winding_number(p), exact.winding_number_exact(p));
  // Closed outward mesh: 1 inside, 0 outside.
  MeshDistanceField closed(sphere);
  EXPECT_NEAR(closed.winding_number({0.1, 0.2, -0.3}), 1.0, 1e-2);
  EXPECT_NEAR(closed.winding_number_exact({0.1, 0.2, -0.3}), 1.0, 1e-12);
  EXPECT_NEAR(closed.winding_number({1.5, 0.2, -0.3}), 0.0, 1e-3);
}

TEST(MeshDistance, UnsignedOptionIsAbsoluteValueOfSigned) {
  const TriangleMesh sphere = make_icosphere(3);
  MeshDistanceField sdf(sphere);
  MeshDistanceOptions opts;
  opts.signed_distance = false;
  MeshDistanceField udf(sphere, opts);
  for (Vec3 p : random_points(300, 1.5, 6)) {
    const Sample s = eval(sdf, p), u = eval(udf, p);
    EXPECT_EQ(u.value, std::abs(s.value));
    EXPECT_GE(u.value, 0);
    EXPECT_TRUE(u.gradient == (s.value < 0 ? -s.gradient : s.gradient));
  }
  EXPECT_NE(udf.description().find("unsigned distance"), std::string::npos);
}

TEST(MeshDistance, TetrahedronKnownValuesAndSurfaceGradientIsNormal) {
  auto sdf = load_mesh_distance_field(data_path("sdf_tetrahedron.off"));
  EXPECT_TRUE(sdf->closed());
  EXPECT_NE(sdf->description().find("sdf_tetrahedron.off"), std::string::npos);
  // Inside, nearest to the face x = 0.
  Sample s = eval(*sdf, {0.1, 0.2, 0.3});
  EXPECT_NEAR(s.value, -0.1, 1e-15);
  // -(p - q)/|p - q| = -(+x): towards the face, the outward normal -x.
  EXPECT_NEAR(s.gradient.x, -1, 1e-15);
  // Outside below the base: distance to z = 0.
  s = eval(*sdf, {0.2, 0.2, -0.5});
  EXPECT_NEAR(s.value, 0.5, 1e-15);
  EXPECT_NEAR(s.gradient.z, -1, 1e-15);
  // Outside beyond the slanted face: distance to the plane x + y + z = 1.
  s = eval(*sdf, {0.5, 0.5, 0.5});
  EXPECT_NEAR(s.value, 0.5 / std::sqrt(3.0), 1e-15);
  // On the surface: 0 and the face's unit normal.
  s = eval(*sdf, {0.25, 0.25, 0.0});
  EXPECT_EQ(s.value, 0);
  EXPECT_NEAR(s.gradient.z, -1, 1e-15);
  s = eval(*sdf, {0.2, 0.0, 0.3});
  EXPECT_EQ(s.value, 0);
  EXPECT_NEAR(s.gradient.y, -1, 1e-15);
  MeshClosestPoint c = sdf->closest_point({0.2, -1, 0.3});
  EXPECT_EQ(c.face, 1u);
  EXPECT_NEAR(c.distance, 1, 1e-15);
}

TEST(MeshDistance, DegenerateReferenceTrianglesAreIgnored) {
  TriangleMesh tet = read_mesh(data_path("sdf_tetrahedron.off"));
  TriangleMesh with = tet;
  // A zero-area face (repeated corner) and a collinear one far away.
  with.positions.insert(with.positions.end(), {5, 5, 5, 6, 6, 6, 7, 7, 7});
  with.triangles.insert(with.triangles.end(), {0, 0, 1, 4, 5, 6});
  MeshDistanceField a(tet), b(with);
  EXPECT_EQ(b.degenerate_faces(), 2u);
  EXPECT_EQ(b.num_faces(), 4u);
  EXPECT_TRUE(b.closed());
  for (Vec3 p : random_points(200, 3, 7)) {
    const Sample sa = eval(a, p), sb = eval(b, p);
    EXPECT_EQ(sa.value, sb.value);
    EXPECT_EQ(sa.gradient, sb.gradient);
  }
}

TEST(MeshDistance, RangeContainsEveryValueInTheBox) {
  const TriangleMesh sphere = make_icosphere(3);
  TriangleMesh open = without_faces(sphere, [](size_t, Vec3 c) { return c.z > 0.7; }, nullptr);
  MeshDistanceOptions uopts;
  uopts.signed_distance = false;
  MeshDistanceField closed(sphere), holed(open), unsigned_field(sphere, uopts);
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-1.5, 1.5), s(0.01, 0.6);
  for (int b = 0; b < 100; ++b) {
    Vec3 lo{u(rng), u(rng), u(rng)};
    Box3 box{lo, lo + Vec3{s(rng), s(rng), s(rng)}};
    for (const MeshDistanceField* f : {&closed, &holed, &unsigned_field}) {
      std::optional<Interval> r = f->range(box);
      ASSERT_TRUE(r.has_value());
      std::uniform_real_distribution<double> ux(box.lo.x, box.hi.x), uy(box.lo.y, box.hi.y),
          uz(box.lo.z, box.hi.z);
      for (int i = 0; i < 30; ++i) {
        const double v = eval(*f, {ux(rng), uy(rng), uz(rng)}).value;
        EXPECT_TRUE(r->contains(v)) << f->description() << " " << v << " not in [" << r->lo << ", " << r->hi << "]";
      }
      if (f == &unsigned_field) {
        EXPECT_GE(r->lo, 0);
      }
    }
  }
}

TEST(MeshDistance, IsolinesOfSdfToTranslatedSphereFormCircleAtAnalyticLocation) {
  // Target: unit sphere at the origin; reference: unit sphere centred at
  // (t, 0, 0). {sdf = 0} on the target is the circle x = t/2, radius
  // sqrt(1 - t^2/4), up to both meshes' chordal errors.
  const double t = 0.6;
  const TriangleMesh target = make_icosphere(3);
  TriangleMesh reference = make_icosphere(4);
  for (size_t v = 0; v < reference.num_vertices(); ++v) reference.positions[3 * v] += t;
  const double h = chordal_error(target, 1) + chordal_error(make_icosphere(4), 1);
  MeshDistanceField sdf(reference);
  const double iso = 0;
  IsolineResult r = extract_isolines(target, sdf, {&iso, 1});
  ASSERT_EQ(r.polylines.size(), 1u);
  EXPECT_TRUE(r.polylines[0].closed);
  EXPECT_EQ(r.stats.nan_points, 0u);
  const double radius = std::sqrt(1 - t * t / 4);
  // |x - t/2| <= (|p|^2 and |p - t e_x|^2 errors) / (2t) ~ h / t.
  const double tol = 1.5 * h / t + 1e-9;
  for (Vec3 p : r.polylines[0].points) {
    EXPECT_NEAR(p.x, t / 2, tol);
    EXPECT_NEAR(std::hypot(p.y, p.z), radius, tol);
  }
  EXPECT_GT(r.polylines[0].points.size(), 30u);
  // |f - c| along the segments: chord sag of a curved isoline, not vertex error.
  EXPECT_LT(r.stats.e_max, 2e-3);
}

TEST(MeshDistance, ConcurrentEvaluationIsBitIdentical) {
  const TriangleMesh sphere = make_icosphere(4);
  TriangleMesh open = without_faces(sphere, [](size_t, Vec3 c) { return c.x > 0.7; }, nullptr);
  MeshDistanceField sdf(open);
  test::expect_concurrent_evaluation_identical(sdf, random_points(20000, 1.5, 9));
}

TEST(MeshDistance, BadInputThrowsWithUsefulMessage) {
  auto message = [](auto&& fn) -> std::string {
    try {
      fn();
    } catch (const InvalidInput& e) {
      return std::string("InvalidInput: ") + e.what();
    } catch (const IoError& e) {
      return std::string("IoError: ") + e.what();
    }
    return "no exception";
  };
  auto has = [](const std::string& s, const std::string& part) {
    return s.find(part) != std::string::npos;
  };
  std::string m = message([] { MeshDistanceField f(TriangleMesh{}); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "no faces")) << m;

  TriangleMesh flat;
  flat.positions = {0, 0, 0, 1, 1, 1, 2, 2, 2};
  flat.triangles = {0, 1, 2, 0, 0, 1};
  MeshDistanceOptions named;
  named.name = "flat.obj";
  m = message([&] { MeshDistanceField f(flat, named); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "flat.obj") && has(m, "all 2 faces") && has(m, "degenerate")) << m;

  TriangleMesh huge;  // a real triangle, but too large for the predicates
  huge.positions = {0, 0, 0, 1e300, 0, 0, 0, 1e300, 0};
  huge.triangles = {0, 1, 2};
  m = message([&] { MeshDistanceField f(huge); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "vertex 1") && has(m, "beyond +-1e30")) << m;

  TriangleMesh bad_index = flat;
  bad_index.triangles = {0, 1, 7};
  m = message([&] { MeshDistanceField f(bad_index); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "reference mesh") && has(m, "vertex 7")) << m;

  MeshDistanceOptions bad_beta;
  bad_beta.winding_beta = 1;
  m = message([&] { MeshDistanceField f(make_icosphere(1), bad_beta); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "winding_beta")) << m;
  MeshDistanceOptions bad_order;
  bad_order.winding_order = 3;
  m = message([&] { MeshDistanceField f(make_icosphere(1), bad_order); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "winding_order")) << m;

  const std::string missing = data_path("sdf_does_not_exist.off");
  m = message([&] { load_mesh_distance_field(missing); });
  EXPECT_TRUE(has(m, "IoError") && has(m, missing) && has(m, "reference mesh")) << m;
  m = message([&] { load_mesh_distance_field(data_path("sdf_no_faces.off")); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "sdf_no_faces.off") && has(m, "no faces")) << m;
  m = message([&] { load_mesh_distance_field(data_path("sdf_bad_index.off")); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "sdf_bad_index.off") && has(m, "vertex 9")) << m;
  m = message([&] { load_mesh_distance_field(data_path("empty.off")); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "empty.off")) << m;
  m = message([&] { load_mesh_distance_field(data_path("sdf_tetrahedron.xyz")); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "sdf_tetrahedron.xyz") && has(m, "unsupported")) << m;

  MeshDistanceField ok(make_icosphere(1));
  Vec3 p{};
  double v[2];
  Vec3 g[1];
  m = message([&] { ok.evaluate({&p, 1}, {}, {v, 2}, {g, 1}); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "span sizes")) << m;
  // A non-finite query gives NaN, not an exception or garbage.
  const Vec3 q{std::nan(""), 0, 0};
  ok.evaluate({&q, 1}, {}, {v, 1}, {g, 1});
  EXPECT_TRUE(std::isnan(v[0]));
}

/// Build time and query rate (value + gradient + sign) on real meshes.
TEST(MeshDistanceTiming, ReportsBuildTimeAndQueryRate) {
  int measured = 0;
  for (const char* name : {"elephant.off", "ChineseDragon-10kv.off", "bunny00.off"}) {
    const std::string path = mesh_path(name);
    if (!exists(path)) continue;
    TriangleMesh mesh = read_mesh(path);
    normalize_to_unit_cube(mesh);
    for (double beta : {2.0, 3.0}) {
      MeshDistanceOptions opts;
      opts.winding_beta = beta;
      auto t0 = std::chrono::steady_clock::now();
      MeshDistanceField sdf(mesh, opts);
      auto t1 = std::chrono::steady_clock::now();
      const std::vector<Vec3> pts = random_points(20000, 1.2, 10);
      std::vector<double> v(pts.size());
      std::vector<Vec3> g(pts.size());
      sdf.evaluate(pts, {}, v, g);
      auto t2 = std::chrono::steady_clock::now();
      // Winding-number accuracy against the exact sum, and its share of the time.
      double worst = 0;
      for (size_t i = 0; i < 200; ++i)
        worst = std::max(worst, std::abs(sdf.winding_number(pts[i]) - sdf.winding_number_exact(pts[i])));
      auto t3 = std::chrono::steady_clock::now();
      for (Vec3 p : pts) (void)sdf.closest_point(p);
      auto t4 = std::chrono::steady_clock::now();
      double wsum = 0;
      for (Vec3 p : pts) wsum += sdf.winding_number(p);
      auto t5 = std::chrono::steady_clock::now();
      // Near the surface, as when contouring on a nearby mesh: vertices moved
      // by up to 2% of the size.
      std::vector<Vec3> near(std::min<size_t>(20000, mesh.num_vertices()));
      std::mt19937 rng(11);
      std::uniform_real_distribution<double> jitter(-0.02, 0.02);
      for (size_t i = 0; i < near.size(); ++i)
        near[i] = mesh.vertex(i * mesh.num_vertices() / near.size()) + Vec3{jitter(rng), jitter(rng), jitter(rng)};
      std::vector<double> nv(near.size());
      std::vector<Vec3> ng(near.size());
      auto t6 = std::chrono::steady_clock::now();
      sdf.evaluate(near, {}, nv, ng);
      auto t7 = std::chrono::steady_clock::now();
      const double build = std::chrono::duration<double>(t1 - t0).count();
      const double query = std::chrono::duration<double>(t2 - t1).count();
      const double closest = std::chrono::duration<double>(t4 - t3).count();
      const double wind = std::chrono::duration<double>(t5 - t4).count();
      const double near_query = std::chrono::duration<double>(t7 - t6).count();
      std::printf(
          "%-24s %6zu faces beta %.0f: build %.3f s; queries/s (value+gradient+sign) %.0f in the "
          "box, %.0f near the surface; closest point alone %.0f/s, winding number alone %.0f/s; "
          "max |w - w_exact| %.1e (200 points); closed %d%s\n",
          name, sdf.num_faces(), beta, build, pts.size() / query, near.size() / near_query,
          pts.size() / closest, pts.size() / wind, worst, sdf.closed(), wsum > -1 ? "" : " ");
      EXPECT_LT(worst, 0.01);
    }
    ++measured;
  }
  if (measured == 0) GTEST_SKIP() << "data/meshes is empty (run sh deploy/fetch-meshes.sh)";
}

}  // namespace
}  // namespace isoslice

namespace isoslice {
namespace {

// Faces with several pieces sample f along the power diagram's chords. The
// chords once came in the order of CGAL's edge iterator, which depends on
// heap addresses, so a second extraction in the same process could differ.
TEST(MeshDistance, RepeatedExtractionInOneProcessIsBitIdentical) {
  const TriangleMesh mesh = make_icosphere(3);
  const TriangleMesh ref = make_torus(0.7, 0.2, 24, 12);
  const std::vector<double> isos = {0.1, 0.35};
  IsolineOptions o;
  o.threads = 1;
  MeshDistanceField sdf(ref);
  const IsolineResult first = extract_isolines(mesh, sdf, isos, o);
  ASSERT_GT(first.polylines.size(), 10u);
  std::vector<std::unique_ptr<int[]>> heap_noise;  // shift later allocations
  for (int round = 0; round < 3; ++round) {
    heap_noise.emplace_back(new int[1000 * (round + 1)]);
    MeshDistanceField fresh(ref);
    for (const Field* f : {static_cast<const Field*>(&sdf), static_cast<const Field*>(&fresh)}) {
      const IsolineResult again = extract_isolines(mesh, *f, isos, o);
      EXPECT_EQ(again.stats.field_evaluations, first.stats.field_evaluations);
      ASSERT_EQ(again.polylines.size(), first.polylines.size());
      for (size_t i = 0; i < first.polylines.size(); ++i) {
        ASSERT_EQ(again.polylines[i].points.size(), first.polylines[i].points.size()) << "polyline " << i;
        EXPECT_TRUE(std::equal(first.polylines[i].points.begin(), first.polylines[i].points.end(),
                               again.polylines[i].points.begin()))
            << "polyline " << i << ", round " << round;
      }
    }
  }
}

}  // namespace
}  // namespace isoslice
