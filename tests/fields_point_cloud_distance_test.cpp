// Known answers and invariants of the unsigned distance to a point cloud.
#include "core/fields/point_cloud_distance.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <numbers>
#include <random>

#include "core/errors.h"
#include "core/isolines.h"
#include "core/shapes.h"
#include "tests/support/test_support.h"

namespace isoslice {
namespace {

std::string data_path(const std::string& name) { return std::string(ISOSLICE_TEST_DATA) + "/" + name; }

struct Sample {
  double value;
  Vec3 gradient;
};
Sample eval(const Field& f, Vec3 p) {
  Sample s;
  f.evaluate({&p, 1}, {}, {&s.value, 1}, {&s.gradient, 1});
  return s;
}

/// n points on the circle of radius R around the origin in the plane z = 0.
std::vector<Vec3> circle_points(size_t n, double R) {
  std::vector<Vec3> pts(n);
  for (size_t i = 0; i < n; ++i) {
    const double a = 2 * std::numbers::pi * static_cast<double>(i) / static_cast<double>(n);
    pts[i] = {R * std::cos(a), R * std::sin(a), 0};
  }
  return pts;
}

double circle_distance(Vec3 p, double R) { return std::hypot(std::hypot(p.x, p.y) - R, p.z); }

std::vector<Vec3> random_points(size_t n, double half, uint32_t seed) {
  return test::random_points(test::cube(half), n, seed);
}

/// A scratch directory removed at the end of the test.
class TempDir {
 public:
  TempDir() {
    char tmpl[] = "/tmp/isoslice_udf_XXXXXX";
    const char* d = mkdtemp(tmpl);
    EXPECT_NE(d, nullptr);
    path_ = d ? d : "/tmp";
  }
  ~TempDir() {
    for (const std::string& f : files_) std::remove(f.c_str());
    rmdir(path_.c_str());
  }
  std::string file(const std::string& name, const std::string& content) {
    std::string p = path_ + "/" + name;
    std::ofstream(p, std::ios::binary) << content;
    files_.push_back(p);
    return p;
  }

 private:
  std::string path_;
  std::vector<std::string> files_;
};

template <class T>
void put_le(std::string& s, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));  // the test machine is little endian (x86-64, arm64)
  s.append(b, sizeof(T));
}

TEST(PointCloudDistance, CircleSamplesMatchCircleDistanceWithinSamplingGap) {
  const double R = 0.5;
  const size_t n = 200;
  PointCloudDistanceField udf(circle_points(n, R));
  EXPECT_EQ(udf.num_points(), n);
  // The nearest circle point has a sample within half a chord:
  // d_circle <= d_cloud <= d_circle + gap / 2.
  const double gap = 2 * R * std::sin(std::numbers::pi / n);
  double worst = 0;
  for (Vec3 p : random_points(3000, 1.0, 1)) {
    const double exact = circle_distance(p, R);
    const Sample s = eval(udf, p);
    EXPECT_GE(s.value, exact - 1e-12);
    EXPECT_LE(s.value, exact + gap / 2 + 1e-12);
    worst = std::max(worst, s.value - exact);
    EXPECT_NEAR(norm(s.gradient), 1.0, 1e-12);
    // The gradient points away from the nearest sample.
    const Vec3 q = udf.nearest(p);
    EXPECT_NEAR(dot(s.gradient, p - q), s.value, 1e-12);
  }
  EXPECT_GT(worst, 0);  // the samples are not the circle
}

TEST(PointCloudDistance, AtACloudPointValueIsZeroAndGradientZero) {
  const std::vector<Vec3> pts = circle_points(16, 1.0);
  PointCloudDistanceField udf(pts);
  for (Vec3 p : pts) {
    const Sample s = eval(udf, p);
    EXPECT_EQ(s.value, 0);
    EXPECT_TRUE(s.gradient == Vec3{});
  }
}

TEST(PointCloudDistance, IsolinesOfCircleUdfOnPlaneAreTwoClosedCurvesAtRadiusPlusMinusC) {
  const double R = 0.5, c = 0.1;
  const size_t n = 200;
  PointCloudDistanceField udf(circle_points(n, R));
  const TriangleMesh grid = make_grid(-1, -1, 1, 1, 40, 40);
  IsolineResult r = extract_isolines(grid, udf, {&c, 1});
  ASSERT_EQ(r.polylines.size(), 2u);
  // The isoline is the boundary of the union of discs of radius c around the
  // samples: between two samples it dips by at most c - sqrt(c^2 - (gap/2)^2)
  // towards the circle, and moves in by the chord's sagitta.
  const double gap = 2 * R * std::sin(std::numbers::pi / n);
  const double dip = c - std::sqrt(c * c - gap * gap / 4);
  const double sagitta = R * (1 - std::cos(std::numbers::pi / n));
  int inner = 0, outer = 0;
  for (const Polyline& pl : r.polylines) {
    EXPECT_TRUE(pl.closed);
    EXPECT_GT(pl.points.size(), 50u);
    const bool is_outer = std::hypot(pl.points[0].x, pl.points[0].y) > R;
    (is_outer ? outer : inner)++;
    const double target = is_outer ? R + c : R - c;
    for (Vec3 p : pl.points) {
      const double rad = std::hypot(p.x, p.y);
      EXPECT_NEAR(rad, target, dip + sagitta + 1e-6);
      // Every point is on the isoline of the cloud's distance.
      EXPECT_NEAR(eval(udf, p).value, c, 1e-6);
    }
  }
  EXPECT_EQ(inner, 1);
  EXPECT_EQ(outer, 1);
}

TEST(PointCloudDistance, RangeContainsEveryValueInTheBoxAndIsNonNegative) {
  PointCloudDistanceField udf(circle_points(50, 0.7));
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(-1, 1), s(0.01, 0.8);
  for (int b = 0; b < 200; ++b) {
    Vec3 lo{u(rng), u(rng), u(rng) * 0.2};
    Box3 box{lo, lo + Vec3{s(rng), s(rng), s(rng)}};
    std::optional<Interval> r = udf.range(box);
    ASSERT_TRUE(r.has_value());
    EXPECT_GE(r->lo, 0);
    std::uniform_real_distribution<double> ux(box.lo.x, box.hi.x), uy(box.lo.y, box.hi.y),
        uz(box.lo.z, box.hi.z);
    for (int i = 0; i < 30; ++i) {
      const double v = eval(udf, {ux(rng), uy(rng), uz(rng)}).value;
      EXPECT_TRUE(r->contains(v)) << v << " not in [" << r->lo << ", " << r->hi << "]";
    }
  }
}

TEST(PointCloudDistance, ReadsXyzWithCommentsCommasAndExtraColumns) {
  const std::vector<Vec3> pts = read_point_cloud(data_path("udf_square.xyz"));
  ASSERT_EQ(pts.size(), 4u);
  EXPECT_TRUE(pts[0] == (Vec3{0, 0, 0}));
  EXPECT_TRUE(pts[1] == (Vec3{1, 0, 0}));
  EXPECT_TRUE(pts[2] == (Vec3{1, 1, 0}));
  EXPECT_TRUE(pts[3] == (Vec3{0, 1, 0}));
  auto udf = load_point_cloud_distance_field(data_path("udf_square.xyz"));
  EXPECT_NEAR(eval(*udf, {0.5, 0.5, 0}).value, std::sqrt(0.5), 1e-15);
  EXPECT_NE(udf->description().find("udf_square.xyz"), std::string::npos);
  EXPECT_NE(udf->description().find("4 points"), std::string::npos);
  // Bit-exact decimal parsing.
  const std::vector<Vec3> exact = parse_point_cloud("0.1 -2.5e-3 1e300\n", "xyz", "mem");
  EXPECT_EQ(exact[0].x, 0.1);
  EXPECT_EQ(exact[0].y, -2.5e-3);
  EXPECT_EQ(exact[0].z, 1e300);
}

TEST(PointCloudDistance, ReadsAsciiAndBinaryPlyVertices) {
  TempDir tmp;
  // Binary little endian: float x y z with an extra uchar, and a face element.
  std::string bin =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty uchar "
      "quality\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int "
      "vertex_indices\nend_header\n";
  const float fv[3][3] = {{0.5f, 1, 2}, {-1, 0.25f, 3}, {4, 5, -6}};
  for (const auto& v : fv) {
    put_le(bin, v[0]);
    put_le(bin, uint8_t{7});
    put_le(bin, v[1]);
    put_le(bin, v[2]);
  }
  put_le(bin, uint8_t{3});
  for (int32_t i : {0, 1, 2}) put_le(bin, i);
  std::vector<Vec3> pts = read_point_cloud(tmp.file("udf_points_float.ply", bin));
  ASSERT_EQ(pts.size(), 3u);
  EXPECT_TRUE(pts[1] == (Vec3{-1, 0.25, 3}));
  // Doubles, no faces.
  std::string dbl =
      "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty double x\nproperty double "
      "y\nproperty double z\nend_header\n";
  for (double d : {0.1, 0.2, 0.3, -1e-300, 7.0, 8.0}) put_le(dbl, d);
  pts = read_point_cloud(tmp.file("udf_points_double.ply", dbl));
  ASSERT_EQ(pts.size(), 2u);
  EXPECT_TRUE(pts[0] == (Vec3{0.1, 0.2, 0.3}));
  EXPECT_TRUE(pts[1] == (Vec3{-1e-300, 7, 8}));
  // ASCII.
  pts = parse_point_cloud(
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float "
      "z\nend_header\n1 2 3\n4 5 6\n",
      ".PLY", "mem.ply");
  ASSERT_EQ(pts.size(), 2u);
  EXPECT_TRUE(pts[1] == (Vec3{4, 5, 6}));
}

TEST(PointCloudDistance, ConcurrentEvaluationIsBitIdentical) {
  std::vector<Vec3> cloud = random_points(5000, 1.0, 3);
  PointCloudDistanceField udf(cloud);
  const std::vector<Vec3> pts = random_points(40000, 1.2, 4);
  test::expect_concurrent_evaluation_identical(udf, pts);
  std::vector<double> v1(pts.size());
  std::vector<Vec3> g1(pts.size());
  udf.evaluate(pts, {}, v1, g1);
  // Brute force agrees.
  for (size_t i = 0; i < 500; ++i) {
    double best = 1e300;
    for (Vec3 c : cloud) best = std::min(best, norm(pts[i] - c));
    EXPECT_EQ(v1[i], best);
  }
}

TEST(PointCloudDistance, BadInputThrowsWithUsefulMessage) {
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
  std::string m = message([] { PointCloudDistanceField f({}); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "no points")) << m;
  m = message([] {
    PointCloudDistanceField f({{0, 0, 0}, {1, 2, 3}, {0, std::nan(""), 0}});
  });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "point 2") && has(m, "non-finite")) << m;
  m = message([] { PointCloudDistanceField f({{0, 0, 0}, {0, 0, 1e300}}); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "point 1") && has(m, "beyond +-1e30")) << m;
  m = message([] { load_point_cloud_distance_field(data_path("udf_nan.xyz")); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "udf_nan.xyz") && has(m, "point 2") &&
              has(m, "line 3"))
      << m;
  m = message([] { load_point_cloud_distance_field(data_path("udf_inf.ply")); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "udf_inf.ply") && has(m, "vertex 2")) << m;
  m = message([] { load_point_cloud_distance_field(data_path("udf_empty.xyz")); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "udf_empty.xyz") && has(m, "no points")) << m;
  m = message([] { load_point_cloud_distance_field(data_path("udf_short_line.xyz")); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "udf_short_line.xyz:2") && has(m, "expected x y z")) << m;
  m = message([] { parse_point_cloud("1 2 3\n1 2 zz\n", "xyz", "mem.xyz"); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "mem.xyz:2") && has(m, "'zz'")) << m;
  m = message([] { parse_point_cloud("1 2 3x\n", "xyz", "mem.xyz"); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "mem.xyz:1")) << m;
  const std::string missing = data_path("udf_does_not_exist.xyz");
  m = message([&] { load_point_cloud_distance_field(missing); });
  EXPECT_TRUE(has(m, "IoError") && has(m, missing)) << m;
  m = message([] { read_point_cloud(data_path("sdf_tetrahedron.stl")); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "unsupported")) << m;
  m = message([] { parse_point_cloud("ply\nformat ascii 1.0\nend_header\n", "ply", "mem.ply"); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "mem.ply")) << m;
  PointCloudDistanceOptions bad;
  bad.bucket_size = 0;
  m = message([&] { PointCloudDistanceField f({{0, 0, 0}}, bad); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "bucket_size")) << m;

  PointCloudDistanceField ok({{0, 0, 0}});
  Vec3 p{};
  double v[2];
  Vec3 g[1];
  m = message([&] { ok.evaluate({&p, 1}, {}, {v, 2}, {g, 1}); });
  EXPECT_TRUE(has(m, "InvalidInput") && has(m, "span sizes")) << m;
  const Vec3 q{std::nan(""), 0, 0};
  ok.evaluate({&q, 1}, {}, {v, 1}, {g, 1});
  EXPECT_TRUE(std::isnan(v[0]));
}

}  // namespace
}  // namespace isoslice
