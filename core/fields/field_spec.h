// One description of "which field", shared by the CLI and the service: a
// kind plus its data, turned into a Field for a given mesh.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/field.h"
#include "core/fields/geodesic.h"
#include "core/fields/grid.h"
#include "core/mesh.h"
#include "core/vec.h"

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

  /// In-memory data, used instead of reading `path` (or parsing `sources`)
  /// when set: the service receives data, not file names. `path` then only
  /// names the data in descriptions and messages.
  std::optional<std::vector<double>> vertex_values;  ///< vertex_values: one per vertex.
  std::vector<Vec3> vertex_gradients;                ///< vertex_values: optional, one per vertex.
  std::optional<Grid3> grid;                         ///< grid.
  std::optional<TriangleMesh> reference_mesh;        ///< mesh_distance.
  std::optional<std::vector<Vec3>> points;           ///< point_cloud_distance.
  std::optional<std::vector<GeodesicSource>> geodesic_sources;  ///< geodesic.
};

/// Builds the field. The mesh is the one being sliced (vertex values and
/// geodesics live on it); it must outlive the field. Throws InvalidInput for
/// bad data (wrong counts, NaN, bad sources, a malformed expression) and
/// IoError for files that cannot be read.
std::unique_ptr<Field> make_field(const FieldSpec& spec, const TriangleMesh& mesh);

/// The kind's name as the CLI spells it ("expression", "vertex-values", ...).
const char* field_kind_name(FieldSpec::Kind kind);

}  // namespace isoslice
