// Reading and writing triangle meshes (OBJ, OFF, PLY, STL).
#pragma once

#include <string>
#include <string_view>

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
/// (Also accepts .stl: binary STL, float precision, attributes dropped.)
/// Numbers are written in shortest round-trip form, so reading an OBJ, OFF
/// or PLY file back gives bit-identical positions, normals and UVs.
void write_mesh(const TriangleMesh& mesh, const std::string& path);

/// Parses mesh file content already in memory. `format` is an extension
/// ("obj", ".OFF", "ply", "stl"; case-insensitive) and `name` is the file name
/// used in error messages. Same rules and errors as read_mesh (no IoError).
TriangleMesh parse_mesh(std::string_view data, std::string_view format, const std::string& name);

/// The extensions read_mesh accepts, for messages: ".obj, .off, .ply, .stl".
const char* supported_mesh_extensions();

}  // namespace isoslice
