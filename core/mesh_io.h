// Reading and writing triangle meshes (OBJ, OFF, PLY, STL).
#pragma once

#include <cstdint>
#include <span>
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
///
/// Details: vertex ids are the file's vertex order; faces keep file order.
/// Error messages count faces and vertices from 0 in file order and quote
/// indices as written (1-based for OBJ). OBJ: negative indices are relative;
/// vertices must be defined before a face uses them; per-corner vt/vn become
/// per-vertex UVs/normals by each vertex's first reference (vertices are never
/// split at seams); "v x y z r g b [a]" gives colours. OFF: [ST][C][N]OFF
/// (colours as floats in [0,1] or bytes in [0,255]). PLY: ascii and binary of
/// both endiannesses; other elements and properties are skipped. STL (ascii or
/// binary): corners with exactly equal positions are merged into one vertex,
/// numbered by first appearance, so neighbouring facets share edges; facet
/// normals are ignored.
TriangleMesh read_mesh(const std::string& path);

/// Writes a mesh, choosing the format by extension (.obj, .off, .ply).
/// Writes attributes the format supports. Throws IoError on failure.
/// (Also accepts .stl: binary STL, float precision, attributes dropped.)
/// Numbers are written in shortest round-trip form, so reading an OBJ, OFF
/// or PLY file back gives bit-identical positions, normals and UVs.
void write_mesh(const TriangleMesh& mesh, const std::string& path);

/// What write_mesh can add beyond the mesh itself.
struct MeshWriteOptions {
  /// Empty, or one label per face (for example the band of each face of a
  /// seam mesh). PLY: an `int` face property named face_label_name. OBJ: a
  /// `g NAME_K` group line wherever the label changes (faces with equal labels
  /// should be contiguous). OFF and STL have no place for it: the caller keeps
  /// a side file (see write_face_labels).
  std::span<const uint32_t> face_labels;
  std::string face_label_name = "label";
};

/// write_mesh with options. Throws InvalidInput if face_labels is neither
/// empty nor one per face, or the name is not a plain identifier.
void write_mesh(const TriangleMesh& mesh, const std::string& path, const MeshWriteOptions& opts);

/// Writes one label per line (decimal), face order. Throws IoError on failure.
void write_face_labels(std::span<const uint32_t> labels, const std::string& path);

/// Parses mesh file content already in memory. `format` is an extension
/// ("obj", ".OFF", "ply", "stl"; case-insensitive) and `name` is the file name
/// used in error messages. Same rules and errors as read_mesh (no IoError).
TriangleMesh parse_mesh(std::string_view data, std::string_view format, const std::string& name);

/// The extensions read_mesh accepts, for messages: ".obj, .off, .ply, .stl".
const char* supported_mesh_extensions();

}  // namespace isoslice
