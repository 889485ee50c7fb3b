// One description of "which field", shared by the CLI and the service: a
// kind plus its data, turned into a Field for a given mesh.
#pragma once

#include <memory>
#include <string>

#include "core/field.h"
#include "core/mesh.h"

namespace isoslice {

struct FieldSpec {
  enum class Kind {
    expression,            ///< `expression`: a built-in name or an expression in x, y, z.
    vertex_values,         ///< `path`: one value per mesh vertex (text, one per line).
    grid,                  ///< `path`: a regular 3D grid (.grid header or raw NRRD).
    mesh_distance,         ///< `path`: a reference mesh; signed distance to it.
    point_cloud_distance,  ///< `path`: points (.xyz or PLY); unsigned distance to them.
    geodesic,              ///< `sources`: geodesic distance on the mesh from these sources.
  };
  Kind kind = Kind::expression;
  std::string expression;
  std::string path;
  /// Geodesic sources: vertex ids "12,57", or lines "v ID" / "f FACE b0 b1 b2",
  /// or the path of a file holding such lines.
  std::string sources;
  bool linear = false;           ///< vertex_values: linear instead of cubic; grid: trilinear.
  bool unsigned_distance = false;  ///< mesh_distance: |p - q| instead of the signed distance.
  bool heat = false;             ///< geodesic: heat method instead of exact.
};

/// Builds the field. The mesh is the one being sliced (vertex values and
/// geodesics live on it); it must outlive the field. Throws InvalidInput for
/// bad data (wrong counts, NaN, bad sources, a malformed expression) and
/// IoError for files that cannot be read.
std::unique_ptr<Field> make_field(const FieldSpec& spec, const TriangleMesh& mesh);

/// The kind's name as the CLI spells it ("expression", "vertex-values", ...).
const char* field_kind_name(FieldSpec::Kind kind);

}  // namespace isoslice
