// Distance to a reference triangle mesh (the paper's Figure 11): the signed
// distance field of one mesh, contoured on another.
//
// Closest points come from a CGAL AABB tree over the reference triangles.
// The sign comes from the generalized winding number w(p) of the reference
// (Jacobson et al. 2013: the sum of the solid angles of all triangles seen
// from p, over 4 pi), so that open, non-manifold and self-intersecting meshes
// get a sensible inside: p is inside if w(p) > 0.5, and inside is negative.
//
// Winding number evaluation (Barill et al. 2018, "fast winding numbers"): a
// BVH over the triangles stores, per node, the area-weighted centre p~, the
// radius r of the node around p~, and the moments of the node's area vectors
// up to order 2. A node whose centre is farther than beta * r from the query
// is taken from its Taylor expansion (dipole, first and second order terms);
// nearer nodes are opened, and leaves near the query are summed exactly
// (van Oosterom-Strackee solid angle). A node's truncation error falls as
// (r/d)^(order+1) relative to its dipole term. Measured maximum absolute
// winding-number errors (300 points around a unit-size mesh; see
// tests/fields_mesh_distance_test.cpp): order 2 gives 4e-3 at beta = 2 (the
// default), 6e-4 at beta = 3, 2e-4 at beta = 4, 1e-5 at beta = 8; orders 0
// and 1 give about 4e-2 and 6e-2 at beta = 2. The sign only needs w on the
// right side of 0.5: far from it (w is 0 or 1 up to that error) except near
// the virtual surface that closes a hole, where the inside is ambiguous
// anyway. Cost: the AABB closest-point query dominates; the winding number
// adds roughly 20% at beta = 2 and 50% at beta = 3 (timings in the test).
// beta = infinity gives the exact O(F) sum.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>

#include "core/field.h"
#include "core/mesh.h"

namespace isoslice {

struct MeshDistanceOptions {
  /// true: signed distance, negative inside (winding number > 0.5).
  /// false: unsigned distance |p - q|.
  bool signed_distance = true;
  /// Far-field acceptance of the winding-number BVH: a node of radius r is
  /// expanded when the query is farther than beta * r from its centre. Must be
  /// > 1; larger is more accurate and slower; infinity = exact sum over all
  /// triangles (O(F) per query).
  double winding_beta = 2.0;
  /// Order of the far-field expansion: 0 (dipole), 1 or 2.
  int winding_order = 2;
  /// Largest number of triangles in a BVH leaf (>= 1).
  int leaf_size = 8;
  /// Name used in description() and error messages, e.g. the file name.
  std::string name;
};

/// Closest point of the reference mesh to a query.
struct MeshClosestPoint {
  Vec3 point;              ///< Closest point on the reference surface.
  uint32_t face = kNoFace; ///< Face of the reference mesh it lies on (original face id).
  double distance = 0;     ///< |p - point|.
};

/// The (signed) distance to a reference triangle mesh.
///
/// Value: d(p) = s(p) * |p - q(p)|, q the closest point on the reference and
/// s = -1 if the winding number at p exceeds 0.5, else +1 (s = +1 for the
/// unsigned option).
/// Gradient: s * (p - q) / |p - q|. Where p lies on the reference surface
/// (|p - q| == 0) the value is 0 and the gradient is the closest triangle's
/// unit normal (the gradient of the signed distance from the outside, with
/// the sign taken as +1: the winding number is 0.5 there and undefined).
///
/// Degenerate reference triangles (zero area, up to rounding: twice the area
/// below 1e-14 times the squared longest edge) are ignored by both the
/// distance and the winding number; they are counted in degenerate_faces().
/// Thread-safe: all acceleration structures are built in the constructor and
/// the const methods only read them.
class MeshDistanceField : public Field {
 public:
  /// Builds the AABB tree and the winding-number BVH over `reference`.
  /// Throws InvalidInput if the mesh is invalid (validate_mesh), has no
  /// non-degenerate triangle, or the options are out of range; messages name
  /// opts.name (or "reference mesh").
  explicit MeshDistanceField(const TriangleMesh& reference, MeshDistanceOptions opts = {});
  ~MeshDistanceField() override;
  MeshDistanceField(MeshDistanceField&&) noexcept;
  MeshDistanceField& operator=(MeshDistanceField&&) noexcept;

  /// Value and gradient at each point (see the class comment); `faces` is
  /// ignored (may be empty). Throws InvalidInput if the span sizes disagree.
  /// Non-finite points give NaN values and gradients.
  void evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                std::span<double> values, std::span<Vec3> gradients) const override;

  /// Conservative bound from the 1-Lipschitz property of the distance:
  /// |d(p)| lies within |d(centre)| +- r, r = half the box diagonal (plus a
  /// few ulps). Unsigned, or signed on a closed, consistently oriented
  /// reference (where the sign changes only across the surface, so d is
  /// 1-Lipschitz): [d(centre) - r, d(centre) + r], clamped at 0 if unsigned.
  /// Signed on an open reference the sign may jump across the virtual surface
  /// closing a hole, so the bound is [-(|d(c)| + r), |d(c)| + r].
  std::optional<Interval> range(const Box3& box) const override;

  /// "signed distance to <name> (<F> faces)" or "unsigned distance to ...".
  std::string description() const override;

  /// Closest point on the reference surface (ties: the AABB tree's choice).
  MeshClosestPoint closest_point(Vec3 p) const;
  /// Generalized winding number of the reference at p, from the BVH with the
  /// options' accuracy (about 1 inside a closed outward mesh, 0 outside).
  double winding_number(Vec3 p) const;
  /// The exact winding number (sum over all triangles, O(F)); for tests.
  double winding_number_exact(Vec3 p) const;

  /// Reference triangles used (non-degenerate).
  size_t num_faces() const;
  /// Reference triangles ignored as degenerate.
  size_t degenerate_faces() const;
  /// True if every directed edge of the used triangles is matched by an
  /// opposite one (closed and consistently oriented, non-manifold allowed).
  bool closed() const;
  const MeshDistanceOptions& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Reads the reference mesh with read_mesh and builds the field; opts.name
/// defaults to the path. Throws IoError if the file cannot be opened or read,
/// InvalidInput if it is malformed, empty or has no usable triangle; every
/// message names the file.
std::unique_ptr<MeshDistanceField> load_mesh_distance_field(const std::string& path,
                                                            MeshDistanceOptions opts = {});

}  // namespace isoslice
