#include "proto/wire.h"

#include <openssl/evp.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>

#include "core/errors.h"

namespace isoslice::wire {

namespace {

constexpr uint64_t kMaxIndexable = std::numeric_limits<uint32_t>::max();

const char* mesh_array_name(int array) {
  switch (array) {
    case v1::MeshChunk::POSITIONS: return "POSITIONS";
    case v1::MeshChunk::INDICES: return "INDICES";
    case v1::MeshChunk::NORMALS: return "NORMALS";
    case v1::MeshChunk::UVS: return "UVS";
    case v1::MeshChunk::COLORS: return "COLORS";
    case v1::MeshChunk::ORIGINAL_VERTEX: return "ORIGINAL_VERTEX";
    default: return "ARRAY_UNSPECIFIED";
  }
}

const char* data_array_name(v1::DataChunk::Array array) {
  return v1::DataChunk::Array_Name(array).c_str();
}

}  // namespace

v1::MeshInfo mesh_info(const TriangleMesh& mesh) {
  v1::MeshInfo info;
  info.set_num_vertices(mesh.num_vertices());
  info.set_num_faces(mesh.num_faces());
  info.set_has_normals(!mesh.normals.empty());
  info.set_has_uvs(!mesh.uvs.empty());
  info.set_has_colors(!mesh.colors.empty());
  return info;
}

void for_each_mesh_chunk(const TriangleMesh& mesh, const std::function<void(v1::MeshChunk&&)>& emit,
                         size_t elements, bool f32) {
  elements = std::max<size_t>(elements, 1);
  auto send_doubles = [&](v1::MeshChunk::Array array, const auto& values, bool f32) {
    for (size_t begin = 0; begin < values.size(); begin += elements) {
      size_t end = std::min(values.size(), begin + elements);
      v1::MeshChunk c;
      c.set_array(array);
      c.set_offset(begin);
      if (f32) {
        auto* out = c.mutable_values_f32();
        out->Reserve(static_cast<int>(end - begin));
        for (size_t i = begin; i < end; ++i) out->AddAlreadyReserved(static_cast<float>(values[i]));
      } else {
        auto* out = c.mutable_values_f64();
        out->Reserve(static_cast<int>(end - begin));
        for (size_t i = begin; i < end; ++i) out->AddAlreadyReserved(static_cast<double>(values[i]));
      }
      emit(std::move(c));
    }
  };
  send_doubles(v1::MeshChunk::POSITIONS, mesh.positions, f32);
  for (size_t begin = 0; begin < mesh.triangles.size(); begin += elements) {
    size_t end = std::min(mesh.triangles.size(), begin + elements);
    v1::MeshChunk c;
    c.set_array(v1::MeshChunk::INDICES);
    c.set_offset(begin);
    c.mutable_indices()->Add(mesh.triangles.begin() + begin, mesh.triangles.begin() + end);
    emit(std::move(c));
  }
  send_doubles(v1::MeshChunk::NORMALS, mesh.normals, f32);
  send_doubles(v1::MeshChunk::UVS, mesh.uvs, f32);
  send_doubles(v1::MeshChunk::COLORS, mesh.colors, true);  // floats already: f32 is exact
}

// ---- MeshAssembler ---------------------------------------------------------

MeshAssembler::MeshAssembler(const v1::MeshInfo& info, std::string what)
    : what_(std::move(what)), info_(info) {
  if (info.num_vertices() > kMaxIndexable / 4)
    throw InvalidInput(what_ + ": " + std::to_string(info.num_vertices()) +
                       " vertices is more than 32-bit indices can address");
  if (info.num_faces() > kMaxIndexable / 3)
    throw InvalidInput(what_ + ": " + std::to_string(info.num_faces()) + " faces is too many");
  skip_absent_stages();
}

size_t MeshAssembler::stage_size(int stage) const {
  const size_t nv = info_.num_vertices();
  switch (stage) {
    case 0: return 3 * nv;
    case 1: return 3 * static_cast<size_t>(info_.num_faces());
    case 2: return info_.has_normals() ? 3 * nv : 0;
    case 3: return info_.has_uvs() ? 2 * nv : 0;
    case 4: return info_.has_colors() ? 4 * nv : 0;
    default: return 0;
  }
}

void MeshAssembler::skip_absent_stages() {
  while (stage_ < kStages - 1 && filled_ == stage_size(stage_)) {
    ++stage_;
    filled_ = 0;
  }
  if (stage_ == kStages - 1) stage_ = kStages;
}

std::vector<double>* MeshAssembler::double_target() {
  switch (stage_) {
    case 0: return &mesh_.positions;
    case 2: return &mesh_.normals;
    case 3: return &mesh_.uvs;
    default: return nullptr;
  }
}

void MeshAssembler::add(const v1::MeshChunk& chunk) {
  const std::string where = what_ + " chunk " + std::to_string(chunks_++);
  if (complete())
    throw InvalidInput(where + ": the " + what_ + " is already complete (" +
                       std::to_string(info_.num_vertices()) + " vertices, " +
                       std::to_string(info_.num_faces()) + " faces announced)");
  static constexpr int kStageArray[] = {v1::MeshChunk::POSITIONS, v1::MeshChunk::INDICES,
                                        v1::MeshChunk::NORMALS, v1::MeshChunk::UVS,
                                        v1::MeshChunk::COLORS};
  const int expected = kStageArray[stage_];
  if (chunk.array() != expected)
    throw InvalidInput(where + ": expected " + mesh_array_name(expected) + " at offset " +
                       std::to_string(filled_) + ", got " + mesh_array_name(chunk.array()) +
                       " at offset " + std::to_string(chunk.offset()));
  if (chunk.offset() != filled_)
    throw InvalidInput(where + ": " + mesh_array_name(expected) + " at offset " +
                       std::to_string(chunk.offset()) + ", expected offset " +
                       std::to_string(filled_) + " (chunks out of order?)");
  const size_t size = stage_size(stage_);
  if (expected == v1::MeshChunk::INDICES) {
    if (chunk.values_f64_size() || chunk.values_f32_size())
      throw InvalidInput(where + ": INDICES go in `indices`, not in values");
    const size_t n = chunk.indices_size();
    if (n == 0) throw InvalidInput(where + ": empty INDICES chunk");
    if (filled_ + n > size)
      throw InvalidInput(where + ": INDICES overrun: " + std::to_string(filled_ + n) + " of " +
                         std::to_string(size) + " announced (" +
                         std::to_string(info_.num_faces()) + " faces)");
    if (mesh_.triangles.empty()) mesh_.triangles.reserve(size);
    const uint32_t nv = static_cast<uint32_t>(info_.num_vertices());
    for (size_t i = 0; i < n; ++i) {
      uint32_t id = chunk.indices(static_cast<int>(i));
      if (id >= nv)
        throw InvalidInput(where + ": face " + std::to_string((filled_ + i) / 3) +
                           " references vertex " + std::to_string(id) + " of " +
                           std::to_string(nv));
    }
    mesh_.triangles.insert(mesh_.triangles.end(), chunk.indices().begin(), chunk.indices().end());
    filled_ += n;
  } else {
    if (chunk.indices_size())
      throw InvalidInput(where + ": " + mesh_array_name(expected) + " go in values, not `indices`");
    const bool has64 = chunk.values_f64_size() > 0, has32 = chunk.values_f32_size() > 0;
    if (has64 == has32)
      throw InvalidInput(where + ": give exactly one of values_f64 and values_f32");
    const size_t n = has64 ? chunk.values_f64_size() : chunk.values_f32_size();
    if (filled_ + n > size)
      throw InvalidInput(where + ": " + mesh_array_name(expected) + " overrun: " +
                         std::to_string(filled_ + n) + " of " + std::to_string(size) +
                         " announced");
    const int per = expected == v1::MeshChunk::POSITIONS || expected == v1::MeshChunk::NORMALS ? 3
                    : expected == v1::MeshChunk::UVS                                       ? 2
                                                                                            : 4;
    auto value = [&](size_t i) -> double {
      return has64 ? chunk.values_f64(static_cast<int>(i)) : chunk.values_f32(static_cast<int>(i));
    };
    for (size_t i = 0; i < n; ++i)
      if (!std::isfinite(value(i)))
        throw InvalidInput(where + ": " + mesh_array_name(expected) + " of vertex " +
                           std::to_string((filled_ + i) / per) + " is not finite");
    if (expected == v1::MeshChunk::COLORS) {
      if (mesh_.colors.empty()) mesh_.colors.reserve(size);
      for (size_t i = 0; i < n; ++i) mesh_.colors.push_back(static_cast<float>(value(i)));
    } else {
      std::vector<double>& target = *double_target();
      if (target.empty()) target.reserve(size);
      for (size_t i = 0; i < n; ++i) target.push_back(value(i));
    }
    filled_ += n;
  }
  skip_absent_stages();
}

TriangleMesh MeshAssembler::take() {
  if (!complete()) {
    static constexpr const char* kNames[] = {"positions", "indices", "normals", "uvs", "colors"};
    throw InvalidInput(what_ + ": incomplete: " + std::to_string(filled_) + " of " +
                       std::to_string(stage_size(stage_)) + " " + kNames[stage_] + " received");
  }
  validate_mesh(mesh_);
  return std::move(mesh_);
}

size_t MeshAssembler::bytes() const { return mesh_bytes(mesh_); }

// ---- Field data ------------------------------------------------------------

std::vector<DataArraySpec> data_arrays(const v1::FieldDescription& field, size_t num_vertices) {
  using A = v1::DataChunk;
  std::vector<DataArraySpec> out;
  auto checked = [](uint64_t a, uint64_t b, const char* what) {
    if (a != 0 && b > (uint64_t{1} << 40) / a)
      throw InvalidInput(std::string("field: ") + what + " too large");
    return static_cast<size_t>(a * b);
  };
  switch (field.kind_case()) {
    case v1::FieldDescription::kExpression:
    case v1::FieldDescription::kGeodesic:
      break;
    case v1::FieldDescription::kVertexValues:
      out.push_back({A::VERTEX_VALUES, num_vertices});
      if (field.vertex_values().has_gradients()) out.push_back({A::VERTEX_GRADIENTS, 3 * num_vertices});
      break;
    case v1::FieldDescription::kGrid: {
      const auto& g = field.grid();
      size_t n = checked(checked(g.nx(), g.ny(), "grid dims"), g.nz(), "grid dims");
      out.push_back({A::GRID_VALUES, n});
      break;
    }
    case v1::FieldDescription::kMeshDistance: {
      const auto& m = field.mesh_distance();
      if (m.num_vertices() > kMaxIndexable / 4 || m.num_faces() > kMaxIndexable / 3)
        throw InvalidInput("field: reference mesh too large");
      out.push_back({A::REFERENCE_POSITIONS, 3 * static_cast<size_t>(m.num_vertices())});
      out.push_back({A::REFERENCE_INDICES, 3 * static_cast<size_t>(m.num_faces())});
      break;
    }
    case v1::FieldDescription::kPointCloudDistance:
      out.push_back({A::POINTS, checked(field.point_cloud_distance().num_points(), 3, "point count")});
      break;
    default:
      throw InvalidInput("field: the field description has no kind (set one of expression, "
                         "vertex_values, grid, mesh_distance, point_cloud_distance, geodesic)");
  }
  return out;
}

DataAssembler::DataAssembler(std::vector<DataArraySpec> arrays) {
  for (const DataArraySpec& a : arrays) slots_.push_back({a, 0});
  values_.resize(v1::DataChunk::Array_ARRAYSIZE);
}

DataAssembler::Slot* DataAssembler::find(v1::DataChunk::Array array) {
  for (Slot& s : slots_)
    if (s.spec.array == array) return &s;
  return nullptr;
}

void DataAssembler::add(const v1::DataChunk& chunk) {
  const std::string where = "data chunk " + std::to_string(chunks_++);
  const auto array = chunk.array();
  Slot* slot = find(array);
  if (!slot) {
    std::string wanted;
    for (const Slot& s : slots_) wanted += (wanted.empty() ? "" : ", ") + v1::DataChunk::Array_Name(s.spec.array);
    throw InvalidInput(where + ": this field takes no " + v1::DataChunk::Array_Name(array) +
                       " data (it takes: " + (wanted.empty() ? "none" : wanted) + ")");
  }
  if (chunk.offset() != slot->filled)
    throw InvalidInput(where + ": " + data_array_name(array) + " at offset " +
                       std::to_string(chunk.offset()) + ", expected offset " +
                       std::to_string(slot->filled) + " (chunks out of order?)");
  const bool is_indices = array == v1::DataChunk::REFERENCE_INDICES;
  const size_t n = is_indices ? chunk.indices_size() : chunk.values_size();
  if ((is_indices && chunk.values_size()) || (!is_indices && chunk.indices_size()))
    throw InvalidInput(where + ": " + data_array_name(array) + " go in " +
                       (is_indices ? "`indices`" : "`values`"));
  if (n == 0) throw InvalidInput(where + ": empty " + std::string(data_array_name(array)) + " chunk");
  if (slot->filled + n > slot->spec.length)
    throw InvalidInput(where + ": " + data_array_name(array) + " overrun: " +
                       std::to_string(slot->filled + n) + " of " +
                       std::to_string(slot->spec.length) + " announced");
  if (is_indices) {
    if (indices_.empty()) indices_.reserve(slot->spec.length);
    indices_.insert(indices_.end(), chunk.indices().begin(), chunk.indices().end());
  } else {
    for (int i = 0; i < chunk.values_size(); ++i)
      if (!std::isfinite(chunk.values(i)))
        throw InvalidInput(where + ": " + data_array_name(array) + " value " +
                           std::to_string(slot->filled + i) + " is not finite");
    std::vector<double>& v = values_[array];
    if (v.empty()) v.reserve(slot->spec.length);
    v.insert(v.end(), chunk.values().begin(), chunk.values().end());
  }
  slot->filled += n;
}

bool DataAssembler::complete() const { return missing().empty(); }

std::string DataAssembler::missing() const {
  for (const Slot& s : slots_)
    if (s.filled != s.spec.length)
      return v1::DataChunk::Array_Name(s.spec.array) + ": " + std::to_string(s.filled) + " of " +
             std::to_string(s.spec.length) + " values received";
  return "";
}

size_t DataAssembler::bytes() const {
  size_t b = indices_.size() * sizeof(uint32_t);
  for (const auto& v : values_) b += v.size() * sizeof(double);
  return b;
}

std::vector<double>& DataAssembler::values(v1::DataChunk::Array array) { return values_[array]; }

namespace {

std::vector<Vec3> to_points(const std::vector<double>& xyz) {
  std::vector<Vec3> p(xyz.size() / 3);
  for (size_t i = 0; i < p.size(); ++i) p[i] = {xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]};
  return p;
}

void append_points(const std::vector<Vec3>& points, std::vector<double>& out) {
  out.reserve(out.size() + 3 * points.size());
  for (const Vec3& p : points) {
    out.push_back(p.x);
    out.push_back(p.y);
    out.push_back(p.z);
  }
}

}  // namespace

FieldSpec field_spec_from_wire(const v1::FieldDescription& field, DataAssembler& data) {
  using A = v1::DataChunk;
  if (!data.complete()) throw InvalidInput("field data incomplete: " + data.missing());
  FieldSpec spec;
  switch (field.kind_case()) {
    case v1::FieldDescription::kExpression:
      spec.kind = FieldSpec::Kind::expression;
      spec.expression = field.expression().expression();
      if (spec.expression.empty()) throw InvalidInput("field: empty expression");
      break;
    case v1::FieldDescription::kVertexValues: {
      const auto& f = field.vertex_values();
      spec.kind = FieldSpec::Kind::vertex_values;
      spec.path = f.name();
      spec.linear = f.interpolation() == v1::LINEAR;
      spec.vertex_values = std::move(data.values(A::VERTEX_VALUES));
      if (f.has_gradients()) spec.vertex_gradients = to_points(data.values(A::VERTEX_GRADIENTS));
      break;
    }
    case v1::FieldDescription::kGrid: {
      const auto& g = field.grid();
      spec.kind = FieldSpec::Kind::grid;
      spec.path = g.name();
      spec.linear = g.interpolation() == v1::LINEAR;
      Grid3 grid;
      grid.origin = {g.origin_x(), g.origin_y(), g.origin_z()};
      grid.spacing = {g.spacing_x(), g.spacing_y(), g.spacing_z()};
      grid.dims = {static_cast<size_t>(g.nx()), static_cast<size_t>(g.ny()),
                   static_cast<size_t>(g.nz())};
      const std::vector<double>& v = data.values(A::GRID_VALUES);
      grid.values.assign(v.begin(), v.end());
      validate_grid(grid);
      spec.grid = std::move(grid);
      break;
    }
    case v1::FieldDescription::kMeshDistance: {
      const auto& m = field.mesh_distance();
      spec.kind = FieldSpec::Kind::mesh_distance;
      spec.path = m.name();
      spec.unsigned_distance = m.unsigned_distance();
      TriangleMesh ref;
      ref.positions = std::move(data.values(A::REFERENCE_POSITIONS));
      ref.triangles = std::move(data.indices());
      try {
        validate_mesh(ref);
      } catch (const InvalidInput& e) {
        throw InvalidInput(std::string("reference mesh: ") + e.what());
      }
      spec.reference_mesh = std::move(ref);
      break;
    }
    case v1::FieldDescription::kPointCloudDistance:
      spec.kind = FieldSpec::Kind::point_cloud_distance;
      spec.path = field.point_cloud_distance().name();
      spec.points = to_points(data.values(A::POINTS));
      break;
    case v1::FieldDescription::kGeodesic: {
      const auto& g = field.geodesic();
      spec.kind = FieldSpec::Kind::geodesic;
      spec.sources = g.name();
      spec.heat = g.method() == v1::GeodesicField::HEAT;
      std::vector<GeodesicSource> sources;
      for (uint32_t v : g.source_vertices()) sources.push_back(GeodesicSource::at_vertex(v));
      for (const auto& p : g.source_points())
        sources.push_back(GeodesicSource::on_face(p.face(), {p.b0(), p.b1(), p.b2()}));
      if (sources.empty()) throw InvalidInput("geodesic field: no sources given");
      spec.geodesic_sources = std::move(sources);
      break;
    }
    default:
      data_arrays(field, 0);  // throws the "no kind" message
  }
  return spec;
}

v1::FieldDescription field_description(const FieldSpec& spec) {
  v1::FieldDescription d;
  const auto interpolation = spec.linear ? v1::LINEAR : v1::INTERPOLATION_DEFAULT;
  switch (spec.kind) {
    case FieldSpec::Kind::expression:
      d.mutable_expression()->set_expression(spec.expression);
      break;
    case FieldSpec::Kind::vertex_values: {
      if (!spec.vertex_values) throw InvalidInput("vertex values: no data loaded");
      auto* f = d.mutable_vertex_values();
      f->set_has_gradients(!spec.vertex_gradients.empty());
      f->set_interpolation(interpolation);
      f->set_name(spec.path);
      break;
    }
    case FieldSpec::Kind::grid: {
      if (!spec.grid) throw InvalidInput("grid: no data loaded");
      const Grid3& g = *spec.grid;
      auto* f = d.mutable_grid();
      f->set_nx(g.dims[0]);
      f->set_ny(g.dims[1]);
      f->set_nz(g.dims[2]);
      f->set_origin_x(g.origin.x);
      f->set_origin_y(g.origin.y);
      f->set_origin_z(g.origin.z);
      f->set_spacing_x(g.spacing.x);
      f->set_spacing_y(g.spacing.y);
      f->set_spacing_z(g.spacing.z);
      f->set_interpolation(interpolation);
      f->set_name(spec.path);
      break;
    }
    case FieldSpec::Kind::mesh_distance: {
      if (!spec.reference_mesh) throw InvalidInput("reference mesh: no data loaded");
      auto* f = d.mutable_mesh_distance();
      f->set_num_vertices(spec.reference_mesh->num_vertices());
      f->set_num_faces(spec.reference_mesh->num_faces());
      f->set_unsigned_distance(spec.unsigned_distance);
      f->set_name(spec.path);
      break;
    }
    case FieldSpec::Kind::point_cloud_distance: {
      if (!spec.points) throw InvalidInput("point cloud: no data loaded");
      auto* f = d.mutable_point_cloud_distance();
      f->set_num_points(spec.points->size());
      f->set_name(spec.path);
      break;
    }
    case FieldSpec::Kind::geodesic: {
      if (!spec.geodesic_sources) throw InvalidInput("geodesic sources: none parsed");
      auto* f = d.mutable_geodesic();
      for (const GeodesicSource& s : *spec.geodesic_sources) {
        if (s.kind == GeodesicSource::Kind::vertex) {
          f->add_source_vertices(s.vertex);
        } else {
          auto* p = f->add_source_points();
          p->set_face(s.face);
          p->set_b0(s.barycentric.x);
          p->set_b1(s.barycentric.y);
          p->set_b2(s.barycentric.z);
        }
      }
      f->set_method(spec.heat ? v1::GeodesicField::HEAT : v1::GeodesicField::EXACT);
      f->set_name(spec.sources);
      break;
    }
  }
  return d;
}

void for_each_data_chunk(const FieldSpec& spec, const std::function<void(v1::DataChunk&&)>& emit,
                         size_t elements) {
  elements = std::max<size_t>(elements, 1);
  auto send = [&](v1::DataChunk::Array array, const auto& values) {
    for (size_t begin = 0; begin < values.size(); begin += elements) {
      size_t end = std::min(values.size(), begin + elements);
      v1::DataChunk c;
      c.set_array(array);
      c.set_offset(begin);
      if (array == v1::DataChunk::REFERENCE_INDICES)
        for (size_t i = begin; i < end; ++i) c.add_indices(static_cast<uint32_t>(values[i]));
      else
        for (size_t i = begin; i < end; ++i) c.add_values(static_cast<double>(values[i]));
      emit(std::move(c));
    }
  };
  switch (spec.kind) {
    case FieldSpec::Kind::vertex_values:
      if (spec.vertex_values) send(v1::DataChunk::VERTEX_VALUES, *spec.vertex_values);
      if (!spec.vertex_gradients.empty()) {
        std::vector<double> g;
        append_points(spec.vertex_gradients, g);
        send(v1::DataChunk::VERTEX_GRADIENTS, g);
      }
      break;
    case FieldSpec::Kind::grid:
      if (spec.grid) send(v1::DataChunk::GRID_VALUES, spec.grid->values);
      break;
    case FieldSpec::Kind::mesh_distance:
      if (spec.reference_mesh) {
        send(v1::DataChunk::REFERENCE_POSITIONS, spec.reference_mesh->positions);
        send(v1::DataChunk::REFERENCE_INDICES, spec.reference_mesh->triangles);
      }
      break;
    case FieldSpec::Kind::point_cloud_distance:
      if (spec.points) {
        std::vector<double> p;
        append_points(*spec.points, p);
        send(v1::DataChunk::POINTS, p);
      }
      break;
    case FieldSpec::Kind::expression:
    case FieldSpec::Kind::geodesic:
      break;
  }
}

// ---- Polylines -------------------------------------------------------------

void for_each_polyline_chunk(const std::vector<Polyline>& polylines,
                             const std::function<void(v1::PolylineChunk&&)>& emit,
                             size_t elements) {
  v1::PolylineChunk chunk;
  size_t in_chunk = 0;
  for (const Polyline& p : polylines) {
    const size_t n = 3 * p.points.size();
    if (in_chunk > 0 && in_chunk + n > elements) {
      emit(std::move(chunk));
      chunk = v1::PolylineChunk();
      in_chunk = 0;
    }
    v1::PolylineMessage* m = chunk.add_polylines();
    m->set_iso(p.iso);
    m->set_closed(p.closed);
    auto* pts = m->mutable_points();
    pts->Reserve(static_cast<int>(n));
    for (const Vec3& q : p.points) {
      pts->AddAlreadyReserved(q.x);
      pts->AddAlreadyReserved(q.y);
      pts->AddAlreadyReserved(q.z);
    }
    m->mutable_faces()->Add(p.faces.begin(), p.faces.end());
    in_chunk += n;
  }
  if (chunk.polylines_size() > 0) emit(std::move(chunk));
}

void append_polylines(const v1::PolylineChunk& chunk, size_t num_isovalues,
                      std::vector<Polyline>& out) {
  for (const v1::PolylineMessage& m : chunk.polylines()) {
    const std::string where = "polyline " + std::to_string(out.size());
    if (m.iso() >= num_isovalues)
      throw InvalidInput(where + ": isovalue index " + std::to_string(m.iso()) + " of " +
                         std::to_string(num_isovalues));
    if (m.points_size() % 3 != 0)
      throw InvalidInput(where + ": " + std::to_string(m.points_size()) +
                         " coordinates is not a multiple of 3");
    Polyline p;
    p.iso = m.iso();
    p.closed = m.closed();
    p.points.resize(m.points_size() / 3);
    for (size_t i = 0; i < p.points.size(); ++i) {
      p.points[i] = {m.points(3 * i), m.points(3 * i + 1), m.points(3 * i + 2)};
      if (!std::isfinite(p.points[i].x) || !std::isfinite(p.points[i].y) ||
          !std::isfinite(p.points[i].z))
        throw InvalidInput(where + ": point " + std::to_string(i) + " is not finite");
    }
    p.faces.assign(m.faces().begin(), m.faces().end());
    out.push_back(std::move(p));
  }
}

// ---- Cut bands -------------------------------------------------------------

void for_each_band_chunk(uint32_t band, const TriangleMesh& mesh,
                         const std::vector<uint32_t>& original_vertex,
                         const std::function<void(v1::CutMeshChunk&&)>& emit, size_t elements) {
  v1::CutMeshChunk head;
  head.set_band(band);
  head.set_first(true);
  *head.mutable_info() = mesh_info(mesh);
  emit(std::move(head));
  for_each_mesh_chunk(
      mesh,
      [&](v1::MeshChunk&& c) {
        v1::CutMeshChunk out;
        out.set_band(band);
        *out.mutable_data() = std::move(c);
        emit(std::move(out));
      },
      elements);
  elements = std::max<size_t>(elements, 1);
  for (size_t begin = 0; begin < original_vertex.size(); begin += elements) {
    size_t end = std::min(original_vertex.size(), begin + elements);
    v1::CutMeshChunk out;
    out.set_band(band);
    auto* d = out.mutable_data();
    d->set_array(v1::MeshChunk::ORIGINAL_VERTEX);
    d->set_offset(begin);
    d->mutable_indices()->Add(original_vertex.begin() + begin, original_vertex.begin() + end);
    emit(std::move(out));
  }
}

void BandAssembler::add(const v1::CutMeshChunk& chunk) {
  const std::string what = "band " + std::to_string(chunk.band());
  if (chunk.first()) {
    finish();
    if (chunk.band() != bands.size())
      throw InvalidInput(what + ": expected band " + std::to_string(bands.size()) + " next");
    current_ = std::make_unique<MeshAssembler>(chunk.info(), what);
    num_vertices_ = chunk.info().num_vertices();
    original_filled_ = 0;
    original_vertex.emplace_back();
    original_vertex.back().reserve(num_vertices_);
    bands.emplace_back();
    return;
  }
  if (!current_ || chunk.band() + 1 != bands.size())
    throw InvalidInput(what + ": chunk without its band's header chunk");
  if (chunk.data().array() == v1::MeshChunk::ORIGINAL_VERTEX) {
    if (!current_->complete())
      throw InvalidInput(what + ": ORIGINAL_VERTEX before the mesh arrays are complete");
    if (chunk.data().offset() != original_filled_ ||
        original_filled_ + chunk.data().indices_size() > num_vertices_)
      throw InvalidInput(what + ": ORIGINAL_VERTEX chunk at offset " +
                         std::to_string(chunk.data().offset()) + ", expected " +
                         std::to_string(original_filled_));
    auto& ov = original_vertex.back();
    ov.insert(ov.end(), chunk.data().indices().begin(), chunk.data().indices().end());
    original_filled_ += chunk.data().indices_size();
    return;
  }
  current_->add(chunk.data());
}

void BandAssembler::finish() {
  if (!current_) return;
  bands.back() = current_->take();
  if (original_filled_ != num_vertices_)
    throw InvalidInput("band " + std::to_string(bands.size() - 1) + ": " +
                       std::to_string(original_filled_) + " of " + std::to_string(num_vertices_) +
                       " ORIGINAL_VERTEX entries received");
  current_.reset();
}

// ---- Hash and size ---------------------------------------------------------

std::string mesh_content_hash(const TriangleMesh& mesh) {
  static_assert(std::endian::native == std::endian::little, "hash assumes little-endian");
  std::unique_ptr<EVP_MD_CTX, decltype(&EVP_MD_CTX_free)> ctx(EVP_MD_CTX_new(), EVP_MD_CTX_free);
  if (!ctx || EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) != 1)
    throw InternalError("sha256: cannot initialise");
  auto update = [&](const void* data, size_t n) {
    if (n && EVP_DigestUpdate(ctx.get(), data, n) != 1) throw InternalError("sha256: update failed");
  };
  const uint64_t sizes[5] = {mesh.positions.size(), mesh.triangles.size(), mesh.normals.size(),
                             mesh.uvs.size(), mesh.colors.size()};
  update(sizes, sizeof sizes);
  update(mesh.positions.data(), mesh.positions.size() * sizeof(double));
  update(mesh.triangles.data(), mesh.triangles.size() * sizeof(uint32_t));
  update(mesh.normals.data(), mesh.normals.size() * sizeof(double));
  update(mesh.uvs.data(), mesh.uvs.size() * sizeof(double));
  update(mesh.colors.data(), mesh.colors.size() * sizeof(float));
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  if (EVP_DigestFinal_ex(ctx.get(), digest, &len) != 1) throw InternalError("sha256: final failed");
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex;
  for (unsigned i = 0; i < len; ++i) {
    hex.push_back(kHex[digest[i] >> 4]);
    hex.push_back(kHex[digest[i] & 15]);
  }
  return hex;
}

size_t mesh_bytes(const TriangleMesh& mesh) {
  return mesh.positions.size() * sizeof(double) + mesh.triangles.size() * sizeof(uint32_t) +
         mesh.normals.size() * sizeof(double) + mesh.uvs.size() * sizeof(double) +
         mesh.colors.size() * sizeof(float);
}

}  // namespace isoslice::wire
