// Geodesic distance on the mesh surface from one or more sources (the
// paper's Figure 13), as a Field.
//
// Two methods:
//  - exact: the Xin-Wang window propagation ([XW09]) of CGAL's
//    Surface_mesh_shortest_path. The sequence tree is built once for all
//    sources in the constructor; every query is then located on its context
//    face and answered exactly (up to floating point) for the polyhedral
//    surface. The gradient is the unit direction of the last straight leg of
//    the shortest path, taken from an exact unfolding (see evaluate()).
//  - heat: CGAL's heat method (Crane et al.) gives approximate distances at
//    the vertices only, fast; inside faces they are interpolated by
//    VertexValuesField's cubic (default, gradients estimated over the
//    one-ring) or linearly. Accuracy against the exact polyhedral distance,
//    measured: within 6% of the distance plus 1.5 edge lengths (5.3% on a
//    uniform grid, 4% on an icosphere), so it is for previews and large
//    meshes, not for answers.
//
// With several sources the field is the minimum distance to any of them.
//
// Mesh requirements (both methods): a manifold, consistently oriented
// triangle mesh without repeated corners or zero-area faces. Boundaries and
// several connected components are fine; points on a component without a
// source get +infinity (the core counts them as undefined and skips them).
// Anything else throws InvalidInput at construction: the unfolding needs a
// well-defined neighbour across every edge. Repair (split non-manifold
// vertices, orient) before building the field.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "core/field.h"
#include "core/mesh.h"
#include "core/vec.h"

namespace isoslice {

/// A geodesic source: a mesh vertex, or a point on a face given by
/// barycentric coordinates with respect to the face's corners in the order
/// of TriangleMesh::triangles (barycentric.x weights corner 0).
struct GeodesicSource {
  enum class Kind { vertex, surface_point };
  Kind kind = Kind::vertex;
  uint32_t vertex = 0;    ///< Kind::vertex: vertex id.
  uint32_t face = 0;      ///< Kind::surface_point: face id.
  Vec3 barycentric;       ///< Kind::surface_point: (b0, b1, b2), each >= 0, summing to 1.

  static GeodesicSource at_vertex(uint32_t v) { return {Kind::vertex, v, 0, {}}; }
  static GeodesicSource on_face(uint32_t f, Vec3 b) { return {Kind::surface_point, 0, f, b}; }
};

struct GeodesicOptions {
  enum class Method {
    exact,  ///< CGAL Surface_mesh_shortest_path (Xin-Wang): exact on the polyhedron.
    heat,   ///< CGAL heat method at vertices, linear inside faces: approximate, fast.
  };
  Method method = Method::exact;
  /// Heat method only: solve on an intrinsic Delaunay triangulation of the
  /// mesh (CGAL's Intrinsic_Delaunay mode), which is markedly more accurate
  /// on meshes with obtuse triangles. false = use the mesh as is (Direct).
  bool heat_intrinsic_delaunay = true;
  /// Heat method only: how the vertex distances are interpolated inside
  /// faces.
  enum class Interpolation {
    linear,  ///< Barycentric; gradient constant per face (PLM-like isolines).
    cubic,   ///< VertexValuesField's cubic Bezier triangle (C0) with vertex
             ///< gradients fitted by its default least-squares surface fit,
             ///< so isolines curve inside faces. Default.
  };
  Interpolation heat_interpolation = Interpolation::cubic;
};

/// Timings and sizes of the construction, for stats and benchmarks.
struct GeodesicBuildInfo {
  double mesh_seconds = 0;   ///< Checking the mesh and building the half-edge mesh.
  double solve_seconds = 0;  ///< exact: building the sequence tree; heat: the solve.
  size_t sources = 0;
  size_t heat_exact_fallbacks = 0;  ///< Heat solves that failed (a distance beyond any
                                    ///< path along edges) and took the exact vertex distances.
};

/// Geodesic distance from `sources` on a triangle mesh; see the file comment.
/// Thread-safe: evaluate() and range() only read state built in the
/// constructor (for the exact method this relies on CGAL 5.5's
/// Surface_mesh_shortest_path queries being read-only once the tree is
/// built, which we checked in its source; with another CGAL version queries
/// are serialized behind a mutex).
class GeodesicDistanceField : public Field {
 public:
  /// Builds the field; the mesh is copied (the field does not refer to it
  /// afterwards). Cost: exact method O(n^2) worst case, in practice about
  /// O(n^1.5) for the sequence tree; heat method one sparse factorization.
  /// Throws InvalidInput for
  ///  - an invalid mesh (see validate_mesh) or an empty one;
  ///  - a face with a repeated corner or zero area, an edge shared by more
  ///    than two faces, two faces with opposite orientation across an edge,
  ///    or a non-manifold vertex (two fans touching at one vertex);
  ///  - an empty source list;
  ///  - a source vertex out of range ("geodesic source 3: vertex 99999 of
  ///    5000") or on no face, a source face out of range, barycentric
  ///    coordinates that are negative, non-finite or do not sum to 1 (within
  ///    1e-9);
  ///  - with the heat method, a surface-point source (the heat method only
  ///    takes vertex sources: use a vertex or the exact method).
  GeodesicDistanceField(const TriangleMesh& mesh, std::vector<GeodesicSource> sources,
                        const GeodesicOptions& opts = {});
  ~GeodesicDistanceField() override;
  GeodesicDistanceField(GeodesicDistanceField&&) noexcept;
  GeodesicDistanceField& operator=(GeodesicDistanceField&&) noexcept;

  /// Distance and its 3D gradient at each point. `faces[i]` must be a face
  /// the point lies on: the point is projected onto that face's plane and its
  /// barycentric coordinates clamped into the triangle (so points off the
  /// face are evaluated at the nearest point of the triangle's plane region,
  /// clamped). Coordinates below 1e-13 are snapped to 0 so that points on
  /// edges and vertices are treated as such by the exact method.
  ///
  /// Gradient (exact method): the unit vector, in the plane of faces[i],
  /// along the last straight leg of the shortest path (pointing away from
  /// the source). It is found by unfolding the faces the path crosses, from
  /// the query's face up to the path's last bend (a mesh vertex) or the
  /// source, into the plane of faces[i]; so it is exact even when the path's
  /// first edge crossing is arbitrarily close to the point. At a source the
  /// gradient is 0; at a mesh vertex (where the distance is not
  /// differentiable) it is the direction from the path's next point.
  /// Gradient (heat method): the exact gradient of the interpolant in the
  /// face plane (constant per face for linear).
  ///
  /// Points with no face context (faces empty, or kNoFace) get NaN with the
  /// exact method and with heat + linear: a geodesic distance needs to know
  /// where on the surface the point is. Heat + cubic evaluates them at the
  /// nearest face (VertexValuesField's AABB tree). A face id out of range
  /// gives NaN. Points unreachable from every
  /// source (another connected component) get +infinity and a zero gradient.
  /// Throws InvalidInput if the span sizes disagree. Thread-safe.
  void evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                std::span<double> values, std::span<Vec3> gradients) const override;

  /// exact and heat + linear: nullopt. No cheap bound from a box alone is
  /// tight enough to help (the box does not say which faces it meets; the
  /// global bound [straight-line distance to the box, max vertex distance +
  /// longest edge] never tightens and made the core's hidden-loop search 6x
  /// slower on elephant.off for the same output). heat + cubic:
  /// VertexValuesField::range (the Bezier control-point hull of the faces
  /// meeting the box).
  std::optional<Interval> range(const Box3& box) const override;

  /// "geodesic distance (exact) from N sources", or "(heat, cubic)" /
  /// "(heat, linear)".
  std::string description() const override;

  /// Distance at every mesh vertex (exact or heat, per the method); +infinity
  /// at vertices unreachable from every source, and at isolated vertices.
  const std::vector<double>& vertex_distances() const;
  /// The sources as given.
  const std::vector<GeodesicSource>& sources() const;
  const GeodesicOptions& options() const;
  const GeodesicBuildInfo& build_info() const;
  /// Number of exact-method gradients that fell back to the direction from
  /// the next path point because the unfolding did not apply (queries at
  /// vertices, paths leaving through the far side of an edge query). For
  /// tests and diagnostics.
  size_t gradient_fallbacks() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Parses a list of geodesic sources for the CLI. Format, line by line:
///  - `v ID`                  a vertex source;
///  - `f FACE b0 b1 b2`       a point on face FACE with barycentric
///                            coordinates (b0, b1, b2) w.r.t. its corners;
///  - `ID, ID, ...` or `ID ID ...`  one or more vertex ids (a line starting
///                            with a digit), separated by commas and/or
///                            whitespace; so "12,57,300" on its own is valid.
///  - `#` starts a comment to the end of the line; blank lines are skipped.
/// Ids are non-negative decimal integers below 2^32 - 1; ranges are checked
/// against the mesh by GeodesicDistanceField, barycentric sums too.
/// Throws InvalidInput naming the line, e.g. "geodesic sources line 3:
/// expected 'v ID', 'f FACE b0 b1 b2' or a list of vertex ids, got 'x 1'",
/// and for a text with no source at all.
std::vector<GeodesicSource> parse_geodesic_sources(std::string_view text);

}  // namespace isoslice
