// Generated meshes: icosphere, torus, grid, open cone. All are consistently
// oriented, with shared vertices (no duplicate positions), so the closed ones
// are closed 2-manifolds.
#include "core/shapes.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/errors.h"

namespace isoslice {
namespace {

uint32_t add_vertex(TriangleMesh& m, Vec3 p) {
  m.positions.insert(m.positions.end(), {p.x, p.y, p.z});
  return static_cast<uint32_t>(m.num_vertices() - 1);
}

void add_triangle(TriangleMesh& m, uint32_t a, uint32_t b, uint32_t c) {
  m.triangles.insert(m.triangles.end(), {a, b, c});
}

/// Quad a-b-c-d (counter-clockwise) as two triangles.
void add_quad(TriangleMesh& m, uint32_t a, uint32_t b, uint32_t c, uint32_t d) {
  add_triangle(m, a, b, c);
  add_triangle(m, a, c, d);
}

Vec3 on_sphere(Vec3 p, double radius) { return (radius / norm(p)) * p; }

/// The regular icosahedron on the sphere of `radius`, faces outward ccw. The
/// faces are found as the vertex triples at mutual edge distance rather than
/// typed in, and oriented by their centroids, which avoids a table of
/// hand-written indices.
TriangleMesh icosahedron(double radius) {
  const double phi = std::numbers::phi;
  TriangleMesh m;
  std::vector<Vec3> raw;
  for (double a : {-1.0, 1.0})
    for (double b : {-phi, phi}) {
      raw.push_back({0, a, b});
      raw.push_back({a, b, 0});
      raw.push_back({b, 0, a});
    }
  for (Vec3 p : raw) add_vertex(m, on_sphere(p, radius));
  // Edge length of the raw icosahedron is 2: squared distance 4.
  auto adjacent = [&](size_t i, size_t j) { return std::abs(norm2(raw[i] - raw[j]) - 4.0) < 1e-9; };
  for (size_t i = 0; i < 12; ++i)
    for (size_t j = i + 1; j < 12; ++j)
      for (size_t k = j + 1; k < 12; ++k) {
        if (!adjacent(i, j) || !adjacent(j, k) || !adjacent(i, k)) continue;
        Vec3 n = cross(raw[j] - raw[i], raw[k] - raw[i]);
        if (dot(n, raw[i] + raw[j] + raw[k]) > 0)
          add_triangle(m, uint32_t(i), uint32_t(j), uint32_t(k));
        else
          add_triangle(m, uint32_t(i), uint32_t(k), uint32_t(j));
      }
  ISOSLICE_ASSERT(m.num_faces() == 20, "icosahedron must have 20 faces");
  return m;
}

void require(bool ok, const std::string& what) {
  if (!ok) throw InvalidInput(what);
}

}  // namespace

TriangleMesh make_icosphere(int subdivisions, double radius) {
  require(subdivisions >= 0 && subdivisions <= 10,
          "icosphere subdivisions must be in [0, 10], got " + std::to_string(subdivisions));
  require(std::isfinite(radius) && radius > 0, "icosphere radius must be positive and finite");
  TriangleMesh m = icosahedron(radius);
  for (int s = 0; s < subdivisions; ++s) {
    // One new vertex per edge, shared by both faces of the edge.
    std::unordered_map<uint64_t, uint32_t> midpoint;
    midpoint.reserve(m.num_faces() * 3 / 2);
    auto mid = [&](uint32_t a, uint32_t b) {
      uint64_t key = a < b ? (uint64_t{a} << 32 | b) : (uint64_t{b} << 32 | a);
      auto [it, inserted] = midpoint.try_emplace(key, 0);
      if (inserted) it->second = add_vertex(m, on_sphere(m.vertex(a) + m.vertex(b), radius));
      return it->second;
    };
    std::vector<uint32_t> old = std::move(m.triangles);
    m.triangles.clear();
    m.triangles.reserve(old.size() * 4);
    for (size_t f = 0; f < old.size(); f += 3) {
      uint32_t a = old[f], b = old[f + 1], c = old[f + 2];
      uint32_t ab = mid(a, b), bc = mid(b, c), ca = mid(c, a);
      add_triangle(m, a, ab, ca);
      add_triangle(m, ab, b, bc);
      add_triangle(m, ca, bc, c);
      add_triangle(m, ab, bc, ca);
    }
  }
  return m;
}

TriangleMesh make_torus(double R, double r, int nu, int nv) {
  require(nu >= 3 && nv >= 3, "torus needs at least 3 segments each way");
  require(std::isfinite(R) && std::isfinite(r) && r > 0 && R > r,
          "torus radii must satisfy R > r > 0");
  const double two_pi = 2 * std::numbers::pi;
  TriangleMesh m;
  m.positions.reserve(3 * size_t(nu) * size_t(nv));
  for (int i = 0; i < nu; ++i) {
    double u = two_pi * i / nu;
    for (int j = 0; j < nv; ++j) {
      double v = two_pi * j / nv;
      double rho = R + r * std::cos(v);
      add_vertex(m, {rho * std::cos(u), rho * std::sin(u), r * std::sin(v)});
    }
  }
  auto id = [&](int i, int j) { return uint32_t((i % nu) * nv + (j % nv)); };
  // d/du x d/dv points away from the tube's core circle, so (u, v)-ordered
  // quads face outward.
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) add_quad(m, id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
  return m;
}

TriangleMesh make_grid(double x0, double y0, double x1, double y1, int nx, int ny) {
  require(nx >= 1 && ny >= 1, "grid needs at least one cell each way");
  require(std::isfinite(x0) && std::isfinite(y0) && std::isfinite(x1) && std::isfinite(y1) && x0 != x1 &&
              y0 != y1,
          "grid extent must be finite and non-empty");
  TriangleMesh m;
  m.positions.reserve(3 * size_t(nx + 1) * size_t(ny + 1));
  for (int j = 0; j <= ny; ++j) {
    // The last row/column is set exactly so the grid spans [x0, x1] x [y0, y1].
    double y = j == ny ? y1 : y0 + (y1 - y0) * j / ny;
    for (int i = 0; i <= nx; ++i) {
      double x = i == nx ? x1 : x0 + (x1 - x0) * i / nx;
      add_vertex(m, {x, y, 0});
    }
  }
  // A reversed range would mirror the grid; swap the winding to keep +z.
  const bool flip = (x1 - x0) * (y1 - y0) < 0;
  auto id = [&](int i, int j) { return uint32_t(j * (nx + 1) + i); };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      if (flip)
        add_quad(m, id(i, j), id(i, j + 1), id(i + 1, j + 1), id(i + 1, j));
      else
        add_quad(m, id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
    }
  return m;
}

TriangleMesh make_open_cone(double height, int segments, int rings) {
  require(segments >= 3 && rings >= 1, "cone needs at least 3 segments and 1 ring");
  require(std::isfinite(height) && height != 0, "cone height must be finite and non-zero");
  const double two_pi = 2 * std::numbers::pi;
  TriangleMesh m;
  m.positions.reserve(3 * (1 + size_t(segments) * size_t(rings)));
  const uint32_t apex = add_vertex(m, {0, 0, height});
  for (int k = 1; k <= rings; ++k) {
    double t = double(k) / rings;  // 1 at the rim
    for (int i = 0; i < segments; ++i) {
      double a = two_pi * i / segments;
      add_vertex(m, {t * std::cos(a), t * std::sin(a), height * (1 - t)});
    }
  }
  auto id = [&](int k, int i) { return uint32_t(1 + (k - 1) * segments + (i % segments)); };
  // Counter-clockwise seen from +z gives normals with +z component; that is
  // outward (away from the axis) for an apex above the rim, inward below it.
  const bool flip = height < 0;
  auto tri = [&](uint32_t a, uint32_t b, uint32_t c) {
    if (flip)
      add_triangle(m, a, c, b);
    else
      add_triangle(m, a, b, c);
  };
  for (int i = 0; i < segments; ++i) tri(apex, id(1, i), id(1, i + 1));
  for (int k = 1; k < rings; ++k)
    for (int i = 0; i < segments; ++i) {
      tri(id(k, i), id(k + 1, i), id(k + 1, i + 1));
      tri(id(k, i), id(k + 1, i + 1), id(k, i + 1));
    }
  return m;
}

}  // namespace isoslice
