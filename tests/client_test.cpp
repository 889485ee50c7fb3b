// The client library: target parsing, retry backoff, errors without a
// server, and against real isoslice-server processes (if built): results
// equal to in-process extraction, upload and reuse by id, round_robin over
// two replicas, and a killed replica's calls retried on the other. Sharded
// jobs (run_sharded) over two replicas: bit-identical to one job and to
// in-process extraction, with a killed replica, an unknown mesh id, and more
// shards than the replicas admit at once.
#include "client/client.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include "core/fields/builtins.h"
#include "core/isolines.h"
#include "core/polyline_io.h"
#include "core/shapes.h"

extern char** environ;

namespace isoslice {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// ---- Targets -------------------------------------------------------------------

TEST(ClientTarget, SingleAddressIsPassedThroughForDnsResolution) {
  EXPECT_EQ(grpc_target("127.0.0.1:50051").value(), "127.0.0.1:50051");
  EXPECT_EQ(grpc_target("isoslice.default.svc:50051").value(), "isoslice.default.svc:50051");
  EXPECT_EQ(grpc_target("[::1]:50051").value(), "[::1]:50051");
}

TEST(ClientTarget, AddressListBecomesOneIpv4Target) {
  EXPECT_EQ(grpc_target("127.0.0.1:5001,127.0.0.2:5002,10.1.2.3:7").value(),
            "ipv4:127.0.0.1:5001,127.0.0.2:5002,10.1.2.3:7");
}

TEST(ClientTarget, Ipv6ListBecomesOneIpv6Target) {
  EXPECT_EQ(grpc_target("[::1]:5001,[fe80::1]:5002").value(), "ipv6:[::1]:5001,[fe80::1]:5002");
}

TEST(ClientTarget, NamesInAListAreResolvedToIpv4) {
  absl::StatusOr<std::string> t = grpc_target("localhost:5001,127.0.0.2:5002");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->rfind("ipv4:", 0), 0u) << *t;
  EXPECT_NE(t->find("127.0.0.1:5001"), std::string::npos) << *t;
  EXPECT_NE(t->find("127.0.0.2:5002"), std::string::npos) << *t;
}

TEST(ClientTarget, UrisArePassedThrough) {
  for (const char* uri : {"dns:///isoslice-headless.ns.svc.cluster.local:50051", "ipv4:1.2.3.4:5,1.2.3.5:5",
                          "unix:/tmp/isoslice.sock", "dns://8.8.8.8/example.org:443"})
    EXPECT_EQ(grpc_target(uri).value(), uri);
}

TEST(ClientTarget, MalformedTargetsAreInvalidArgument) {
  for (const char* bad : {"", "127.0.0.1", "127.0.0.1:", "127.0.0.1:99999", "127.0.0.1:50x",
                          "127.0.0.1:1,,127.0.0.1:2", "127.0.0.1:1,", "127.0.0.1:1,[::1]:2",
                          "127.0.0.1:1,no-such-host.invalid:2", "[::1:5"}) {
    absl::StatusOr<std::string> t = grpc_target(bad);
    EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument) << "'" << bad << "'";
  }
}

// ---- Backoff ---------------------------------------------------------------------

TEST(ClientRetry, DelayIsFullJitterUnderACappedExponentialBound) {
  ClientOptions o;
  o.initial_backoff_seconds = 0.1;
  o.backoff_multiplier = 2;
  o.max_backoff_seconds = 0.5;
  EXPECT_DOUBLE_EQ(retry_delay_seconds(o, 1, 0.0), 0.0);
  EXPECT_DOUBLE_EQ(retry_delay_seconds(o, 1, 1.0), 0.1);
  EXPECT_DOUBLE_EQ(retry_delay_seconds(o, 2, 1.0), 0.2);
  EXPECT_DOUBLE_EQ(retry_delay_seconds(o, 3, 0.5), 0.2);
  EXPECT_DOUBLE_EQ(retry_delay_seconds(o, 4, 1.0), 0.5);  // 0.8, capped
  EXPECT_DOUBLE_EQ(retry_delay_seconds(o, 30, 1.0), 0.5);
}

// ---- Errors without a server ---------------------------------------------------------

/// A port on 127.0.0.1 that nothing listens on (bound, then closed).
int free_port() {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    close(fd);
    return 1;
  }
  close(fd);
  return ntohs(a.sin_port);
}

JobRequest small_job(const TriangleMesh& mesh) {
  JobRequest job;
  job.mesh = &mesh;
  job.mesh_name = "icosphere";
  job.field.expression = "x*y + z";
  job.isovalues = {-0.3, 0.2};
  return job;
}

TEST(Client, UnreachableTargetIsUnavailableAfterRetriesWithinTheDeadline) {
  ClientOptions o;
  o.target = "127.0.0.1:" + std::to_string(free_port());
  o.max_attempts = 3;
  o.deadline_seconds = 10;
  Client client(o);
  ASSERT_TRUE(client.status().ok()) << client.status();
  TriangleMesh mesh = make_icosphere(1);
  const auto t0 = Clock::now();
  absl::StatusOr<bool> h = client.health();
  EXPECT_EQ(h.status().code(), absl::StatusCode::kUnavailable) << h.status();
  EXPECT_NE(h.status().message().find("after 3 attempts"), absl::string_view::npos) << h.status();
  absl::StatusOr<JobResult> r = client.run(small_job(mesh));
  EXPECT_EQ(r.status().code(), absl::StatusCode::kUnavailable) << r.status();
  EXPECT_EQ(client.upload_mesh(mesh).status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(client.list_functions().status().code(), absl::StatusCode::kUnavailable);
  EXPECT_LT(seconds_since(t0), 10.0);
}

TEST(Client, UnreachableTargetGivesUpAtTheDeadline) {
  ClientOptions o;
  o.target = "127.0.0.1:" + std::to_string(free_port());
  o.max_attempts = 1000;
  o.deadline_seconds = 1.0;
  Client client(o);
  const auto t0 = Clock::now();
  absl::StatusOr<bool> h = client.health();
  const double s = seconds_since(t0);
  EXPECT_TRUE(h.status().code() == absl::StatusCode::kUnavailable ||
              h.status().code() == absl::StatusCode::kDeadlineExceeded)
      << h.status();
  EXPECT_LT(s, 2.5);
}

TEST(Client, SilentPeerHitsTheDeadline) {
  // Accepts TCP (the kernel's backlog) but never speaks HTTP/2.
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  ASSERT_EQ(listen(fd, 16), 0);
  ASSERT_EQ(getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len), 0);
  ClientOptions o;
  o.target = "127.0.0.1:" + std::to_string(ntohs(a.sin_port));
  o.deadline_seconds = 0.5;
  Client client(o);
  TriangleMesh mesh = make_icosphere(1);
  const auto t0 = Clock::now();
  absl::StatusOr<JobResult> r = client.run(small_job(mesh));
  const double s = seconds_since(t0);
  close(fd);
  EXPECT_TRUE(r.status().code() == absl::StatusCode::kDeadlineExceeded ||
              r.status().code() == absl::StatusCode::kUnavailable)
      << r.status();
  EXPECT_LT(s, 3.0);
}

TEST(Client, BadTargetFailsEveryCall) {
  Client client({.target = "127.0.0.1:1,,127.0.0.1:2"});
  EXPECT_EQ(client.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(client.health().status().code(), absl::StatusCode::kInvalidArgument);
  TriangleMesh mesh = make_icosphere(0);
  EXPECT_EQ(client.run(small_job(mesh)).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Client, UnreadableTlsFileIsFailedPrecondition) {
  ClientOptions o;
  o.tls_root_ca_file = "/nonexistent/ca.pem";
  Client client(o);
  EXPECT_EQ(client.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(client.status().message().find("/nonexistent/ca.pem"), absl::string_view::npos);
}

TEST(Client, RequestsThatCannotBeSentAreInvalidArgument) {
  Client client({.target = "127.0.0.1:" + std::to_string(free_port())});
  JobRequest job;
  job.field.expression = "z";
  job.isovalues = {0};
  EXPECT_EQ(client.run(job).status().code(), absl::StatusCode::kInvalidArgument);  // no mesh
  TriangleMesh mesh = make_icosphere(0);
  job.mesh = &mesh;
  job.field.kind = FieldSpec::Kind::vertex_values;  // without its values
  EXPECT_EQ(client.run(job).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Client, StopRequestCancels) {
  Client client({.target = "127.0.0.1:" + std::to_string(free_port())});
  TriangleMesh mesh = make_icosphere(0);
  std::stop_source stop;
  stop.request_stop();
  EXPECT_EQ(client.run(small_job(mesh), {}, stop.get_token()).status().code(), absl::StatusCode::kCancelled);
}

// ---- Against real servers ------------------------------------------------------------

/// An isoslice-server child process on ephemeral 127.0.0.1 ports.
class ServerProcess {
 public:
  explicit ServerProcess(const std::string& name, const std::string& listen = "127.0.0.1:0",
                         std::vector<std::string> flags = {}) {
    const std::string bin = std::string(ISOSLICE_BIN_DIR) + "/isoslice-server";
    if (access(bin.c_str(), X_OK) != 0) return;
    dir_ = std::filesystem::temp_directory_path() / ("client_test_" + name + "_" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
    const std::string ports = (dir_ / "ports").string();
    log_ = (dir_ / "log").string();
    std::vector<std::string> args = {bin, "--listen=" + listen, "--metrics_listen=127.0.0.1:0",
                                     "--port_file=" + ports};
    args.insert(args.end(), flags.begin(), flags.end());
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    if (posix_spawn(&pid_, bin.c_str(), &fa, nullptr, argv.data(), environ) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&fa);
    for (int i = 0; i < 200 && pid_ > 0 && port_ == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      std::ifstream in(ports);
      std::string line;
      while (std::getline(in, line))
        if (line.rfind("grpc=", 0) == 0) port_ = std::stoi(line.substr(5));
    }
  }
  ~ServerProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    std::error_code ec;
    if (!dir_.empty()) std::filesystem::remove_all(dir_, ec);
  }
  bool running() const { return pid_ > 0 && port_ > 0; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  /// Jobs the server has logged.
  int jobs() const {
    std::ifstream in(log_);
    std::string line;
    int n = 0;
    while (std::getline(in, line)) n += line.find("level=info job ") != std::string::npos;
    return n;
  }
  void kill_now() {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }
  /// SIGTERM; the exit code (or -1).
  int stop() {
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

 private:
  std::filesystem::path dir_;
  std::string log_;
  pid_t pid_ = -1;
  int port_ = 0;
};

/// Waits (up to 5 s) until the servers have logged `n` jobs in all: a job's
/// log line is written just after its reply.
int logged_jobs(const std::vector<const ServerProcess*>& servers, int n) {
  int total = 0;
  for (int i = 0; i < 100; ++i) {
    total = 0;
    for (const ServerProcess* s : servers) total += s->jobs();
    if (total >= n) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return total;
}

#define REQUIRE_SERVER(s) \
  if (!(s).running()) GTEST_SKIP() << "isoslice-server not built or did not start"

void expect_same_polylines(const std::vector<Polyline>& a, const std::vector<Polyline>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].iso, b[i].iso);
    EXPECT_EQ(a[i].closed, b[i].closed);
    ASSERT_EQ(a[i].points.size(), b[i].points.size());
    for (size_t k = 0; k < a[i].points.size(); ++k) EXPECT_TRUE(a[i].points[k] == b[i].points[k]);
    EXPECT_EQ(a[i].faces, b[i].faces);
  }
}

TEST(ClientServer, JobEqualsInProcessExtractionAndReportsProgressAndTraffic) {
  ServerProcess server("one");
  REQUIRE_SERVER(server);
  Client client({.target = server.address(), .deadline_seconds = 60});
  EXPECT_TRUE(client.health().value());
  EXPECT_TRUE(client.health("isoslice.v1.Isoslice").value());
  TriangleMesh mesh = make_icosphere(3);
  JobRequest job = small_job(mesh);
  job.want_cut = true;
  int progress_calls = 0;
  absl::StatusOr<JobResult> r = client.run(job, [&](std::string_view phase, uint64_t done, uint64_t total) {
    EXPECT_FALSE(phase.empty());
    EXPECT_LE(done, total);
    ++progress_calls;
  });
  ASSERT_TRUE(r.ok()) << r.status();
  IsolineResult local = extract_isolines(mesh, *make_expression_field(job.field.expression), job.isovalues);
  expect_same_polylines(r->polylines, local.polylines);
  EXPECT_EQ(r->num_polylines, local.stats.polylines);
  EXPECT_EQ(r->num_faces, mesh.num_faces());
  EXPECT_EQ(r->bands.size(), 3u);
  EXPECT_EQ(r->band_original_vertex.size(), 3u);
  EXPECT_EQ(r->sorted_isovalues, (std::vector<double>{-0.3, 0.2}));
  EXPECT_NE(r->stats_json.find("\"polylines\": "), std::string::npos);
  EXPECT_NE(r->cut_json.find("\"faces_in\": "), std::string::npos);
  EXPECT_FALSE(r->request_id.empty());
  EXPECT_GT(progress_calls, 0);
  EXPECT_EQ(r->wire.attempts, 1);
  EXPECT_GT(r->wire.bytes_sent, mesh.positions.size() * sizeof(double));
  EXPECT_GT(r->wire.messages_received, 3u);
  EXPECT_GT(r->wire.seconds_to_first_result, 0);
  EXPECT_LE(r->wire.seconds_to_first_result, r->wire.seconds_total);
  EXPECT_EQ(server.stop(), 0);
}

TEST(ClientServer, UploadThenRunByIdGivesTheSameResult) {
  ServerProcess server("upload");
  REQUIRE_SERVER(server);
  Client client({.target = server.address(), .deadline_seconds = 60});
  TriangleMesh mesh = make_icosphere(3);
  absl::StatusOr<UploadResult> up = client.upload_mesh(mesh, "icosphere");
  ASSERT_TRUE(up.ok()) << up.status();
  EXPECT_EQ(up->mesh_id.size(), 64u);
  EXPECT_FALSE(up->already_cached);
  EXPECT_TRUE(client.upload_mesh(mesh).value().already_cached);
  JobRequest streamed = small_job(mesh);
  JobRequest by_id = streamed;
  by_id.mesh = nullptr;
  by_id.mesh_id = up->mesh_id;
  absl::StatusOr<JobResult> a = client.run(streamed), b = client.run(by_id);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status() << " " << b.status();
  expect_same_polylines(a->polylines, b->polylines);
  EXPECT_LT(b->wire.bytes_sent * 10, a->wire.bytes_sent);  // no mesh on the wire
  by_id.mesh_id = std::string(64, '0');
  EXPECT_EQ(client.run(by_id).status().code(), absl::StatusCode::kNotFound);
  JobRequest bad = streamed;
  bad.field.expression = "sin(x";
  absl::StatusOr<JobResult> e = client.run(bad);
  EXPECT_EQ(e.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(e.status().message().find("position"), absl::string_view::npos) << e.status();
}

TEST(ClientServer, RoundRobinSpreadsCallsOverReplicas) {
  ServerProcess a("rr_a"), b("rr_b");
  REQUIRE_SERVER(a);
  REQUIRE_SERVER(b);
  Client client({.target = a.address() + "," + b.address(), .deadline_seconds = 60});
  // Once both subchannels are connected, round_robin alternates.
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(client.health().ok());
  TriangleMesh mesh = make_icosphere(2);
  for (int i = 0; i < 12; ++i) ASSERT_TRUE(client.run(small_job(mesh)).ok());
  EXPECT_EQ(logged_jobs({&a, &b}, 12), 12);
  EXPECT_GE(a.jobs(), 4) << "replica a: " << a.jobs() << ", b: " << b.jobs();
  EXPECT_GE(b.jobs(), 4) << "replica a: " << a.jobs() << ", b: " << b.jobs();
}

TEST(ClientServer, KilledReplicaCallsAreRetriedOnTheOther) {
  ServerProcess a("fo_a"), b("fo_b");
  REQUIRE_SERVER(a);
  REQUIRE_SERVER(b);
  Client client({.target = a.address() + "," + b.address(), .deadline_seconds = 60});
  TriangleMesh mesh = make_icosphere(2);
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(client.run(small_job(mesh)).ok());
  ASSERT_EQ(logged_jobs({&a, &b}, 4), 4);
  const int b_before = b.jobs();
  a.kill_now();
  for (int i = 0; i < 6; ++i) {
    absl::StatusOr<JobResult> r = client.run(small_job(mesh));
    ASSERT_TRUE(r.ok()) << "job " << i << ": " << r.status();
  }
  EXPECT_EQ(logged_jobs({&b}, b_before + 6), b_before + 6);
}

TEST(ClientServer, RetriesReachAServerThatComesUpLate) {
  const std::string port = std::to_string(free_port());
  ClientOptions o;
  o.target = "127.0.0.1:" + port;
  o.deadline_seconds = 20;
  o.max_attempts = 50;
  o.initial_backoff_seconds = 0.2;
  o.max_backoff_seconds = 0.4;
  Client client(o);
  TriangleMesh mesh = make_icosphere(2);
  std::unique_ptr<ServerProcess> server;
  std::thread starter([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(800));
    server = std::make_unique<ServerProcess>("late", "127.0.0.1:" + port);
  });
  absl::StatusOr<JobResult> r = client.run(small_job(mesh));
  starter.join();
  if (!server->running()) GTEST_SKIP() << "isoslice-server not built or did not start";
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GT(r->wire.attempts, 1);
  EXPECT_FALSE(r->polylines.empty());
  std::printf("reached after %d attempts, %.2f s\n", r->wire.attempts, r->wire.seconds_total);
}

// ---- Sharded jobs ----------------------------------------------------------------

TEST(ClientShards, RequestsThatCannotBeShardedAreInvalidArgument) {
  // Checked before any call: no server needed.
  Client client({.target = "127.0.0.1:" + std::to_string(free_port())});
  TriangleMesh mesh = make_icosphere(1);
  JobRequest job = small_job(mesh);
  EXPECT_EQ(client.run_sharded(job, 0).status().code(), absl::StatusCode::kInvalidArgument);
  JobRequest cut = job;
  cut.want_cut = true;
  absl::StatusOr<JobResult> r = client.run_sharded(cut, 2);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("cut is not sharded"), absl::string_view::npos) << r.status();
  JobRequest picture = job;
  picture.want_picture = true;
  EXPECT_EQ(client.run_sharded(picture, 2).status().code(), absl::StatusCode::kInvalidArgument);
  JobRequest by_id = job;
  by_id.mesh = nullptr;
  by_id.mesh_id = std::string(64, 'a');
  EXPECT_EQ(client.run_sharded(by_id, 2).status().code(), absl::StatusCode::kInvalidArgument);
  JobRequest ranged = job;
  ranged.face_end = 10;
  EXPECT_EQ(client.run_sharded(ranged, 2).status().code(), absl::StatusCode::kInvalidArgument);
}

void expect_same_raw_result(const JobResult& r, const IsolineResult& local) {
  ASSERT_EQ(r.crossings.size(), local.crossings.size());
  EXPECT_EQ(r.crossing_iso, local.crossing_iso);
  for (size_t i = 0; i < r.crossings.size(); ++i) {
    const Crossing &a = r.crossings[i], &b = local.crossings[i];
    EXPECT_TRUE(a.position == b.position && a.edge == b.edge && a.vertex == b.vertex && a.t == b.t)
        << "crossing " << i;
  }
  ASSERT_EQ(r.pieces.size(), local.pieces.size());
  for (size_t i = 0; i < r.pieces.size(); ++i) {
    const CurvePiece &a = r.pieces[i], &b = local.pieces[i];
    EXPECT_TRUE(a.face == b.face && a.iso == b.iso && a.begin == b.begin && a.end == b.end &&
                a.edge == b.edge && a.interior == b.interior)
        << "piece " << i;
  }
}

/// The stats JSON without what depends on where and how the work ran: the
/// seconds, threads, field evaluations (two shards both sample the edges
/// they share) and e_avg (a sharded job's is the shards' point-weighted mean).
std::string stats_without_timings(const std::string& json) {
  std::istringstream in(json);
  std::string line, out;
  bool in_seconds = false;
  while (std::getline(in, line)) {
    if (line.find("\"seconds\": {") != std::string::npos) in_seconds = true;
    const bool skip = in_seconds || line.find("\"threads\"") != std::string::npos ||
                      line.find("\"field_evaluations\"") != std::string::npos ||
                      line.find("\"e_avg\"") != std::string::npos;
    if (in_seconds && line.find('}') != std::string::npos) in_seconds = false;
    if (!skip) out += line + "\n";
  }
  return out;
}

TEST(ClientServer, PiecesAndTypedStatsComeBackWhenAsked) {
  ServerProcess server("pieces");
  REQUIRE_SERVER(server);
  Client client({.target = server.address(), .deadline_seconds = 60});
  TriangleMesh mesh = make_icosphere(3);
  JobRequest job = small_job(mesh);
  job.want_pieces = true;
  absl::StatusOr<JobResult> r = client.run(job);
  ASSERT_TRUE(r.ok()) << r.status();
  IsolineResult local =
      extract_isolines(mesh, *make_expression_field(job.field.expression), job.isovalues);
  expect_same_polylines(r->polylines, local.polylines);
  expect_same_raw_result(*r, local);
  EXPECT_EQ(r->stats.faces, local.stats.faces);
  EXPECT_EQ(r->stats.edges, local.stats.edges);
  EXPECT_EQ(r->stats.crossings, local.stats.crossings);
  EXPECT_EQ(r->stats.crossed_faces, local.stats.crossed_faces);
  EXPECT_EQ(r->stats.points, local.stats.points);
  EXPECT_EQ(r->stats.e_max, local.stats.e_max);
  EXPECT_GT(r->stats.seconds.total, 0);
  EXPECT_FALSE(r->peer.empty());
  // stats_json, rebuilt from the typed stats, is the server's but for timings.
  StatsInfo info;
  info.mesh = "icosphere";
  info.field = job.field.expression;
  info.field_description = r->field_description;
  info.samples = 10;
  IsolineResult typed;
  typed.isovalues = job.isovalues;
  typed.polylines = r->polylines;
  typed.stats = r->stats;
  EXPECT_EQ(stats_json(typed, info), r->stats_json);
  // Without want_pieces, none.
  job.want_pieces = false;
  r = client.run(job);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->crossings.empty() && r->pieces.empty());
}

/// A sharded job's checks: polylines bit-identical to one job on the
/// replicas and to in-process extraction, crossings and pieces identical to
/// in-process, and the same stats but for timings.
void check_sharded(Client& client, const TriangleMesh& mesh, JobRequest job,
                   const std::string& what) {
  SCOPED_TRACE(what);
  const IsolineResult local =
      extract_isolines(mesh, *make_expression_field(job.field.expression), job.isovalues);
  ASSERT_GT(local.polylines.size(), 0u);
  absl::StatusOr<JobResult> single = client.run(job);
  ASSERT_TRUE(single.ok()) << single.status();
  expect_same_polylines(single->polylines, local.polylines);
  job.want_pieces = true;
  for (int n : {2, 3, 5}) {
    SCOPED_TRACE(std::to_string(n) + " shards");
    int calls = 0;
    absl::StatusOr<JobResult> r =
        client.run_sharded(job, n, [&](std::string_view phase, uint64_t done, uint64_t total) {
          EXPECT_FALSE(phase.empty());
          EXPECT_LE(done, total);
          ++calls;
        });
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_GT(calls, 0);
    expect_same_polylines(r->polylines, single->polylines);
    expect_same_raw_result(*r, local);
    EXPECT_EQ(stats_without_timings(r->stats_json), stats_without_timings(single->stats_json));
    EXPECT_EQ(r->num_polylines, single->num_polylines);
    EXPECT_EQ(r->points, single->points);
    EXPECT_EQ(r->crossed_faces, single->crossed_faces);
    EXPECT_EQ(r->e_max, single->e_max);
    EXPECT_EQ(r->num_faces, mesh.num_faces());
    ASSERT_EQ(r->shards.size(), static_cast<size_t>(n));
    EXPECT_EQ(r->shards.front().face_begin, 0u);
    EXPECT_EQ(r->shards.back().face_end, mesh.num_faces());
    for (size_t k = 1; k < r->shards.size(); ++k)
      EXPECT_EQ(r->shards[k].face_begin, r->shards[k - 1].face_end);
    for (const ShardReport& s : r->shards) EXPECT_FALSE(s.peer.empty());
    EXPECT_GE(r->wire.attempts, n);
  }
}

TEST(ClientShards, ShardedRunOverTwoReplicasEqualsOneRunBitForBit) {
  ServerProcess a("sh_a"), b("sh_b");
  REQUIRE_SERVER(a);
  REQUIRE_SERVER(b);
  Client client({.target = a.address() + "," + b.address(), .deadline_seconds = 120});
  {
    // Closed curves at three levels; c = 0 passes exactly through the
    // vertices at (R + r, 0, 0) and (R - r, 0, 0), where y = z = 0.
    TriangleMesh torus = make_torus(0.7, 0.25, 96, 48);
    JobRequest job;
    job.mesh = &torus;
    job.mesh_name = "torus";
    job.field.expression = "x*y + z + 0.2*sin(7*x)*y";
    job.isovalues = {-0.15, 0.0, 0.2};
    const IsolineResult local =
        extract_isolines(torus, *make_expression_field(job.field.expression), job.isovalues);
    size_t at_vertices = 0;
    for (const Crossing& x : local.crossings) at_vertices += x.edge == kNoFace;
    EXPECT_GE(at_vertices, 2u) << "the test wants crossings at vertices";
    check_sharded(client, torus, job, "torus");
  }
  {
    // Open curves through vertices and along edges lying at c = 0.
    TriangleMesh grid = make_grid(-1, -1, 1, 1, 40, 40);
    JobRequest job;
    job.mesh = &grid;
    job.mesh_name = "grid";
    job.field.expression = "x";
    job.isovalues = {0.0, 0.3, -0.55};
    check_sharded(client, grid, job, "grid");
  }
  // Both replicas worked.
  EXPECT_GT(a.jobs(), 0) << "replica a: " << a.jobs() << ", b: " << b.jobs();
  EXPECT_GT(b.jobs(), 0) << "replica a: " << a.jobs() << ", b: " << b.jobs();
}

TEST(ClientShards, ShardsOfAKilledReplicaAreRetriedOnTheOther) {
  ServerProcess a("shk_a"), b("shk_b");
  REQUIRE_SERVER(a);
  REQUIRE_SERVER(b);
  Client client({.target = a.address() + "," + b.address(), .deadline_seconds = 60});
  TriangleMesh mesh = make_icosphere(4);
  JobRequest job = small_job(mesh);
  ASSERT_TRUE(client.run_sharded(job, 2).ok());
  a.kill_now();
  absl::StatusOr<JobResult> r = client.run_sharded(job, 4);
  ASSERT_TRUE(r.ok()) << r.status();
  IsolineResult local =
      extract_isolines(mesh, *make_expression_field(job.field.expression), job.isovalues);
  expect_same_polylines(r->polylines, local.polylines);
  for (const ShardReport& s : r->shards)
    EXPECT_NE(s.peer.find(b.address()), std::string::npos) << s.peer;
}

TEST(ClientShards, AnUnknownMeshIdIsStreamedInstead) {
  ServerProcess server("shid");
  REQUIRE_SERVER(server);
  Client client({.target = server.address(), .deadline_seconds = 60});
  TriangleMesh mesh = make_icosphere(3);
  JobRequest job = small_job(mesh);
  job.mesh_id = std::string(64, '0');  // not cached: each shard gets NOT_FOUND, then streams
  absl::StatusOr<JobResult> r = client.run_sharded(job, 3);
  ASSERT_TRUE(r.ok()) << r.status();
  IsolineResult local =
      extract_isolines(mesh, *make_expression_field(job.field.expression), job.isovalues);
  expect_same_polylines(r->polylines, local.polylines);
}

TEST(ClientShards, MoreShardsThanTheReplicaAdmitsWaitForEachOther) {
  ServerProcess server("shcap", "127.0.0.1:0", {"--max_concurrent_jobs=1"});
  REQUIRE_SERVER(server);
  Client client({.target = server.address(), .deadline_seconds = 120});
  TriangleMesh mesh = make_icosphere(4);
  JobRequest job = small_job(mesh);
  absl::StatusOr<JobResult> r = client.run_sharded(job, 4);
  ASSERT_TRUE(r.ok()) << r.status();
  IsolineResult local =
      extract_isolines(mesh, *make_expression_field(job.field.expression), job.isovalues);
  expect_same_polylines(r->polylines, local.polylines);
}

}  // namespace
}  // namespace isoslice
