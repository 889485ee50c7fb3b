// Per-vertex samples: a field given by one value per mesh vertex (and
// optionally one 3D gradient per vertex), interpolated inside each face.
//
// Interpolation (VertexValuesOptions::interpolation):
//  - linear: barycentric interpolation of the three corner values, the field
//    of the piecewise-linear method (PLM). Gradient: the face's constant
//    in-plane gradient.
//  - cubic (default): a cubic Bézier triangle per face. Its corner control
//    points are the vertex values; the two control points on edge (a, b) are
//    f_a + g_a·(P_b - P_a)/3 and f_b + g_b·(P_a - P_b)/3, so the value along an
//    edge depends only on that edge's two vertices (the interpolant is C0
//    across edges and the core's shared edge samples agree between the two
//    faces); it is not C1 across edges. The centre control point follows the
//    quadratic-precision rule b111 = (sum of edge points)/4 - (sum of corner
//    values)/6, so the interpolant reproduces every quadratic exactly when
//    the vertex gradients are exact. The gradient returned is the exact
//    gradient of the interpolant in the face plane.
//
// Vertex gradients: given by the caller (any 3D vectors; only their
// components along the edges are used), or estimated by least squares over
// each vertex's neighbours (VertexValuesOptions::gradient_fit):
//  - surface_polynomial (default): the two-ring of the vertex (three-ring
//    where the two-ring has fewer than 18 vertices, e.g. on the boundary) is
//    expressed in the vertex's tangent plane (area-weighted vertex normal,
//    face normals sign-aligned) and a cubic in u, v (9 terms, no constant)
//    is fitted to the value differences by least squares weighted 1/r^4
//    (r = 3D distance relative to the one-ring's RMS edge length; points
//    more than twice as far off the tangent plane as along it, as across a
//    fold or from the far side of a thin part, are left out: they are not on
//    the height function the fit assumes).
//    The gradient is its linear part (tangential, no normal component):
//    third-order accurate for a smooth function on a planar region, which
//    makes cubic interpolation fourth order there like with exact gradients.
//    Where the cubic system has fewer than 12 points or is singular the fit
//    drops to a quadratic (5 terms), then to linear u, v (minimum norm, i.e.
//    only the directions the neighbours span). On planar pieces this
//    reproduces a linear function exactly; on curved meshes a 3D linear
//    field a·p is reproduced only to O(h^2 |a·n| / R), because values alone
//    cannot tell the field's normal derivative from the surface's curvature
//    and the fit treats the data as a function on the surface (right for
//    data that lives on the surface, such as geodesic distance).
//  - ambient_linear: a 3D linear fit g·(P_j - P_i) = f_j - f_i over the
//    one-ring (directions the ring does not span get 0). Reproduces any 3D
//    linear field exactly on any mesh, but is only first-order accurate on
//    curved meshes.
//  Isolated vertices (no neighbours) get a zero gradient; they lie in no face,
//  so their value is never used. Degenerate neighbourhoods (all neighbours
//  coincide with the vertex, zero vertex normal) fall back to ambient_linear,
//  then to zero.
//
// Face context: evaluate() uses faces[i] when given. With kNoFace (or an
// empty `faces` span) the nearest non-degenerate face is found with an AABB
// tree, built once on first use (thread-safe), and the interpolant is
// evaluated at the closest point of that face. A point given with its face is
// expressed in barycentric coordinates of its projection onto the face's
// plane; it is not clamped into the face, so points slightly outside
// (rounding) extrapolate smoothly. Zero-area faces
// are evaluated along their longest edge (the point projected onto it).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/field.h"
#include "core/mesh.h"
#include "core/vec.h"

namespace isoslice {

struct VertexValuesOptions {
  enum class Interpolation {
    linear,  ///< Barycentric (PLM's field).
    cubic,   ///< Cubic Bézier triangle from values and gradients (C0, quadratic precision).
  };
  enum class GradientFit {
    surface_polynomial,  ///< Tangent-plane cubic least squares over the two-ring (default).
    ambient_linear,     ///< 3D linear least squares over the one-ring (exact for 3D linear).
  };
  Interpolation interpolation = Interpolation::cubic;
  GradientFit gradient_fit = GradientFit::surface_polynomial;  ///< Used only without gradients.
  std::string name;  ///< Optional name for description(), e.g. the file it came from.
};

/// A field given by per-vertex samples on a triangle mesh. The mesh geometry
/// (positions and triangles) and the samples are copied: the arguments may be
/// destroyed after construction. Thread-safe for concurrent const calls.
class VertexValuesField : public Field {
 public:
  /// `values`: mesh.num_vertices() finite values. `gradients`: empty (then
  /// estimated, see the file comment) or mesh.num_vertices() finite 3D
  /// vectors. Throws InvalidInput for an invalid mesh (validate_mesh), a
  /// wrong count ("vertex values: 99 values for 100 vertices", "vertex
  /// gradients: 3 gradients for 100 vertices") or a non-finite entry
  /// ("vertex values: value 7 is NaN", "vertex gradients: gradient 3 is not
  /// finite"). Linear interpolation ignores gradients (none are estimated).
  VertexValuesField(const TriangleMesh& mesh, std::vector<double> values,
                    std::vector<Vec3> gradients = {}, const VertexValuesOptions& opts = {});
  ~VertexValuesField() override;
  VertexValuesField(VertexValuesField&&) noexcept;
  VertexValuesField& operator=(VertexValuesField&&) noexcept;

  /// Value and gradient of the interpolant at each point, in the face
  /// faces[i] (or the nearest face when faces is empty or faces[i] ==
  /// kNoFace). Throws InvalidInput if the span sizes disagree or a face id is
  /// neither kNoFace nor below num_faces(). With kNoFace on a mesh without
  /// faces the value is NaN. Non-finite points give NaN.
  void evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                std::span<double> values, std::span<Vec3> gradients) const override;
  /// Conservative bound of the interpolant on the part of the surface inside
  /// `box`: the hull of the Bézier control points (linear: corner values) of
  /// every non-degenerate face that meets the box (convex hull property).
  /// Uses the AABB tree (built on first use). nullopt if no face meets the
  /// box. Points off the surface are not covered.
  std::optional<Interval> range(const Box3& box) const override;
  /// "vertex values (cubic, estimated gradients, N vertices)" or with the name.
  std::string description() const override;

  /// The vertex gradients used by the cubic interpolant (given or estimated);
  /// empty for linear interpolation.
  const std::vector<Vec3>& vertex_gradients() const;
  /// The vertex values as given.
  const std::vector<double>& vertex_values() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Per-vertex gradients by least squares over each vertex's neighbourhood,
/// as described in the file comment (`fit` selects the model). `values` has
/// mesh.num_vertices() entries. Returns one gradient per vertex. Throws
/// InvalidInput for an invalid mesh or a wrong value count.
std::vector<Vec3> estimate_vertex_gradients(
    const TriangleMesh& mesh, std::span<const double> values,
    VertexValuesOptions::GradientFit fit = VertexValuesOptions::GradientFit::surface_polynomial);

/// Reads one value per line from a text file. '#' starts a comment to the end
/// of the line; blank lines are skipped; every other line holds exactly one
/// finite number. Throws IoError if the file cannot be read, InvalidInput for
/// a line that does not parse ("values.txt:12: expected one number, got
/// 'abc'"), a non-finite number (with its line) or a count different from
/// `expected` ("values.txt: 99 values for 100 vertices"). PLY vertex
/// properties are not read.
std::vector<double> read_vertex_values(const std::string& path, size_t expected);

/// read_vertex_values on content already in memory: the same rules and
/// messages, with `name` in place of the path (no IoError).
std::vector<double> parse_vertex_values(std::string_view data, size_t expected,
                                        const std::string& name);

}  // namespace isoslice
