// The indexed triangle mesh every algorithm in core/ works on.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/vec.h"

namespace isoslice {

/// An indexed triangle soup. Nothing is assumed about topology: open,
/// non-manifold, inconsistently oriented and self-intersecting meshes are all
/// valid input, and every triangle is processed on its own.
struct TriangleMesh {
  std::vector<double> positions;    ///< 3 * num_vertices(): x, y, z per vertex, model units.
  std::vector<uint32_t> triangles;  ///< 3 * num_faces(): vertex ids, counter-clockwise seen
                                    ///< from the face normal.

  /// Optional per-vertex attributes kept by the readers and interpolated by
  /// the cutter. Each is either empty or sized as stated.
  std::vector<double> normals;  ///< 3 * num_vertices() or empty.
  std::vector<double> uvs;      ///< 2 * num_vertices() or empty.
  std::vector<float> colors;    ///< 4 * num_vertices() (RGBA in [0,1]) or empty.

  size_t num_vertices() const { return positions.size() / 3; }
  size_t num_faces() const { return triangles.size() / 3; }
  Vec3 vertex(size_t v) const { return {positions[3 * v], positions[3 * v + 1], positions[3 * v + 2]}; }
  /// Vertex id of corner k (0, 1, 2) of face f.
  uint32_t corner(size_t f, int k) const { return triangles[3 * f + k]; }
};

/// Throws InvalidInput unless the arrays are consistent: sizes are multiples
/// of 3, every index is below num_vertices(), coordinates are finite, and the
/// attribute arrays are empty or of the documented size. Messages name the
/// offending face or vertex, e.g. "face 12 references vertex 99 of 50".
void validate_mesh(const TriangleMesh& mesh);

/// Largest |coordinate| the geometric algorithms accept: beyond it, products
/// in their predicates overflow (CGAL's exact fallback would abort).
inline constexpr double kMaxGeometricCoordinate = 1e30;

/// Throws InvalidInput naming the first vertex with a coordinate beyond
/// +-kMaxGeometricCoordinate. The readers accept such values; the isoline
/// and cutting algorithms call this first.
void check_coordinate_range(const TriangleMesh& mesh);

/// Axis-aligned bounding box of the vertices (zero box for an empty mesh).
Box3 bounding_box(const TriangleMesh& mesh);

/// Maps the mesh uniformly (one scale for all axes) so that its bounding box
/// is centred at the origin and its longest side spans [-1, 1], as the paper
/// normalizes its inputs. Normals are left as they are (a uniform scale keeps
/// directions).
void normalize_to_unit_cube(TriangleMesh& mesh);

/// Twice the area vector of face f: cross(p1 - p0, p2 - p0).
Vec3 face_area_vector(const TriangleMesh& mesh, size_t f);

/// Total surface area.
double surface_area(const TriangleMesh& mesh);

}  // namespace isoslice
