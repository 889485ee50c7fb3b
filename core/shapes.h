// Generated meshes for tests and examples.
#pragma once

#include "core/mesh.h"

namespace isoslice {

/// Icosahedron subdivided `subdivisions` times (20 * 4^s faces), vertices
/// projected onto the sphere of `radius` around the origin. Closed, outward.
TriangleMesh make_icosphere(int subdivisions, double radius = 1.0);

/// Torus around the z axis: major radius R, minor radius r, nu segments
/// around the axis and nv around the tube. Closed, outward, 2*nu*nv faces.
TriangleMesh make_torus(double R, double r, int nu, int nv);

/// Flat grid in the plane z = 0 over [x0, x1] x [y0, y1], nx by ny cells, each
/// split into two triangles. Normal +z. Open (a disk).
TriangleMesh make_grid(double x0, double y0, double x1, double y1, int nx, int ny);

/// Open cone with apex (0, 0, height) over the unit circle in z = 0, no base:
/// `segments` around, `rings` from apex to rim. Normals point outward.
TriangleMesh make_open_cone(double height, int segments, int rings);

}  // namespace isoslice
