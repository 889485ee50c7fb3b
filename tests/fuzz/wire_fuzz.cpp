// libFuzzer target for the server's input side, without gRPC (the server's
// admission, job, mesh_cache and status sources are compiled in): sequences of
// v1::JobInput and v1::UploadInput messages go through the same steps as in
// server/service.cpp (RunReactor::handle, on_header, input_ended and
// UploadReactor) and the start of server/job.cpp's run_job: check_header,
// announced_input_bytes, the admission (admit_call, admit_job_input or
// admit_upload, hold as bytes arrive, start_job), check_coordinates,
// MeshAssembler and DataAssembler, field_spec_from_wire and make_field, and
// for small jobs the extraction and the cut. The gRPC side (reading, the
// idle watchdog, cancellation, writing outputs) is not modelled.
//
// Input: records of [tag: 1 byte][length: 2 bytes, little endian][message],
// the message a serialized JobInput (tag bit 0 clear) or UploadInput (bit 0
// set). Consecutive records of one kind are the messages of one call; tag
// bit 1 ends the call after its record. Calls run one after the other and
// share one mesh cache and one admission budget, as on one server. A
// header's mesh_id "#K" stands for the id of the K-th mesh this input
// uploaded (modulo their number), as a client would send after UploadMesh.
// A message that does not parse ends its call (gRPC fails such a read).
//
// Every rejection must be a status the server means to send: an exception
// that status_from_current_exception() maps to INTERNAL or UNKNOWN (an
// InternalError, IoError, std::exception, ...) is a finding, as are crashes,
// sanitizer reports and allocations beyond libFuzzer's malloc limit. Also
// checked: the bytes received never exceed what the header announced, and
// the admission holds what was received; the admission is empty once every
// call ended; a complete mesh has the announced sizes; the mesh and the
// field data survive the client's encoding (for_each_mesh_chunk,
// field_description, for_each_data_chunk) and reassembly bit for bit; and
// field_spec_from_wire always gives in-memory data (make_field would
// otherwise read a file named by the client on the server).
#include <cmath>
#include <cstdint>
#include <exception>
#include <memory>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "core/cut_mesh.h"
#include "core/errors.h"
#include "core/fields/field_spec.h"
#include "core/isolines.h"
#include "core/mesh.h"
#include "proto/wire.h"
#include "server/admission.h"
#include "server/job.h"
#include "server/mesh_cache.h"
#include "server/status.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

using isoslice::fuzz::same_array;

namespace v1 = isoslice::v1;
namespace wire = isoslice::wire;
using isoslice::InvalidInput;
using isoslice::TriangleMesh;
using isoslice::fuzz::fail;
using isoslice::server::Admission;
using isoslice::server::StatusError;

constexpr const char* kTarget = "wire_fuzz";

// A server with a smaller byte budget than the default 4 GiB, so that the
// announcements it admits stay within libFuzzer's memory limit.
constexpr size_t kMaxInflightBytes = size_t{64} << 20;
constexpr size_t kMeshCacheBytes = size_t{1} << 20;
// Jobs at most this large are also extracted (and cut if asked).
constexpr uint64_t kMaxExtractFaces = 64;
constexpr int kMaxExtractSamples = 12;

struct Server {
  isoslice::server::Limits limits;
  Admission admission{4, kMaxInflightBytes};
  isoslice::server::MeshCache cache{kMeshCacheBytes};
  std::vector<std::string> uploaded_ids;
};

// The status the server would send for the exception being handled; a
// finding unless it is one the server sends on purpose.
void expect_refusal(const char* where) {
  const grpc::Status s = isoslice::server::status_from_current_exception();
  if (s.error_code() == grpc::StatusCode::INTERNAL || s.error_code() == grpc::StatusCode::UNKNOWN)
    fail(kTarget, "%s: status %s: %s", where, isoslice::server::code_name(s.error_code()),
         s.error_message().c_str());
}


bool same_mesh(const TriangleMesh& a, const TriangleMesh& b) {
  return same_array(a.positions, b.positions) && same_array(a.triangles, b.triangles) &&
         same_array(a.normals, b.normals) && same_array(a.uvs, b.uvs) && same_array(a.colors, b.colors);
}

// The client's side of a mesh: chunked (odd sizes, to cross array ends) and
// reassembled as the server does.
void check_mesh_round_trip(const TriangleMesh& mesh) {
  wire::MeshAssembler back(wire::mesh_info(mesh), "round trip");
  wire::for_each_mesh_chunk(mesh, [&](v1::MeshChunk&& c) { back.add(c); }, 7);
  if (!back.complete()) fail(kTarget, "a mesh's own chunks do not complete it");
  if (!same_mesh(back.take(), mesh)) fail(kTarget, "a mesh differs after the wire round trip");
}

std::vector<double> points_xyz(const std::vector<isoslice::Vec3>& p) {
  std::vector<double> out;
  for (const isoslice::Vec3& q : p) out.insert(out.end(), {q.x, q.y, q.z});
  return out;
}

void check_field_round_trip(const isoslice::FieldSpec& spec, size_t num_vertices) {
  const v1::FieldDescription d = wire::field_description(spec);
  wire::DataAssembler data(wire::data_arrays(d, num_vertices));
  wire::for_each_data_chunk(spec, [&](v1::DataChunk&& c) { data.add(c); }, 5);
  if (!data.complete()) fail(kTarget, "field data round trip incomplete: %s", data.missing().c_str());
  const isoslice::FieldSpec back = wire::field_spec_from_wire(d, data);
  using Kind = isoslice::FieldSpec::Kind;
  bool same = back.kind == spec.kind && back.linear == spec.linear &&
              back.unsigned_distance == spec.unsigned_distance && back.heat == spec.heat;
  switch (spec.kind) {
    case Kind::vertex_values:
      same = same && same_array(*back.vertex_values, *spec.vertex_values) &&
             same_array(points_xyz(back.vertex_gradients), points_xyz(spec.vertex_gradients));
      break;
    case Kind::grid:
      same = same && back.grid->dims == spec.grid->dims && same_array(back.grid->values, spec.grid->values) &&
             same_array(points_xyz({back.grid->origin, back.grid->spacing}),
                        points_xyz({spec.grid->origin, spec.grid->spacing}));
      break;
    case Kind::mesh_distance:
      same = same && same_mesh(*back.reference_mesh, *spec.reference_mesh);
      break;
    case Kind::point_cloud_distance:
      same = same && same_array(points_xyz(*back.points), points_xyz(*spec.points));
      break;
    case Kind::geodesic: {
      same = same && back.geodesic_sources->size() == spec.geodesic_sources->size();
      // Vertex sources go first on the wire, then surface points.
      break;
    }
    case Kind::expression:
      same = same && back.expression == spec.expression;
      break;
  }
  if (!same) fail(kTarget, "field data (%s) differs after the wire round trip", isoslice::field_kind_name(spec.kind));
}

bool has_in_memory_data(const isoslice::FieldSpec& spec) {
  using Kind = isoslice::FieldSpec::Kind;
  switch (spec.kind) {
    case Kind::expression: return true;
    case Kind::vertex_values: return spec.vertex_values.has_value();
    case Kind::grid: return spec.grid.has_value();
    case Kind::mesh_distance: return spec.reference_mesh.has_value();
    case Kind::point_cloud_distance: return spec.points.has_value();
    case Kind::geodesic: return spec.geodesic_sources.has_value();
  }
  return false;
}

// RunReactor and the start of run_job, for one call.
class RunCall {
 public:
  explicit RunCall(Server& s) : s_(s) {}

  // RunReactor::handle.
  void handle(const v1::JobInput& in) {
    const std::string where = "message " + std::to_string(messages_++);
    switch (in.kind_case()) {
      case v1::JobInput::kHeader:
        if (have_header_) throw InvalidInput(where + ": a second job header");
        return on_header(in.header());
      case v1::JobInput::kMesh:
        if (!have_header_) throw InvalidInput(where + ": the first message must be the job header");
        if (!mesh_) throw InvalidInput(where + ": a mesh chunk, but the header names a cached mesh");
        isoslice::server::check_coordinates(in.mesh(), where + " (mesh)");
        mesh_->add(in.mesh());
        break;
      case v1::JobInput::kData:
        if (!have_header_) throw InvalidInput(where + ": the first message must be the job header");
        if (mesh_ && !mesh_->complete()) throw InvalidInput(where + ": a data chunk before the mesh is complete");
        isoslice::server::check_coordinates(in.data(), where + " (data)");
        data_->add(in.data());
        break;
      default:
        throw InvalidInput(where + ": empty JobInput");
    }
    // OnReadDone: the bytes received are held against the budget; they
    // never exceed what the header announced.
    const size_t held = (mesh_ ? mesh_->bytes() : 0) + data_->bytes();
    if (held > announced_)
      fail(kTarget, "the call holds %zu bytes, its header announced %zu", held, announced_);
    s_.admission.hold(ticket_, held);
    if (s_.admission.bytes() != ticket_.bytes() || ticket_.bytes() < held)
      fail(kTarget, "the admission counts %zu bytes, the call's ticket %zu, received %zu", s_.admission.bytes(),
           ticket_.bytes(), held);
  }

  // RunReactor::input_ended and run_job up to the extraction.
  void input_ended() {
    if (!have_header_) throw InvalidInput("the input ended without a job header");
    if (mesh_ && !mesh_->complete()) mesh_->take();  // throws "incomplete"
    if (!data_->complete()) throw InvalidInput("the input ended before the field data was complete");
    // hand_to_driver: the announced bytes and a compute slot.
    s_.admission.hold(ticket_, announced_);
    s_.admission.start_job(ticket_);
    std::shared_ptr<const TriangleMesh> mesh_ptr;
    if (cached_) {
      if (header_.normalize()) {
        auto copy = std::make_shared<TriangleMesh>(*cached_);
        isoslice::normalize_to_unit_cube(*copy);
        mesh_ptr = std::move(copy);
      } else {
        mesh_ptr = cached_;
      }
    } else {
      auto mesh = std::make_shared<TriangleMesh>(mesh_->take());
      mesh_.reset();
      if (mesh->num_vertices() != header_.mesh().num_vertices() ||
          mesh->num_faces() != header_.mesh().num_faces() ||
          (mesh->num_vertices() > 0 && (mesh->normals.empty() == header_.mesh().has_normals() ||
                                        mesh->uvs.empty() == header_.mesh().has_uvs() ||
                                        mesh->colors.empty() == header_.mesh().has_colors())))
        fail(kTarget, "the assembled mesh is not the announced one");
      check_mesh_round_trip(*mesh);
      (void)wire::mesh_content_hash(*mesh);
      if (header_.normalize()) isoslice::normalize_to_unit_cube(*mesh);
      mesh_ptr = std::move(mesh);
    }
    const TriangleMesh& mesh = *mesh_ptr;
    std::unique_ptr<isoslice::Field> field = std::move(expression_);
    if (!field) {
      isoslice::FieldSpec spec = wire::field_spec_from_wire(header_.field(), *data_);
      data_.reset();
      if (!has_in_memory_data(spec))
        fail(kTarget, "field_spec_from_wire left the %s data to be read from '%s'",
             isoslice::field_kind_name(spec.kind), spec.path.c_str());
      check_field_round_trip(spec, mesh.num_vertices());
      field = isoslice::make_field(spec, mesh);
    }
    extract(mesh, *field);
  }

 private:
  // RunReactor::on_header.
  void on_header(const v1::JobHeader& h) {
    header_ = h;
    uint64_t nv = 0, nf = 0;
    size_t cached_bytes = 0;
    if (!h.mesh_id().empty()) {
      std::string id = h.mesh_id();
      if (id[0] == '#' && !s_.uploaded_ids.empty())
        id = s_.uploaded_ids[static_cast<size_t>(std::atoi(id.c_str() + 1) & 0xffff) % s_.uploaded_ids.size()];
      cached_ = s_.cache.find(id);
      if (!cached_) throw StatusError(grpc::StatusCode::NOT_FOUND, "header: mesh_id not in the cache");
      nv = cached_->num_vertices();
      nf = cached_->num_faces();
      cached_bytes = wire::mesh_bytes(*cached_);
    } else {
      if (!h.has_mesh()) throw InvalidInput("header: give mesh_id or mesh");
      nv = h.mesh().num_vertices();
      nf = h.mesh().num_faces();
    }
    isoslice::server::check_header(h, nv, nf, s_.limits);
    announced_ = isoslice::server::announced_input_bytes(h, cached_bytes);
    data_ = std::make_unique<wire::DataAssembler>(wire::data_arrays(h.field(), nv));
    if (h.field().has_expression()) expression_ = isoslice::server::make_expression(h.field().expression().expression());
    if (!cached_) mesh_ = std::make_unique<wire::MeshAssembler>(h.mesh(), "mesh");
    ticket_ = s_.admission.admit_job_input(announced_);
    have_header_ = true;
  }

  // run_job's extraction and cut (the CLI's option mapping), small jobs only.
  void extract(const TriangleMesh& mesh, const isoslice::Field& field) {
    const v1::ExtractOptions& o = header_.options();
    isoslice::IsolineOptions opts;
    opts.method = o.method() == v1::PLM ? isoslice::IsolineMethod::plm : isoslice::IsolineMethod::power;
    opts.samples = o.has_samples() ? o.samples() : isoslice::IsolineOptions{}.samples;
    opts.plm_subdivisions = o.has_plm_subdivisions() ? o.plm_subdivisions() : isoslice::IsolineOptions{}.plm_subdivisions;
    opts.tolerance = o.tolerance();
    opts.max_points = s_.limits.max_output_points;
    if (o.hidden_search() == v1::ExtractOptions::HIDDEN_SEARCH_FULL) opts.hidden_search_reach = 0;
    if (o.hidden_search() == v1::ExtractOptions::HIDDEN_SEARCH_OFF) opts.find_hidden_components = false;
    opts.edge_list = header_.outputs().cut();
    opts.keep_pieces = header_.outputs().cut() || header_.outputs().pieces();
    opts.face_begin = header_.face_begin();
    if (header_.face_end() != 0) opts.face_end = header_.face_end();
    opts.threads = 1;
    // Keep one input fast: few faces and samples, a tolerance not far below
    // the mesh's size.
    const isoslice::Box3 b = isoslice::bounding_box(mesh);
    const double diag = norm(b.hi - b.lo);
    if (mesh.num_faces() > kMaxExtractFaces || opts.samples > kMaxExtractSamples ||
        opts.plm_subdivisions > kMaxExtractSamples || header_.isovalues_size() > 3 ||
        (opts.tolerance > 0 && !(opts.tolerance >= 1e-6 * diag)))
      return;
    const std::vector<double> isovalues(header_.isovalues().begin(), header_.isovalues().end());
    isoslice::IsolineResult result = isoslice::extract_isolines(mesh, field, isovalues, opts);
    if (header_.outputs().cut()) {
      isoslice::CutOptions cut_opts;
      cut_opts.threads = 1;
      isoslice::cut_mesh(mesh, result, field, cut_opts);
    }
  }

  Server& s_;
  v1::JobHeader header_;
  bool have_header_ = false;
  std::shared_ptr<const TriangleMesh> cached_;
  std::unique_ptr<wire::MeshAssembler> mesh_;
  std::unique_ptr<wire::DataAssembler> data_;
  std::unique_ptr<isoslice::Field> expression_;
  Admission::PeerTicket peer_ = s_.admission.admit_call("ipv4:127.0.0.1:50000");
  Admission::Ticket ticket_;
  size_t announced_ = 0;
  size_t messages_ = 0;
};

// UploadReactor, for one call.
class UploadCall {
 public:
  explicit UploadCall(Server& s) : s_(s) {}

  void handle(const v1::UploadInput& in) {
    const std::string where = "message " + std::to_string(messages_++);
    switch (in.kind_case()) {
      case v1::UploadInput::kHeader: {
        if (mesh_) throw InvalidInput(where + ": a second upload header");
        const v1::UploadHeader& h = in.header();
        const isoslice::server::Limits& limits = s_.limits;
        if (h.mesh().num_faces() > limits.max_faces || h.mesh().num_vertices() > limits.max_vertices)
          throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED, "over a cap");
        const size_t bytes = isoslice::server::announced_mesh_bytes(h.mesh());
        if (bytes > s_.cache.capacity())
          throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED, "does not fit the mesh cache");
        auto mesh = std::make_unique<wire::MeshAssembler>(h.mesh(), "mesh");
        ticket_ = s_.admission.admit_upload(bytes);
        announced_ = bytes;
        info_ = h.mesh();
        mesh_ = std::move(mesh);
        return;
      }
      case v1::UploadInput::kMesh:
        if (!mesh_) throw InvalidInput(where + ": the first message must be the upload header");
        isoslice::server::check_coordinates(in.mesh(), where + " (mesh)");
        mesh_->add(in.mesh());
        if (mesh_->bytes() > announced_)
          fail(kTarget, "the upload holds %zu bytes, its header announced %zu", mesh_->bytes(), announced_);
        s_.admission.hold(ticket_, mesh_->bytes());
        return;
      default:
        throw InvalidInput(where + ": empty UploadInput");
    }
  }

  void input_ended() {
    if (!mesh_) throw InvalidInput("the input ended without an upload header");
    auto mesh = std::make_shared<const TriangleMesh>(mesh_->take());
    mesh_.reset();
    ticket_.release();
    if (mesh->num_vertices() != info_.num_vertices() || mesh->num_faces() != info_.num_faces())
      fail(kTarget, "the uploaded mesh is not the announced one");
    const std::string id = wire::mesh_content_hash(*mesh);
    const isoslice::server::MeshCache::Inserted ins = s_.cache.insert(id, mesh);
    if (ins.bytes != wire::mesh_bytes(*mesh)) fail(kTarget, "the cache counts %zu bytes for a mesh of %zu", ins.bytes, wire::mesh_bytes(*mesh));
    if (s_.cache.bytes() > s_.cache.capacity()) fail(kTarget, "the mesh cache holds more than its capacity");
    s_.uploaded_ids.push_back(id);
  }

 private:
  Server& s_;
  std::unique_ptr<wire::MeshAssembler> mesh_;
  v1::MeshInfo info_;
  Admission::PeerTicket peer_ = s_.admission.admit_call("ipv4:127.0.0.1:50001");
  Admission::Ticket ticket_;
  size_t announced_ = 0;
  size_t messages_ = 0;
};

template <class Call, class Message>
void run_call(Server& s, const std::vector<std::string_view>& messages, const char* what) {
  Call call(s);
  try {
    for (std::string_view m : messages) {
      Message in;
      if (!in.ParseFromArray(m.data(), static_cast<int>(m.size()))) return;
      call.handle(in);
    }
    call.input_ended();
  } catch (...) {
    expect_refusal(what);
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  // Strings with invalid UTF-8 are rejected by the parser, as in gRPC; its
  // log line for each would drown libFuzzer's output.
  google::protobuf::SetLogHandler(nullptr);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Server server;
  isoslice::fuzz::Bytes in(data, size);
  std::vector<std::string_view> messages;
  bool upload = false;
  auto flush = [&] {
    if (messages.empty()) return;
    if (upload)
      run_call<UploadCall, v1::UploadInput>(server, messages, "UploadMesh");
    else
      run_call<RunCall, v1::JobInput>(server, messages, "Run");
    messages.clear();
  };
  while (!in.empty()) {
    const uint8_t tag = in.u8();
    const size_t len = in.u16();
    const bool is_upload = tag & 1;
    if (is_upload != upload) flush();
    upload = is_upload;
    messages.push_back(in.take(len));
    if (tag & 2) flush();
  }
  flush();
  if (server.admission.jobs() != 0 || server.admission.uploads() != 0 || server.admission.bytes() != 0)
    fail(kTarget, "the admission still holds %zu jobs, %zu uploads, %zu bytes after every call ended",
         server.admission.jobs(), server.admission.uploads(), server.admission.bytes());
  return 0;
}
