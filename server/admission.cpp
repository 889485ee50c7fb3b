#include "server/admission.h"

#include <cmath>
#include <cstdio>
#include <string>

#include "core/errors.h"
#include "core/isolines.h"
#include "proto/wire.h"
#include "server/status.h"

namespace isoslice::server {

namespace {

// Saturating arithmetic: announced sizes come from the client.
uint64_t sat_mul(uint64_t a, uint64_t b) {
  if (a != 0 && b > UINT64_MAX / a) return UINT64_MAX;
  return a * b;
}
uint64_t sat_add(uint64_t a, uint64_t b) { return a > UINT64_MAX - b ? UINT64_MAX : a + b; }

[[noreturn]] void over_cap(const std::string& what, uint64_t cap, const char* flag) {
  throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                    what + "; this server's cap is " + std::to_string(cap) + " (--" + flag + ")");
}

constexpr size_t kMaxExpressionBytes = 64 * 1024;
constexpr uint32_t kMaxPictureSide = 16384;

}  // namespace

size_t announced_mesh_bytes(const v1::MeshInfo& info) {
  const uint64_t nv = info.num_vertices(), nf = info.num_faces();
  uint64_t per_vertex = 3 * sizeof(double);
  if (info.has_normals()) per_vertex += 3 * sizeof(double);
  if (info.has_uvs()) per_vertex += 2 * sizeof(double);
  if (info.has_colors()) per_vertex += 4 * sizeof(float);
  return sat_add(sat_mul(nv, per_vertex), sat_mul(nf, 3 * sizeof(uint32_t)));
}

size_t announced_input_bytes(const v1::JobHeader& header, size_t cached_mesh_bytes) {
  const bool streamed = header.mesh_id().empty();
  uint64_t bytes = streamed ? announced_mesh_bytes(header.mesh())
                            : (header.normalize() ? cached_mesh_bytes : 0);
  const size_t nv = streamed ? header.mesh().num_vertices() : 0;
  for (const wire::DataArraySpec& a : wire::data_arrays(header.field(), nv)) {
    const size_t element =
        a.array == v1::DataChunk::REFERENCE_INDICES ? sizeof(uint32_t) : sizeof(double);
    bytes = sat_add(bytes, sat_mul(a.length, element));
  }
  return bytes;
}

void check_header(const v1::JobHeader& h, uint64_t nv, uint64_t nf, const Limits& limits) {
  if (nf > limits.max_faces) over_cap("the mesh has " + std::to_string(nf) + " faces", limits.max_faces, "max_faces");
  if (nv > limits.max_vertices)
    over_cap("the mesh has " + std::to_string(nv) + " vertices", limits.max_vertices, "max_vertices");

  if (h.isovalues_size() == 0) throw InvalidInput("header: no isovalues (give at least one)");
  if (static_cast<uint64_t>(h.isovalues_size()) > limits.max_isovalues)
    over_cap("the job has " + std::to_string(h.isovalues_size()) + " isovalues", limits.max_isovalues,
             "max_isovalues");
  for (int i = 0; i < h.isovalues_size(); ++i)
    if (!std::isfinite(h.isovalues(i)))
      throw InvalidInput("header: isovalue " + std::to_string(i) + " is not finite");

  const v1::ExtractOptions& o = h.options();
  if (!v1::Method_IsValid(o.method()))
    throw InvalidInput("header: options.method " + std::to_string(o.method()) + " is not a known method");
  if (!v1::ExtractOptions::HiddenSearch_IsValid(o.hidden_search()))
    throw InvalidInput("header: options.hidden_search " + std::to_string(o.hidden_search()) +
                       " is not a known mode");
  const bool plm = o.method() == v1::PLM;
  const int64_t samples = o.has_samples() ? o.samples() : IsolineOptions{}.samples;
  const int64_t k = o.has_plm_subdivisions() ? o.plm_subdivisions() : IsolineOptions{}.plm_subdivisions;
  if (samples < 0) throw InvalidInput("header: options.samples is " + std::to_string(samples) + " (must be >= 0)");
  // plm_subdivisions has one cap, the core's: no server flag raises or lowers it.
  if (plm && (k < 1 || k > kMaxPlmSubdivisions))
    throw InvalidInput("header: options.plm_subdivisions is " + std::to_string(k) + " (must be in [1, " +
                       std::to_string(kMaxPlmSubdivisions) + "])");
  if (static_cast<uint64_t>(samples) > limits.max_samples)
    over_cap("options.samples is " + std::to_string(samples), limits.max_samples, "max_samples");
  if (!std::isfinite(o.tolerance()) || o.tolerance() < 0)
    throw InvalidInput("header: options.tolerance must be finite and >= 0");
  {
    // At most 3 edges per face (a triangle soup); PLM adds its interior grid.
    const uint64_t per_edge = plm ? static_cast<uint64_t>(k - 1) : static_cast<uint64_t>(samples);
    uint64_t points = sat_add(nv, sat_mul(sat_mul(3, nf), per_edge));
    if (plm && k > 2) points = sat_add(points, sat_mul(nf, static_cast<uint64_t>((k - 1) * (k - 2) / 2)));
    if (points > limits.max_sample_points)
      over_cap("the job needs about " + std::to_string(points) + " field samples (faces x samples)",
               limits.max_sample_points, "max_sample_points");
  }

  const v1::FieldDescription& f = h.field();
  switch (f.kind_case()) {
    case v1::FieldDescription::kExpression:
      if (f.expression().expression().size() > kMaxExpressionBytes)
        throw InvalidInput("field: the expression has " + std::to_string(f.expression().expression().size()) +
                           " bytes (at most 65536)");
      break;
    case v1::FieldDescription::kVertexValues:
      if (!v1::Interpolation_IsValid(f.vertex_values().interpolation()))
        throw InvalidInput("field: vertex_values.interpolation is not a known value");
      break;
    case v1::FieldDescription::kGrid: {
      const v1::GridField& g = f.grid();
      if (!v1::Interpolation_IsValid(g.interpolation()))
        throw InvalidInput("field: grid.interpolation is not a known value");
      const double extent[3] = {g.spacing_x() * static_cast<double>(g.nx()), g.spacing_y() * static_cast<double>(g.ny()),
                                g.spacing_z() * static_cast<double>(g.nz())};
      for (double v : {g.origin_x(), g.origin_y(), g.origin_z(), extent[0], extent[1], extent[2]})
        if (!std::isfinite(v) || std::abs(v) > kMaxCoordinate)
          throw InvalidInput("field: the grid's origin or extent (spacing x samples) is not finite or beyond +-1e30");
      break;
    }
    case v1::FieldDescription::kGeodesic:
      if (!v1::GeodesicField::Method_IsValid(f.geodesic().method()))
        throw InvalidInput("field: geodesic.method is not a known value");
      break;
    default:
      break;
  }
  if (h.normalize()) {
    const char* kind = f.kind_case() == v1::FieldDescription::kGrid               ? "grid"
                       : f.kind_case() == v1::FieldDescription::kMeshDistance       ? "mesh_distance"
                       : f.kind_case() == v1::FieldDescription::kPointCloudDistance ? "point_cloud_distance"
                                                                                     : nullptr;
    if (kind)
      throw InvalidInput(std::string("header: normalize moves the mesh but not the data of a ") + kind +
                         " field; send the mesh in the data's coordinates");
  }

  const v1::Outputs& out = h.outputs();
  if (h.face_end() != 0 || h.face_begin() != 0) {
    const uint64_t end = h.face_end() != 0 ? h.face_end() : nf;
    if (h.face_begin() > end || end > nf)
      throw InvalidInput("header: face range [" + std::to_string(h.face_begin()) + ", " + std::to_string(end) +
                         ") does not fit the mesh's " + std::to_string(nf) + " faces");
    if (out.cut() && (h.face_begin() != 0 || end != nf))
      throw InvalidInput("header: outputs.cut needs the whole mesh, not the shard [" +
                         std::to_string(h.face_begin()) + ", " + std::to_string(end) + ")");
  }
  if (out.picture()) {
    const v1::PictureOptions& p = out.picture_options();
    if (!v1::PictureOptions::View_IsValid(p.view()))
      throw InvalidInput("header: picture_options.view is not a known view");
    if (p.width() > kMaxPictureSide || p.height() > kMaxPictureSide)
      throw InvalidInput("header: picture size " + std::to_string(p.width()) + "x" +
                         std::to_string(p.height()) + " (each side at most 16384)");
    const uint64_t w = p.width() ? p.width() : 1024, ht = p.height() ? p.height() : 768;
    if (w * ht > limits.max_picture_pixels)
      over_cap("the picture has " + std::to_string(w * ht) + " pixels", limits.max_picture_pixels,
               "max_picture_pixels");
  }
}

namespace {

template <class Values>
void check_values(const Values& values, uint64_t offset, const std::string& what, const char* array) {
  for (int i = 0; i < values.size(); ++i) {
    const double v = values.Get(i);
    if (std::isfinite(v) && std::abs(v) > kMaxCoordinate) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.6g", v);
      throw InvalidInput(what + ": " + array + " of point " + std::to_string((offset + i) / 3) + " is " + buf +
                         "; coordinates beyond +-1e30 are refused (the geometric predicates would overflow)");
    }
  }
}

}  // namespace

void check_coordinates(const v1::MeshChunk& chunk, const std::string& what) {
  if (chunk.array() != v1::MeshChunk::POSITIONS) return;
  check_values(chunk.values_f64(), chunk.offset(), what, "POSITIONS");
  check_values(chunk.values_f32(), chunk.offset(), what, "POSITIONS");
}

void check_coordinates(const v1::DataChunk& chunk, const std::string& what) {
  if (chunk.array() == v1::DataChunk::REFERENCE_POSITIONS)
    check_values(chunk.values(), chunk.offset(), what, "REFERENCE_POSITIONS");
  else if (chunk.array() == v1::DataChunk::POINTS)
    check_values(chunk.values(), chunk.offset(), what, "POINTS");
}

// ---- Admission --------------------------------------------------------------

std::string peer_host(std::string_view peer) {
  // "ipv4:1.2.3.4:port", "ipv6:[::1]:port", "unix:/path" (no port).
  if (peer.rfind("ipv4:", 0) == 0 || peer.rfind("ipv6:", 0) == 0) {
    const size_t colon = peer.rfind(':');
    const size_t bracket = peer.rfind(']');
    if (colon != std::string_view::npos && colon > 4 && (bracket == std::string_view::npos || colon > bracket))
      return std::string(peer.substr(0, colon));
  }
  return std::string(peer);
}

Admission::Ticket& Admission::Ticket::operator=(Ticket&& o) noexcept {
  if (this != &o) {
    release();
    owner_ = o.owner_;
    bytes_ = o.bytes_;
    job_ = o.job_;
    upload_ = o.upload_;
    o.owner_ = nullptr;
  }
  return *this;
}

void Admission::Ticket::release() {
  if (owner_) owner_->release(*this);
  owner_ = nullptr;
}

Admission::PeerTicket& Admission::PeerTicket::operator=(PeerTicket&& o) noexcept {
  if (this != &o) {
    release();
    owner_ = o.owner_;
    host_ = std::move(o.host_);
    o.owner_ = nullptr;
  }
  return *this;
}

void Admission::PeerTicket::release() {
  if (owner_) owner_->release(*this);
  owner_ = nullptr;
}

Admission::PeerTicket Admission::admit_call(std::string_view peer) {
  std::string host = peer_host(peer);
  std::lock_guard<std::mutex> lock(mutex_);
  size_t& n = calls_by_host_[host];
  if (n >= caps_.max_calls_per_peer) {
    throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                      "this peer (" + host + ") has " + std::to_string(n) +
                          " calls open; this server allows at most " + std::to_string(caps_.max_calls_per_peer) +
                          " per peer host (--max_calls_per_peer); finish some first");
  }
  ++n;
  ++calls_;
  PeerTicket t;
  t.owner_ = this;
  t.host_ = std::move(host);
  return t;
}

void Admission::release(PeerTicket& t) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = calls_by_host_.find(t.host_);
  if (it == calls_by_host_.end()) return;
  --calls_;
  if (--it->second == 0) calls_by_host_.erase(it);
}

void Admission::check_room_locked(size_t bytes, const char* what) const {
  if (bytes > caps_.max_bytes || bytes_ + bytes > caps_.max_bytes)
    throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                      std::string(what) + " " + std::to_string(bytes) + " bytes; with " + std::to_string(bytes_) +
                          " bytes already held for other requests that exceeds " +
                          std::to_string(caps_.max_bytes) + " (--max_inflight_bytes)");
}

void Admission::check_job_slot_locked() const {
  if (jobs_ >= caps_.max_jobs)
    throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                      std::to_string(jobs_) + " jobs are running; this server runs at most " +
                          std::to_string(caps_.max_jobs) + " at once (--max_concurrent_jobs); retry later");
}

Admission::Ticket Admission::admit_job_input(size_t announced) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (draining_)
    throw StatusError(grpc::StatusCode::UNAVAILABLE, "the server is shutting down; retry on another replica");
  check_job_slot_locked();
  check_room_locked(announced, "the input announces");
  Ticket t;
  t.owner_ = this;
  return t;
}

Admission::Ticket Admission::admit_upload(size_t announced) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (draining_)
    throw StatusError(grpc::StatusCode::UNAVAILABLE, "the server is shutting down; retry on another replica");
  if (uploads_ >= caps_.max_uploads)
    throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                      std::to_string(uploads_) + " uploads are receiving; this server takes at most " +
                          std::to_string(caps_.max_uploads) + " at once (--max_concurrent_uploads); retry later");
  check_room_locked(announced, "the upload announces");
  ++uploads_;
  Ticket t;
  t.owner_ = this;
  t.upload_ = true;
  return t;
}

void Admission::hold(Ticket& t, size_t bytes) {
  if (!t.owner_ || bytes <= t.bytes_) return;
  std::lock_guard<std::mutex> lock(mutex_);
  check_room_locked(bytes - t.bytes_, "the input needs");
  bytes_ += bytes - t.bytes_;
  t.bytes_ = bytes;
}

void Admission::start_job(Ticket& t) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!t.owner_ || t.job_) return;
  // A call admitted before a drain began still runs: the drain lets
  // in-flight calls finish, those still sending their input included.
  check_job_slot_locked();
  ++jobs_;
  t.job_ = true;
}

void Admission::release(Ticket& t) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (t.job_) --jobs_;
  if (t.upload_) --uploads_;
  bytes_ -= t.bytes_;
  t.bytes_ = 0;
  t.job_ = t.upload_ = false;
}

void Admission::start_draining() {
  std::lock_guard<std::mutex> lock(mutex_);
  draining_ = true;
}

bool Admission::draining() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return draining_;
}

size_t Admission::jobs() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return jobs_;
}
size_t Admission::uploads() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return uploads_;
}
size_t Admission::bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return bytes_;
}
size_t Admission::calls() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return calls_;
}

}  // namespace isoslice::server
