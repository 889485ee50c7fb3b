#include "core/fields/field_spec.h"

#include <fstream>
#include <sstream>

#include "core/errors.h"
#include "core/fields/builtins.h"
#include "core/fields/geodesic.h"
#include "core/fields/grid.h"
#include "core/fields/mesh_distance.h"
#include "core/fields/point_cloud_distance.h"
#include "core/fields/vertex_values.h"

namespace isoslice {

namespace {

// Geodesic sources come inline ("12,57" or "v 12") or from a file.
std::string source_text(const std::string& sources) {
  std::ifstream in(sources);
  if (!in) return sources;
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

const char* field_kind_name(FieldSpec::Kind kind) {
  switch (kind) {
    case FieldSpec::Kind::expression: return "expression";
    case FieldSpec::Kind::vertex_values: return "vertex-values";
    case FieldSpec::Kind::grid: return "grid";
    case FieldSpec::Kind::mesh_distance: return "sdf";
    case FieldSpec::Kind::point_cloud_distance: return "udf";
    case FieldSpec::Kind::geodesic: return "geodesic";
  }
  return "unknown";
}

std::unique_ptr<Field> make_field(const FieldSpec& spec, const TriangleMesh& mesh) {
  switch (spec.kind) {
    case FieldSpec::Kind::expression:
      return make_expression_field(spec.expression);
    case FieldSpec::Kind::vertex_values: {
      VertexValuesOptions opts;
      opts.interpolation = spec.linear ? VertexValuesOptions::Interpolation::linear
                                       : VertexValuesOptions::Interpolation::cubic;
      opts.name = spec.path;
      if (spec.vertex_values)
        return std::make_unique<VertexValuesField>(mesh, *spec.vertex_values, spec.vertex_gradients,
                                                   opts);
      return std::make_unique<VertexValuesField>(
          mesh, read_vertex_values(spec.path, mesh.num_vertices()), std::vector<Vec3>{}, opts);
    }
    case FieldSpec::Kind::grid: {
      GridOptions opts;
      opts.interpolation =
          spec.linear ? GridOptions::Interpolation::trilinear : GridOptions::Interpolation::tricubic;
      opts.name = spec.path;
      return std::make_unique<GridField>(spec.grid ? *spec.grid : read_grid(spec.path), opts);
    }
    case FieldSpec::Kind::mesh_distance: {
      MeshDistanceOptions opts;
      opts.signed_distance = !spec.unsigned_distance;
      if (spec.reference_mesh) {
        opts.name = spec.path;
        return std::make_unique<MeshDistanceField>(*spec.reference_mesh, opts);
      }
      return load_mesh_distance_field(spec.path, opts);
    }
    case FieldSpec::Kind::point_cloud_distance:
      if (spec.points) {
        PointCloudDistanceOptions opts;
        opts.name = spec.path;
        return std::make_unique<PointCloudDistanceField>(*spec.points, opts);
      }
      return load_point_cloud_distance_field(spec.path);
    case FieldSpec::Kind::geodesic: {
      GeodesicOptions opts;
      opts.method = spec.heat ? GeodesicOptions::Method::heat : GeodesicOptions::Method::exact;
      return std::make_unique<GeodesicDistanceField>(
          mesh,
          spec.geodesic_sources ? *spec.geodesic_sources
                                : parse_geodesic_sources(source_text(spec.sources)),
          opts);
    }
  }
  throw InvalidInput("field: unknown kind");
}

}  // namespace isoslice
