// The thin C++ client of the isoslice.v1 service: one class that owns a
// gRPC channel and stub, speaks only core's domain types (TriangleMesh,
// FieldSpec, Polyline) and returns absl::StatusOr. No protobuf type appears
// here; the wire format lives in proto/isoslice/v1/isoslice.proto.
//
//   isoslice::Client client({.target = "10.0.0.5:50051,10.0.0.6:50051"});
//   isoslice::JobRequest job;
//   job.mesh = &mesh;
//   job.field.expression = "torus";
//   job.isovalues = {2, 3};
//   absl::StatusOr<isoslice::JobResult> r = client.run(job);
//   if (!r.ok()) return r.status();
//   use(r->polylines);
//
// Targets: "host:port" (resolved by DNS, every address it resolves to
// balanced), several comma-separated "host:port" entries (one ipv4:/ipv6:
// target, balanced), or any gRPC target URI ("dns:///svc.ns:50051",
// "unix:/path", "ipv4:a:p,b:p"). Calls are spread with gRPC's built-in
// round_robin policy, as against the addresses of a headless Kubernetes
// Service.
//
// Retries: a call that fails with UNAVAILABLE is retried with exponential
// backoff and full jitter, up to max_attempts, within the deadline, when it
// is safe to: health checks, ListFunctions, UploadMesh (the id is the
// content hash), and Run (a job is a pure function of its input, so running
// it again on another replica gives the same answer), also when the replica
// died while its results streamed: run() returns only a complete result, so
// a partial one is dropped. Each retry is a new call and so may pick
// another replica. Other codes are returned at once.
//
// Errors: the server's status code and message, unchanged. Client-side
// problems use INVALID_ARGUMENT (a request that cannot be sent, e.g. a
// FieldSpec without its data, a bad target), DATA_LOSS (a reply that breaks
// the protocol) and FAILED_PRECONDITION (TLS files that cannot be read).
//
// Sharding (run_sharded): one large job split into face ranges that run
// concurrently as separate jobs, spread over the target's replicas by
// round_robin, and merged on the client (core/shards.h) into exactly the
// polylines of one unsharded run.
//
// Thread safety: a Client may be shared by threads; each call is independent.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stop_token>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/fields/field_spec.h"
#include "core/isolines.h"
#include "core/mesh.h"

namespace isoslice {

// Members without a default carry `{}` so that designated initializers
// ({.target = ...}) stay quiet under GCC's -Wmissing-field-initializers.
struct ClientOptions {
  /// Where the servers are; see the file comment. Default: the server's
  /// default listen address.
  std::string target = "127.0.0.1:50051";
  /// Load-balancing policy over the target's addresses.
  std::string load_balancing_policy = "round_robin";

  /// TLS. Off unless `tls` is set or a CA or client certificate is given.
  bool tls = false;
  std::string tls_root_ca_file{};      ///< PEM roots to verify the server; empty = system roots.
  std::string tls_cert_file{};         ///< PEM client certificate chain (mutual TLS), or empty.
  std::string tls_key_file{};          ///< PEM private key of tls_cert_file.
  std::string tls_server_name{};       ///< Name to verify instead of the target's host (tests).

  /// Bearer token, sent as "authorization: Bearer TOKEN". Empty = none.
  std::string token{};

  /// Per-call deadline covering all attempts, seconds (0 = none).
  double deadline_seconds = 0;

  /// Attempts per retryable call (1 = no retry).
  int max_attempts = 4;
  double initial_backoff_seconds = 0.1;  ///< Upper bound of the first retry's delay.
  double max_backoff_seconds = 2.0;      ///< Cap of the delay bound.
  double backoff_multiplier = 2.0;       ///< Growth of the bound per attempt.

  /// Elements (doubles or indices) per upload chunk: 128Ki = ~1 MiB of
  /// doubles, well inside the server's message limit.
  size_t chunk_elements = 128 * 1024;
  /// Send positions and attributes as float32 (half the bytes, rounded).
  /// Off: results are then identical to in-process runs.
  bool f32_positions = false;
  /// Largest reply message accepted, bytes. A long polyline is one message.
  int max_receive_message_bytes = 256 * 1024 * 1024;
};

/// Progress of a job: "upload" while the client streams the mesh and field
/// data (elements sent out of all), then the server's phases ("sampling",
/// "crossings", "power_diagram", "refinement", "chaining", "cut",
/// "picture") with the work done out of the phase's total.
using ProgressCallback =
    std::function<void(std::string_view phase, uint64_t done, uint64_t total)>;

/// Which loops-inside-faces search the server runs (CLI --hidden-search).
enum class HiddenSearch { automatic, full, off };

/// The picture a job can draw (CLI --view, --size, --up).
struct PictureRequest {
  enum class View { iso, front, back, top, bottom, left, right } view = View::iso;
  int width = 1024, height = 768;  ///< Pixels, 1..16384.
  bool y_up = false;               ///< The model's +y points up instead of +z.
};

/// One job. Either `mesh` (streamed with the job) or `mesh_id` (a mesh
/// uploaded before with upload_mesh) names the mesh; mesh_id wins if both.
struct JobRequest {
  const TriangleMesh* mesh = nullptr;  ///< Must outlive the call.
  std::string mesh_id{};
  std::string mesh_name{};  ///< Label: the stats' "mesh" and the server's logs.
  /// The field, with the in-memory data of its kind set (vertex_values,
  /// grid, reference_mesh, points, geodesic_sources); `path` (or `sources`)
  /// only names it, as in the stats' field_description.
  FieldSpec field{};
  std::vector<double> isovalues{};  ///< Finite, at least one.
  IsolineMethod method = IsolineMethod::power;
  std::optional<int> samples{};           ///< power: Steiner points per edge (server default 10).
  std::optional<int> plm_subdivisions{};  ///< plm: K (server default 1).
  double tolerance = 0;                 ///< Model units; 0 = off.
  HiddenSearch hidden_search = HiddenSearch::automatic;
  bool normalize = false;  ///< Map the mesh into [-1,1]^3 first (server side).
  bool want_polylines = true;
  bool want_cut = false;      ///< The mesh cut into bands between isovalues.
  bool want_picture = false;  ///< A PNG drawn by the server.
  PictureRequest picture{};
  std::string request_id{};  ///< Sent as x-request-id; empty = the server makes one.
  /// Only faces [face_begin, face_end) are traced (a shard; face_end 0 =
  /// through the last face). The whole mesh is still sent or named.
  uint64_t face_begin = 0, face_end = 0;
  /// Also return the raw result before chaining (JobResult::crossings,
  /// crossing_iso, pieces), as merge_isoline_shards needs it.
  bool want_pieces = false;
};

/// Traffic of one logical call, all attempts included. Bytes are the
/// serialized protobuf messages plus gRPC's 5-byte length prefix each (HTTP/2
/// framing and headers not counted).
struct WireStats {
  uint64_t messages_sent = 0, bytes_sent = 0;
  uint64_t messages_received = 0, bytes_received = 0;
  int attempts = 0;
  double seconds_to_accept = 0;        ///< Call start (last attempt) to JobAccepted.
  double seconds_to_first_result = 0;  ///< Call start (last attempt) to the first result message.
  double seconds_total = 0;            ///< Whole call, retries included.
};

/// One shard of a run_sharded job: where it ran and what it cost.
struct ShardReport {
  uint64_t face_begin = 0, face_end = 0;  ///< Its face range.
  std::string peer{};                     ///< The replica that answered ("ipv4:127.0.0.1:50051").
  std::string request_id{};
  int attempts = 0;               ///< Calls made, retries included.
  double seconds = 0;             ///< Wall time of the shard's calls.
  double seconds_extraction = 0;  ///< Server compute time.
};

struct JobResult {
  std::vector<double> isovalues{};   ///< As requested; Polyline::iso indexes them.
  std::vector<Polyline> polylines{}; ///< In the server's deterministic order (if wanted).
  /// The raw result (if want_pieces): canonical crossings, the isovalue of
  /// each, and the per-face pieces referring to them by index, as in
  /// IsolineResult.
  std::vector<Crossing> crossings{};
  std::vector<uint32_t> crossing_iso{};
  std::vector<CurvePiece> pieces{};
  /// The server's figures (those of stats_json, typed). nan_faces holds at
  /// most the first 1000 (kStatsMaxNanFaces); nan_faces_total counts them all.
  IsolineStats stats{};
  uint64_t nan_faces_total = 0;
  /// The cut (if wanted): bands[b] between sorted_isovalues[b-1] and [b];
  /// band_original_vertex[b][v] the input vertex of band vertex v, or
  /// kNoFace for a vertex the cut created.
  std::vector<TriangleMesh> bands{};
  std::vector<std::vector<uint32_t>> band_original_vertex{};
  std::vector<double> sorted_isovalues{};
  std::string png{};         ///< The picture's PNG bytes (if wanted).
  std::string stats_json{};  ///< Exactly what `isoslice extract --stats` writes.
  std::string cut_json{};    ///< Exactly what `isoslice slice` writes to cut.json (if cut).
  std::string request_id{};
  std::string mesh_id{};            ///< Content hash of the job's mesh.
  std::string field_description{};  ///< How the server understood the field.
  uint64_t num_faces = 0, num_vertices = 0;
  uint64_t num_polylines = 0, closed_polylines = 0, points = 0, crossed_faces = 0;
  double e_avg = 0, e_max = 0;
  double seconds_extraction = 0, seconds_cut = 0;  ///< Server compute time.
  std::string peer{};  ///< The server that answered (its gRPC peer address).
  WireStats wire{};
  std::vector<ShardReport> shards{};  ///< run_sharded: one per shard, in face order.
};

/// What upload_mesh stored.
struct UploadResult {
  std::string mesh_id{};          ///< Use as JobRequest::mesh_id.
  uint64_t bytes = 0;           ///< Memory the cached mesh takes on the server.
  bool already_cached = false;  ///< The server had this content already.
  WireStats wire{};
};

/// A built-in function of the server (as core's BuiltinFunction).
struct RemoteFunction {
  std::string name{}, expression{}, description{};
  bool smooth = true;
};

/// A field kind the server accepts, with its parameters.
struct RemoteFieldKind {
  struct Parameter {
    std::string name{}, type{}, description{};
  };
  std::string name{};     ///< "expression", "vertex-values", "grid", "sdf", "udf", "geodesic".
  std::string message{};  ///< The FieldDescription member that selects it.
  std::string description{};
  std::vector<Parameter> parameters{};
  std::vector<std::string> data_arrays{};
};

struct FunctionList {
  std::vector<RemoteFunction> functions{};
  std::vector<RemoteFieldKind> field_kinds{};
};

/// The gRPC target string that ClientOptions::target stands for: an
/// "ipv4:" / "ipv6:" list for comma-separated addresses (host names in a
/// list are resolved here, IPv4 only), the text unchanged otherwise.
/// INVALID_ARGUMENT for an empty entry, a missing port, a name that does not
/// resolve, or a list mixing IPv4 and IPv6.
absl::StatusOr<std::string> grpc_target(std::string_view target);

/// The delay before retry `attempt` (1 = the first retry): uniform in
/// [0, min(max_backoff, initial * multiplier^(attempt-1))] ("full jitter").
/// `unit` in [0, 1) is the random draw.
double retry_delay_seconds(const ClientOptions& opts, int attempt, double unit);

class Client {
 public:
  /// Creates the channel (connections are made lazily, on the first call).
  /// Check status() before use: a bad target or unreadable TLS files make
  /// every call return that error.
  explicit Client(ClientOptions opts = {});
  ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  /// OK, or why the channel could not be set up.
  const absl::Status& status() const { return status_; }
  const ClientOptions& options() const { return opts_; }

  /// Runs a job. `progress` is called on the calling thread for every
  /// Progress message. A stop request on `stop` cancels the call (the server
  /// stops the job's work) and returns CANCELLED.
  absl::StatusOr<JobResult> run(const JobRequest& job, const ProgressCallback& progress = {},
                                std::stop_token stop = {});

  /// Runs `job` as `shards` jobs over contiguous face ranges
  /// (shard_face_ranges), concurrently, one thread each, and merges them
  /// (merge_isoline_shards). The polylines (and with want_pieces the
  /// crossings and pieces) are bit-identical to run(job)'s. Needs job.mesh,
  /// whose face count is split. The mesh is uploaded first to each address of
  /// a comma-separated target (to the one channel otherwise) and the shards
  /// name it by id; a shard that meets NOT_FOUND (an evicted mesh, a
  /// restarted replica, a DNS target's other addresses) streams it instead.
  /// A job.mesh_id given is used instead of uploading.
  ///
  /// Retries: each shard as run() (UNAVAILABLE, within max_attempts and the
  /// deadline, all shards sharing the deadline); a shard refused for a
  /// replica's --max_concurrent_jobs waits for another shard to end, or
  /// backs off when none of its own is running, and tries again. The first
  /// shard to fail otherwise cancels the others and its status is returned.
  ///
  /// The result: stats are the merge's (counts summed over the shards, e_max
  /// and distance_bound the maxima, e_avg the shards' mean weighted by their
  /// points, times the slowest shard's; field_evaluations adds up the shards'
  /// work: each samples every vertex, and both sample the edges two shards
  /// share), stats_json is core's stats_json of them; wire sums
  /// every call, upload included; shards reports each shard. shards == 1 is
  /// run(job). INVALID_ARGUMENT for shards < 1, and with shards > 1 for
  /// want_cut or want_picture (the cut and the picture need the whole
  /// result; run them unsharded) or a job without `mesh`. `progress` is
  /// called from the shard threads, one call at a time: "upload", then the
  /// phase of the shard furthest behind with done/total summed over the
  /// shards in it.
  absl::StatusOr<JobResult> run_sharded(const JobRequest& job, int shards,
                                        const ProgressCallback& progress = {},
                                        std::stop_token stop = {});

  /// Stores `mesh` in the server's cache; returns its id for JobRequest::mesh_id.
  /// `progress` sees the "upload" phase.
  absl::StatusOr<UploadResult> upload_mesh(const TriangleMesh& mesh, std::string_view name = {},
                                           const ProgressCallback& progress = {});

  /// The server's built-in functions and field kinds.
  absl::StatusOr<FunctionList> list_functions();

  /// grpc.health.v1 Check: true if `service` ("" = the whole server,
  /// "isoslice.v1.Isoslice") is SERVING, false if NOT_SERVING (or unknown
  /// to the health service: NOT_FOUND is returned as such).
  absl::StatusOr<bool> health(std::string_view service = "");

 private:
  struct ShardCall;  // a shard's face range, mesh id and shared deadline
  /// run(), or with `shard` one shard of run_sharded: its face range, mesh
  /// id and request id, pieces instead of polylines, the job's deadline.
  absl::StatusOr<JobResult> run_attempts(const JobRequest& job, const ProgressCallback& progress,
                                         std::stop_token stop, const ShardCall* shard);
  struct Impl;
  ClientOptions opts_;
  absl::Status status_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace isoslice
