// Per-vertex sample fields: exactness, continuity, gradients, accuracy of
// extracted isolines against the analytic curve, bad input and the reader.
#include "core/fields/vertex_values.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numeric>
#include <random>

#include <unistd.h>

#include "core/edge_table.h"
#include "core/errors.h"
#include "core/isolines.h"
#include "core/shapes.h"
#include "tests/support/test_support.h"

namespace isoslice {
namespace {

using Interp = VertexValuesOptions::Interpolation;
using Fit = VertexValuesOptions::GradientFit;

struct Analytic {
  std::function<double(Vec3)> f;
  std::function<Vec3(Vec3)> grad;
};

std::vector<double> sample_values(const TriangleMesh& m, const Analytic& a) {
  std::vector<double> v(m.num_vertices());
  for (size_t i = 0; i < v.size(); ++i) v[i] = a.f(m.vertex(i));
  return v;
}
std::vector<Vec3> sample_gradients(const TriangleMesh& m, const Analytic& a) {
  std::vector<Vec3> g(m.num_vertices());
  for (size_t i = 0; i < g.size(); ++i) g[i] = a.grad(m.vertex(i));
  return g;
}

VertexValuesOptions with(Interp interp, Fit fit = Fit::surface_polynomial) {
  VertexValuesOptions o;
  o.interpolation = interp;
  o.gradient_fit = fit;
  return o;
}

double eval1(const Field& f, Vec3 p, uint32_t face, Vec3* grad = nullptr) {
  double v;
  Vec3 g;
  f.evaluate({&p, 1}, {&face, 1}, {&v, 1}, {&g, 1});
  if (grad) *grad = g;
  return v;
}

Vec3 point_in_face(const TriangleMesh& m, size_t f, double b1, double b2) {
  const Vec3 p0 = m.vertex(m.corner(f, 0)), p1 = m.vertex(m.corner(f, 1)),
             p2 = m.vertex(m.corner(f, 2));
  return p0 + b1 * (p1 - p0) + b2 * (p2 - p0);
}

Vec3 face_normal(const TriangleMesh& m, size_t f) {
  const Vec3 n = face_area_vector(m, f);
  return (1 / norm(n)) * n;
}

Vec3 tangential(Vec3 g, Vec3 n) { return g - dot(g, n) * n; }

// A planar mesh with jittered interior vertices, tilted out of every
// coordinate plane: irregular rings, nothing axis-aligned.
TriangleMesh tilted_jittered_plane() {
  TriangleMesh m = make_grid(-1, -1, 1, 1, 9, 7);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.08, 0.08);
  const Vec3 u = (1 / std::sqrt(3.0)) * Vec3{1, 1, 1};
  const Vec3 w = (1 / std::sqrt(2.0)) * Vec3{1, -1, 0};
  const Vec3 v = cross(u, w);
  for (size_t i = 0; i < m.num_vertices(); ++i) {
    Vec3 p = m.vertex(i);
    if (std::abs(std::abs(p.x) - 1) > 1e-9 && std::abs(std::abs(p.y) - 1) > 1e-9)
      p = p + Vec3{jitter(rng), jitter(rng), 0};
    const Vec3 q = Vec3{0.3, -0.2, 0.5} + p.x * w + p.y * v;
    m.positions[3 * i] = q.x, m.positions[3 * i + 1] = q.y, m.positions[3 * i + 2] = q.z;
  }
  return m;
}

const Analytic kLinear{[](Vec3 p) { return 0.7 * p.x - 1.3 * p.y + 0.4 * p.z + 0.25; },
                       [](Vec3) { return Vec3{0.7, -1.3, 0.4}; }};

// Max |interpolant - f| and max |tangential gradient error| over points in
// every face (interior and on edges).
std::pair<double, double> max_errors(const TriangleMesh& m, const Field& field, const Analytic& a) {
  const double bary[][2] = {{0, 0},     {1, 0},     {0, 1},     {0.5, 0},  {0.5, 0.5},
                            {0, 0.5},   {1.0 / 3, 1.0 / 3}, {0.1, 0.7}, {0.6, 0.25}, {0.05, 0.05}};
  double ev = 0, eg = 0;
  for (size_t f = 0; f < m.num_faces(); ++f) {
    const Vec3 n = face_normal(m, f);
    for (auto& b : bary) {
      const Vec3 p = point_in_face(m, f, b[0], b[1]);
      Vec3 g;
      const double v = eval1(field, p, static_cast<uint32_t>(f), &g);
      ev = std::max(ev, std::abs(v - a.f(p)));
      eg = std::max(eg, norm(tangential(g, n) - tangential(a.grad(p), n)));
    }
  }
  return {ev, eg};
}

TEST(VertexValues, LinearFieldIsReproducedExactlyByBothInterpolations) {
  const TriangleMesh plane = tilted_jittered_plane();
  const TriangleMesh sphere = make_icosphere(2);
  for (Interp interp : {Interp::linear, Interp::cubic}) {
    // Given gradients, planar and curved.
    for (const TriangleMesh* m : {&plane, &sphere}) {
      VertexValuesField field(*m, sample_values(*m, kLinear), sample_gradients(*m, kLinear),
                              with(interp));
      auto [ev, eg] = max_errors(*m, field, kLinear);
      EXPECT_LT(ev, 1e-12);
      EXPECT_LT(eg, 1e-11);
    }
  }
  // Estimated gradients: the tangent-plane fit is exact on planar pieces,
  // the ambient fit on any mesh.
  {
    VertexValuesField field(plane, sample_values(plane, kLinear), {}, with(Interp::cubic));
    auto [ev, eg] = max_errors(plane, field, kLinear);
    EXPECT_LT(ev, 1e-12);
    EXPECT_LT(eg, 1e-11);
  }
  for (const TriangleMesh* m : {&plane, &sphere}) {
    VertexValuesField field(*m, sample_values(*m, kLinear), {},
                            with(Interp::cubic, Fit::ambient_linear));
    auto [ev, eg] = max_errors(*m, field, kLinear);
    EXPECT_LT(ev, 1e-12);
    EXPECT_LT(eg, 1e-11);
  }
}

TEST(VertexValues, EstimatedGradientsOfALinearFieldOnAPlaneAreExactIncludingBoundary) {
  const TriangleMesh plane = tilted_jittered_plane();
  const std::vector<Vec3> g = estimate_vertex_gradients(plane, sample_values(plane, kLinear));
  const Vec3 n = face_normal(plane, 0);
  const Vec3 want = tangential(kLinear.grad({}), n);
  for (size_t v = 0; v < g.size(); ++v) EXPECT_LT(norm(g[v] - want), 1e-11) << "vertex " << v;
}

TEST(VertexValues, CubicReproducesAQuadraticGivenExactGradients) {
  const Analytic q{[](Vec3 p) { return p.x * p.x + 0.5 * p.y * p.y - 0.3 * p.x * p.y + p.x - 2; },
                   [](Vec3 p) { return Vec3{2 * p.x - 0.3 * p.y + 1, p.y - 0.3 * p.x, 0}; }};
  const TriangleMesh m = make_grid(-1, -1, 1, 1, 5, 4);
  VertexValuesField field(m, sample_values(m, q), sample_gradients(m, q), with(Interp::cubic));
  auto [ev, eg] = max_errors(m, field, q);
  EXPECT_LT(ev, 1e-12);
  EXPECT_LT(eg, 1e-11);
}

TEST(VertexValues, CubicIsContinuousAcrossEveryEdge) {
  const TriangleMesh m = make_icosphere(2);
  const Analytic a{[](Vec3 p) { return std::sin(2 * p.x) * std::cos(p.y) + p.z * p.z; },
                   [](Vec3) { return Vec3{}; }};
  VertexValuesField field(m, sample_values(m, a), {}, with(Interp::cubic));
  const EdgeTable et = build_edge_table(m);
  std::vector<uint32_t> all(et.num_edges());
  std::iota(all.begin(), all.end(), 0u);
  const EdgeFaces ef = edge_faces(et, all);
  size_t checked = 0;
  double worst = 0;
  for (size_t e = 0; e < et.num_edges(); ++e) {
    if (ef.count(e) != 2) continue;
    const uint32_t f0 = ef.faces[ef.offsets[e]];
    const uint32_t f1 = ef.faces[ef.offsets[e] + 1];
    const Vec3 a0 = m.vertex(et.edge(m, e).v0), a1 = m.vertex(et.edge(m, e).v1);
    for (double t : {0.0, 0.13, 0.5, 0.77, 1.0}) {
      const Vec3 p = lerp(a0, a1, t);
      const double v0 = eval1(field, p, f0), v1 = eval1(field, p, f1);
      worst = std::max(worst, std::abs(v0 - v1));
      ++checked;
    }
  }
  EXPECT_EQ(checked, 5 * et.num_edges());
  EXPECT_LT(worst, 1e-14);
}

TEST(VertexValues, GradientMatchesFiniteDifferencesOfTheInterpolant) {
  const TriangleMesh m = make_icosphere(2);
  const Analytic a{[](Vec3 p) { return std::exp(p.x) * std::sin(3 * p.y) + p.z; },
                   [](Vec3) { return Vec3{}; }};
  for (Interp interp : {Interp::linear, Interp::cubic}) {
    VertexValuesField field(m, sample_values(m, a), {}, with(interp));
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(0.05, 0.45);
    double worst = 0;
    for (size_t f = 0; f < m.num_faces(); f += 7) {
      const uint32_t face = static_cast<uint32_t>(f);
      const Vec3 p = point_in_face(m, f, u(rng), u(rng));
      Vec3 g;
      eval1(field, p, face, &g);
      const Vec3 e1 = m.vertex(m.corner(f, 1)) - m.vertex(m.corner(f, 0));
      const Vec3 e2 = m.vertex(m.corner(f, 2)) - m.vertex(m.corner(f, 0));
      for (Vec3 d : {e1, e2}) {
        const double h = 1e-6;
        const double fd = (eval1(field, p + h * d, face) - eval1(field, p - h * d, face)) / (2 * h);
        worst = std::max(worst, std::abs(fd - dot(g, d)));
      }
      // The gradient lies in the face plane.
      EXPECT_LT(std::abs(dot(g, face_normal(m, f))), 1e-9 * (1 + norm(g)));
    }
    EXPECT_LT(worst, 1e-7) << (interp == Interp::cubic ? "cubic" : "linear");
  }
}

TEST(VertexValues, MissingFaceUsesTheNearestFace) {
  const TriangleMesh m = make_icosphere(2);
  const Analytic a{[](Vec3 p) { return p.x * p.y + std::sin(p.z); }, [](Vec3) { return Vec3{}; }};
  VertexValuesField field(m, sample_values(m, a), {}, with(Interp::cubic));
  std::vector<Vec3> pts;
  std::vector<uint32_t> faces;
  for (size_t f = 0; f < m.num_faces(); f += 5) {
    pts.push_back(point_in_face(m, f, 0.3, 0.3));
    faces.push_back(static_cast<uint32_t>(f));
  }
  std::vector<double> with_face(pts.size()), without(pts.size()), no_ctx(pts.size());
  std::vector<Vec3> g1(pts.size()), g2(pts.size()), g3(pts.size());
  field.evaluate(pts, faces, with_face, g1);
  field.evaluate(pts, {}, without, g2);
  std::vector<uint32_t> none(pts.size(), kNoFace);
  field.evaluate(pts, none, no_ctx, g3);
  for (size_t i = 0; i < pts.size(); ++i) {
    EXPECT_NEAR(with_face[i], without[i], 1e-13);
    EXPECT_NEAR(with_face[i], no_ctx[i], 1e-13);
  }
  // A point off the surface is evaluated at its closest surface point.
  const Vec3 c = point_in_face(m, 0, 0.3, 0.3);
  EXPECT_NEAR(eval1(field, c + 0.01 * face_normal(m, 0), kNoFace), eval1(field, c, 0), 1e-12);
}

TEST(VertexValues, ConcurrentEvaluationWithoutFacesIsConsistent) {
  const TriangleMesh m = make_icosphere(3);
  const Analytic a{[](Vec3 p) { return p.x + p.y * p.z; }, [](Vec3) { return Vec3{}; }};
  VertexValuesField field(m, sample_values(m, a), {}, with(Interp::cubic));
  std::vector<Vec3> pts;
  for (size_t f = 0; f < m.num_faces(); ++f) pts.push_back(point_in_face(m, f, 0.2, 0.5));
  test::expect_concurrent_evaluation_identical(field, pts);
}

TEST(VertexValues, RangeBoundsTheInterpolantOnFacesInTheBox) {
  const TriangleMesh m = make_icosphere(3);
  const Analytic a{[](Vec3 p) { return std::sin(4 * p.x) + p.y * p.y; }, [](Vec3) { return Vec3{}; }};
  for (Interp interp : {Interp::linear, Interp::cubic}) {
    VertexValuesField field(m, sample_values(m, a), {}, with(interp));
    const Box3 box{{0.1, -0.3, -1}, {0.5, 0.2, 1}};
    const auto r = field.range(box);
    ASSERT_TRUE(r.has_value());
    size_t inside = 0;
    for (size_t f = 0; f < m.num_faces(); ++f)
      for (double b1 = 0; b1 <= 1; b1 += 0.125)
        for (double b2 = 0; b1 + b2 <= 1; b2 += 0.125) {
          const Vec3 p = point_in_face(m, f, b1, b2);
          if (p.x < box.lo.x || p.x > box.hi.x || p.y < box.lo.y || p.y > box.hi.y) continue;
          ++inside;
          EXPECT_TRUE(r->contains(eval1(field, p, static_cast<uint32_t>(f))));
        }
    EXPECT_GT(inside, 100u);
    EXPECT_FALSE(field.range({{5, 5, 5}, {6, 6, 6}}).has_value());
  }
}

TEST(VertexValues, EstimatedGradientsIgnoreTheFarSideOfAThinTube) {
  // A thin torus tube: each vertex's two-ring wraps around the tube, and the
  // far side projects almost onto the vertex in its tangent plane. Those
  // points must not dominate the fit: on a linear field the tangential
  // gradient stays close to the truth everywhere.
  TriangleMesh mesh = make_torus(0.7, 0.02, 48, 8);
  const Vec3 a{1.0, 0.5, 0.25};
  std::vector<double> values(mesh.num_vertices());
  for (size_t v = 0; v < values.size(); ++v) values[v] = dot(a, mesh.vertex(v));
  const std::vector<Vec3> g = estimate_vertex_gradients(mesh, values);
  double worst = 0;
  for (size_t v = 0; v < values.size(); ++v) {
    // Tube normal at v: from the tube's centre circle to v.
    const Vec3 p = mesh.vertex(v);
    const double rho = std::hypot(p.x, p.y);
    const Vec3 centre{0.7 * p.x / rho, 0.7 * p.y / rho, 0};
    Vec3 n = p - centre;
    n = (1 / norm(n)) * n;
    const Vec3 tangential = a - dot(a, n) * n;
    worst = std::max(worst, norm(g[v] - tangential) / norm(a));
  }
  EXPECT_LT(worst, 0.35);
}

TEST(VertexValues, ZeroAreaFaceIsEvaluatedAlongItsLongestEdge) {
  // Two triangles and a sliver with a corner on the shared edge's midpoint.
  TriangleMesh m;
  m.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0, 0.5, 0.5, 0};
  m.triangles = {0, 1, 2, 1, 3, 2, 1, 4, 2};
  const Analytic a{[](Vec3 p) { return p.x * p.x + 2 * p.y; },
                   [](Vec3 p) { return Vec3{2 * p.x, 2, 0}; }};
  VertexValuesField field(m, sample_values(m, a), sample_gradients(m, a), with(Interp::cubic));
  const Vec3 p = lerp(m.vertex(1), m.vertex(2), 0.3);
  EXPECT_NEAR(eval1(field, p, 2), eval1(field, p, 0), 1e-14);
  EXPECT_NEAR(eval1(field, p, 2), a.f(p), 1e-12);  // quadratic along the edge: exact
}

TEST(VertexValues, IsolatedVertexGetsAZeroGradient) {
  TriangleMesh m = make_grid(0, 0, 1, 1, 2, 2);
  m.positions.insert(m.positions.end(), {5, 5, 5});
  std::vector<double> v = sample_values(m, kLinear);
  const std::vector<Vec3> g = estimate_vertex_gradients(m, v);
  EXPECT_EQ(norm(g.back()), 0.0);
  VertexValuesField field(m, v, {}, with(Interp::cubic));
  EXPECT_NEAR(eval1(field, {0.3, 0.6, 0}, 0), kLinear.f({0.3, 0.6, 0}), 1e-12);
}

TEST(VertexValues, GradientEstimationAndEvaluationTimes) {
  const TriangleMesh m = make_icosphere(6);  // 40962 vertices, 81920 faces
  const Analytic a{[](Vec3 p) { return std::sin(3 * p.x) + p.y * p.z; }, {}};
  const auto values = sample_values(m, a);
  const auto t0 = std::chrono::steady_clock::now();
  VertexValuesField field(m, values, {}, with(Interp::cubic));
  const auto t1 = std::chrono::steady_clock::now();
  std::vector<Vec3> pts;
  std::vector<uint32_t> faces;
  for (size_t f = 0; f < m.num_faces(); ++f) {
    pts.push_back(point_in_face(m, f, 0.2, 0.3));
    faces.push_back(static_cast<uint32_t>(f));
  }
  std::vector<double> v(pts.size());
  std::vector<Vec3> g(pts.size());
  field.evaluate(pts, faces, v, g);
  const auto t2 = std::chrono::steady_clock::now();
  const double est = std::chrono::duration<double>(t1 - t0).count();
  const double ns = std::chrono::duration<double, std::nano>(t2 - t1).count() / pts.size();
  std::printf("gradient estimation: %.1f ms for %zu vertices (%.2f us/vertex); cubic evaluation "
              "%.0f ns/point\n",
              1e3 * est, m.num_vertices(), 1e6 * est / m.num_vertices(), ns);
  EXPECT_LT(est, 20.0);
}

// ---------------------------------------------------------------------------
// Accuracy: geometric distance of the extracted curve to the true isoline.

// Distance from p (in the plane z = 0) to {f = c}: Newton steps along the
// gradient to the curve (the foot is the closest point to second order).
double distance_to_isoline(const Analytic& a, double c, Vec3 p) {
  Vec3 q = p;
  for (int it = 0; it < 50; ++it) {
    Vec3 g = a.grad(q);
    g.z = 0;
    const double step = (a.f(q) - c) / norm2(g);
    q = q - step * g;
    if (std::abs(step) * norm(g) < 1e-15) break;
  }
  return norm(q - p);
}

struct Accuracy {
  double max = 0, avg = 0;
};

Accuracy isoline_error(const TriangleMesh& m, const Field& field, const Analytic& a,
                       const std::vector<double>& isos,
                       const std::function<double(double, Vec3)>& distance) {
  IsolineOptions opts;
  opts.refine_tolerance = 1e-12;
  opts.tolerance = 1e-7;  // segments follow the interpolant's isoline closely
  const IsolineResult r = extract_isolines(m, field, isos, opts);
  Accuracy acc;
  size_t n = 0;
  for (const Polyline& pl : r.polylines) {
    const size_t np = pl.points.size();
    const size_t segs = pl.closed ? np : np - 1;
    for (size_t i = 0; i < segs; ++i)
      for (double t : {0.0, 0.5}) {
        const Vec3 p = lerp(pl.points[i], pl.points[(i + 1) % np], t);
        const double d = distance(isos[pl.iso], p);
        acc.max = std::max(acc.max, d);
        acc.avg += d;
        ++n;
      }
  }
  EXPECT_GT(n, 0u);
  acc.avg /= std::max<size_t>(n, 1);
  (void)a;
  return acc;
}

struct Gains {
  Accuracy linear, cubic_given, cubic_estimated;
};

Gains measure(const TriangleMesh& m, const Analytic& a, const std::vector<double>& isos,
              const std::function<double(double, Vec3)>& distance) {
  const auto values = sample_values(m, a);
  Gains g;
  g.linear = isoline_error(m, VertexValuesField(m, values, {}, with(Interp::linear)), a, isos,
                           distance);
  g.cubic_given = isoline_error(
      m, VertexValuesField(m, values, sample_gradients(m, a), with(Interp::cubic)), a, isos,
      distance);
  g.cubic_estimated =
      isoline_error(m, VertexValuesField(m, values, {}, with(Interp::cubic)), a, isos, distance);
  return g;
}

void report(const char* what, const Gains& g) {
  std::printf("%s\n  linear          max %.3e  avg %.3e\n"
              "  cubic given     max %.3e  avg %.3e  (gain %.0fx max, %.0fx avg)\n"
              "  cubic estimated max %.3e  avg %.3e  (gain %.0fx max, %.0fx avg)\n",
              what, g.linear.max, g.linear.avg, g.cubic_given.max, g.cubic_given.avg,
              g.linear.max / g.cubic_given.max, g.linear.avg / g.cubic_given.avg,
              g.cubic_estimated.max, g.cubic_estimated.avg, g.linear.max / g.cubic_estimated.max,
              g.linear.avg / g.cubic_estimated.avg);
}

TEST(VertexValuesAccuracy, CubicIsTenTimesMoreAccurateOnCircles) {
  // f = sin(x^2 + y^2): isolines are circles of radius sqrt(asin(c)).
  const Analytic a{[](Vec3 p) { return std::sin(p.x * p.x + p.y * p.y); },
                   [](Vec3 p) {
                     const double c = 2 * std::cos(p.x * p.x + p.y * p.y);
                     return Vec3{c * p.x, c * p.y, 0};
                   }};
  const std::vector<double> isos = {0.1, 0.3, 0.6};
  const auto distance = [](double c, Vec3 p) {
    return std::abs(std::hypot(p.x, p.y) - std::sqrt(std::asin(c)));
  };
  const TriangleMesh m = make_grid(-1, -1, 1, 1, 16, 16);
  const Gains g = measure(m, a, isos, distance);
  report("sin(x^2+y^2), isovalues 0.1 0.3 0.6, 16x16 grid on [-1,1]^2 (512 faces)", g);
  EXPECT_GE(g.linear.max / g.cubic_given.max, 10);
  EXPECT_GE(g.linear.max / g.cubic_estimated.max, 10);
  EXPECT_GE(g.linear.avg / g.cubic_estimated.avg, 10);
}

TEST(VertexValuesAccuracy, CubicIsTenTimesMoreAccurateOnATrigonometricField) {
  const Analytic a{[](Vec3 p) { return std::sin(2 * p.x) * std::cos(p.y); },
                   [](Vec3 p) {
                     return Vec3{2 * std::cos(2 * p.x) * std::cos(p.y),
                                 -std::sin(2 * p.x) * std::sin(p.y), 0};
                   }};
  const std::vector<double> isos = {-0.5, -0.2, 0.05, 0.4};
  const auto distance = [&](double c, Vec3 p) { return distance_to_isoline(a, c, p); };
  for (int n : {12, 24}) {
    const TriangleMesh m = make_grid(-1.5, -1.5, 1.5, 1.5, n, n);
    const Gains g = measure(m, a, isos, distance);
    const std::string what = "sin(2x)cos(y), isovalues -0.5 -0.2 0.05 0.4, " + std::to_string(n) +
                             "x" + std::to_string(n) + " grid on [-1.5,1.5]^2";
    report(what.c_str(), g);
    EXPECT_GE(g.linear.max / g.cubic_given.max, 10);
    EXPECT_GE(g.linear.max / g.cubic_estimated.max, 10);
  }
}

// Largest distance from the extracted points to the true isoline {f = c} on
// the flat faces, by Newton in each point's face plane.
double max_face_plane_distance(const TriangleMesh& m, const Field& field,
                               const std::vector<double>& isos,
                               const std::function<double(Vec3)>& f,
                               const std::function<Vec3(Vec3)>& grad) {
  IsolineOptions opts;
  opts.refine_tolerance = 1e-12;
  opts.tolerance = 1e-7;
  const IsolineResult r = extract_isolines(m, field, isos, opts);
  EXPECT_FALSE(r.polylines.empty());
  double worst = 0;
  for (const Polyline& pl : r.polylines)
    for (size_t i = 0; i < pl.points.size(); ++i) {
      const size_t face = pl.faces[i];
      if (face == kNoFace) continue;
      const Vec3 n = face_normal(m, face);
      Vec3 q = pl.points[i];
      for (int it = 0; it < 30; ++it) {
        const Vec3 g = tangential(grad(q), n);
        q = q - ((f(q) - isos[pl.iso]) / norm2(g)) * g;
      }
      worst = std::max(worst, norm(q - pl.points[i]));
    }
  return worst;
}

TEST(VertexValuesAccuracy, CubicIsMoreAccurateOnAnIcosphere) {
  // A 3D field sampled on an icosphere; the true isoline is {f = c} on the
  // flat faces. Distance: Newton in the plane of the segment's face.
  const Analytic a{[](Vec3 p) { return std::sin(2 * p.x) * std::cos(p.y) + 0.5 * p.z; },
                   [](Vec3 p) {
                     return Vec3{2 * std::cos(2 * p.x) * std::cos(p.y),
                                 -std::sin(2 * p.x) * std::sin(p.y), 0.5};
                   }};
  const TriangleMesh m = make_icosphere(3);
  const std::vector<double> isos = {-0.3, 0.2};
  const auto values = sample_values(m, a);
  const auto error = [&](const Field& field) {
    return max_face_plane_distance(m, field, isos, a.f, a.grad);
  };
  const double lin = error(VertexValuesField(m, values, {}, with(Interp::linear)));
  const double given =
      error(VertexValuesField(m, values, sample_gradients(m, a), with(Interp::cubic)));
  const double est_amb = error(VertexValuesField(m, values, {}, with(Interp::cubic, Fit::ambient_linear)));
  const double est_surf = error(VertexValuesField(m, values, {}, with(Interp::cubic)));
  std::printf("icosphere(3) (1280 faces), sin(2x)cos(y) + z/2, isovalues -0.3 0.2, max distance:\n"
              "  linear %.3e, cubic given %.3e (%.0fx), cubic estimated surface_polynomial %.3e "
              "(%.1fx), ambient_linear %.3e (%.1fx)\n",
              lin, given, lin / given, est_surf, lin / est_surf, est_amb, lin / est_amb);
  EXPECT_GE(lin / given, 10);
}

// Data that lives on a curved surface: g on the smooth surface, carried to
// the flat faces along the surface normals (a(p) = g(closest point of the
// smooth surface)), so its normal derivative is 0 there. The true isoline on
// the mesh is {a = c}; that is what per-vertex samples of a surface quantity
// describe, and the fit's tangential gradients are then what the cubic needs.
// (A 3D field restricted to the surface is another matter: its normal
// derivative cannot be told from the curvature, see the test above.)
double surface_function_error(const TriangleMesh& m, const std::function<Vec3(Vec3)>& project,
                              const std::vector<double>& isos, const Field& field) {
  const auto g = [](Vec3 q) { return std::sin(2 * q.x) * std::cos(q.y) + 0.5 * q.z; };
  const auto a = [&](Vec3 p) { return g(project(p)); };
  const auto grad = [&](Vec3 p) {  // central differences: the truth, not the method
    const double h = 1e-6;
    return Vec3{(a(p + Vec3{h, 0, 0}) - a(p - Vec3{h, 0, 0})) / (2 * h),
                (a(p + Vec3{0, h, 0}) - a(p - Vec3{0, h, 0})) / (2 * h),
                (a(p + Vec3{0, 0, h}) - a(p - Vec3{0, 0, h})) / (2 * h)};
  };
  return max_face_plane_distance(m, field, isos, a, grad);
}

TEST(VertexValuesAccuracy, CubicWithEstimatedGradientsIsTenTimesMoreAccurateForSurfaceData) {
  const auto g = [](Vec3 q) { return std::sin(2 * q.x) * std::cos(q.y) + 0.5 * q.z; };
  struct Case {
    std::string name;
    TriangleMesh mesh;
    std::function<Vec3(Vec3)> project;
    std::vector<double> isos;
  };
  const double R = 0.7, r = 0.3;
  const auto onto_sphere = [](Vec3 p) { return (1 / norm(p)) * p; };
  const auto onto_torus = [=](Vec3 p) {
    const double rho = std::hypot(p.x, p.y);
    const Vec3 c{R * p.x / rho, R * p.y / rho, 0};
    return c + (r / norm(p - c)) * (p - c);
  };
  std::vector<Case> cases;
  cases.push_back({"icosphere(3), 1280 faces", make_icosphere(3), onto_sphere, {-0.3, 0.2}});
  cases.push_back({"icosphere(4), 5120 faces", make_icosphere(4), onto_sphere, {-0.3, 0.2}});
  cases.push_back({"torus R=0.7 r=0.3, 48x24, 2304 faces", make_torus(R, r, 48, 24), onto_torus,
                   {-0.3, 0.2}});
  for (const Case& k : cases) {
    std::vector<double> values(k.mesh.num_vertices());
    for (size_t v = 0; v < values.size(); ++v) values[v] = g(k.project(k.mesh.vertex(v)));
    const double lin = surface_function_error(
        k.mesh, k.project, k.isos, VertexValuesField(k.mesh, values, {}, with(Interp::linear)));
    const double est = surface_function_error(
        k.mesh, k.project, k.isos, VertexValuesField(k.mesh, values, {}, with(Interp::cubic)));
    std::printf("%s, surface data sin(2x)cos(y) + z/2, max distance: linear %.3e, cubic with "
                "estimated gradients %.3e (%.1fx)\n",
                k.name.c_str(), lin, est, lin / est);
    EXPECT_GE(lin / est, 10) << k.name;
  }
}

// ---------------------------------------------------------------------------
// Bad input and the reader.

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return "(no InvalidInput)";
}

TEST(VertexValuesBadInput, WrongCountsAndNonFiniteDataAreRejectedWithWhatAndWhere) {
  const TriangleMesh m = make_grid(0, 0, 1, 1, 9, 9);  // 100 vertices
  ASSERT_EQ(m.num_vertices(), 100u);
  EXPECT_EQ(error_of([&] { VertexValuesField(m, std::vector<double>(99, 0.0)); }),
            "vertex values: 99 values for 100 vertices");
  std::vector<double> v(100, 1.0);
  v[7] = std::nan("");
  EXPECT_EQ(error_of([&] { VertexValuesField(m, v); }), "vertex values: value 7 is NaN");
  v[7] = INFINITY;
  EXPECT_EQ(error_of([&] { VertexValuesField(m, v); }), "vertex values: value 7 is infinite");
  v[7] = 1;
  EXPECT_EQ(error_of([&] { VertexValuesField(m, v, std::vector<Vec3>(3)); }),
            "vertex gradients: 3 gradients for 100 vertices");
  std::vector<Vec3> g(100);
  g[42].y = NAN;
  EXPECT_EQ(error_of([&] { VertexValuesField(m, v, g); }),
            "vertex gradients: gradient 42 is not finite");
  VertexValuesField field(m, v);
  Vec3 p{0.5, 0.5, 0};
  double out;
  Vec3 grad;
  uint32_t bad_face = 5000;
  EXPECT_EQ(error_of([&] { field.evaluate({&p, 1}, {&bad_face, 1}, {&out, 1}, {&grad, 1}); }),
            "vertex values: face 5000 of 162");
  EXPECT_NE(error_of([&] { field.evaluate({&p, 1}, {}, {}, {&grad, 1}); }), "(no InvalidInput)");
}

class VertexValuesFile : public ::testing::Test {
 protected:
  std::filesystem::path dir_ = std::filesystem::temp_directory_path() /
                               ("isoslice_vv_" + std::to_string(::getpid()));
  void SetUp() override { std::filesystem::create_directories(dir_); }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    const std::string p = (dir_ / name).string();
    std::ofstream(p, std::ios::binary) << text;
    return p;
  }
};

TEST_F(VertexValuesFile, ReadsOneValuePerLineWithCommentsAndBlankLines) {
  const std::string p =
      write("v.txt", "# values\n1.5\n\n  -2e-3  # trailing comment\n+4\r\n0.1\n\t\n");
  EXPECT_EQ(read_vertex_values(p, 4), (std::vector<double>{1.5, -2e-3, 4, 0.1}));
}

TEST_F(VertexValuesFile, RoundTripsValuesExactly) {
  const TriangleMesh m = make_icosphere(1);
  std::vector<double> v = sample_values(m, {[](Vec3 p) { return std::sin(p.x) / 3; }, {}});
  std::string text;
  char buf[64];
  for (double x : v) text += (std::snprintf(buf, sizeof buf, "%.17g\n", x), buf);
  EXPECT_EQ(read_vertex_values(write("r.txt", text), m.num_vertices()), v);
}

TEST_F(VertexValuesFile, ReportsLineNumbersAndCounts) {
  const std::string bad = write("bad.txt", "1\n2\n# c\nabc\n");
  EXPECT_EQ(error_of([&] { read_vertex_values(bad, 3); }),
            bad + ":4: expected one number, got 'abc'");
  const std::string two = write("two.txt", "1\n2 3\n");
  EXPECT_EQ(error_of([&] { read_vertex_values(two, 3); }),
            two + ":2: expected one number, got '2 3'");
  const std::string nan = write("nan.txt", "1\nnan\n");
  EXPECT_EQ(error_of([&] { read_vertex_values(nan, 2); }),
            nan + ":2: value is not finite ('nan')");
  const std::string few = write("few.txt", "1\n2\n");
  EXPECT_EQ(error_of([&] { read_vertex_values(few, 100); }), few + ": 2 values for 100 vertices");
  EXPECT_THROW(read_vertex_values((dir_ / "missing.txt").string(), 1), IoError);
}

TEST(VertexValuesParse, ParsesContentInMemoryWithTheNameInMessages) {
  // The last line needs no newline; a NUL is not a line end.
  EXPECT_EQ(parse_vertex_values("# v\n1.5\n\n  -2e-3 # c\n+4\r\n0.1", 4, "mem"),
            (std::vector<double>{1.5, -2e-3, 4, 0.1}));
  EXPECT_EQ(error_of([] { parse_vertex_values("1\n2\n# c\nabc\n", 3, "mem"); }),
            "mem:4: expected one number, got 'abc'");
  // (what() ends the message at the NUL.)
  EXPECT_EQ(error_of([] { parse_vertex_values(std::string_view("1\n2\0x", 5), 2, "mem"); }),
            "mem:2: expected one number, got '2");
  EXPECT_EQ(error_of([] { parse_vertex_values("1e999\n", 1, "mem"); }),
            "mem:1: number out of range '1e999'");
  EXPECT_EQ(error_of([] { parse_vertex_values("", 1, "mem"); }), "mem: 0 values for 1 vertices");
  EXPECT_TRUE(parse_vertex_values("\n# nothing\n", 0, "mem").empty());
}

TEST(VertexValuesFileData, ReadsTheCheckedInSample) {
  const TriangleMesh m = make_grid(0, 0, 1, 1, 1, 1);  // 4 vertices
  const auto v = read_vertex_values(std::string(ISOSLICE_TEST_DATA) + "/vertex_values_square.txt",
                                    m.num_vertices());
  VertexValuesField field(m, v, {}, with(Interp::linear));
  EXPECT_NE(field.description().find("linear"), std::string::npos);
  const IsolineResult r = extract_isolines(m, field, std::vector<double>{0.5});
  ASSERT_EQ(r.polylines.size(), 1u);
  EXPECT_FALSE(r.polylines[0].closed);
}

}  // namespace
}  // namespace isoslice
