#include "core/mesh.h"

#include <algorithm>
#include <cmath>

#include "core/errors.h"

namespace isoslice {

void validate_mesh(const TriangleMesh& mesh) {
  if (mesh.positions.size() % 3 != 0)
    throw InvalidInput("mesh positions: " + std::to_string(mesh.positions.size()) +
                       " values is not a multiple of 3");
  if (mesh.triangles.size() % 3 != 0)
    throw InvalidInput("mesh triangles: " + std::to_string(mesh.triangles.size()) +
                       " indices is not a multiple of 3");
  const size_t nv = mesh.num_vertices();
  for (size_t v = 0; v < nv; ++v) {
    if (!is_finite(mesh.vertex(v)))
      throw InvalidInput("vertex " + std::to_string(v) + " has a non-finite coordinate");
  }
  const size_t nf = mesh.num_faces();
  for (size_t f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      uint32_t v = mesh.corner(f, k);
      if (v >= nv)
        throw InvalidInput("face " + std::to_string(f) + " references vertex " +
                           std::to_string(v) + " of " + std::to_string(nv));
    }
  }
  auto check_attr = [&](size_t size, size_t per, const char* name) {
    if (size != 0 && size != per * nv)
      throw InvalidInput(std::string("vertex ") + name + ": " + std::to_string(size) +
                         " values for " + std::to_string(nv) + " vertices (expected " +
                         std::to_string(per * nv) + ")");
  };
  check_attr(mesh.normals.size(), 3, "normals");
  check_attr(mesh.uvs.size(), 2, "uvs");
  check_attr(mesh.colors.size(), 4, "colors");
}

void check_coordinate_range(const TriangleMesh& mesh) {
  for (size_t i = 0; i < mesh.positions.size(); ++i)
    if (std::abs(mesh.positions[i]) > kMaxGeometricCoordinate)
      throw InvalidInput("vertex " + std::to_string(i / 3) +
                         " has a coordinate beyond +-1e30 (the geometric predicates would overflow)");
}

Box3 bounding_box(const TriangleMesh& mesh) {
  Box3 box;
  const size_t nv = mesh.num_vertices();
  if (nv == 0) return box;
  box.lo = box.hi = mesh.vertex(0);
  for (size_t v = 1; v < nv; ++v) {
    Vec3 p = mesh.vertex(v);
    box.lo = {std::min(box.lo.x, p.x), std::min(box.lo.y, p.y), std::min(box.lo.z, p.z)};
    box.hi = {std::max(box.hi.x, p.x), std::max(box.hi.y, p.y), std::max(box.hi.z, p.z)};
  }
  return box;
}

void normalize_to_unit_cube(TriangleMesh& mesh) {
  Box3 box = bounding_box(mesh);
  Vec3 center = 0.5 * (box.lo + box.hi);
  Vec3 ext = box.hi - box.lo;
  double longest = std::max({ext.x, ext.y, ext.z});
  double scale = longest > 0 ? 2.0 / longest : 1.0;
  for (size_t i = 0; i < mesh.positions.size(); i += 3) {
    mesh.positions[i] = (mesh.positions[i] - center.x) * scale;
    mesh.positions[i + 1] = (mesh.positions[i + 1] - center.y) * scale;
    mesh.positions[i + 2] = (mesh.positions[i + 2] - center.z) * scale;
  }
}

Vec3 face_area_vector(const TriangleMesh& mesh, size_t f) {
  Vec3 p0 = mesh.vertex(mesh.corner(f, 0));
  Vec3 p1 = mesh.vertex(mesh.corner(f, 1));
  Vec3 p2 = mesh.vertex(mesh.corner(f, 2));
  return cross(p1 - p0, p2 - p0);
}

double surface_area(const TriangleMesh& mesh) {
  double a = 0;
  for (size_t f = 0; f < mesh.num_faces(); ++f) a += 0.5 * norm(face_area_vector(mesh, f));
  return a;
}

}  // namespace isoslice
