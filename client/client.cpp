#include "client/client.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>

#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <fstream>
#include <future>
#include <iterator>
#include <mutex>
#include <random>
#include <sstream>
#include <system_error>
#include <thread>
#include <utility>

#include "core/errors.h"
#include "core/polyline_io.h"
#include "core/shards.h"
#include "isoslice/v1/isoslice.grpc.pb.h"
#include "proto/wire.h"

namespace isoslice {

namespace v1 = ::isoslice::v1;
using Clock = std::chrono::steady_clock;

namespace {

// Debian's Abseil has its own string_view, so messages are built with a stream.
template <class... Parts>
std::string cat(const Parts&... parts) {
  std::ostringstream os;
  (os << ... << parts);
  return os.str();
}

// gRPC's codes have the same numbers as absl's.
absl::Status to_absl(const grpc::Status& s) {
  if (s.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(s.error_code()), s.error_message());
}

double seconds_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// ---- Targets ---------------------------------------------------------------

bool is_ipv4_literal(const std::string& host) {
  in_addr a;
  return inet_pton(AF_INET, host.c_str(), &a) == 1;
}

bool is_ipv6_literal(const std::string& host) {
  in6_addr a;
  return inet_pton(AF_INET6, host.c_str(), &a) == 1;
}

// Splits "host:port" / "[v6]:port"; the port must be a number.
absl::Status split_host_port(std::string_view entry, std::string& host, std::string& port) {
  size_t colon;
  if (!entry.empty() && entry.front() == '[') {
    size_t close = entry.find(']');
    if (close == std::string_view::npos || close + 1 >= entry.size() || entry[close + 1] != ':')
      return absl::InvalidArgumentError(cat("target entry '", entry, "': expected [IPV6]:PORT"));
    host = std::string(entry.substr(1, close - 1));
    colon = close + 1;
  } else {
    colon = entry.rfind(':');
    if (colon == std::string_view::npos || colon == 0)
      return absl::InvalidArgumentError(cat("target entry '", entry, "': expected HOST:PORT"));
    host = std::string(entry.substr(0, colon));
  }
  port = std::string(entry.substr(colon + 1));
  if (port.empty() || port.size() > 5 ||
      !std::all_of(port.begin(), port.end(), [](char c) { return c >= '0' && c <= '9'; }) ||
      std::stoi(port) > 65535)
    return absl::InvalidArgumentError(cat("target entry '", entry, "': bad port '", port, "'"));
  return absl::OkStatus();
}

std::string read_file(const std::string& path, absl::Status& status) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    status = absl::FailedPreconditionError(cat("cannot read '", path, "'"));
    return {};
  }
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// ---- grpc.health.v1 ----------------------------------------------------------
// The two messages of Health/Check are encoded by hand (HealthCheckRequest:
// field 1 string service; HealthCheckResponse: field 1 enum status), so the
// client needs no copy of health.proto and cannot clash with one linked
// elsewhere into the same program.

std::string encode_health_request(std::string_view service) {
  std::string out;
  if (service.empty()) return out;
  out.push_back(0x0a);  // field 1, length-delimited
  for (uint64_t n = service.size(); ; n >>= 7) {
    if (n < 0x80) {
      out.push_back(static_cast<char>(n));
      break;
    }
    out.push_back(static_cast<char>((n & 0x7f) | 0x80));
  }
  out.append(service);
  return out;
}

bool read_varint(std::string_view& in, uint64_t& v) {
  v = 0;
  for (int shift = 0; shift < 64; shift += 7) {
    if (in.empty()) return false;
    const auto b = static_cast<unsigned char>(in.front());
    in.remove_prefix(1);
    v |= static_cast<uint64_t>(b & 0x7f) << shift;
    if (!(b & 0x80)) return true;
  }
  return false;
}

// The status field (0 = UNKNOWN, 1 = SERVING, 2 = NOT_SERVING, 3 =
// SERVICE_UNKNOWN), or -1 if the bytes are not a valid message.
int decode_health_status(std::string_view in) {
  int status = 0;
  while (!in.empty()) {
    uint64_t tag, v;
    if (!read_varint(in, tag)) return -1;
    switch (tag & 7) {
      case 0:
        if (!read_varint(in, v)) return -1;
        if ((tag >> 3) == 1) status = static_cast<int>(v);
        break;
      case 1:
        if (in.size() < 8) return -1;
        in.remove_prefix(8);
        break;
      case 2:
        if (!read_varint(in, v) || v > in.size()) return -1;
        in.remove_prefix(v);
        break;
      case 5:
        if (in.size() < 4) return -1;
        in.remove_prefix(4);
        break;
      default:
        return -1;
    }
  }
  return status;
}

/// Thrown from a chunk callback when the stream broke, to stop producing chunks.
struct StreamClosed {};

v1::PictureOptions::View picture_view(PictureRequest::View v) {
  switch (v) {
    case PictureRequest::View::iso: return v1::PictureOptions::ISO;
    case PictureRequest::View::front: return v1::PictureOptions::FRONT;
    case PictureRequest::View::back: return v1::PictureOptions::BACK;
    case PictureRequest::View::top: return v1::PictureOptions::TOP;
    case PictureRequest::View::bottom: return v1::PictureOptions::BOTTOM;
    case PictureRequest::View::left: return v1::PictureOptions::LEFT;
    case PictureRequest::View::right: return v1::PictureOptions::RIGHT;
  }
  return v1::PictureOptions::ISO;
}

}  // namespace

// ---- Public helpers ----------------------------------------------------------

absl::StatusOr<std::string> grpc_target(std::string_view target) {
  if (target.empty()) return absl::InvalidArgumentError("empty server target");
  // A URI (dns:///, ipv4:, ipv6:, unix:, ...) is gRPC's business.
  for (std::string_view scheme : {"dns:", "ipv4:", "ipv6:", "unix:", "unix-abstract:", "vsock:", "xds:"})
    if (target.substr(0, scheme.size()) == scheme) return std::string(target);
  if (target.find("://") != std::string_view::npos) return std::string(target);
  if (target.find(',') == std::string_view::npos) {
    std::string host, port;
    if (absl::Status s = split_host_port(target, host, port); !s.ok()) return s;
    return std::string(target);
  }
  std::vector<std::string> v4, v6;
  size_t start = 0;
  while (true) {
    size_t comma = target.find(',', start);
    std::string_view entry = target.substr(start, comma == std::string_view::npos ? target.npos : comma - start);
    if (entry.empty())
      return absl::InvalidArgumentError(cat("empty entry in server list '", target, "'"));
    std::string host, port;
    if (absl::Status s = split_host_port(entry, host, port); !s.ok()) return s;
    if (is_ipv4_literal(host)) {
      v4.push_back(cat(host, ":", port));
    } else if (is_ipv6_literal(host)) {
      v6.push_back(cat("[", host, "]:", port));
    } else {
      addrinfo hints{};
      hints.ai_family = AF_INET;
      hints.ai_socktype = SOCK_STREAM;
      addrinfo* res = nullptr;
      int rc = getaddrinfo(host.c_str(), nullptr, &hints, &res);
      if (rc != 0 || !res)
        return absl::InvalidArgumentError(
            cat("cannot resolve '", host, "' (IPv4) in server list '", target,
                         "'; for a DNS name use one dns:///NAME:PORT target"));
      std::vector<std::string> seen;
      for (addrinfo* a = res; a; a = a->ai_next) {
        char buf[INET_ADDRSTRLEN];
        const auto* sin = reinterpret_cast<const sockaddr_in*>(a->ai_addr);
        if (!inet_ntop(AF_INET, &sin->sin_addr, buf, sizeof buf)) continue;
        std::string addr = cat(buf, ":", port);
        if (std::find(seen.begin(), seen.end(), addr) == seen.end()) seen.push_back(addr);
      }
      freeaddrinfo(res);
      v4.insert(v4.end(), seen.begin(), seen.end());
    }
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  if (!v4.empty() && !v6.empty())
    return absl::InvalidArgumentError(
        cat("server list '", target, "' mixes IPv4 and IPv6 addresses"));
  const std::vector<std::string>& list = v4.empty() ? v6 : v4;
  std::string out = v4.empty() ? "ipv6:" : "ipv4:";
  for (size_t i = 0; i < list.size(); ++i) out += (i ? "," : "") + list[i];
  return out;
}

double retry_delay_seconds(const ClientOptions& opts, int attempt, double unit) {
  double bound = opts.initial_backoff_seconds * std::pow(opts.backoff_multiplier, std::max(0, attempt - 1));
  bound = std::min(bound, opts.max_backoff_seconds);
  return std::max(0.0, bound) * std::clamp(unit, 0.0, 1.0);
}

// ---- Client ------------------------------------------------------------------

struct Client::Impl {
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::Isoslice::Stub> stub;
  std::unique_ptr<grpc::GenericStub> generic;
  std::mutex rng_mutex;
  std::mt19937_64 rng{std::random_device{}()};

  double uniform() {
    std::lock_guard<std::mutex> lock(rng_mutex);
    return std::uniform_real_distribution<double>(0, 1)(rng);
  }
};

Client::Client(ClientOptions opts) : opts_(std::move(opts)), impl_(std::make_unique<Impl>()) {
  absl::StatusOr<std::string> target = grpc_target(opts_.target);
  if (!target.ok()) {
    status_ = target.status();
    return;
  }
  std::shared_ptr<grpc::ChannelCredentials> creds;
  const bool tls = opts_.tls || !opts_.tls_root_ca_file.empty() || !opts_.tls_cert_file.empty() ||
                   !opts_.tls_key_file.empty();
  if (tls) {
    if (opts_.tls_cert_file.empty() != opts_.tls_key_file.empty()) {
      status_ = absl::InvalidArgumentError("mutual TLS needs both a client certificate and its key");
      return;
    }
    grpc::SslCredentialsOptions ssl;
    if (!opts_.tls_root_ca_file.empty()) ssl.pem_root_certs = read_file(opts_.tls_root_ca_file, status_);
    if (!opts_.tls_cert_file.empty()) {
      ssl.pem_cert_chain = read_file(opts_.tls_cert_file, status_);
      ssl.pem_private_key = read_file(opts_.tls_key_file, status_);
    }
    if (!status_.ok()) return;
    creds = grpc::SslCredentials(ssl);
  } else {
    creds = grpc::InsecureChannelCredentials();
  }
  grpc::ChannelArguments args;
  args.SetLoadBalancingPolicyName(opts_.load_balancing_policy);
  // Our policy, not one from DNS TXT records.
  args.SetInt(GRPC_ARG_SERVICE_CONFIG_DISABLE_RESOLUTION, 1);
  args.SetMaxReceiveMessageSize(opts_.max_receive_message_bytes);
  args.SetMaxSendMessageSize(-1);
  // Reconnect soon after a refused connection, so that retries within a
  // few seconds see a restarted replica (gRPC's default starts at 1 s).
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 5000);
  // Our own retries (below) replace gRPC's transparent ones, which are
  // limited to what fits its retry buffer and would hide attempts from us.
  args.SetInt(GRPC_ARG_ENABLE_RETRIES, 0);
  if (!opts_.tls_server_name.empty()) args.SetSslTargetNameOverride(opts_.tls_server_name);
  impl_->channel = grpc::CreateCustomChannel(*target, creds, args);
  impl_->stub = v1::Isoslice::NewStub(impl_->channel);
  impl_->generic = std::make_unique<grpc::GenericStub>(impl_->channel);
}

Client::~Client() = default;

namespace {

// Deadline, metadata and retries shared by every call.
class CallPolicy {
 public:
  /// `deadline`: an absolute one shared with other calls (a sharded job's),
  /// instead of deadline_seconds from now.
  CallPolicy(const ClientOptions& opts, grpc::Channel& channel, std::string request_id = {},
             std::optional<Clock::time_point> deadline = std::nullopt)
      : opts_(opts), channel_(channel), request_id_(std::move(request_id)), start_(Clock::now()) {
    if (deadline)
      deadline_ = deadline;
    else if (opts.deadline_seconds > 0)
      deadline_ = start_ + std::chrono::duration_cast<Clock::duration>(
                               std::chrono::duration<double>(opts.deadline_seconds));
  }

  void prepare(grpc::ClientContext& ctx) const {
    if (deadline_) {
      // ClientContext wants a system_clock deadline.
      ctx.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::duration_cast<std::chrono::system_clock::duration>(*deadline_ - Clock::now()));
    }
    if (!opts_.token.empty()) ctx.AddMetadata("authorization", "Bearer " + opts_.token);
    if (!request_id_.empty()) ctx.AddMetadata("x-request-id", request_id_);
  }

  /// Whether to try again after `status` on attempt `attempt` (1-based);
  /// sleeps the backoff first. False when attempts or time ran out, or stop
  /// was requested.
  bool retry(const absl::Status& status, int attempt, double unit, const std::stop_token& stop) const {
    if (status.code() != absl::StatusCode::kUnavailable || attempt >= opts_.max_attempts) return false;
    const Clock::time_point until =
        Clock::now() + std::chrono::duration_cast<Clock::duration>(
                           std::chrono::duration<double>(retry_delay_seconds(opts_, attempt, unit)));
    if (deadline_ && until >= *deadline_) return false;
    // Wait on the channel rather than sleep: with the sync API nothing else
    // polls its sockets between calls, and a reconnection in progress would
    // otherwise only be noticed by gRPC's 5-second backup poller.
    while (!stop.stop_requested()) {
      const Clock::time_point now = Clock::now();
      if (now >= until) break;
      const auto slice = std::min<Clock::duration>(until - now, std::chrono::milliseconds(50));
      channel_.WaitForStateChange(channel_.GetState(/*try_to_connect=*/true),
                                  std::chrono::system_clock::now() + slice);
    }
    return !stop.stop_requested();
  }

  double elapsed() const { return seconds_between(start_, Clock::now()); }

 private:
  const ClientOptions& opts_;
  grpc::Channel& channel_;
  std::string request_id_;
  Clock::time_point start_;
  std::optional<Clock::time_point> deadline_;
};

// The last failure (code and message), saying how many attempts were made.
absl::Status with_attempts(absl::Status s, int attempts) {
  if (s.ok() || attempts <= 1) return s;
  return absl::Status(s.code(), cat(s.message(), " (after ", attempts, " attempts)"));
}

template <class Message>
void count(uint64_t& messages, uint64_t& bytes, const Message& m) {
  ++messages;
  bytes += m.ByteSizeLong() + 5;
}

bool finite(double x, double y, double z) {
  return std::isfinite(x) && std::isfinite(y) && std::isfinite(z);
}

// A PieceChunk into `r` (isoslice.proto): every crossing comes before every
// piece, and pieces name crossings by index counted from the first.
void append_pieces(const v1::PieceChunk& c, size_t num_isovalues, JobResult& r) {
  if (c.crossings_size() > 0 && !r.pieces.empty())
    throw InvalidInput(cat("piece chunk: crossing after ", r.pieces.size(), " pieces"));
  for (const v1::CrossingMessage& m : c.crossings()) {
    if (m.iso() >= num_isovalues)
      throw InvalidInput(
          cat("crossing ", r.crossings.size(), ": isovalue ", m.iso(), " of ", num_isovalues));
    if (!finite(m.x(), m.y(), m.z()) || !std::isfinite(m.t()))
      throw InvalidInput(cat("crossing ", r.crossings.size(), ": non-finite coordinates"));
    r.crossings.push_back({{m.x(), m.y(), m.z()}, m.edge(), m.vertex(), m.t()});
    r.crossing_iso.push_back(m.iso());
  }
  for (const v1::PieceMessage& m : c.pieces()) {
    const size_t i = r.pieces.size();
    if (m.iso() >= num_isovalues)
      throw InvalidInput(cat("piece ", i, ": isovalue ", m.iso(), " of ", num_isovalues));
    const bool loop = m.begin() == kNoFace && m.end() == kNoFace;
    if (!loop && (m.begin() >= r.crossings.size() || m.end() >= r.crossings.size()))
      throw InvalidInput(
          cat("piece ", i, ": crossings ", m.begin(), ", ", m.end(), " of ", r.crossings.size()));
    if (m.interior_size() % 3 != 0)
      throw InvalidInput(cat("piece ", i, ": interior not in x, y, z threes"));
    CurvePiece p;
    p.face = m.face();
    p.iso = m.iso();
    p.begin = m.begin();
    p.end = m.end();
    p.edge = m.edge();
    p.interior.reserve(m.interior_size() / 3);
    for (int k = 0; k + 2 < m.interior_size(); k += 3) {
      if (!finite(m.interior(k), m.interior(k + 1), m.interior(k + 2)))
        throw InvalidInput(cat("piece ", i, ": non-finite interior point"));
      p.interior.push_back({m.interior(k), m.interior(k + 1), m.interior(k + 2)});
    }
    r.pieces.push_back(std::move(p));
  }
}

// The summary's stats; from its older key counts if the server sends no
// ExtractionStats.
void read_stats(const v1::JobSummary& s, JobResult& r) {
  IsolineStats& st = r.stats;
  if (!s.has_stats()) {
    st.faces = r.num_faces;
    st.vertices = r.num_vertices;
    st.polylines = s.polylines();
    st.closed_polylines = s.closed_polylines();
    st.points = s.points();
    st.crossed_faces = s.crossed_faces();
    st.e_avg = s.e_avg();
    st.e_max = s.e_max();
    st.seconds.total = s.seconds_total();
    return;
  }
  const v1::ExtractionStats& m = s.stats();
  st.faces = m.faces();
  st.vertices = m.vertices();
  st.edges = m.edges();
  st.degenerate_faces = m.degenerate_faces();
  st.crossed_faces = m.crossed_faces();
  st.faces_at_isovalue = m.faces_at_isovalue();
  st.crossings = m.crossings();
  st.polylines = m.polylines();
  st.closed_polylines = m.closed_polylines();
  st.points = m.points();
  st.singular_points = m.singular_points();
  st.hidden_components = m.hidden_components();
  st.unresolved_regions = m.unresolved_regions();
  st.unconverged_points = m.unconverged_points();
  st.nan_points = m.nan_points();
  st.nan_faces.assign(m.nan_faces().begin(), m.nan_faces().end());
  r.nan_faces_total = std::max<uint64_t>(m.nan_faces_total(), st.nan_faces.size());
  st.field_evaluations = m.field_evaluations();
  st.threads = m.threads();
  st.e_avg = m.e_avg();
  st.e_max = m.e_max();
  st.distance_bound = m.distance_bound();
  st.seconds.topology = m.seconds_topology();
  st.seconds.sampling = m.seconds_sampling();
  st.seconds.crossings = m.seconds_crossings();
  st.seconds.power_diagram = m.seconds_power_diagram();
  st.seconds.refinement = m.seconds_refinement();
  st.seconds.chaining = m.seconds_chaining();
  st.seconds.triangulation_cpu = m.seconds_triangulation_cpu();
  st.seconds.total = m.seconds_total();
}

}  // namespace

struct Client::ShardCall {
  uint64_t face_begin = 0, face_end = 0;
  std::string mesh_id;  ///< The mesh by id; empty = stream job.mesh.
  std::string request_id;
  std::optional<Clock::time_point> deadline;  ///< The sharded job's.
};

absl::StatusOr<JobResult> Client::run(const JobRequest& job, const ProgressCallback& progress,
                                      std::stop_token stop) {
  return run_attempts(job, progress, std::move(stop), nullptr);
}

absl::StatusOr<JobResult> Client::run_attempts(const JobRequest& job,
                                               const ProgressCallback& progress,
                                               std::stop_token stop, const ShardCall* shard) {
  if (!status_.ok()) return status_;
  const std::string& mesh_id = shard ? shard->mesh_id : job.mesh_id;
  // The header once; chunks are cut from the request anew on each attempt.
  v1::JobInput head;
  v1::JobHeader& h = *head.mutable_header();
  try {
    if (!mesh_id.empty()) {
      h.set_mesh_id(mesh_id);
    } else if (job.mesh) {
      *h.mutable_mesh() = wire::mesh_info(*job.mesh);
    } else {
      return absl::InvalidArgumentError("job: give a mesh or a mesh id");
    }
    *h.mutable_field() = wire::field_description(job.field);
  } catch (const InvalidInput& e) {
    return absl::InvalidArgumentError(e.what());
  }
  h.set_normalize(job.normalize);
  for (double c : job.isovalues) h.add_isovalues(c);
  v1::ExtractOptions& o = *h.mutable_options();
  o.set_method(job.method == IsolineMethod::plm ? v1::PLM : v1::POWER);
  if (job.samples) o.set_samples(*job.samples);
  if (job.plm_subdivisions) o.set_plm_subdivisions(*job.plm_subdivisions);
  o.set_tolerance(job.tolerance);
  o.set_hidden_search(job.hidden_search == HiddenSearch::full ? v1::ExtractOptions::HIDDEN_SEARCH_FULL
                      : job.hidden_search == HiddenSearch::off
                          ? v1::ExtractOptions::HIDDEN_SEARCH_OFF
                          : v1::ExtractOptions::HIDDEN_SEARCH_AUTO);
  h.set_face_begin(shard ? shard->face_begin : job.face_begin);
  h.set_face_end(shard ? shard->face_end : job.face_end);
  v1::Outputs& out = *h.mutable_outputs();
  out.set_polylines(shard ? false : job.want_polylines);
  out.set_pieces(shard ? true : job.want_pieces);
  out.set_cut(job.want_cut);
  out.set_picture(job.want_picture);
  if (job.want_picture) {
    v1::PictureOptions& p = *out.mutable_picture_options();
    p.set_view(picture_view(job.picture.view));
    p.set_width(static_cast<uint32_t>(std::max(0, job.picture.width)));
    p.set_height(static_cast<uint32_t>(std::max(0, job.picture.height)));
    p.set_y_up(job.picture.y_up);
  }
  h.set_mesh_name(job.mesh_name);
  const bool stream_mesh = mesh_id.empty();
  // Elements to upload, for the "upload" progress phase.
  uint64_t upload_total = 0;
  if (stream_mesh)
    upload_total += job.mesh->positions.size() + job.mesh->triangles.size() + job.mesh->normals.size() +
                    job.mesh->uvs.size() + job.mesh->colors.size();
  const FieldSpec& f = job.field;
  if (f.vertex_values) upload_total += f.vertex_values->size() + 3 * f.vertex_gradients.size();
  if (f.grid) upload_total += f.grid->values.size();
  if (f.reference_mesh) upload_total += f.reference_mesh->positions.size() + f.reference_mesh->triangles.size();
  if (f.points) upload_total += 3 * f.points->size();

  CallPolicy policy(opts_, *impl_->channel, shard ? shard->request_id : job.request_id,
                    shard ? shard->deadline : std::nullopt);
  WireStats wire;
  for (int attempt = 1;; ++attempt) {
    wire.attempts = attempt;
    JobResult result;
    result.isovalues = job.isovalues;
    bool got_result = false, got_summary = false;
    absl::Status fail;  // A protocol error found on our side.
    grpc::ClientContext ctx;
    policy.prepare(ctx);
    std::stop_callback on_stop(stop, [&ctx] { ctx.TryCancel(); });
    const Clock::time_point t0 = Clock::now();
    std::unique_ptr<grpc::ClientReaderWriter<v1::JobInput, v1::JobOutput>> stream = impl_->stub->Run(&ctx);

    // Input: header, mesh, data, half-close. A failed write means the server
    // already ended the call; its status comes from Finish().
    uint64_t uploaded = 0;
    auto write = [&](const v1::JobInput& m) {
      count(wire.messages_sent, wire.bytes_sent, m);
      if (!stream->Write(m)) throw StreamClosed{};
      if (!progress || m.has_header()) return;
      uploaded += m.has_mesh() ? m.mesh().values_f64_size() + m.mesh().values_f32_size() + m.mesh().indices_size()
                               : m.data().values_size() + m.data().indices_size();
      progress("upload", std::min(uploaded, upload_total), upload_total);
    };
    try {
      write(head);
      if (stream_mesh)
        wire::for_each_mesh_chunk(
            *job.mesh,
            [&](v1::MeshChunk&& c) {
              v1::JobInput in;
              *in.mutable_mesh() = std::move(c);
              write(in);
            },
            opts_.chunk_elements, opts_.f32_positions);
      wire::for_each_data_chunk(
          job.field,
          [&](v1::DataChunk&& c) {
            v1::JobInput in;
            *in.mutable_data() = std::move(c);
            write(in);
          },
          opts_.chunk_elements);
      stream->WritesDone();
    } catch (const StreamClosed&) {
    }

    // Output, in the documented order.
    wire::BandAssembler bands;
    v1::JobOutput msg;
    while (stream->Read(&msg)) {
      count(wire.messages_received, wire.bytes_received, msg);
      if (!fail.ok()) continue;  // drain; the error stands
      try {
        switch (msg.kind_case()) {
          case v1::JobOutput::kAccepted:
            result.request_id = msg.accepted().request_id();
            result.mesh_id = msg.accepted().mesh_id();
            result.num_faces = msg.accepted().num_faces();
            result.num_vertices = msg.accepted().num_vertices();
            wire.seconds_to_accept = seconds_between(t0, Clock::now());
            break;
          case v1::JobOutput::kProgress:
            if (progress) progress(msg.progress().phase(), msg.progress().done(), msg.progress().total());
            break;
          case v1::JobOutput::kPolylines:
          case v1::JobOutput::kPieces:
          case v1::JobOutput::kCutMesh:
          case v1::JobOutput::kPicture:
            if (!got_result) wire.seconds_to_first_result = seconds_between(t0, Clock::now());
            got_result = true;
            if (msg.has_polylines())
              wire::append_polylines(msg.polylines(), job.isovalues.size(), result.polylines);
            else if (msg.has_pieces())
              append_pieces(msg.pieces(), job.isovalues.size(), result);
            else if (msg.has_cut_mesh())
              bands.add(msg.cut_mesh());
            else
              result.png += msg.picture().png();
            break;
          case v1::JobOutput::kSummary: {
            got_summary = true;
            const v1::JobSummary& s = msg.summary();
            if (!s.request_id().empty()) result.request_id = s.request_id();
            result.stats_json = s.stats_json();
            result.cut_json = s.cut_json();
            result.num_polylines = s.polylines();
            result.closed_polylines = s.closed_polylines();
            result.points = s.points();
            result.crossed_faces = s.crossed_faces();
            result.e_avg = s.e_avg();
            result.e_max = s.e_max();
            result.seconds_extraction = s.seconds_total();
            result.seconds_cut = s.seconds_cut();
            result.sorted_isovalues.assign(s.sorted_isovalues().begin(), s.sorted_isovalues().end());
            result.field_description = s.field_description();
            read_stats(s, result);
            break;
          }
          default:
            fail = absl::DataLossError("server sent an empty JobOutput");
        }
      } catch (const InvalidInput& e) {
        fail = absl::DataLossError(cat("malformed reply: ", e.what()));
      }
      if (!fail.ok()) ctx.TryCancel();
    }
    absl::Status status = to_absl(stream->Finish());
    if (!fail.ok()) return fail;
    if (status.ok()) {
      try {
        bands.finish();
      } catch (const InvalidInput& e) {
        return absl::DataLossError(cat("malformed reply: ", e.what()));
      }
      if (!got_summary) return absl::DataLossError("the job's reply ended without a JobSummary");
      if (job.want_cut && bands.bands.size() != result.sorted_isovalues.size() + 1)
        return absl::DataLossError(cat("the cut has ", bands.bands.size(), " bands for ",
                                                result.sorted_isovalues.size(), " isovalues"));
      result.bands = std::move(bands.bands);
      result.band_original_vertex = std::move(bands.original_vertex);
      result.peer = ctx.peer();
      wire.seconds_total = policy.elapsed();
      result.wire = wire;
      return result;
    }
    if (stop.stop_requested()) return absl::CancelledError("cancelled by the caller");
    // Results that arrived before a failure are dropped with `result`: the
    // caller only ever gets a complete one, so a retry is safe at any point.
    if (!policy.retry(status, attempt, impl_->uniform(), stop))
      return with_attempts(status, attempt);
  }
}

namespace {

// The addresses of a comma-separated target one by one, as targets of their
// own ("127.0.0.1:5001"), or empty for a target that names one address or
// leaves resolution to gRPC (a DNS name, a URI).
std::vector<std::string> replica_addresses(const std::string& target) {
  absl::StatusOr<std::string> t = grpc_target(target);
  if (!t.ok() || t->find(',') == std::string::npos) return {};
  std::string list;
  for (const char* scheme : {"ipv4:", "ipv6:"})
    if (t->rfind(scheme, 0) == 0) list = t->substr(std::string_view(scheme).size());
  std::vector<std::string> out;
  for (size_t start = 0; !list.empty();) {
    const size_t comma = list.find(',', start);
    out.push_back(
        list.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

void add_wire(WireStats& a, const WireStats& b) {
  a.messages_sent += b.messages_sent;
  a.bytes_sent += b.bytes_sent;
  a.messages_received += b.messages_received;
  a.bytes_received += b.bytes_received;
  a.attempts += b.attempts;
}

// The field as the stats' "field" key records it (the server's label).
std::string field_label(const FieldSpec& f) {
  switch (f.kind) {
    case FieldSpec::Kind::expression:
      return f.expression;
    case FieldSpec::Kind::geodesic:
      return f.sources;
    default:
      return f.path;
  }
}

// f(i) on a new thread, or here if no thread can be made (nothing may
// escape the library).
template <class F>
void spawn_or_run(std::vector<std::thread>& threads, F& f, size_t i) {
  try {
    threads.emplace_back(f, i);
  } catch (const std::system_error&) {
    f(i);
  }
}

// Order of the server's phases, for "the shard furthest behind".
int phase_rank(std::string_view phase) {
  static constexpr std::string_view kOrder[] = {"upload",        "sampling",   "crossings",
                                                "power_diagram", "refinement", "chaining"};
  for (size_t i = 0; i < std::size(kOrder); ++i)
    if (phase == kOrder[i]) return static_cast<int>(i);
  return static_cast<int>(std::size(kOrder));
}

// A replica's --max_concurrent_jobs refusal (server/admission.cpp), which
// passes as its jobs end; other RESOURCE_EXHAUSTED answers are caps of the
// request and final.
bool job_cap_refusal(const absl::Status& s) {
  return s.code() == absl::StatusCode::kResourceExhausted &&
         s.message().find("--max_concurrent_jobs") != absl::string_view::npos;
}

}  // namespace

absl::StatusOr<JobResult> Client::run_sharded(const JobRequest& job, int shards,
                                              const ProgressCallback& progress,
                                              std::stop_token stop) {
  if (!status_.ok()) return status_;
  if (shards < 1) return absl::InvalidArgumentError(cat("shards: ", shards, " is not >= 1"));
  if (shards == 1) return run(job, progress, std::move(stop));
  if (job.want_cut)
    return absl::InvalidArgumentError(
        "the cut is not sharded: run a job with want_cut unsharded (shards = 1)");
  if (job.want_picture)
    return absl::InvalidArgumentError(
        "the picture is not sharded: run a job with want_picture unsharded (shards = 1), or draw "
        "the merged "
        "polylines");
  if (!job.mesh)
    return absl::InvalidArgumentError("a sharded job needs job.mesh: its faces are what is split");
  if (job.face_begin != 0 || job.face_end != 0)
    return absl::InvalidArgumentError(
        "a sharded job splits the whole mesh; leave face_begin and face_end at 0");
  const Clock::time_point t0 = Clock::now();
  std::optional<Clock::time_point> deadline;
  if (opts_.deadline_seconds > 0)
    deadline = t0 + std::chrono::duration_cast<Clock::duration>(
                        std::chrono::duration<double>(opts_.deadline_seconds));
  // Connect every subchannel while the mesh uploads, so that round_robin has
  // them all once the shards start.
  impl_->channel->GetState(/*try_to_connect=*/true);

  std::mutex progress_mutex;
  WireStats wire;

  // The mesh, once per replica (a cached mesh lives on the server that got
  // it; round_robin would hand one upload to one replica). Uploads only save
  // bytes: a shard whose replica lacks the mesh streams it.
  std::string mesh_id = job.mesh_id;
  if (mesh_id.empty()) {
    const std::vector<std::string> addresses = replica_addresses(opts_.target);
    const size_t n = std::max<size_t>(addresses.size(), 1);
    std::vector<std::pair<uint64_t, uint64_t>> sent(n, {0, 0});
    std::vector<absl::StatusOr<UploadResult>> ups(n, absl::UnknownError("not run"));
    auto upload_one = [&](size_t i) {
      ProgressCallback forward;
      if (progress)
        forward = [&, i](std::string_view phase, uint64_t done, uint64_t total) {
          std::lock_guard<std::mutex> lock(progress_mutex);
          sent[i] = {done, total};
          uint64_t d = 0, t = 0;
          for (auto [a, b] : sent) d += a, t += b;
          progress(phase, d, t);
        };
      if (addresses.empty()) {
        ups[i] = upload_mesh(*job.mesh, job.mesh_name, forward);
        return;
      }
      ClientOptions o = opts_;
      o.target = addresses[i];
      if (deadline) o.deadline_seconds = std::max(1e-3, seconds_between(Clock::now(), *deadline));
      Client one(o);
      ups[i] = one.upload_mesh(*job.mesh, job.mesh_name, forward);
    };
    std::vector<std::thread> threads;
    for (size_t i = 1; i < n; ++i) spawn_or_run(threads, upload_one, i);
    upload_one(0);
    for (std::thread& t : threads) t.join();
    for (const absl::StatusOr<UploadResult>& up : ups)
      if (up.ok()) {
        add_wire(wire, up->wire);
        if (mesh_id.empty()) mesh_id = up->mesh_id;
      }
    if (stop.stop_requested()) return absl::CancelledError("cancelled by the caller");
    // A mesh every replica refuses (INVALID_ARGUMENT, a cap) fails the same
    // way as a job; the shards stream it and report that.
  }
  const double seconds_upload = seconds_between(t0, Clock::now());

  // The shards, one thread each. The first failure cancels the rest.
  const std::vector<std::pair<size_t, size_t>> ranges =
      shard_face_ranges(job.mesh->num_faces(), shards);
  const size_t k_shards = ranges.size();
  std::vector<std::optional<absl::StatusOr<JobResult>>> results(k_shards);
  std::vector<ShardReport> reports(k_shards);
  struct Phase {
    int rank = -1;  // -1: nothing reported yet
    std::string name;
    uint64_t done = 0, total = 0;
  };
  std::vector<Phase> phases(k_shards);
  std::mutex mutex;  // guards running, first_error; cv waits on it
  std::condition_variable shard_ended;
  size_t running = k_shards;
  absl::Status first_error;
  std::stop_source cancel;
  std::stop_callback forward_stop(stop, [&cancel] { cancel.request_stop(); });

  auto report = [&](size_t k, std::string_view phase, uint64_t done, uint64_t total) {
    if (!progress) return;
    std::lock_guard<std::mutex> lock(progress_mutex);
    phases[k] = {phase_rank(phase), std::string(phase), done, total};
    int behind = -1;
    for (const Phase& p : phases)
      if (p.rank >= 0 && (behind < 0 || p.rank < behind)) behind = p.rank;
    uint64_t d = 0, t = 0;
    std::string name;
    for (const Phase& p : phases)
      if (p.rank == behind) d += p.done, t += p.total, name = p.name;
    progress(name, d, t);
  };

  auto run_shard = [&](size_t k) {
    const Clock::time_point s0 = Clock::now();
    ShardCall call;
    call.face_begin = ranges[k].first;
    call.face_end = ranges[k].second;
    call.mesh_id = mesh_id;
    call.request_id = job.request_id.empty() ? std::string() : cat(job.request_id, "/", k);
    call.deadline = deadline;
    ProgressCallback forward;
    if (progress)
      forward = [&, k](std::string_view phase, uint64_t done, uint64_t total) {
        report(k, phase, done, total);
      };
    absl::StatusOr<JobResult> r = absl::UnknownError("not run");
    int attempts = 0, refusals = 0;
    for (;;) {
      try {
        r = run_attempts(job, forward, cancel.get_token(), &call);
      } catch (const std::exception& e) {  // bad_alloc and the like: nothing escapes a thread
        r = absl::InternalError(cat("shard ", k, ": ", e.what()));
      }
      attempts += r.ok() ? r->wire.attempts : 1;
      if (r.ok() || cancel.stop_requested()) break;
      if (r.status().code() == absl::StatusCode::kNotFound && !call.mesh_id.empty()) {
        call.mesh_id.clear();  // that replica has no copy: stream the mesh
        continue;
      }
      if (!job_cap_refusal(r.status())) break;
      // The replica is full. Our own shards free slots as they end; without
      // any of them running, back off as for UNAVAILABLE.
      std::unique_lock<std::mutex> lock(mutex);
      const bool others = running > 1;
      if (!others && ++refusals >= opts_.max_attempts) break;
      auto until = Clock::now() +
                   std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
                       retry_delay_seconds(opts_, std::min(refusals + 1, 30), impl_->uniform())));
      if (deadline && until >= *deadline) break;
      const size_t before = running;
      shard_ended.wait_until(lock, until,
                             [&] { return running != before || cancel.stop_requested(); });
      if (cancel.stop_requested()) break;
    }
    ShardReport& rep = reports[k];
    rep.face_begin = call.face_begin;
    rep.face_end = call.face_end;
    rep.attempts = attempts;
    rep.seconds = seconds_between(s0, Clock::now());
    if (r.ok()) {
      rep.peer = r->peer;
      rep.request_id = r->request_id;
      rep.seconds_extraction = r->seconds_extraction;
    }
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (!r.ok() && first_error.ok() && !stop.stop_requested())
        first_error =
            absl::Status(r.status().code(), cat("shard ", k, " (faces ", call.face_begin, "..",
                                                call.face_end, "): ", r.status().message()));
      --running;
      results[k] = std::move(r);
    }
    if (!results[k]->ok()) cancel.request_stop();
    {
      std::lock_guard<std::mutex> lock(progress_mutex);
      phases[k].rank = -1;  // done: no longer behind
    }
    shard_ended.notify_all();
  };
  {
    std::vector<std::thread> threads;
    for (size_t k = 1; k < k_shards; ++k) spawn_or_run(threads, run_shard, k);
    run_shard(0);
    for (std::thread& t : threads) t.join();
  }
  if (stop.stop_requested()) return absl::CancelledError("cancelled by the caller");
  if (!first_error.ok()) return first_error;

  // Merge in face order.
  JobResult out;
  out.isovalues = job.isovalues;
  std::vector<IsolineResult> parts;
  parts.reserve(k_shards);
  uint64_t nan_faces_total = 0;
  std::vector<std::string> peers;
  for (size_t k = 0; k < k_shards; ++k) {
    JobResult& r = **results[k];
    if (k == 0) {
      out.request_id = job.request_id.empty() ? r.request_id : job.request_id;
      out.mesh_id = r.mesh_id;
      out.field_description = r.field_description;
      out.num_faces = r.num_faces;
      out.num_vertices = r.num_vertices;
    }
    if (std::find(peers.begin(), peers.end(), r.peer) == peers.end()) peers.push_back(r.peer);
    nan_faces_total += r.nan_faces_total;
    add_wire(wire, r.wire);
    wire.seconds_to_accept = std::max(wire.seconds_to_accept, r.wire.seconds_to_accept);
    IsolineResult p;
    p.isovalues = job.isovalues;
    p.crossings = std::move(r.crossings);
    p.crossing_iso = std::move(r.crossing_iso);
    p.pieces = std::move(r.pieces);
    p.stats = std::move(r.stats);
    parts.push_back(std::move(p));
  }
  results.clear();
  IsolineResult merged;
  try {
    merged = merge_isoline_shards(std::move(parts));
  } catch (const InvalidInput& e) {
    return absl::DataLossError(cat("the shards do not merge: ", e.what()));
  }
  StatsInfo info;
  info.mesh = job.mesh_name;
  info.field = field_label(job.field);
  info.field_description = out.field_description;
  info.method = job.method;
  info.samples = job.samples.value_or(IsolineOptions{}.samples);
  info.plm_subdivisions = job.plm_subdivisions.value_or(IsolineOptions{}.plm_subdivisions);
  info.tolerance = job.tolerance;
  info.normalized = job.normalize;
  out.stats_json = stats_json(merged, info);
  // The shards sent their first kStatsMaxNanFaces each: the merged list's
  // first ones are right (shards are in face order), its length may not be.
  if (nan_faces_total > merged.stats.nan_faces.size()) {
    auto replace = [&](const std::string& from, const std::string& to) {
      const size_t at = out.stats_json.find(from);
      if (at != std::string::npos) out.stats_json.replace(at, from.size(), to);
    };
    replace(cat("\"nan_faces_total\": ", merged.stats.nan_faces.size(), ","),
            cat("\"nan_faces_total\": ", nan_faces_total, ","));
    if (nan_faces_total > kStatsMaxNanFaces)
      replace("\"nan_faces_truncated\": false", "\"nan_faces_truncated\": true");
  }
  out.nan_faces_total = std::max<uint64_t>(nan_faces_total, merged.stats.nan_faces.size());
  const IsolineStats& st = merged.stats;
  out.num_polylines = st.polylines;
  out.closed_polylines = st.closed_polylines;
  out.points = st.points;
  out.crossed_faces = st.crossed_faces;
  out.e_avg = st.e_avg;
  out.e_max = st.e_max;
  out.seconds_extraction = st.seconds.total;
  if (job.want_polylines) out.polylines = std::move(merged.polylines);
  if (job.want_pieces) {
    out.crossings = std::move(merged.crossings);
    out.crossing_iso = std::move(merged.crossing_iso);
    out.pieces = std::move(merged.pieces);
  }
  out.stats = std::move(merged.stats);
  for (size_t i = 0; i < peers.size(); ++i) out.peer += (i ? "," : "") + peers[i];
  wire.seconds_total = seconds_between(t0, Clock::now());
  wire.seconds_to_accept += seconds_upload;
  // The merged result exists only once every shard is in.
  wire.seconds_to_first_result = wire.seconds_total;
  out.wire = wire;
  out.shards = std::move(reports);
  return out;
}

absl::StatusOr<UploadResult> Client::upload_mesh(const TriangleMesh& mesh, std::string_view name,
                                                 const ProgressCallback& progress) {
  if (!status_.ok()) return status_;
  v1::UploadInput head;
  *head.mutable_header()->mutable_mesh() = wire::mesh_info(mesh);
  head.mutable_header()->set_name(std::string(name));
  CallPolicy policy(opts_, *impl_->channel);
  WireStats wire;
  for (int attempt = 1;; ++attempt) {
    wire.attempts = attempt;
    grpc::ClientContext ctx;
    policy.prepare(ctx);
    v1::UploadReply reply;
    std::unique_ptr<grpc::ClientWriter<v1::UploadInput>> writer = impl_->stub->UploadMesh(&ctx, &reply);
    const uint64_t total = mesh.positions.size() + mesh.triangles.size() + mesh.normals.size() +
                           mesh.uvs.size() + mesh.colors.size();
    uint64_t uploaded = 0;
    auto write = [&](const v1::UploadInput& m) {
      count(wire.messages_sent, wire.bytes_sent, m);
      if (!writer->Write(m)) throw StreamClosed{};
      if (!progress || !m.has_mesh()) return;
      uploaded += m.mesh().values_f64_size() + m.mesh().values_f32_size() + m.mesh().indices_size();
      progress("upload", std::min(uploaded, total), total);
    };
    try {
      write(head);
      wire::for_each_mesh_chunk(
          mesh,
          [&](v1::MeshChunk&& c) {
            v1::UploadInput in;
            *in.mutable_mesh() = std::move(c);
            write(in);
          },
          opts_.chunk_elements, opts_.f32_positions);
      writer->WritesDone();
    } catch (const StreamClosed&) {
    }
    absl::Status status = to_absl(writer->Finish());
    if (status.ok()) {
      count(wire.messages_received, wire.bytes_received, reply);
      wire.seconds_total = policy.elapsed();
      if (reply.mesh_id().empty()) return absl::DataLossError("UploadMesh replied without a mesh id");
      return UploadResult{reply.mesh_id(), reply.bytes(), reply.already_cached(), wire};
    }
    if (!policy.retry(status, attempt, impl_->uniform(), {})) return with_attempts(status, attempt);
  }
}

absl::StatusOr<FunctionList> Client::list_functions() {
  if (!status_.ok()) return status_;
  CallPolicy policy(opts_, *impl_->channel);
  for (int attempt = 1;; ++attempt) {
    grpc::ClientContext ctx;
    policy.prepare(ctx);
    v1::ListFunctionsReply reply;
    absl::Status status = to_absl(impl_->stub->ListFunctions(&ctx, v1::ListFunctionsRequest(), &reply));
    if (status.ok()) {
      FunctionList list;
      for (const v1::BuiltinFunction& f : reply.functions())
        list.functions.push_back({f.name(), f.expression(), f.description(), f.smooth()});
      for (const v1::FieldKind& k : reply.field_kinds()) {
        RemoteFieldKind kind{k.name(), k.message(), k.description(), {}, {}};
        for (const v1::Parameter& p : k.parameters())
          kind.parameters.push_back({p.name(), p.type(), p.description()});
        kind.data_arrays.assign(k.data_arrays().begin(), k.data_arrays().end());
        list.field_kinds.push_back(std::move(kind));
      }
      return list;
    }
    if (!policy.retry(status, attempt, impl_->uniform(), {})) return with_attempts(status, attempt);
  }
}

absl::StatusOr<bool> Client::health(std::string_view service) {
  if (!status_.ok()) return status_;
  CallPolicy policy(opts_, *impl_->channel);
  const std::string request = encode_health_request(service);
  for (int attempt = 1;; ++attempt) {
    grpc::ClientContext ctx;
    policy.prepare(ctx);
    grpc::Slice slice(request);
    grpc::ByteBuffer req(&slice, 1), resp;
    std::promise<grpc::Status> done;
    impl_->generic->UnaryCall(&ctx, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &req, &resp,
                              [&done](grpc::Status s) { done.set_value(std::move(s)); });
    absl::Status status = to_absl(done.get_future().get());
    if (status.ok()) {
      std::vector<grpc::Slice> slices;
      std::string bytes;
      if (resp.Dump(&slices).ok())
        for (const grpc::Slice& s : slices)
          bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
      const int serving = decode_health_status(bytes);
      if (serving < 0) return absl::DataLossError("malformed health check reply");
      return serving == 1;
    }
    if (!policy.retry(status, attempt, impl_->uniform(), {})) return with_attempts(status, attempt);
  }
}

}  // namespace isoslice
