// Core types <-> isoslice.v1 messages: splitting meshes, field data,
// polylines and cut bands into chunks, and reassembling them with checks.
// Shared by the server and the client library so both sides agree on the
// chunk order the .proto documents. Every check throws InvalidInput with a
// message that names the chunk and what was expected.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/fields/field_spec.h"
#include "core/isolines.h"
#include "core/mesh.h"
#include "isoslice/v1/isoslice.pb.h"

namespace isoslice::wire {

namespace v1 = ::isoslice::v1;

/// Elements per chunk such that a chunk stays near 1 MiB of payload.
inline constexpr size_t kChunkElements = 128 * 1024;

/// The sizes and attributes of `mesh` as a MeshInfo.
v1::MeshInfo mesh_info(const TriangleMesh& mesh);

/// Calls `emit` with the mesh's chunks in the documented order (positions,
/// indices, normals, uvs, colors), at most `elements` elements each.
/// Positions and attributes go as values_f64 unless `f32`.
void for_each_mesh_chunk(const TriangleMesh& mesh, const std::function<void(v1::MeshChunk&&)>& emit,
                         size_t elements = kChunkElements, bool f32 = false);

/// Rebuilds a mesh from MeshChunk messages, checking order, offsets, sizes
/// and types as they arrive, so memory never exceeds what `info` announced.
class MeshAssembler {
 public:
  /// `what` names the mesh in messages ("mesh", "reference mesh", "band 2").
  /// Throws InvalidInput if the announced sizes overflow 32-bit indices.
  MeshAssembler(const v1::MeshInfo& info, std::string what = "mesh");

  /// Adds the next chunk. Throws InvalidInput for a chunk out of order, a
  /// wrong array, an offset that is not the expected one, too many elements,
  /// both or neither value kind, or a non-finite value.
  void add(const v1::MeshChunk& chunk);

  /// All announced arrays are complete.
  bool complete() const { return stage_ == kStages; }

  /// The mesh. Throws InvalidInput unless complete() ("mesh: 300 of 900
  /// positions received") or if validate_mesh fails (index out of range).
  TriangleMesh take();

  /// Bytes held so far.
  size_t bytes() const;

 private:
  static constexpr int kStages = 6;  // positions, indices, normals, uvs, colors, done
  void skip_absent_stages();
  std::vector<double>* double_target();
  size_t stage_size(int stage) const;
  std::string what_;
  v1::MeshInfo info_;
  TriangleMesh mesh_;
  std::vector<uint32_t>* index_target_ = nullptr;
  int stage_ = 0;
  size_t filled_ = 0;
  size_t chunks_ = 0;
};

/// The data arrays a field description needs, with their lengths (elements).
struct DataArraySpec {
  v1::DataChunk::Array array;
  size_t length;
};

/// Which DataChunk arrays `field` needs for a mesh of `num_vertices`
/// vertices, and how long each is. Throws InvalidInput for a description
/// without a kind or with sizes that overflow.
std::vector<DataArraySpec> data_arrays(const v1::FieldDescription& field, size_t num_vertices);

/// Collects DataChunk messages into the arrays data_arrays() announced.
class DataAssembler {
 public:
  explicit DataAssembler(std::vector<DataArraySpec> arrays);
  /// Throws InvalidInput for an array the field does not use, an offset
  /// that is not where that array ended, too many elements, or non-finite
  /// values.
  void add(const v1::DataChunk& chunk);
  bool complete() const;
  /// "VERTEX_VALUES: 10 of 100 values received" for the first incomplete
  /// array, or "" when complete.
  std::string missing() const;
  size_t bytes() const;
  /// The filled arrays (empty for arrays not announced).
  std::vector<double>& values(v1::DataChunk::Array array);
  std::vector<uint32_t>& indices() { return indices_; }

 private:
  struct Slot {
    DataArraySpec spec;
    size_t filled = 0;
  };
  Slot* find(v1::DataChunk::Array array);
  std::vector<Slot> slots_;
  std::vector<std::vector<double>> values_;  // indexed by array enum value
  std::vector<uint32_t> indices_;
  size_t chunks_ = 0;
};

/// The FieldSpec (with in-memory data moved out of `data`) that a field
/// description and its data arrays stand for. `data` must be complete.
/// Throws InvalidInput for a description that is not usable (no kind,
/// empty expression, bad grid sizes, bad barycentric coordinates).
FieldSpec field_spec_from_wire(const v1::FieldDescription& field, DataAssembler& data);

/// The reverse: the description of an in-memory FieldSpec (the data
/// fields set, `path` as the name), and its data chunks through `emit`.
v1::FieldDescription field_description(const FieldSpec& spec);
void for_each_data_chunk(const FieldSpec& spec, const std::function<void(v1::DataChunk&&)>& emit,
                         size_t elements = kChunkElements);

/// Polylines into chunks of at most ~`elements` coordinates each (a long
/// polyline is never split; it gets a chunk of its own).
void for_each_polyline_chunk(const std::vector<Polyline>& polylines,
                             const std::function<void(v1::PolylineChunk&&)>& emit,
                             size_t elements = kChunkElements);

/// Appends a chunk's polylines to `out`, checking iso < num_isovalues,
/// coordinates in threes, faces per segment, and finite coordinates.
void append_polylines(const v1::PolylineChunk& chunk, size_t num_isovalues,
                      std::vector<Polyline>& out);

/// A band of a cut mesh into CutMeshChunk messages: a header chunk, then the
/// mesh's arrays and ORIGINAL_VERTEX.
void for_each_band_chunk(uint32_t band, const TriangleMesh& mesh,
                         const std::vector<uint32_t>& original_vertex,
                         const std::function<void(v1::CutMeshChunk&&)>& emit,
                         size_t elements = kChunkElements);

/// Reassembles bands from CutMeshChunk messages (bands in order, each
/// complete before the next begins).
class BandAssembler {
 public:
  void add(const v1::CutMeshChunk& chunk);
  /// Throws InvalidInput if a band is incomplete.
  void finish();
  std::vector<TriangleMesh> bands;
  std::vector<std::vector<uint32_t>> original_vertex;

 private:
  std::unique_ptr<MeshAssembler> current_;
  size_t original_filled_ = 0;
  size_t num_vertices_ = 0;
};

/// SHA-256 of the mesh's canonical content (sizes, positions, indices and
/// attributes as little-endian bytes), as 64 hex digits: the mesh cache id.
std::string mesh_content_hash(const TriangleMesh& mesh);

/// Bytes a mesh holds in memory (its arrays' payload).
size_t mesh_bytes(const TriangleMesh& mesh);

}  // namespace isoslice::wire
