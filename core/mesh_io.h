// Reading and writing triangle meshes (OBJ, OFF, PLY, STL).
#pragma once

#include <string>

#include "core/mesh.h"

namespace isoslice {

/// Reads a mesh, choosing the format by extension (.obj, .off, .ply, .stl;
/// case-insensitive). Every face of the file is kept: non-manifold, duplicate
/// and inconsistently oriented faces included; polygons are fan-triangulated.
/// Per-vertex normals, UVs and colours are kept when the file has them.
/// Throws IoError if the file cannot be opened, InvalidInput if it is
/// malformed (the message names the file and the line, face or vertex), and
/// validates the result with validate_mesh.
TriangleMesh read_mesh(const std::string& path);

/// Writes a mesh, choosing the format by extension (.obj, .off, .ply).
/// Writes attributes the format supports. Throws IoError on failure.
void write_mesh(const TriangleMesh& mesh, const std::string& path);

}  // namespace isoslice
