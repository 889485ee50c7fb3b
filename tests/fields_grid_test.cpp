// Regular 3D grid fields: polynomial reproduction, gradients, outside
// policies, range bounds, bad input, file round trips, isolines end to end.
#include "core/fields/grid.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

#include <unistd.h>

#include "core/errors.h"
#include "core/isolines.h"
#include "core/shapes.h"
#include "tests/support/test_support.h"

namespace isoslice {
namespace {

using Interp = GridOptions::Interpolation;
using Outside = GridOptions::Outside;

Grid3 sample_grid(std::array<size_t, 3> dims, Vec3 origin, Vec3 spacing,
                  const std::function<double(Vec3)>& f) {
  Grid3 g;
  g.dims = dims;
  g.origin = origin;
  g.spacing = spacing;
  g.values.resize(dims[0] * dims[1] * dims[2]);
  for (size_t k = 0; k < dims[2]; ++k)
    for (size_t j = 0; j < dims[1]; ++j)
      for (size_t i = 0; i < dims[0]; ++i)
        g.values[i + dims[0] * (j + dims[1] * k)] = static_cast<float>(f(g.position(i, j, k)));
  return g;
}

GridOptions with(Interp interp, Outside outside = Outside::clamp) {
  GridOptions o;
  o.interpolation = interp;
  o.outside = outside;
  return o;
}

double eval1(const Field& f, Vec3 p, Vec3* grad = nullptr) {
  double v;
  Vec3 g;
  f.evaluate({&p, 1}, {}, {&v, 1}, {&g, 1});
  if (grad) *grad = g;
  return v;
}

using test::random_points;

// Spacing 0.5 and small integer coefficients: every sample is exact in float.
const Vec3 kOrigin{-1, -0.5, 0.5};
const Vec3 kSpacing{0.5, 0.5, 0.5};

TEST(Grid, TrilinearReproducesATrilinearFunctionExactly) {
  const auto f = [](Vec3 p) {
    return 1 + p.x + 2 * p.y - p.z + p.x * p.y - 0.5 * p.y * p.z + p.x * p.y * p.z;
  };
  const auto grad = [](Vec3 p) {
    return Vec3{1 + p.y + p.y * p.z, 2 + p.x - 0.5 * p.z + p.x * p.z, -1 - 0.5 * p.y + p.x * p.y};
  };
  GridField field(sample_grid({5, 4, 3}, kOrigin, kSpacing, f), with(Interp::trilinear));
  for (Vec3 p : random_points(field.grid().box(), 500, 1)) {
    Vec3 g;
    EXPECT_NEAR(eval1(field, p, &g), f(p), 1e-12);
    EXPECT_LT(norm(g - grad(p)), 1e-11);
  }
}

TEST(Grid, TricubicReproducesAQuadraticUpToTheBoundary) {
  const auto f = [](Vec3 p) {
    return p.x * p.x - 2 * p.x * p.y + 3 * p.z * p.z + p.y - 0.5 * p.y * p.z + 2;
  };
  const auto grad = [](Vec3 p) {
    return Vec3{2 * p.x - 2 * p.y, -2 * p.x + 1 - 0.5 * p.z, 6 * p.z - 0.5 * p.y};
  };
  // Axes of 6, 3 and 4 samples: interior cells and both boundary ghosts.
  GridField field(sample_grid({6, 3, 4}, kOrigin, kSpacing, f), with(Interp::tricubic));
  double worst = 0, worst_g = 0;
  for (Vec3 p : random_points(field.grid().box(), 2000, 2)) {
    Vec3 g;
    worst = std::max(worst, std::abs(eval1(field, p, &g) - f(p)));
    worst_g = std::max(worst_g, norm(g - grad(p)));
  }
  EXPECT_LT(worst, 1e-12);
  EXPECT_LT(worst_g, 1e-11);
}

TEST(Grid, TricubicDoesNotReproduceACubicButInterpolatesTheSamples) {
  const auto f = [](Vec3 p) { return p.x * p.x * p.x + p.y * p.z; };
  const Grid3 grid = sample_grid({6, 5, 4}, kOrigin, kSpacing, f);
  GridField field(grid, with(Interp::tricubic));
  EXPECT_GT(std::abs(eval1(field, {-0.35, 0.25, 1.25}) - f({-0.35, 0.25, 1.25})), 1e-3);
  for (size_t k = 0; k < 4; ++k)
    for (size_t j = 0; j < 5; ++j)
      for (size_t i = 0; i < 6; ++i)
        EXPECT_EQ(eval1(field, grid.position(i, j, k)), grid.values[i + 6 * (j + 5 * k)]);
}

TEST(Grid, TricubicOnAnAxisOfTwoSamplesIsLinearAlongIt) {
  const auto f = [](Vec3 p) { return p.x * p.x + 3 * p.z; };
  GridField field(sample_grid({5, 2, 2}, kOrigin, kSpacing, f), with(Interp::tricubic));
  for (Vec3 p : random_points(field.grid().box(), 200, 3)) EXPECT_NEAR(eval1(field, p), f(p), 1e-12);
}

TEST(Grid, GradientMatchesFiniteDifferences) {
  const auto f = [](Vec3 p) { return std::sin(2 * p.x) * std::cos(p.y) + p.z * p.z * p.x; };
  const Grid3 grid = sample_grid({9, 8, 7}, {0, 0, 0}, {0.2, 0.25, 0.3}, f);
  for (Interp interp : {Interp::tricubic, Interp::trilinear}) {
    GridField field(grid, with(interp));
    Box3 box = field.grid().box();
    box.lo = box.lo + Vec3{0.01, 0.01, 0.01};
    box.hi = box.hi - Vec3{0.01, 0.01, 0.01};
    double worst = 0;
    for (Vec3 p : random_points(box, 300, 4)) {
      Vec3 g;
      eval1(field, p, &g);
      const double h = 1e-7;
      const Vec3 fd{(eval1(field, p + Vec3{h, 0, 0}) - eval1(field, p - Vec3{h, 0, 0})) / (2 * h),
                    (eval1(field, p + Vec3{0, h, 0}) - eval1(field, p - Vec3{0, h, 0})) / (2 * h),
                    (eval1(field, p + Vec3{0, 0, h}) - eval1(field, p - Vec3{0, 0, h})) / (2 * h)};
      // Trilinear: skip points within h of a cell face (the derivative jumps).
      worst = std::max(worst, norm(fd - g));
    }
    EXPECT_LT(worst, interp == Interp::tricubic ? 1e-6 : 1e-5);
  }
}

TEST(Grid, TricubicIsContinuouslyDifferentiableAcrossCells) {
  const auto f = [](Vec3 p) { return std::exp(p.x) * std::sin(p.y + p.z); };
  GridField field(sample_grid({6, 6, 6}, {0, 0, 0}, {0.3, 0.3, 0.3}, f), with(Interp::tricubic));
  const double x = 0.6;  // a cell face
  for (double y : {0.1, 0.45, 0.8})
    for (double z : {0.2, 0.9}) {
      Vec3 gl, gr;
      const double vl = eval1(field, {x - 1e-12, y, z}, &gl);
      const double vr = eval1(field, {x + 1e-12, y, z}, &gr);
      EXPECT_NEAR(vl, vr, 1e-10);
      EXPECT_LT(norm(gl - gr), 1e-9);
    }
}

TEST(Grid, ClampPolicyUsesTheNearestBoxPointWithZeroOutwardDerivative) {
  const auto f = [](Vec3 p) { return p.x + 2 * p.y + 3 * p.z; };
  GridField field(sample_grid({4, 4, 4}, {0, 0, 0}, {1, 1, 1}, f), with(Interp::tricubic));
  Vec3 g;
  EXPECT_NEAR(eval1(field, {-5, 1.5, 2}, &g), f({0, 1.5, 2}), 1e-12);
  EXPECT_EQ(g.x, 0.0);
  EXPECT_NEAR(g.y, 2, 1e-12);
  EXPECT_NEAR(g.z, 3, 1e-12);
  EXPECT_NEAR(eval1(field, {10, 10, 10}, &g), f({3, 3, 3}), 1e-12);
  EXPECT_EQ(norm(g), 0.0);
  EXPECT_NEAR(eval1(field, {INFINITY, 1, 1}), f({3, 1, 1}), 1e-12);
  EXPECT_TRUE(std::isnan(eval1(field, {NAN, 1, 1})));
}

TEST(Grid, NanPolicyGivesNanOutsideButNotOnTheBoundary) {
  const auto f = [](Vec3 p) { return p.x * p.y; };
  GridField field(sample_grid({4, 4, 4}, {0, 0, 0}, {0.1, 0.1, 0.1}, f),
                  with(Interp::tricubic, Outside::nan));
  Vec3 g;
  EXPECT_TRUE(std::isnan(eval1(field, {-0.01, 0.1, 0.1}, &g)));
  EXPECT_TRUE(std::isnan(g.x));
  EXPECT_TRUE(std::isnan(eval1(field, {0.1, 0.1, 0.31})));
  EXPECT_NEAR(eval1(field, {0.3, 0.3, 0.3}), 0.09, 1e-7);  // 3 * 0.1 rounds above 0.3
  EXPECT_NEAR(eval1(field, {-1e-17, 0.2, 0}), 0, 1e-12);
}

TEST(Grid, RangeIsConservativeAndTrilinearRangeIsTheSampleHull) {
  // A step: Catmull–Rom overshoots next to it, the range must still hold.
  const auto f = [](Vec3 p) { return (p.x > 0.45 ? 1.0 : 0.0) + 0.1 * std::sin(5 * p.y + p.z); };
  const Grid3 grid = sample_grid({10, 7, 6}, {0, 0, 0}, {0.1, 0.15, 0.2}, f);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.2, 1.2);
  for (Interp interp : {Interp::tricubic, Interp::trilinear})
    for (Outside outside : {Outside::clamp, Outside::nan}) {
      GridField field(grid, with(interp, outside));
      double overshoot = 0;
      for (int b = 0; b < 200; ++b) {
        Vec3 a{u(rng), u(rng), u(rng)}, c{u(rng), u(rng), u(rng)};
        if (b % 2) c = a + 0.1 * (c - a);  // small boxes too
        const Box3 box{{std::min(a.x, c.x), std::min(a.y, c.y), std::min(a.z, c.z)},
                       {std::max(a.x, c.x), std::max(a.y, c.y), std::max(a.z, c.z)}};
        const auto r = field.range(box);
        bool any_finite = false;
        for (Vec3 p : random_points(box, 200, b)) {
          const double v = eval1(field, p);
          if (std::isnan(v)) continue;
          any_finite = true;
          ASSERT_TRUE(r.has_value());
          EXPECT_TRUE(r->contains(v)) << v << " not in [" << r->lo << ", " << r->hi << "]";
          overshoot = std::max(overshoot, v - 1.1);
        }
        if (!any_finite && outside == Outside::nan && !r) continue;
      }
      if (interp == Interp::tricubic) {
        EXPECT_GT(overshoot, 0.01);  // it does overshoot
      }
    }
  GridField lin(grid, with(Interp::trilinear));
  const auto r = lin.range({{0.12, 0.2, 0.3}, {0.18, 0.25, 0.35}});  // inside one cell
  ASSERT_TRUE(r.has_value());
  float lo = INFINITY, hi = -INFINITY;
  for (size_t k : {1, 2})
    for (size_t j : {1, 2})
      for (size_t i : {1, 2}) {
        lo = std::min(lo, grid.values[i + 10 * (j + 7 * k)]);
        hi = std::max(hi, grid.values[i + 10 * (j + 7 * k)]);
      }
  EXPECT_NEAR(r->lo, lo, 1e-9);
  EXPECT_NEAR(r->hi, hi, 1e-9);
  GridField nan_field(grid, with(Interp::tricubic, Outside::nan));
  EXPECT_FALSE(nan_field.range({{5, 5, 5}, {6, 6, 6}}).has_value());
  EXPECT_TRUE(GridField(grid).range({{5, 5, 5}, {6, 6, 6}}).has_value());
  EXPECT_FALSE(GridField(grid).range({{1, 0, 0}, {0, 1, 1}}).has_value());
}

TEST(Grid, ConcurrentEvaluationIsConsistent) {
  GridField field(sample_grid({20, 20, 20}, {0, 0, 0}, {0.1, 0.1, 0.1},
                              [](Vec3 p) { return std::sin(p.x * 7) + p.y * p.z; }));
  test::expect_concurrent_evaluation_identical(field, random_points({{-0.1, -0.1, -0.1}, {2, 2, 2}}, 20000, 9));
}

TEST(Grid, EvaluationSpeed) {
  GridField field(sample_grid({64, 64, 64}, {-1, -1, -1}, {2.0 / 63, 2.0 / 63, 2.0 / 63},
                              [](Vec3 p) { return norm(p); }));
  const auto pts = random_points({{-1, -1, -1}, {1, 1, 1}}, 1000000, 11);
  std::vector<double> v(pts.size());
  std::vector<Vec3> g(pts.size());
  for (Interp interp : {Interp::tricubic, Interp::trilinear}) {
    GridField f(field.grid(), with(interp));
    f.evaluate(pts, {}, v, g);  // warm up
    const auto t0 = std::chrono::steady_clock::now();
    f.evaluate(pts, {}, v, g);
    const double ns =
        std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count() /
        pts.size();
    std::printf("%s value+gradient: %.0f ns/point (64^3 grid, random points)\n",
                interp == Interp::tricubic ? "tricubic" : "trilinear", ns);
    EXPECT_LT(ns, 2000);
  }
}

// ---------------------------------------------------------------------------
// Isolines end to end.

TEST(GridIsolines, SampledSphereDistanceCutByAPlaneIsOneCircleOfTheRightRadius) {
  GridField field(sample_grid({41, 41, 41}, {-1, -1, -1}, {0.05, 0.05, 0.05},
                              [](Vec3 p) { return norm(p); }));
  TriangleMesh plane = make_grid(-0.9, -0.9, 0.9, 0.9, 12, 12);
  for (size_t i = 0; i < plane.num_vertices(); ++i) plane.positions[3 * i + 2] = 0.1;
  const double r = 0.7, want = std::sqrt(r * r - 0.01);
  IsolineOptions opts;
  opts.tolerance = 1e-6;
  const IsolineResult res = extract_isolines(plane, field, std::vector<double>{r}, opts);
  ASSERT_EQ(res.polylines.size(), 1u);
  EXPECT_TRUE(res.polylines[0].closed);
  double worst = 0;
  for (Vec3 p : res.polylines[0].points) worst = std::max(worst, std::abs(std::hypot(p.x, p.y) - want));
  std::printf("circle from a 41^3 tricubic grid of |p| (h = 0.05): max radius error %.2e\n", worst);
  EXPECT_LT(worst, 2e-4);
  EXPECT_GT(res.polylines[0].points.size(), res.stats.crossings);  // curved inside faces
}

TEST(GridIsolines, NanOutsideSkipsFacesOutsideTheGrid) {
  GridField field(sample_grid({11, 11, 3}, {0, 0, -0.1}, {0.1, 0.1, 0.1},
                              [](Vec3 p) { return p.x; }),
                  with(Interp::tricubic, Outside::nan));
  const TriangleMesh plane = make_grid(-0.5, 0, 1, 1, 15, 10);  // x < 0 is outside the grid
  const IsolineResult res = extract_isolines(plane, field, std::vector<double>{0.55});
  EXPECT_GT(res.stats.nan_points, 0u);
  EXPECT_FALSE(res.stats.nan_faces.empty());
  ASSERT_EQ(res.polylines.size(), 1u);
  for (Vec3 p : res.polylines[0].points) EXPECT_NEAR(p.x, 0.55, 1e-7);  // float samples
}

// ---------------------------------------------------------------------------
// Bad input and files.

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return "(no InvalidInput)";
}

TEST(GridBadInput, DimsSpacingCountsAndNanAreRejectedWithWhatAndWhere) {
  Grid3 g = sample_grid({4, 4, 4}, {0, 0, 0}, {1, 1, 1}, [](Vec3 p) { return p.x; });
  Grid3 bad = g;
  bad.dims = {0, 4, 4};
  EXPECT_EQ(error_of([&] { GridField{bad}; }), "grid: dims 0 x 4 x 4, each must be >= 2");
  bad.dims = {4, 1, 4};
  EXPECT_EQ(error_of([&] { GridField{bad}; }), "grid: dims 4 x 1 x 4, each must be >= 2");
  bad = g;
  bad.spacing.y = -0.5;
  EXPECT_EQ(error_of([&] { GridField{bad}; }), "grid: spacing y is -0.5, must be > 0 and finite");
  bad.spacing.y = 0;
  EXPECT_EQ(error_of([&] { GridField{bad}; }), "grid: spacing y is 0, must be > 0 and finite");
  bad = g;
  bad.values.pop_back();
  EXPECT_EQ(error_of([&] { GridField{bad}; }), "grid: 63 values for dims 4 x 4 x 4 (64 samples)");
  bad = g;
  bad.values[1 + 4 * (2 + 4 * 3)] = NAN;
  EXPECT_EQ(error_of([&] { GridField{bad}; }), "grid: value 57 (i=1, j=2, k=3) is NaN");
  bad.values[57] = -INFINITY;
  EXPECT_EQ(error_of([&] { GridField{bad}; }), "grid: value 57 (i=1, j=2, k=3) is infinite");
  bad = g;
  bad.dims = {size_t(1) << 30, size_t(1) << 30, 4};
  EXPECT_NE(error_of([&] { validate_grid(bad); }).find("too large"), std::string::npos);
  GridField field(g);
  Vec3 p;
  double v;
  EXPECT_NE(error_of([&] { field.evaluate({&p, 1}, {}, {&v, 1}, {}); }), "(no InvalidInput)");
}

class GridFile : public ::testing::Test {
 protected:
  std::filesystem::path dir_ =
      std::filesystem::temp_directory_path() / ("isoslice_grid_" + std::to_string(::getpid()));
  void SetUp() override { std::filesystem::create_directories(dir_); }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  std::string write(const std::string& name, const std::string& bytes) const {
    std::ofstream(path(name), std::ios::binary) << bytes;
    return path(name);
  }
  static std::string raw_le(const std::vector<float>& v) {
    std::string s(v.size() * 4, '\0');
    std::memcpy(s.data(), v.data(), s.size());  // little-endian host (checked below)
    return s;
  }
};

const Grid3& sample() {
  static const Grid3 g = sample_grid({5, 3, 4}, {-1.25, 0.5, 2}, {0.1, 0.2, 0.3},
                                     [](Vec3 p) { return std::sin(p.x) * p.y - p.z / 3; });
  return g;
}

void expect_same(const Grid3& a, const Grid3& b) {
  EXPECT_EQ(a.dims, b.dims);
  EXPECT_EQ(a.origin, b.origin);
  EXPECT_EQ(a.spacing, b.spacing);
  EXPECT_EQ(a.values, b.values);
}

TEST_F(GridFile, GridHeaderRoundTripsBitExactly) {
  write_grid(path("v.grid"), sample());
  EXPECT_TRUE(std::filesystem::exists(path("v.raw")));
  EXPECT_EQ(std::filesystem::file_size(path("v.raw")), 5u * 3 * 4 * 4);
  expect_same(read_grid(path("v.grid")), sample());
  std::filesystem::create_directories(dir_ / "sub");
  write_grid(path("sub/w.grid"), sample(), "w.f32");
  EXPECT_TRUE(std::filesystem::exists(path("sub/w.f32")));
  expect_same(read_grid(path("sub/w.grid")), sample());
}

TEST_F(GridFile, ReadsTheCheckedInSampleFiles) {
  const std::string data = ISOSLICE_TEST_DATA;
  const Grid3 a = read_grid(data + "/grid_ramp.grid");
  const Grid3 b = read_grid(data + "/grid_ramp.nrrd");
  EXPECT_EQ(a.dims, (std::array<size_t, 3>{3, 2, 2}));
  expect_same(a, b);
  // Sample (i, j, k) = i + 10 j + 100 k; origin (1, 2, 3), spacing 0.5 1 2.
  GridField f(a, with(Interp::trilinear));
  EXPECT_NEAR(eval1(f, {1.75, 2.5, 4}), 0.75 * 2 + 10 * 0.5 + 100 * 0.5, 1e-6);
}

TEST_F(GridFile, HeaderErrorsNameTheLine) {
  const std::string raw = raw_le(std::vector<float>(8, 1.0f));
  write("d.raw", raw);
  EXPECT_EQ(error_of([&] { read_grid(write("a.grid", "dims 2 2 2\nspacing 1 1 1\ncolour red\n")); }),
            path("a.grid") + ":3: unknown key 'colour' (expected dims, origin, spacing or data)");
  EXPECT_EQ(error_of([&] { read_grid(write("b.grid", "# c\ndims 2 2\nspacing 1 1 1\ndata d.raw\n")); }),
            path("b.grid") + ":2: expected 'dims NX NY NZ' with non-negative integers");
  EXPECT_EQ(error_of([&] { read_grid(write("c.grid", "dims 2 2 2\ndata d.raw\n")); }),
            "grid header '" + path("c.grid") + "': missing 'spacing'");
  EXPECT_EQ(error_of([&] {
              read_grid(write("e.grid", "dims 2 2 2\nspacing 1 1 1\ndims 2 2 2\ndata d.raw\n"));
            }),
            path("e.grid") + ":3: 'dims' given twice");
  EXPECT_EQ(error_of([&] { read_grid(write("z.grid", "dims 0 2 2\nspacing 1 1 1\ndata d.raw\n")); }),
            "grid: dims 0 x 2 x 2, each must be >= 2");
  EXPECT_EQ(error_of([&] { read_grid(write("n.grid", "dims 2 2 2\nspacing 1 -1 1\ndata d.raw\n")); }),
            "grid: spacing y is -1, must be > 0 and finite");
  EXPECT_EQ(error_of([&] { read_grid(write("s.grid", "dims 2 2 3\nspacing 1 1 1\ndata d.raw\n")); }),
            "grid data '" + path("d.raw") + "': expected 48 bytes (2 x 2 x 3 float32), got 32");
  std::vector<float> with_nan(8, 0.0f);
  with_nan[5] = NAN;
  write("nan.raw", raw_le(with_nan));
  EXPECT_EQ(error_of([&] { read_grid(write("q.grid", "dims 2 2 2\nspacing 1 1 1\ndata nan.raw\n")); }),
            "grid: value 5 (i=1, j=0, k=1) is NaN");
  EXPECT_THROW(read_grid(write("m.grid", "dims 2 2 2\nspacing 1 1 1\ndata missing.raw\n")), IoError);
  EXPECT_THROW(read_grid(path("no_such.grid")), IoError);
}

TEST_F(GridFile, ReadsNrrdAttachedDetachedAndBigEndian) {
  const Grid3& g = sample();
  const std::string fields =
      "type: float\ndimension: 3\nsizes: 5 3 4\nencoding: raw\n"
      "space: right-anterior-superior\nspace origin: (-1.25,0.5,2)\n"
      "space directions: (0.10000000000000001,0,0) (0,0.20000000000000001,0) "
      "(0,0,0.29999999999999999)\n";
  expect_same(read_grid(write("a.nrrd", "NRRD0004\n# comment\n" + fields + "endian: little\n\n" +
                                            raw_le(g.values))),
              g);
  write("det.raw", "HDR!" + raw_le(g.values));
  expect_same(read_grid(write("d.nhdr", "NRRD0005\n" + fields +
                                            "endian: little\nbyte skip: 4\ndata file: det.raw\n")),
              g);
  std::string be = raw_le(g.values);
  for (size_t q = 0; q < be.size(); q += 4) std::reverse(be.begin() + q, be.begin() + q + 4);
  expect_same(read_grid(write("b.nrrd", "NRRD0004\n" + fields + "endian: big\n\n" + be)), g);
  // spacings instead of space directions, double samples.
  std::vector<double> dv(g.values.begin(), g.values.end());
  std::string ds(dv.size() * 8, '\0');
  std::memcpy(ds.data(), dv.data(), ds.size());
  Grid3 s = read_grid(write("s.nrrd", "NRRD0004\ntype: double\ndimension: 3\nsizes: 5 3 4\n"
                                      "spacings: 0.5 0.5 2\nencoding: raw\nendian: little\n\n" + ds));
  EXPECT_EQ(s.values, g.values);
  EXPECT_EQ(s.spacing, (Vec3{0.5, 0.5, 2}));
  EXPECT_EQ(s.origin, (Vec3{0, 0, 0}));
}

TEST_F(GridFile, NrrdErrorsAreClear) {
  const std::string head = "NRRD0004\ndimension: 3\nsizes: 2 2 2\nendian: little\n";
  const std::string raw = raw_le(std::vector<float>(8, 1.0f));
  EXPECT_EQ(error_of([&] { read_grid(write("a.nrrd", head + "type: float\nencoding: gzip\n\n" + raw)); }),
            path("a.nrrd") + ":6: encoding 'gzip' not supported (only raw)");
  EXPECT_EQ(error_of([&] { read_grid(write("b.nrrd", head + "type: short\nencoding: raw\n\n" + raw)); }),
            path("b.nrrd") + ":5: type 'short' not supported (float or double)");
  EXPECT_EQ(error_of([&] {
              read_grid(write("c.nrrd", head + "type: float\nencoding: raw\n"
                                               "space directions: (1,1,0) (0,1,0) (0,0,1)\n\n" + raw));
            }),
            path("c.nrrd") + ":7: only axis-aligned space directions are supported");
  EXPECT_EQ(error_of([&] { read_grid(write("d.nrrd", head + "type: float\nencoding: raw\n\n" + raw.substr(4))); }),
            "grid data '" + path("d.nrrd") + "': expected 32 bytes (2 x 2 x 2 float32), got 28");
  EXPECT_EQ(error_of([&] { read_grid(write("e.nrrd", "P6\n")); }),
            path("e.nrrd") + ":1: not a NRRD file (expected 'NRRD000X')");
  EXPECT_THROW(read_grid(write("f.nhdr", head + "type: float\nencoding: raw\ndata file: gone.raw\n")),
               IoError);
}

}  // namespace
}  // namespace isoslice
