#include "client/client.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>

#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <future>
#include <mutex>
#include <random>
#include <sstream>
#include <utility>

#include "core/errors.h"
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
  CallPolicy(const ClientOptions& opts, grpc::Channel& channel, std::string request_id = {})
      : opts_(opts), channel_(channel), request_id_(std::move(request_id)), start_(Clock::now()) {
    if (opts.deadline_seconds > 0)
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

}  // namespace

absl::StatusOr<JobResult> Client::run(const JobRequest& job, const ProgressCallback& progress,
                                      std::stop_token stop) {
  if (!status_.ok()) return status_;
  // The header once; chunks are cut from the request anew on each attempt.
  v1::JobInput head;
  v1::JobHeader& h = *head.mutable_header();
  try {
    if (!job.mesh_id.empty()) {
      h.set_mesh_id(job.mesh_id);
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
  v1::Outputs& out = *h.mutable_outputs();
  out.set_polylines(job.want_polylines);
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
  const bool stream_mesh = job.mesh_id.empty();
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

  CallPolicy policy(opts_, *impl_->channel, job.request_id);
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
          case v1::JobOutput::kCutMesh:
          case v1::JobOutput::kPicture:
            if (!got_result) wire.seconds_to_first_result = seconds_between(t0, Clock::now());
            got_result = true;
            if (msg.has_polylines())
              wire::append_polylines(msg.polylines(), job.isovalues.size(), result.polylines);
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
      wire.seconds_total = policy.elapsed();
      result.wire = wire;
      return result;
    }
    if (stop.stop_requested()) return absl::CancelledError("cancelled by the caller");
    // Once results have arrived a retry would hand the caller a second copy.
    if (got_result || !policy.retry(status, attempt, impl_->uniform(), stop))
      return with_attempts(status, attempt);
  }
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
