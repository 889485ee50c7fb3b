// The PNG renderer: real pixel checks on a rendered unit sphere.
#include "render/render.h"

#include <cairo.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "core/errors.h"
#include "core/shapes.h"

namespace isoslice {
namespace {

/// A PNG read back with cairo, pixels as opaque RGB bytes.
class Image {
 public:
  explicit Image(const std::string& path) : s_(cairo_image_surface_create_from_png(path.c_str())) {}
  ~Image() { cairo_surface_destroy(s_); }
  Image(const Image&) = delete;
  Image& operator=(const Image&) = delete;
  bool ok() const { return cairo_surface_status(s_) == CAIRO_STATUS_SUCCESS; }
  int width() const { return cairo_image_surface_get_width(s_); }
  int height() const { return cairo_image_surface_get_height(s_); }
  /// r, g, b in 0..255 of pixel (x, y); formats ARGB32 and RGB24 store
  /// 0xAARRGGBB per pixel (premultiplied, but the renderer's output is opaque).
  void rgb(int x, int y, int& r, int& g, int& b) const {
    const unsigned char* row = cairo_image_surface_get_data(s_) + y * cairo_image_surface_get_stride(s_);
    uint32_t px = reinterpret_cast<const uint32_t*>(row)[x];
    r = (px >> 16) & 0xff, g = (px >> 8) & 0xff, b = px & 0xff;
  }
  /// Pixel close to isoline colour 0 (red), drawn at full strength.
  bool red(int x, int y) const {
    int r, g, b;
    rgb(x, y, r, g, b);
    return r > 150 && g < 90 && b < 90;
  }
  /// Pixel tinted red (a dimmed hidden line over the grey surface counts).
  bool reddish(int x, int y) const {
    int r, g, b;
    rgb(x, y, r, g, b);
    return r > g + 20 && r > b + 20;
  }
  bool white(int x, int y) const {
    int r, g, b;
    rgb(x, y, r, g, b);
    return r == 255 && g == 255 && b == 255;
  }
  /// Any pixel in [x0, x1] x [y0, y1] satisfying pred.
  template <class Pred>
  bool any(int x0, int y0, int x1, int y1, Pred pred) const {
    for (int y = std::max(0, y0); y <= std::min(height() - 1, y1); ++y)
      for (int x = std::max(0, x0); x <= std::min(width() - 1, x1); ++x)
        if (pred(x, y)) return true;
    return false;
  }

 private:
  cairo_surface_t* s_;
};

/// The circle z = h on the unit sphere, as isovalue `iso`.
Polyline latitude_circle(double h, uint32_t iso = 0, int n = 256) {
  Polyline pl;
  pl.iso = iso;
  pl.closed = true;
  double r = std::sqrt(1 - h * h);
  for (int i = 0; i < n; ++i) {
    double a = 2 * M_PI * i / n;
    pl.points.push_back({r * std::cos(a), r * std::sin(a), h});
  }
  return pl;
}

std::string temp_png(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("isoslice_render_test_" + std::to_string(getpid()) + "_" + name + ".png"))
      .string();
}

// Image 400x300, margin 0.05 * 300 = 15 px: the unit sphere spans 270 px, so
// its radius is 135 px around the centre (200, 150).
constexpr int kW = 400, kH = 300, kCx = 200, kCy = 150, kR = 135;

class RenderTest : public ::testing::Test {
 protected:
  TriangleMesh sphere = make_icosphere(3);
  RenderOptions opts;
  void SetUp() override {
    opts.width = kW;
    opts.height = kH;
  }
  void TearDown() override {
    for (const std::string& p : written) std::filesystem::remove(p);
  }
  std::string render(RenderScene scene, const std::string& name) {
    std::string path = temp_png(name);
    written.push_back(path);
    render_png(scene, path, opts);
    return path;
  }
  std::vector<std::string> written;
};

TEST_F(RenderTest, FrontViewShowsTheEquatorAsAHorizontalLine) {
  opts.view = RenderOptions::View::front;
  Image img(render({&sphere, {}, {latitude_circle(0)}}, "front"));
  ASSERT_TRUE(img.ok());
  EXPECT_EQ(img.width(), kW);
  EXPECT_EQ(img.height(), kH);
  // Background in the corners, grey sphere in the upper middle.
  for (auto [x, y] : {std::pair{0, 0}, {kW - 1, 0}, {0, kH - 1}, {kW - 1, kH - 1}, {5, kCy}})
    EXPECT_TRUE(img.white(x, y)) << x << "," << y;
  EXPECT_FALSE(img.white(kCx, kCy - 60));
  EXPECT_FALSE(img.reddish(kCx, kCy - 60));
  // The line: red along the middle row, across the sphere's width.
  for (int x : {kCx - kR + 10, kCx - kR / 2, kCx, kCx + kR / 2, kCx + kR - 10})
    EXPECT_TRUE(img.any(x - 1, kCy - 2, x + 1, kCy + 2, [&](int a, int b) { return img.red(a, b); }))
        << "x = " << x;
  // ... and nowhere far above or below it, nor beyond the silhouette.
  EXPECT_FALSE(img.any(0, 0, kW - 1, kCy - 10, [&](int a, int b) { return img.reddish(a, b); }));
  EXPECT_FALSE(img.any(0, kCy + 10, kW - 1, kH - 1, [&](int a, int b) { return img.reddish(a, b); }));
  EXPECT_FALSE(img.any(0, 0, kCx - kR - 5, kH - 1, [&](int a, int b) { return img.reddish(a, b); }));
  EXPECT_FALSE(img.any(kCx + kR + 5, 0, kW - 1, kH - 1, [&](int a, int b) { return img.reddish(a, b); }));
}

TEST_F(RenderTest, TopViewShowsTheEquatorAsARing) {
  opts.view = RenderOptions::View::top;
  Image img(render({&sphere, {}, {latitude_circle(0)}}, "top"));
  ASSERT_TRUE(img.ok());
  auto red_near = [&](int x, int y) {
    return img.any(x - 2, y - 2, x + 2, y + 2, [&](int a, int b) { return img.red(a, b); });
  };
  for (int k = 0; k < 8; ++k) {
    double a = 2 * M_PI * k / 8 + 0.1;
    int x = static_cast<int>(std::lround(kCx + kR * std::cos(a)));
    int y = static_cast<int>(std::lround(kCy - kR * std::sin(a)));
    EXPECT_TRUE(red_near(x, y)) << "ring point " << k << " at " << x << "," << y;
  }
  // Inside the ring: the shaded sphere, no line.
  EXPECT_FALSE(img.any(kCx - kR / 2, kCy - kR / 2, kCx + kR / 2, kCy + kR / 2,
                       [&](int a, int b) { return img.reddish(a, b) || img.white(a, b); }));
  EXPECT_TRUE(img.white(0, 0));
}

TEST_F(RenderTest, LinesBehindTheSurfaceAreDimmedOrHidden) {
  // The circle z = 0.5 faces a camera above and is behind the sphere seen from below.
  RenderScene scene{&sphere, {}, {latitude_circle(0.5)}};
  int ring = static_cast<int>(std::lround(kR * std::sqrt(0.75)));
  auto full = [](const Image& img, int x, int y) {
    return img.any(x - 2, y - 2, x + 2, y + 2, [&](int a, int b) { return img.red(a, b); });
  };
  auto tinted = [](const Image& img, int x, int y) {
    return img.any(x - 2, y - 2, x + 2, y + 2, [&](int a, int b) { return img.reddish(a, b); });
  };
  opts.view = RenderOptions::View::top;
  {
    Image img(render(scene, "lat_top"));
    ASSERT_TRUE(img.ok());
    EXPECT_TRUE(full(img, kCx + ring, kCy));
    EXPECT_TRUE(full(img, kCx, kCy - ring));
  }
  opts.view = RenderOptions::View::bottom;
  {
    Image img(render(scene, "lat_bottom_dim"));
    ASSERT_TRUE(img.ok());
    EXPECT_FALSE(img.any(0, 0, kW - 1, kH - 1, [&](int a, int b) { return img.red(a, b); }));
    EXPECT_TRUE(tinted(img, kCx + ring, kCy));  // dimmed, still there
  }
  opts.dim_hidden_lines = false;
  {
    Image img(render(scene, "lat_bottom_hide"));
    ASSERT_TRUE(img.ok());
    EXPECT_FALSE(img.any(0, 0, kW - 1, kH - 1, [&](int a, int b) { return img.reddish(a, b); }));
  }
}

TEST_F(RenderTest, BandsGetDistinctColours) {
  // Two hemispheres as two bands, seen from the front: band 0 below, band 1 above.
  TriangleMesh below, above;
  below.positions = above.positions = sphere.positions;
  for (size_t f = 0; f < sphere.num_faces(); ++f) {
    double z = 0;
    for (int k = 0; k < 3; ++k) z += sphere.vertex(sphere.corner(f, k)).z;
    TriangleMesh& dst = z < 0 ? below : above;
    for (int k = 0; k < 3; ++k) dst.triangles.push_back(sphere.corner(f, k));
  }
  opts.view = RenderOptions::View::front;
  Image img(render({nullptr, {&below, &above}, {}}, "bands"));
  ASSERT_TRUE(img.ok());
  int r0, g0, b0, r1, g1, b1;
  img.rgb(kCx, kCy + 60, r0, g0, b0);
  img.rgb(kCx, kCy - 60, r1, g1, b1);
  EXPECT_GT(b0, r0 + 30);  // band 0: blue
  EXPECT_GT(r1, b1 + 30);  // band 1: orange
}

TEST_F(RenderTest, BytesInMemoryAreTheFilesBytes) {
  // The server sends the picture without a temporary file: the same PNG.
  opts.view = RenderOptions::View::front;
  RenderScene scene{&sphere, {}, {latitude_circle(0.0)}};
  const std::string path = render(scene, "bytes");
  std::ifstream in(path, std::ios::binary);
  const std::string file((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string bytes = render_png_bytes(scene, opts);
  ASSERT_GT(bytes.size(), 8u);
  EXPECT_EQ(bytes.substr(1, 3), "PNG");
  EXPECT_EQ(bytes, file);
  RenderScene nothing;
  EXPECT_THROW(render_png_bytes(nothing, opts), InvalidInput);
}

TEST(RenderErrors, UnknownView) {
  EXPECT_EQ(parse_view("top"), RenderOptions::View::top);
  EXPECT_EQ(parse_view("iso"), RenderOptions::View::iso);
  EXPECT_THROW(parse_view("diagonal"), InvalidInput);
  EXPECT_THROW(parse_view(""), InvalidInput);
  try {
    parse_view("Top");
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("\"Top\""), std::string::npos) << e.what();
  }
}

TEST_F(RenderTest, YUpTurnsTheModel) {
  // With y up, the front view looks along -z at the model (camera at +z), so
  // the circle z = 0 is seen face on: a ring.
  opts.view = RenderOptions::View::front;
  opts.up = RenderOptions::Up::y;
  Image img(render({&sphere, {}, {latitude_circle(0)}}, "y_up"));
  ASSERT_TRUE(img.ok());
  for (auto [x, y] : {std::pair{kCx + kR, kCy}, {kCx - kR, kCy}, {kCx, kCy - kR}, {kCx, kCy + kR}})
    EXPECT_TRUE(img.any(x - 3, y - 3, x + 3, y + 3, [&](int a, int b) { return img.red(a, b); }))
        << x << "," << y;
  EXPECT_FALSE(img.reddish(kCx, kCy));
  EXPECT_EQ(parse_up("y"), RenderOptions::Up::y);
  EXPECT_THROW(parse_up("x"), InvalidInput);
}

TEST(RenderErrors, ImageSize) {
  EXPECT_EQ(parse_render_size("1024x768"), (std::pair{1024, 768}));
  for (const char* bad : {"", "1024", "x768", "1024x", "0x10", "10x-3", "10x10x", "99999x10", "a1x2"})
    EXPECT_THROW(parse_render_size(bad), InvalidInput) << bad;
}

TEST(RenderErrors, UnwritablePath) {
  TriangleMesh sphere = make_icosphere(1);
  RenderOptions opts;
  opts.width = 64;
  opts.height = 48;
  std::string path = "/nonexistent-dir-isoslice/x.png";
  try {
    render_png({&sphere, {}, {}}, path, opts);
    FAIL() << "no error";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
}

// The server lends its job's cancel flag: a large picture stops within a
// few thousand faces, not at the end, and writes no file.
TEST(RenderErrors, CancelStopsALargePicture) {
  TriangleMesh sphere = make_icosphere(5);  // 20480 faces
  std::atomic<bool> cancel{true};
  RenderOptions opts;
  opts.width = 64;
  opts.height = 48;
  opts.cancel = &cancel;
  std::string path = temp_png("cancelled");
  std::filesystem::remove(path);
  EXPECT_THROW(render_png({&sphere, {}, {}}, path, opts), Cancelled);
  EXPECT_FALSE(std::filesystem::exists(path));
  cancel = false;
  render_png({&sphere, {}, {}}, path, opts);
  EXPECT_TRUE(std::filesystem::exists(path));
}

TEST(RenderErrors, InvalidScenes) {
  TriangleMesh sphere = make_icosphere(1);
  std::string path = temp_png("invalid");
  EXPECT_THROW(render_png({}, path), InvalidInput);
  EXPECT_THROW(render_png({&sphere, {&sphere}, {}}, path), InvalidInput);
  EXPECT_THROW(render_png({nullptr, {nullptr}, {}}, path), InvalidInput);
  TriangleMesh broken = sphere;
  broken.triangles.push_back(9999);
  broken.triangles.push_back(0);
  broken.triangles.push_back(1);
  EXPECT_THROW(render_png({&broken, {}, {}}, path), InvalidInput);
  Polyline nan_line = latitude_circle(0);
  nan_line.points[3].x = NAN;
  EXPECT_THROW(render_png({&sphere, {}, {nan_line}}, path), InvalidInput);
  RenderOptions opts;
  opts.width = 0;
  EXPECT_THROW(render_png({&sphere, {}, {}}, path, opts), InvalidInput);
  EXPECT_FALSE(std::filesystem::exists(path));
}

}  // namespace
}  // namespace isoslice
