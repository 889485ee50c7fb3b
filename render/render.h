// Pictures of the results: a shaded view of a mesh (or of the bands of a
// slice, in distinct colours) with the isolines on top, as PNG (a file or
// bytes in memory) with cairo.
//
// The projection is orthographic along the chosen view and fitted to the
// projected extent of everything drawn, with a margin. Faces are filled flat
// (Lambert, fixed light, two-sided) in painter's-algorithm order: sorted back
// to front by the depth of their centroids. Isolines are drawn last; each
// segment is split into pieces of a few pixels, and a piece whose midpoint
// lies behind the surface (tested against a depth buffer rasterized from the
// triangles at the image resolution) is drawn dimmed and dashed, or left out.
#pragma once

#include <atomic>
#include <cstddef>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/isolines.h"
#include "core/mesh.h"

namespace isoslice {

/// An RGB colour, components in [0, 1].
struct RenderColor {
  double r = 0, g = 0, b = 0;
};

struct RenderOptions {
  int width = 1024, height = 768;  ///< Image size in pixels (1..16384 each).
  /// Camera direction. With z up: front looks along +y (camera at -y), back
  /// along -y, left along +x (camera at -x), right along -x, top down -z
  /// (x to the right, y up in the image), bottom up +z (x right, -y up), and
  /// iso from (1, -1, 1) towards the origin.
  enum class View { iso, front, back, top, bottom, left, right } view = View::iso;
  /// The model axis that points up in the views above: z (default), or y as
  /// in many scanned meshes (the Stanford bunny); with y up the views are
  /// those of the model turned so that its +y becomes +z and its +z becomes -y.
  enum class Up { z, y } up = Up::z;
  bool dim_hidden_lines = true;  ///< Isoline pieces behind the surface: true = drawn with
                                 ///< alpha 0.25 and dashed, false = not drawn.
  bool draw_edges = true;        ///< Thin dark triangle edges (never above kRenderMaxEdgeFaces
                                 ///< faces in total).
  double line_width = 2.0;       ///< Isoline width in pixels.
  double margin = 0.05;          ///< Free border on each side, as a fraction of min(width, height).
  RenderColor background{1, 1, 1};
  /// If set and it becomes true: throws Cancelled (checked every few
  /// thousand faces or segments, so a large picture stops promptly).
  const std::atomic<bool>* cancel = nullptr;
};

/// Above this many faces the triangle edges are not drawn.
inline constexpr size_t kRenderMaxEdgeFaces = 20000;

/// What to draw: `mesh` in grey, or `bands` (a slice's pieces, band k in
/// band_color(k)); not both. Polylines in isoline_color(polyline.iso).
struct RenderScene {
  const TriangleMesh* mesh = nullptr;
  std::vector<const TriangleMesh*> bands;
  std::vector<Polyline> polylines;
};

/// Renders the scene to a PNG file at `png_path`.
/// Throws InvalidInput for an invalid mesh (validate_mesh), a null band,
/// both a mesh and bands, a scene with nothing to draw, non-finite polyline
/// points or out-of-range options; IoError naming the path if the PNG
/// cannot be written.
void render_png(const RenderScene& scene, const std::string& png_path, const RenderOptions& opts = {});

/// The same picture as PNG bytes in memory (cairo's stream writer), for a
/// service that sends it on. Throws as render_png; IoError if encoding fails.
std::string render_png_bytes(const RenderScene& scene, const RenderOptions& opts = {});

/// Parses a view name ("iso", "front", "back", "top", "bottom", "left",
/// "right"). Throws InvalidInput naming the text and the valid names.
RenderOptions::View parse_view(std::string_view name);

/// Parses an up axis name ("z" or "y"). Throws InvalidInput otherwise.
RenderOptions::Up parse_up(std::string_view name);

/// The valid view names, for messages and help: "iso, front, back, top, bottom, left, right".
const char* render_view_names();

/// Parses an image size "WxH" (e.g. "1024x768", each 1..16384). Throws
/// InvalidInput otherwise.
std::pair<int, int> parse_render_size(std::string_view text);

/// Line colour of isovalue index `iso` (a fixed palette of saturated colours,
/// repeating after 8).
RenderColor isoline_color(size_t iso);

/// Unshaded fill colour of band `band` (a fixed pastel palette, repeating
/// after 8).
RenderColor band_color(size_t band);

/// Unshaded fill colour of a plain mesh (light grey).
RenderColor mesh_color();

}  // namespace isoslice
