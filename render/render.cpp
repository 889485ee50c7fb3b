#include "render/render.h"

#include <cairo.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>

#include "core/errors.h"
#include "core/vec.h"

namespace isoslice {
namespace {

constexpr int kMaxImageSide = 16384;

/// Orthonormal camera frame: image right, image up, and towards the viewer.
struct Camera {
  Vec3 right, up, toward;
};

Vec3 normalized(Vec3 v) {
  double n = norm(v);
  return n > 0 ? (1.0 / n) * v : v;
}

Camera camera_for_z_up(RenderOptions::View view) {
  using V = RenderOptions::View;
  switch (view) {
    case V::front: return {{1, 0, 0}, {0, 0, 1}, {0, -1, 0}};
    case V::back: return {{-1, 0, 0}, {0, 0, 1}, {0, 1, 0}};
    case V::top: return {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    case V::bottom: return {{1, 0, 0}, {0, -1, 0}, {0, 0, -1}};
    case V::left: return {{0, -1, 0}, {0, 0, 1}, {-1, 0, 0}};
    case V::right: return {{0, 1, 0}, {0, 0, 1}, {1, 0, 0}};
    case V::iso: break;
  }
  Vec3 toward = normalized({1, -1, 1});
  Vec3 right = normalized(cross({0, 0, 1}, toward));
  return {right, cross(toward, right), toward};
}

/// The camera in model space. For y up the model is seen turned by
/// M: (x, y, z) -> (x, -z, y); dot(M p, c) = dot(p, M^T c).
Camera camera_for(RenderOptions::View view, RenderOptions::Up up) {
  Camera c = camera_for_z_up(view);
  if (up == RenderOptions::Up::y)
    for (Vec3* v : {&c.right, &c.up, &c.toward}) *v = Vec3{v->x, v->z, -v->y};
  return c;
}

/// Model space to image pixels (x right, y down) and depth (larger = nearer).
struct Projection {
  Camera cam;
  double scale = 1, cx = 0, cy = 0, mid_u = 0, mid_v = 0;

  Vec3 operator()(Vec3 p) const {
    return {cx + scale * (dot(p, cam.right) - mid_u), cy - scale * (dot(p, cam.up) - mid_v),
            dot(p, cam.toward)};
  }
};

constexpr std::array<RenderColor, 8> kLinePalette{{{0.85, 0.10, 0.10},
                                                   {0.10, 0.30, 0.90},
                                                   {0.05, 0.60, 0.15},
                                                   {0.95, 0.55, 0.00},
                                                   {0.60, 0.15, 0.75},
                                                   {0.00, 0.65, 0.75},
                                                   {0.90, 0.10, 0.60},
                                                   {0.45, 0.30, 0.10}}};
constexpr std::array<RenderColor, 8> kBandPalette{{{0.55, 0.70, 0.92},
                                                   {0.96, 0.76, 0.50},
                                                   {0.62, 0.86, 0.60},
                                                   {0.92, 0.60, 0.66},
                                                   {0.76, 0.66, 0.92},
                                                   {0.92, 0.90, 0.55},
                                                   {0.60, 0.86, 0.86},
                                                   {0.82, 0.72, 0.62}}};

struct SurfaceDeleter {
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
};
struct ContextDeleter {
  void operator()(cairo_t* c) const { cairo_destroy(c); }
};

/// One face to paint: which mesh, which face, centroid depth.
struct FaceRef {
  double depth;
  uint32_t mesh, face;
};

/// Nearest surface depth per pixel (-inf = background), rasterized at pixel
/// centres from the projected triangles.
class DepthBuffer {
 public:
  DepthBuffer(int w, int h) : w_(w), h_(h), z_(static_cast<size_t>(w) * h, -kInf) {}

  void add_triangle(Vec3 a, Vec3 b, Vec3 c) {
    double area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if (!(std::abs(area) > 1e-12)) return;
    int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x, b.x, c.x}))));
    int x1 = std::min(w_ - 1, static_cast<int>(std::ceil(std::max({a.x, b.x, c.x}))));
    int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y, b.y, c.y}))));
    int y1 = std::min(h_ - 1, static_cast<int>(std::ceil(std::max({a.y, b.y, c.y}))));
    const double inv = 1.0 / area, eps = -1e-9;
    for (int y = y0; y <= y1; ++y) {
      double py = y + 0.5;
      for (int x = x0; x <= x1; ++x) {
        double px = x + 0.5;
        double l0 = ((b.x - px) * (c.y - py) - (b.y - py) * (c.x - px)) * inv;
        double l1 = ((c.x - px) * (a.y - py) - (c.y - py) * (a.x - px)) * inv;
        double l2 = 1.0 - l0 - l1;
        if (l0 < eps || l1 < eps || l2 < eps) continue;
        double z = l0 * a.z + l1 * b.z + l2 * c.z;
        double& slot = z_[static_cast<size_t>(y) * w_ + x];
        slot = std::max(slot, z);
      }
    }
  }

  /// True if the surface is nearer than `depth` + bias at every pixel within
  /// one pixel of (x, y): a point on or next to a silhouette stays visible.
  bool hidden(double x, double y, double depth, double bias) const {
    int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y));
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        int px = ix + dx, py = iy + dy;
        if (px < 0 || py < 0 || px >= w_ || py >= h_) return false;
        if (!(z_[static_cast<size_t>(py) * w_ + px] > depth + bias)) return false;
      }
    return true;
  }

 private:
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  int w_, h_;
  std::vector<double> z_;
};

void check_options(const RenderOptions& o) {
  if (o.width < 1 || o.width > kMaxImageSide || o.height < 1 || o.height > kMaxImageSide)
    throw InvalidInput("render: image size " + std::to_string(o.width) + "x" +
                       std::to_string(o.height) + " is outside 1..16384");
  if (!(o.line_width > 0) || !std::isfinite(o.line_width))
    throw InvalidInput("render: line width must be positive");
  if (!(o.margin >= 0 && o.margin < 0.5)) throw InvalidInput("render: margin must be in [0, 0.5)");
}

void set_color(cairo_t* cr, RenderColor c, double alpha = 1.0) {
  cairo_set_source_rgba(cr, c.r, c.g, c.b, alpha);
}

/// Strokes `pts` (image space) as one open path.
void stroke_run(cairo_t* cr, const std::vector<Vec3>& pts) {
  if (pts.size() < 2) return;
  cairo_move_to(cr, pts[0].x, pts[0].y);
  for (size_t i = 1; i < pts.size(); ++i) cairo_line_to(cr, pts[i].x, pts[i].y);
  cairo_stroke(cr);
}

}  // namespace

RenderColor isoline_color(size_t iso) { return kLinePalette[iso % kLinePalette.size()]; }
RenderColor band_color(size_t band) { return kBandPalette[band % kBandPalette.size()]; }
RenderColor mesh_color() { return {0.80, 0.80, 0.80}; }

const char* render_view_names() { return "iso, front, back, top, bottom, left, right"; }

RenderOptions::View parse_view(std::string_view name) {
  using V = RenderOptions::View;
  static constexpr std::pair<std::string_view, V> kViews[] = {
      {"iso", V::iso},     {"front", V::front}, {"back", V::back},  {"top", V::top},
      {"bottom", V::bottom}, {"left", V::left}, {"right", V::right}};
  for (const auto& [n, v] : kViews)
    if (n == name) return v;
  throw InvalidInput("unknown view \"" + std::string(name) + "\" (valid: " + render_view_names() + ")");
}

RenderOptions::Up parse_up(std::string_view name) {
  if (name == "z") return RenderOptions::Up::z;
  if (name == "y") return RenderOptions::Up::y;
  throw InvalidInput("unknown up axis \"" + std::string(name) + "\" (valid: z, y)");
}

std::pair<int, int> parse_render_size(std::string_view text) {
  auto bad = [&] {
    return InvalidInput("image size \"" + std::string(text) +
                        "\" is not WxH with W and H in 1..16384 (e.g. 1024x768)");
  };
  size_t x = text.find_first_of("xX");
  if (x == std::string_view::npos) throw bad();
  auto parse = [&](std::string_view s) {
    int v = 0;
    auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (s.empty() || ec != std::errc() || p != s.data() + s.size() || v < 1 || v > kMaxImageSide)
      throw bad();
    return v;
  };
  return {parse(text.substr(0, x)), parse(text.substr(x + 1))};
}

namespace {

using Surface = std::unique_ptr<cairo_surface_t, SurfaceDeleter>;

// Draws the scene on a new image surface; `what` names the picture in errors.
Surface draw(const RenderScene& scene, const RenderOptions& opts, const std::string& what) {
  check_options(opts);
  std::vector<const TriangleMesh*> meshes;
  bool banded = !scene.bands.empty();
  if (scene.mesh && banded) throw InvalidInput("render: give a mesh or bands, not both");
  if (scene.mesh) meshes.push_back(scene.mesh);
  for (size_t k = 0; k < scene.bands.size(); ++k) {
    if (!scene.bands[k]) throw InvalidInput("render: band " + std::to_string(k) + " is null");
    meshes.push_back(scene.bands[k]);
  }
  size_t total_faces = 0;
  for (const TriangleMesh* m : meshes) {
    validate_mesh(*m);
    total_faces += m->num_faces();
  }
  size_t total_points = 0;
  for (size_t i = 0; i < scene.polylines.size(); ++i)
    for (const Vec3& p : scene.polylines[i].points) {
      if (!is_finite(p))
        throw InvalidInput("render: polyline " + std::to_string(i) + " has a non-finite point");
      ++total_points;
    }
  if (total_faces == 0 && total_points == 0) throw InvalidInput("render: nothing to draw");

  // Fit the projected extent of every vertex and polyline point.
  Projection proj;
  proj.cam = camera_for(opts.view, opts.up);
  double inf = std::numeric_limits<double>::infinity();
  double u0 = inf, u1 = -inf, v0 = inf, v1 = -inf, d0 = inf, d1 = -inf;
  auto extend = [&](Vec3 p) {
    double u = dot(p, proj.cam.right), v = dot(p, proj.cam.up), d = dot(p, proj.cam.toward);
    u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, v), v1 = std::max(v1, v);
    d0 = std::min(d0, d), d1 = std::max(d1, d);
  };
  for (const TriangleMesh* m : meshes)
    for (uint32_t t : m->triangles) extend(m->vertex(t));
  for (const Polyline& pl : scene.polylines)
    for (const Vec3& p : pl.points) extend(p);
  const double W = opts.width, H = opts.height;
  const double margin = opts.margin * std::min(W, H);
  double du = u1 - u0, dv = v1 - v0;
  double extent = std::max({du, dv, d1 - d0});
  if (!(extent > 0)) extent = 1;  // a single point
  double su = du > 0 ? (W - 2 * margin) / du : inf, sv = dv > 0 ? (H - 2 * margin) / dv : inf;
  proj.scale = std::min(su, sv);
  if (!std::isfinite(proj.scale)) proj.scale = (std::min(W, H) - 2 * margin) / extent;
  proj.cx = W / 2, proj.cy = H / 2, proj.mid_u = (u0 + u1) / 2, proj.mid_v = (v0 + v1) / 2;

  Surface surface(cairo_image_surface_create(CAIRO_FORMAT_ARGB32, opts.width, opts.height));
  if (cairo_surface_status(surface.get()) != CAIRO_STATUS_SUCCESS)
    throw IoError("cannot create a " + std::to_string(opts.width) + "x" +
                  std::to_string(opts.height) + " image for " + what + ": " +
                  cairo_status_to_string(cairo_surface_status(surface.get())));
  std::unique_ptr<cairo_t, ContextDeleter> ctx(cairo_create(surface.get()));
  cairo_t* cr = ctx.get();
  set_color(cr, opts.background);
  cairo_paint(cr);

  size_t work = 0;
  auto check_cancel = [&] {
    if ((++work & 4095) == 0 && opts.cancel && opts.cancel->load(std::memory_order_relaxed)) throw Cancelled();
  };
  // Faces, back to front, and the depth buffer for the isolines.
  DepthBuffer zbuf(opts.width, opts.height);
  std::vector<FaceRef> order;
  order.reserve(total_faces);
  std::vector<std::vector<Vec3>> projected(meshes.size());
  for (uint32_t k = 0; k < meshes.size(); ++k) {
    const TriangleMesh& m = *meshes[k];
    projected[k].resize(m.num_vertices());
    for (size_t v = 0; v < m.num_vertices(); ++v) projected[k][v] = proj(m.vertex(v));
    for (uint32_t f = 0; f < m.num_faces(); ++f) {
      check_cancel();
      const Vec3 &a = projected[k][m.corner(f, 0)], &b = projected[k][m.corner(f, 1)],
                 &c = projected[k][m.corner(f, 2)];
      if (!(norm2(face_area_vector(m, f)) > 0)) continue;  // zero-area face
      zbuf.add_triangle(a, b, c);
      order.push_back({(a.z + b.z + c.z) / 3, k, f});
    }
  }
  std::sort(order.begin(), order.end(), [](const FaceRef& x, const FaceRef& y) {
    if (x.depth != y.depth) return x.depth < y.depth;
    return x.mesh != y.mesh ? x.mesh < y.mesh : x.face < y.face;
  });
  // Light from the upper left, in front of the viewer.
  Vec3 light = normalized(-0.45 * proj.cam.right + 0.55 * proj.cam.up + 1.0 * proj.cam.toward);
  const bool edges = opts.draw_edges && total_faces <= kRenderMaxEdgeFaces;
  cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
  for (const FaceRef& ref : order) {
    check_cancel();
    const TriangleMesh& m = *meshes[ref.mesh];
    Vec3 n = normalized(face_area_vector(m, ref.face));
    if (dot(n, proj.cam.toward) < 0) n = -n;  // two-sided
    double shade = 0.28 + 0.72 * std::max(0.0, dot(n, light));
    RenderColor base = banded ? band_color(ref.mesh) : mesh_color();
    RenderColor c{base.r * shade, base.g * shade, base.b * shade};
    const Vec3 &a = projected[ref.mesh][m.corner(ref.face, 0)],
               &b = projected[ref.mesh][m.corner(ref.face, 1)],
               &d = projected[ref.mesh][m.corner(ref.face, 2)];
    cairo_move_to(cr, a.x, a.y);
    cairo_line_to(cr, b.x, b.y);
    cairo_line_to(cr, d.x, d.y);
    cairo_close_path(cr);
    set_color(cr, c);
    // A thin stroke in the fill colour closes the antialiasing seams.
    cairo_set_line_width(cr, 0.6);
    cairo_fill_preserve(cr);
    if (edges) {
      cairo_stroke_preserve(cr);
      cairo_set_source_rgba(cr, 0.1, 0.1, 0.1, 0.35);
      cairo_set_line_width(cr, 0.5);
    }
    cairo_stroke(cr);
  }

  // Isolines: pieces of at most kPiece pixels, each visible or hidden by the
  // depth of its midpoint; consecutive pieces alike are stroked as one path.
  constexpr double kPiece = 3.0;
  constexpr int kMaxPieces = 4096;
  const double bias = 2e-3 * extent;
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  cairo_set_line_width(cr, opts.line_width);
  const double dashes[] = {4.0 * opts.line_width, 3.0 * opts.line_width};
  for (const Polyline& pl : scene.polylines) {
    size_t n = pl.points.size();
    if (n == 0) continue;
    RenderColor col = isoline_color(pl.iso);
    std::vector<Vec3> run;
    bool run_hidden = false;
    auto flush = [&] {
      if (run.size() >= 2 && (!run_hidden || opts.dim_hidden_lines)) {
        set_color(cr, col, run_hidden ? 0.25 : 1.0);
        cairo_set_dash(cr, dashes, run_hidden ? 2 : 0, 0);
        stroke_run(cr, run);
      }
      run.clear();
    };
    size_t segments = pl.closed ? n : n - 1;
    if (n == 1) segments = 0;
    for (size_t s = 0; s < segments; ++s) {
      check_cancel();
      Vec3 p = pl.points[s], q = pl.points[(s + 1) % n];
      Vec3 pp = proj(p), pq = proj(q);
      double len = std::hypot(pq.x - pp.x, pq.y - pp.y);
      int pieces = std::clamp(static_cast<int>(std::ceil(len / kPiece)), 1, kMaxPieces);
      for (int i = 0; i < pieces; ++i) {
        Vec3 a = lerp(pp, pq, static_cast<double>(i) / pieces);
        Vec3 b = lerp(pp, pq, static_cast<double>(i + 1) / pieces);
        Vec3 mid = lerp(a, b, 0.5);
        bool hidden = zbuf.hidden(mid.x, mid.y, mid.z, bias);
        if (run.empty() || hidden != run_hidden) {
          Vec3 start = run.empty() ? a : run.back();
          flush();
          run_hidden = hidden;
          run.push_back(start);
        }
        run.push_back(b);
      }
    }
    flush();
    cairo_set_dash(cr, nullptr, 0, 0);
    if (n == 1) {  // a lone point: a dot
      Vec3 p = proj(pl.points[0]);
      bool hidden = zbuf.hidden(p.x, p.y, p.z, bias);
      if (!hidden || opts.dim_hidden_lines) {
        set_color(cr, col, hidden ? 0.25 : 1.0);
        cairo_arc(cr, p.x, p.y, opts.line_width, 0, 2 * M_PI);
        cairo_fill(cr);
      }
    }
  }

  cairo_surface_flush(surface.get());
  const cairo_status_t st = cairo_status(cr);
  if (st != CAIRO_STATUS_SUCCESS)
    throw IoError("cannot draw " + what + ": " + cairo_status_to_string(st));
  return surface;
}

cairo_status_t append_png_bytes(void* closure, const unsigned char* data, unsigned int length) {
  static_cast<std::string*>(closure)->append(reinterpret_cast<const char*>(data), length);
  return CAIRO_STATUS_SUCCESS;
}

}  // namespace

void render_png(const RenderScene& scene, const std::string& png_path, const RenderOptions& opts) {
  const Surface surface = draw(scene, opts, png_path);
  const cairo_status_t st = cairo_surface_write_to_png(surface.get(), png_path.c_str());
  if (st != CAIRO_STATUS_SUCCESS)
    throw IoError("cannot write PNG " + png_path + ": " + cairo_status_to_string(st));
}

std::string render_png_bytes(const RenderScene& scene, const RenderOptions& opts) {
  const Surface surface = draw(scene, opts, "the picture");
  std::string png;
  const cairo_status_t st = cairo_surface_write_to_png_stream(surface.get(), append_png_bytes, &png);
  if (st != CAIRO_STATUS_SUCCESS)
    throw IoError(std::string("cannot encode the picture as PNG: ") + cairo_status_to_string(st));
  return png;
}

}  // namespace isoslice
