// End-to-end tests of isoslice-server (suite "server", so that `ctest -R
// server` selects them): each test starts the real binary on
// ephemeral 127.0.0.1 ports (--port_file), talks to it with the generated
// sync stub, and compares against core called directly in the test.
//
// Timing: long jobs are made long by their size (many isovalues on a fine
// sphere), and everything that waits polls with generous deadlines, so a
// loaded 2-core machine only makes the tests slower, not flaky.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <grpcpp/create_channel_posix.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <httplib.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/cut_mesh.h"
#include "core/fields/builtins.h"
#include "core/fields/field_spec.h"
#include "core/isolines.h"
#include "core/mesh.h"
#include "core/polyline_io.h"
#include "core/shapes.h"
#include "core/shards.h"
#include "isoslice/v1/isoslice.grpc.pb.h"
#include "proto/wire.h"

namespace isoslice {
namespace {

namespace v1 = ::isoslice::v1;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

// ---- The server process ----------------------------------------------------------

class ServerProcess {
 public:
  /// Starts isoslice-server with --listen/--metrics_listen on port 0 and the
  /// given extra flags; waits for its port file.
  explicit ServerProcess(std::vector<std::string> flags = {}) {
    char tmpl[] = "/tmp/isoslice-server-test-XXXXXX";
    dir_ = mkdtemp(tmpl);
    const std::string port_file = dir_ + "/ports";
    std::vector<std::string> args = {std::string(ISOSLICE_BIN_DIR) + "/isoslice-server",
                                     "--listen=127.0.0.1:0", "--metrics_listen=127.0.0.1:0",
                                     "--port_file=" + port_file};
    args.insert(args.end(), flags.begin(), flags.end());
    log_ = dir_ + "/server.log";
    pid_ = fork();
    if (pid_ == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);  // no orphaned servers if the test dies
      setenv("UBSAN_OPTIONS", "print_stacktrace=1", 0);  // so reports can be told apart
      int fd = open(log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(fd, 1);
      dup2(fd, 2);
      std::vector<char*> argv;
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    const auto deadline = Clock::now() + 60s;
    while (Clock::now() < deadline) {
      std::ifstream in(port_file);
      std::string line;
      while (std::getline(in, line)) {
        if (line.rfind("grpc=", 0) == 0) grpc_port_ = std::stoi(line.substr(5));
        if (line.rfind("metrics=", 0) == 0) metrics_port_ = std::stoi(line.substr(8));
      }
      if (grpc_port_ > 0 && metrics_port_ > 0) break;
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        ADD_FAILURE() << "server exited at startup:\n" << log();
        return;
      }
      std::this_thread::sleep_for(20ms);
    }
    EXPECT_GT(grpc_port_, 0) << log();
  }

  ~ServerProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    // In sanitizer builds the server reports to its log: any report fails
    // the test (but CGAL's own: its heat method swaps an uninitialized bool
    // of Eigen_sparse_matrix).
    const std::string text = log();
    for (size_t at = text.find("runtime error:"); at != std::string::npos; at = text.find("runtime error:", at + 1))
      if (text.substr(at, 1500).find("Eigen_sparse_matrix") == std::string::npos)
        ADD_FAILURE() << "sanitizer report in the server's log:\n" << text.substr(at, 2000);
    if (const size_t at = text.find("ERROR: AddressSanitizer"); at != std::string::npos)
      ADD_FAILURE() << "sanitizer report in the server's log:\n" << text.substr(at, 4000);
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }

  std::string log() const {
    std::ifstream in(log_);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }

  const std::string& dir() const { return dir_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(grpc_port_); }
  std::string metrics_port() const { return std::to_string(metrics_port_); }

  std::shared_ptr<grpc::Channel> channel(std::shared_ptr<grpc::ChannelCredentials> creds = nullptr,
                                         const grpc::ChannelArguments& args = {}) const {
    return grpc::CreateCustomChannel(address(), creds ? creds : grpc::InsecureChannelCredentials(), args);
  }
  std::unique_ptr<v1::Isoslice::Stub> stub() const { return v1::Isoslice::NewStub(channel()); }

  /// A channel over one connection from the loopback address `source`
  /// ("127.0.0.2"): to the server another peer host than channel()'s
  /// 127.0.0.1. Null (and a test failure) if the socket cannot be set up.
  std::shared_ptr<grpc::Channel> channel_from(const std::string& source) const {
    const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    bool ok = fd >= 0 && inet_pton(AF_INET, source.c_str(), &addr.sin_addr) == 1 &&
              bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0;
    addr.sin_port = htons(static_cast<uint16_t>(grpc_port_));
    ok = ok && inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr) == 1 &&
         connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0;
    if (!ok) {
      ADD_FAILURE() << "cannot connect from " << source << ": " << std::strerror(errno);
      if (fd >= 0) close(fd);
      return nullptr;
    }
    return grpc::CreateInsecureChannelFromFd(address(), fd);  // takes the fd
  }

  void signal(int sig) const { kill(pid_, sig); }

  /// Waits for the process to exit; its exit status, or -1 on timeout.
  int wait_exit(std::chrono::seconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(20ms);
    }
    return -1;
  }

  /// The /metrics text.
  std::string metrics() const {
    httplib::Client http("127.0.0.1", metrics_port_);
    http.set_connection_timeout(10);
    http.set_read_timeout(10);
    auto res = http.Get("/metrics");
    return res && res->status == 200 ? res->body : "";
  }

  /// One sample of /metrics ("isoslice_busy_workers", or with labels
  /// "isoslice_jobs_total{code=\"OK\"}"); 0 if absent, NaN if unreachable.
  double metric(const std::string& name) const {
    const std::string text = metrics();
    if (text.empty()) return NAN;
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line))
      if (line.rfind(name + " ", 0) == 0) return std::stod(line.substr(name.size() + 1));
    return 0;
  }

  /// Polls until the log holds `text` (log lines follow the status by a moment).
  bool wait_log(const std::string& text, std::chrono::seconds timeout = 10s) const {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      if (log().find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(20ms);
    }
    return log().find(text) != std::string::npos;
  }

  /// Polls until metric(name) == value or the timeout; true if reached.
  bool wait_metric(const std::string& name, double value, std::chrono::seconds timeout) const {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      if (metric(name) == value) return true;
      std::this_thread::sleep_for(20ms);
    }
    return metric(name) == value;
  }

 private:
  std::string dir_, log_;
  pid_t pid_ = -1;
  int grpc_port_ = 0, metrics_port_ = 0;
};

// grpc.health.v1.Health/Check by hand (no generated health stubs ship with
// Debian): request {1: service}, response {1: status}; SERVING = 1,
// NOT_SERVING = 2. Returns -1 if the call fails.
int health_status(const std::shared_ptr<grpc::Channel>& channel, const std::string& service) {
  std::string req;
  if (!service.empty()) {
    req.push_back(0x0a);
    req.push_back(static_cast<char>(service.size()));
    req += service;
  }
  grpc::Slice slice(req);
  grpc::ByteBuffer request(&slice, 1), response;
  grpc::GenericStub stub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  std::promise<grpc::Status> done;
  stub.UnaryCall(&ctx, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request, &response,
                 [&](grpc::Status s) { done.set_value(s); });
  grpc::Status s = done.get_future().get();
  if (!s.ok()) return -1;
  std::vector<grpc::Slice> slices;
  if (!response.Dump(&slices).ok()) return -1;
  std::string bytes;
  for (const grpc::Slice& sl : slices) bytes.append(reinterpret_cast<const char*>(sl.begin()), sl.size());
  if (bytes.empty()) return 0;
  return bytes.size() >= 2 && bytes[0] == 0x08 ? bytes[1] : -1;
}

// Server reflection by hand: one ServerReflectionRequest {7: list_services
// ""} on the bidi stream; the raw response names the services.
std::string reflection_services(const std::shared_ptr<grpc::Channel>& channel) {
  grpc::GenericStub stub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  grpc::CompletionQueue cq;
  auto call = stub.PrepareCall(&ctx, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  void* tag = nullptr;
  bool ok = false;
  auto step = [&](intptr_t want) { return cq.Next(&tag, &ok) && ok && reinterpret_cast<intptr_t>(tag) == want; };
  call->StartCall(reinterpret_cast<void*>(1));
  if (!step(1)) return "";
  const std::string req("\x3a\x00", 2);
  grpc::Slice slice(req);
  grpc::ByteBuffer request(&slice, 1), response;
  call->Write(request, reinterpret_cast<void*>(2));
  if (!step(2)) return "";
  call->Read(&response, reinterpret_cast<void*>(3));
  if (!step(3)) return "";
  std::vector<grpc::Slice> slices;
  std::string bytes;
  if (response.Dump(&slices).ok())
    for (const grpc::Slice& sl : slices) bytes.append(reinterpret_cast<const char*>(sl.begin()), sl.size());
  ctx.TryCancel();
  grpc::Status status;
  call->Finish(&status, reinterpret_cast<void*>(4));
  while (cq.Next(&tag, &ok) && reinterpret_cast<intptr_t>(tag) != 4) {
  }
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  return bytes;
}

// ---- Jobs --------------------------------------------------------------------------

v1::JobHeader expression_header(const TriangleMesh& mesh, const std::string& expression,
                                std::vector<double> isovalues) {
  v1::JobHeader h;
  *h.mutable_mesh() = wire::mesh_info(mesh);
  h.mutable_field()->mutable_expression()->set_expression(expression);
  for (double c : isovalues) h.add_isovalues(c);
  h.mutable_outputs()->set_polylines(true);
  h.set_mesh_name("test-mesh");
  return h;
}

/// Header, then the mesh (unless the header names a cached one), then the
/// field's data chunks.
std::vector<v1::JobInput> job_messages(const v1::JobHeader& header, const TriangleMesh* mesh,
                                       const FieldSpec* data = nullptr) {
  std::vector<v1::JobInput> msgs(1);
  *msgs[0].mutable_header() = header;
  if (mesh)
    wire::for_each_mesh_chunk(*mesh, [&](v1::MeshChunk&& c) {
      msgs.emplace_back();
      *msgs.back().mutable_mesh() = std::move(c);
    });
  if (data)
    wire::for_each_data_chunk(*data, [&](v1::DataChunk&& c) {
      msgs.emplace_back();
      *msgs.back().mutable_data() = std::move(c);
    });
  return msgs;
}

struct JobReply {
  grpc::Status status;
  std::vector<v1::JobOutput::KindCase> kinds;  // in arrival order
  size_t progress = 0;
  bool accepted = false;
  v1::JobAccepted accepted_msg;
  std::vector<Polyline> polylines;
  std::vector<v1::PieceChunk> pieces;
  wire::BandAssembler bands;
  std::string png;
  bool has_summary = false;
  v1::JobSummary summary;
  std::string request_id;  // from initial metadata
};

void collect(const v1::JobOutput& out, size_t num_isovalues, JobReply& r) {
  r.kinds.push_back(out.kind_case());
  switch (out.kind_case()) {
    case v1::JobOutput::kAccepted:
      r.accepted = true;
      r.accepted_msg = out.accepted();
      break;
    case v1::JobOutput::kProgress: ++r.progress; break;
    case v1::JobOutput::kPolylines: wire::append_polylines(out.polylines(), num_isovalues, r.polylines); break;
    case v1::JobOutput::kPieces: r.pieces.push_back(out.pieces()); break;
    case v1::JobOutput::kCutMesh: r.bands.add(out.cut_mesh()); break;
    case v1::JobOutput::kPicture: r.png += out.picture().png(); break;
    case v1::JobOutput::kSummary:
      r.has_summary = true;
      r.summary = out.summary();
      break;
    default: break;
  }
}

/// Runs a job: writes every message, half-closes, reads everything.
JobReply run_job(v1::Isoslice::Stub& stub, const std::vector<v1::JobInput>& msgs,
                 std::chrono::seconds timeout = 300s,
                 const std::vector<std::pair<std::string, std::string>>& metadata = {}) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + timeout);
  for (const auto& [k, v] : metadata) ctx.AddMetadata(k, v);
  auto stream = stub.Run(&ctx);
  for (const v1::JobInput& m : msgs)
    if (!stream->Write(m)) break;  // the server may have answered already
  stream->WritesDone();
  JobReply r;
  const size_t isos = msgs.empty() ? 0 : msgs[0].header().isovalues_size();
  v1::JobOutput out;
  while (stream->Read(&out)) collect(out, isos, r);
  r.status = stream->Finish();
  auto it = ctx.GetServerInitialMetadata().find("x-request-id");
  if (it != ctx.GetServerInitialMetadata().end()) r.request_id = std::string(it->second.data(), it->second.size());
  if (r.has_summary) r.bands.finish();
  return r;
}

/// A job long enough to be interrupted on a loaded machine (tens of seconds
/// when run to the end): many isovalues of a wavy field on a fine sphere.
struct LongJob {
  TriangleMesh mesh = make_icosphere(6);  // 81920 faces
  std::vector<v1::JobInput> messages() const {
    std::vector<double> isos;
    for (int i = 0; i < 400; ++i) isos.push_back(-0.9 + 1.8 * i / 399.0);
    v1::JobHeader h = expression_header(mesh, "sin(7*x)*cos(5*y) + 0.5*sin(9*z)", isos);
    h.mutable_options()->set_hidden_search(v1::ExtractOptions::HIDDEN_SEARCH_FULL);
    return job_messages(h, &mesh);
  }
};

std::string strip_timings(const std::string& json) {
  std::istringstream in(json);
  std::string line, out;
  bool in_seconds = false;
  while (std::getline(in, line)) {
    if (line.find("\"seconds\": {") != std::string::npos) in_seconds = true;
    const bool skip = in_seconds || line.find("\"threads\"") != std::string::npos ||
                      line.find("seconds\":") != std::string::npos;
    if (in_seconds && line.find('}') != std::string::npos) in_seconds = false;
    if (!skip) out += line + "\n";
  }
  return out;
}

void expect_same_polylines(const std::vector<Polyline>& got, const std::vector<Polyline>& want) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].iso, want[i].iso) << "polyline " << i;
    EXPECT_EQ(got[i].closed, want[i].closed) << "polyline " << i;
    EXPECT_EQ(got[i].faces, want[i].faces) << "polyline " << i;
    ASSERT_EQ(got[i].points.size(), want[i].points.size()) << "polyline " << i;
    for (size_t j = 0; j < got[i].points.size(); ++j) {
      // Bit for bit: the wire carries doubles.
      EXPECT_EQ(got[i].points[j].x, want[i].points[j].x);
      EXPECT_EQ(got[i].points[j].y, want[i].points[j].y);
      EXPECT_EQ(got[i].points[j].z, want[i].points[j].z);
    }
  }
}

// ---- Results identical to core --------------------------------------------------------

TEST(server, ExtractGivesCorePolylinesBitForBit) {
  ServerProcess server;
  const TriangleMesh mesh = make_torus(1.0, 0.4, 48, 24);
  const std::string expr = "x + 0.5*y*y + z";
  const std::vector<double> isos = {-0.5, 0, 0.5, 1.0};
  JobReply r = run_job(*server.stub(), job_messages(expression_header(mesh, expr, isos), &mesh));
  ASSERT_TRUE(r.status.ok()) << r.status.error_message() << "\n" << server.log();

  auto field = make_expression_field(expr);
  IsolineResult local = extract_isolines(mesh, *field, isos, IsolineOptions{});
  ASSERT_GT(local.polylines.size(), 3u);
  expect_same_polylines(r.polylines, local.polylines);

  // The OBJ the CLI would write from either result is the same file.
  IsolineResult remote;
  remote.isovalues = isos;
  remote.polylines = r.polylines;
  EXPECT_EQ(polylines_obj_string(remote), polylines_obj_string(local));

  ASSERT_TRUE(r.accepted);
  EXPECT_EQ(r.accepted_msg.num_faces(), mesh.num_faces());
  EXPECT_EQ(r.accepted_msg.num_vertices(), mesh.num_vertices());
  EXPECT_EQ(r.accepted_msg.mesh_id(), wire::mesh_content_hash(mesh));
  ASSERT_TRUE(r.has_summary);
  EXPECT_EQ(r.summary.polylines(), local.stats.polylines);
  EXPECT_EQ(r.summary.closed_polylines(), local.stats.closed_polylines);
  EXPECT_EQ(r.summary.points(), local.stats.points);
  EXPECT_EQ(r.summary.crossed_faces(), local.stats.crossed_faces);
  EXPECT_EQ(r.summary.e_max(), local.stats.e_max);
  // The typed copy of the stats.
  const v1::ExtractionStats& ts = r.summary.stats();
  EXPECT_EQ(ts.faces(), local.stats.faces);
  EXPECT_EQ(ts.edges(), local.stats.edges);
  EXPECT_EQ(ts.crossings(), local.stats.crossings);
  EXPECT_EQ(ts.points(), local.stats.points);
  EXPECT_EQ(ts.field_evaluations(), local.stats.field_evaluations);
  EXPECT_EQ(ts.e_avg(), local.stats.e_avg);
  EXPECT_EQ(ts.distance_bound(), local.stats.distance_bound);
  EXPECT_FALSE(r.request_id.empty());
  EXPECT_EQ(r.summary.request_id(), r.request_id);

  // The stats JSON is the CLI's, timings aside.
  StatsInfo info;
  info.mesh = "test-mesh";
  info.field = expr;
  info.field_description = field->description();
  info.samples = IsolineOptions{}.samples;
  EXPECT_EQ(strip_timings(r.summary.stats_json()), strip_timings(stats_json(local, info)));
  EXPECT_EQ(r.summary.field_description(), field->description());
}

TEST(server, OptionsMapLikeTheCli) {
  ServerProcess server;
  const TriangleMesh mesh = make_icosphere(3);
  const std::string expr = "x*y + 0.3*z";
  const std::vector<double> isos = {-0.1, 0.05};
  auto field = make_expression_field(expr);
  auto stub = server.stub();

  // PLM with K = 3 and normalization.
  v1::JobHeader h = expression_header(mesh, expr, isos);
  h.mutable_options()->set_method(v1::PLM);
  h.mutable_options()->set_plm_subdivisions(3);
  h.set_normalize(true);
  JobReply r = run_job(*stub, job_messages(h, &mesh));
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  TriangleMesh normalized = mesh;
  normalize_to_unit_cube(normalized);
  IsolineOptions plm;
  plm.method = IsolineMethod::plm;
  plm.plm_subdivisions = 3;
  expect_same_polylines(r.polylines, extract_isolines(normalized, *field, isos, plm).polylines);

  // Power with 4 samples, a tolerance and hidden_search full / off.
  for (auto mode : {v1::ExtractOptions::HIDDEN_SEARCH_FULL, v1::ExtractOptions::HIDDEN_SEARCH_OFF}) {
    h = expression_header(mesh, expr, isos);
    h.mutable_options()->set_samples(4);
    h.mutable_options()->set_tolerance(1e-3);
    h.mutable_options()->set_hidden_search(mode);
    r = run_job(*stub, job_messages(h, &mesh));
    ASSERT_TRUE(r.status.ok()) << r.status.error_message();
    IsolineOptions o;
    o.samples = 4;
    o.tolerance = 1e-3;
    if (mode == v1::ExtractOptions::HIDDEN_SEARCH_FULL) o.hidden_search_reach = 0;
    else o.find_hidden_components = false;
    expect_same_polylines(r.polylines, extract_isolines(mesh, *field, isos, o).polylines);
  }
}

TEST(server, VertexValuesFieldMatchesCore) {
  ServerProcess server;
  const TriangleMesh mesh = make_icosphere(3);
  FieldSpec spec;
  spec.kind = FieldSpec::Kind::vertex_values;
  spec.path = "z.txt";
  std::vector<double> values;
  for (size_t v = 0; v < mesh.num_vertices(); ++v) values.push_back(mesh.vertex(v).z + 0.2 * mesh.vertex(v).x);
  spec.vertex_values = values;
  v1::JobHeader h;
  *h.mutable_mesh() = wire::mesh_info(mesh);
  *h.mutable_field() = wire::field_description(spec);
  h.add_isovalues(0.1);
  h.mutable_outputs()->set_polylines(true);
  JobReply r = run_job(*server.stub(), job_messages(h, &mesh, &spec));
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  auto field = make_field(spec, mesh);
  const std::vector<double> isos = {0.1};
  expect_same_polylines(r.polylines, extract_isolines(mesh, *field, isos).polylines);
  EXPECT_NE(r.summary.stats_json().find("\"field\": \"z.txt\""), std::string::npos) << r.summary.stats_json();
}

TEST(server, EveryFieldKindMatchesCore) {
  ServerProcess server;
  auto stub = server.stub();
  const TriangleMesh mesh = make_icosphere(3);
  std::vector<std::pair<std::string, FieldSpec>> specs;
  {
    FieldSpec s;
    s.kind = FieldSpec::Kind::vertex_values;
    s.path = "values-with-gradients";
    std::vector<double> v;
    for (size_t i = 0; i < mesh.num_vertices(); ++i) {
      v.push_back(mesh.vertex(i).x * mesh.vertex(i).y);
      s.vertex_gradients.push_back({mesh.vertex(i).y, mesh.vertex(i).x, 0});
    }
    s.vertex_values = v;
    specs.push_back({"vertex values with gradients", s});
    s.vertex_gradients.clear();
    s.linear = true;
    specs.push_back({"vertex values, linear", s});
  }
  {
    FieldSpec s;
    s.kind = FieldSpec::Kind::grid;
    s.path = "grid";
    Grid3 g;
    g.origin = {-1.2, -1.2, -1.2};
    g.spacing = {0.2, 0.2, 0.2};
    g.dims = {13, 13, 13};
    for (size_t k = 0; k < 13; ++k)
      for (size_t j = 0; j < 13; ++j)
        for (size_t i = 0; i < 13; ++i) {
          const Vec3 p = g.position(i, j, k);
          g.values.push_back(static_cast<float>(p.x + 0.5 * p.y * p.z));
        }
    s.grid = g;
    specs.push_back({"grid", s});
    s.linear = true;
    specs.push_back({"grid, trilinear", s});
  }
  {
    FieldSpec s;
    s.kind = FieldSpec::Kind::mesh_distance;
    s.path = "reference";
    TriangleMesh ref = make_torus(0.7, 0.2, 24, 12);
    s.reference_mesh = ref;
    specs.push_back({"signed distance", s});
    s.unsigned_distance = true;
    specs.push_back({"unsigned distance", s});
  }
  {
    FieldSpec s;
    s.kind = FieldSpec::Kind::point_cloud_distance;
    s.path = "points";
    std::vector<Vec3> pts;
    for (int i = 0; i < 50; ++i) pts.push_back({std::cos(0.3 * i), std::sin(0.7 * i), 0.04 * i - 1});
    s.points = pts;
    specs.push_back({"point cloud", s});
  }
  {
    FieldSpec s;
    s.kind = FieldSpec::Kind::geodesic;
    s.sources = "0,f 5 0.2 0.3 0.5";
    s.geodesic_sources = std::vector<GeodesicSource>{GeodesicSource::at_vertex(0),
                                                     GeodesicSource::on_face(5, {0.2, 0.3, 0.5})};
    specs.push_back({"geodesic, exact", s});
    s.heat = true;  // vertex sources only
    s.sources = "0,7";
    s.geodesic_sources = std::vector<GeodesicSource>{GeodesicSource::at_vertex(0), GeodesicSource::at_vertex(7)};
    specs.push_back({"geodesic, heat", s});
  }
  const std::vector<double> isos = {0.1, 0.35};
  for (const auto& [name, spec] : specs) {
    SCOPED_TRACE(name);
    v1::JobHeader h;
    *h.mutable_mesh() = wire::mesh_info(mesh);
    *h.mutable_field() = wire::field_description(spec);
    for (double c : isos) h.add_isovalues(c);
    h.mutable_outputs()->set_polylines(true);
    h.mutable_outputs()->set_cut(true);
    JobReply r = run_job(*stub, job_messages(h, &mesh, &spec));
    ASSERT_TRUE(r.status.ok()) << name << ": " << r.status.error_message();
    auto field = make_field(spec, mesh);
    EXPECT_EQ(r.summary.field_description(), field->description());
    IsolineResult local = extract_isolines(mesh, *field, isos);
    EXPECT_FALSE(local.polylines.empty());
    expect_same_polylines(r.polylines, local.polylines);
    CutResult cut = cut_mesh(mesh, local, *field);
    ASSERT_EQ(r.bands.bands.size(), cut.bands.size());
    for (size_t b = 0; b < cut.bands.size(); ++b) {
      EXPECT_EQ(r.bands.bands[b].positions, cut.bands[b].positions) << "band " << b;
      EXPECT_EQ(r.bands.bands[b].triangles, cut.bands[b].triangles) << "band " << b;
    }
  }
}

TEST(server, SliceGivesCoreBands) {
  ServerProcess server;
  const TriangleMesh mesh = make_icosphere(3);
  const std::string expr = "z + 0.3*x";
  const std::vector<double> isos = {0.2, -0.3};
  v1::JobHeader h = expression_header(mesh, expr, isos);
  h.mutable_outputs()->set_cut(true);
  JobReply r = run_job(*server.stub(), job_messages(h, &mesh));
  ASSERT_TRUE(r.status.ok()) << r.status.error_message() << "\n" << server.log();

  auto field = make_expression_field(expr);
  IsolineResult local = extract_isolines(mesh, *field, isos);
  CutResult cut = cut_mesh(mesh, local, *field);
  ASSERT_EQ(r.bands.bands.size(), cut.bands.size());
  ASSERT_EQ(r.summary.bands(), cut.bands.size());
  double area = 0;
  for (size_t b = 0; b < cut.bands.size(); ++b) {
    EXPECT_EQ(r.bands.bands[b].num_faces(), cut.bands[b].num_faces()) << "band " << b;
    EXPECT_EQ(r.bands.bands[b].positions, cut.bands[b].positions) << "band " << b;
    EXPECT_EQ(r.bands.bands[b].triangles, cut.bands[b].triangles) << "band " << b;
    EXPECT_EQ(r.bands.original_vertex[b], cut.band_original_vertex[b]) << "band " << b;
    area += surface_area(r.bands.bands[b]);
  }
  EXPECT_NEAR(area, surface_area(mesh), 1e-9 * surface_area(mesh));
  EXPECT_EQ(std::vector<double>(r.summary.sorted_isovalues().begin(), r.summary.sorted_isovalues().end()),
            cut.sorted_isovalues);
  EXPECT_EQ(strip_timings(r.summary.cut_json()), strip_timings(cut_stats_json(cut, 0)));
  expect_same_polylines(r.polylines, local.polylines);
}

TEST(server, OutputsComeInTheDocumentedOrder) {
  ServerProcess server;
  const TriangleMesh mesh = make_icosphere(4);
  v1::JobHeader h = expression_header(mesh, "sin(3*x) + z", {-0.5, 0, 0.5});
  h.mutable_outputs()->set_cut(true);
  h.mutable_outputs()->set_picture(true);
  h.mutable_outputs()->mutable_picture_options()->set_width(200);
  h.mutable_outputs()->mutable_picture_options()->set_height(150);
  JobReply r = run_job(*server.stub(), job_messages(h, &mesh));
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  ASSERT_GE(r.kinds.size(), 5u);
  EXPECT_EQ(r.kinds.front(), v1::JobOutput::kAccepted);
  EXPECT_EQ(r.kinds.back(), v1::JobOutput::kSummary);
  EXPECT_GT(r.progress, 0u);
  // accepted < progress < polylines < cut chunks < picture < summary
  auto rank = [](v1::JobOutput::KindCase k) {
    switch (k) {
      case v1::JobOutput::kAccepted: return 0;
      case v1::JobOutput::kProgress: return 1;
      case v1::JobOutput::kPolylines: return 2;
      case v1::JobOutput::kCutMesh: return 4;
      case v1::JobOutput::kPicture: return 5;
      default: return 6;
    }
  };
  for (size_t i = 1; i < r.kinds.size(); ++i)
    EXPECT_LE(rank(r.kinds[i - 1]), rank(r.kinds[i])) << "message " << i;
  EXPECT_EQ(std::count(r.kinds.begin(), r.kinds.end(), v1::JobOutput::kSummary), 1);
  ASSERT_GT(r.png.size(), 8u);
  EXPECT_EQ(r.png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
}

TEST(server, ProgressArrivesBeforeTheSummaryWhileTheJobRuns) {
  ServerProcess server;
  const TriangleMesh mesh = make_icosphere(5);
  std::vector<double> isos;
  for (int i = 0; i < 20; ++i) isos.push_back(-0.9 + 0.09 * i);
  auto msgs = job_messages(expression_header(mesh, "x + y*y - z", isos), &mesh);
  auto stub = server.stub();
  grpc::ClientContext ctx;
  auto stream = stub->Run(&ctx);
  for (const auto& m : msgs) ASSERT_TRUE(stream->Write(m));
  stream->WritesDone();
  v1::JobOutput out;
  std::vector<v1::Progress> progress;
  bool summary = false;
  while (stream->Read(&out)) {
    if (out.has_progress()) {
      EXPECT_FALSE(summary);
      progress.push_back(out.progress());
    }
    if (out.has_summary()) summary = true;
  }
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_TRUE(summary);
  ASSERT_GE(progress.size(), 2u);
  const std::set<std::string> phases = {"sampling", "crossings", "power_diagram", "refinement", "chaining"};
  for (const v1::Progress& p : progress) {
    EXPECT_TRUE(phases.count(p.phase())) << p.phase();
    EXPECT_LE(p.done(), p.total());
  }
}

TEST(server, ShardsMergeIntoTheUnshardedResult) {
  ServerProcess server;
  const TriangleMesh mesh = make_torus(1.0, 0.35, 40, 20);
  const std::string expr = "x*x - y + 0.4*z";
  const std::vector<double> isos = {-0.3, 0.2};
  auto stub = server.stub();
  std::vector<IsolineResult> shards;
  for (auto [b, e] : shard_face_ranges(mesh.num_faces(), 3)) {
    v1::JobHeader h = expression_header(mesh, expr, isos);
    h.mutable_outputs()->set_polylines(false);
    h.mutable_outputs()->set_pieces(true);
    h.set_face_begin(b);
    h.set_face_end(e);
    JobReply r = run_job(*stub, job_messages(h, &mesh));
    ASSERT_TRUE(r.status.ok()) << r.status.error_message();
    EXPECT_TRUE(r.polylines.empty());
    IsolineResult s;
    s.isovalues = isos;
    s.stats.faces = mesh.num_faces();
    s.stats.vertices = mesh.num_vertices();
    for (const v1::PieceChunk& c : r.pieces) {
      for (const v1::CrossingMessage& m : c.crossings()) {
        s.crossings.push_back({{m.x(), m.y(), m.z()}, m.edge(), m.vertex(), m.t()});
        s.crossing_iso.push_back(m.iso());
      }
      for (const v1::PieceMessage& m : c.pieces()) {
        CurvePiece p;
        p.face = m.face();
        p.iso = m.iso();
        p.begin = m.begin();
        p.end = m.end();
        p.edge = m.edge();
        for (int i = 0; i + 2 < m.interior_size(); i += 3)
          p.interior.push_back({m.interior(i), m.interior(i + 1), m.interior(i + 2)});
        s.pieces.push_back(std::move(p));
      }
    }
    shards.push_back(std::move(s));
  }
  auto field = make_expression_field(expr);
  IsolineResult whole = extract_isolines(mesh, *field, isos);
  IsolineResult merged = merge_isoline_shards(std::move(shards));
  expect_same_polylines(merged.polylines, whole.polylines);
}

// ---- The mesh cache ------------------------------------------------------------------

grpc::Status upload(v1::Isoslice::Stub& stub, const TriangleMesh& mesh, v1::UploadReply& reply,
                    const std::string& name = "uploaded") {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 60s);
  auto writer = stub.UploadMesh(&ctx, &reply);
  v1::UploadInput in;
  *in.mutable_header()->mutable_mesh() = wire::mesh_info(mesh);
  in.mutable_header()->set_name(name);
  writer->Write(in);
  wire::for_each_mesh_chunk(mesh, [&](v1::MeshChunk&& c) {
    v1::UploadInput m;
    *m.mutable_mesh() = std::move(c);
    writer->Write(m);
  });
  writer->WritesDone();
  return writer->Finish();
}

TEST(server, UploadedMeshIsReusedById) {
  ServerProcess server;
  auto stub = server.stub();
  const TriangleMesh mesh = make_torus(1.0, 0.3, 36, 18);
  v1::UploadReply reply;
  ASSERT_TRUE(upload(*stub, mesh, reply).ok());
  EXPECT_EQ(reply.mesh_id(), wire::mesh_content_hash(mesh));
  EXPECT_EQ(reply.bytes(), wire::mesh_bytes(mesh));
  EXPECT_FALSE(reply.already_cached());
  v1::UploadReply again;
  ASSERT_TRUE(upload(*stub, mesh, again).ok());
  EXPECT_EQ(again.mesh_id(), reply.mesh_id());
  EXPECT_TRUE(again.already_cached());
  EXPECT_EQ(server.metric("isoslice_mesh_cache_entries"), 1);
  EXPECT_EQ(server.metric("isoslice_mesh_cache_bytes"), static_cast<double>(wire::mesh_bytes(mesh)));

  const std::string expr = "x - 0.3*y + z*z";
  const std::vector<double> isos = {0.0, 0.4};
  v1::JobHeader streamed = expression_header(mesh, expr, isos);
  JobReply a = run_job(*stub, job_messages(streamed, &mesh));
  v1::JobHeader by_id = expression_header(mesh, expr, isos);
  by_id.clear_mesh();
  by_id.set_mesh_id(reply.mesh_id());
  JobReply b = run_job(*stub, job_messages(by_id, nullptr));
  ASSERT_TRUE(a.status.ok() && b.status.ok()) << b.status.error_message();
  ASSERT_FALSE(a.polylines.empty());
  expect_same_polylines(b.polylines, a.polylines);
  EXPECT_EQ(b.accepted_msg.mesh_id(), reply.mesh_id());

  // Normalizing a cached mesh works on a copy: the cached one stays as sent.
  by_id.set_normalize(true);
  JobReply n = run_job(*stub, job_messages(by_id, nullptr));
  ASSERT_TRUE(n.status.ok()) << n.status.error_message();
  TriangleMesh normalized = mesh;
  normalize_to_unit_cube(normalized);
  auto field = make_expression_field(expr);
  expect_same_polylines(n.polylines, extract_isolines(normalized, *field, isos).polylines);
  by_id.set_normalize(false);
  JobReply b2 = run_job(*stub, job_messages(by_id, nullptr));
  expect_same_polylines(b2.polylines, a.polylines);
}

TEST(server, MeshCacheEvictsLeastRecentlyUsed) {
  const TriangleMesh m1 = make_icosphere(2), m2 = make_icosphere(2, 2.0), m3 = make_icosphere(2, 3.0);
  const size_t bytes = wire::mesh_bytes(m1);
  ServerProcess server({"--mesh_cache_bytes=" + std::to_string(2 * bytes + bytes / 2)});
  auto stub = server.stub();
  v1::UploadReply r1, r2, r3, again;
  ASSERT_TRUE(upload(*stub, m1, r1).ok());
  ASSERT_TRUE(upload(*stub, m2, r2).ok());
  ASSERT_TRUE(upload(*stub, m1, again).ok());  // m1 used last: m2 goes first
  ASSERT_TRUE(upload(*stub, m3, r3).ok());
  EXPECT_EQ(server.metric("isoslice_mesh_cache_entries"), 2);
  auto job = [&](const std::string& id) {
    v1::JobHeader h = expression_header(m1, "z", {0.5});
    h.clear_mesh();
    h.set_mesh_id(id);
    return run_job(*stub, job_messages(h, nullptr)).status;
  };
  EXPECT_TRUE(job(r1.mesh_id()).ok());
  EXPECT_TRUE(job(r3.mesh_id()).ok());
  grpc::Status evicted = job(r2.mesh_id());
  EXPECT_EQ(evicted.error_code(), grpc::StatusCode::NOT_FOUND) << evicted.error_message();
  // A mesh larger than the whole cache is refused with the flag's name.
  v1::UploadReply big;
  grpc::Status s = upload(*stub, make_icosphere(4), big);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(s.error_message().find("--mesh_cache_bytes"), std::string::npos) << s.error_message();
}

// ---- Bad input ---------------------------------------------------------------------------

struct BadCase {
  std::string name;
  std::vector<v1::JobInput> messages;
  grpc::StatusCode code;
  std::string message_part;
};

std::vector<BadCase> bad_cases() {
  const TriangleMesh mesh = make_icosphere(1);  // 80 faces, 42 vertices
  const v1::JobHeader good = expression_header(mesh, "z", {0.1});
  auto good_msgs = [&] { return job_messages(good, &mesh); };
  std::vector<BadCase> cases;
  auto add = [&](std::string name, std::vector<v1::JobInput> msgs, std::string part,
                 grpc::StatusCode code = grpc::StatusCode::INVALID_ARGUMENT) {
    cases.push_back({std::move(name), std::move(msgs), code, std::move(part)});
  };

  {
    auto m = good_msgs();
    m.erase(m.begin());
    add("mesh chunk first", m, "first message must be the job header");
  }
  {
    auto m = good_msgs();
    m.insert(m.begin() + 1, m[0]);
    add("header twice", m, "second job header");
  }
  add("no messages", {}, "without a job header");
  {
    v1::JobInput empty;
    add("empty message", {empty}, "empty JobInput");
  }
  {
    v1::JobHeader h = good;
    h.mutable_field()->mutable_expression()->set_expression("sin(x");
    add("malformed expression", job_messages(h, &mesh), "field: ");
    h.mutable_field()->mutable_expression()->set_expression("tours");
    add("misspelt built-in", job_messages(h, &mesh), "'tours' is not a built-in function");
    h.mutable_field()->mutable_expression()->set_expression("");
    add("empty expression", job_messages(h, &mesh), "empty expression");
    h.mutable_field()->mutable_expression()->set_expression(std::string(70000, 'x'));
    add("huge expression", job_messages(h, &mesh), "at most 65536");
  }
  {
    TriangleMesh bad = mesh;
    bad.triangles[3 * 7 + 1] = 99;
    add("index out of range", job_messages(good, &bad), "face 7 references vertex 99 of 42");
  }
  {
    TriangleMesh bad = mesh;
    bad.positions[3 * 5 + 2] = NAN;
    add("NaN position", job_messages(good, &bad), "of vertex 5 is not finite");
  }
  {
    auto m = good_msgs();
    m.pop_back();  // the indices
    add("mesh incomplete", m, "incomplete");
  }
  {
    // Finite but huge coordinates would overflow CGAL's predicates (whose
    // exact fallback aborts on infinity): refused up front.
    TriangleMesh bad = mesh;
    bad.positions[3 * 21 + 1] = 8.9884656743115795e+307;
    add("huge coordinate", job_messages(good, &bad), "POSITIONS of point 21 is 8.98847e+307");
    FieldSpec spec;
    spec.kind = FieldSpec::Kind::point_cloud_distance;
    spec.points = std::vector<Vec3>{{0, 0, 0}, {1, 2e31, 0}};
    v1::JobHeader h = good;
    *h.mutable_field() = wire::field_description(spec);
    add("huge point", job_messages(h, &mesh, &spec), "POINTS of point 1 is 2e+31");
  }
  {
    auto m = good_msgs();
    m[1].mutable_mesh()->set_offset(3);
    add("chunk out of order", m, "expected offset 0");
  }
  {
    auto m = good_msgs();
    std::swap(m[1], m[2]);
    add("indices before positions", m, "expected POSITIONS");
  }
  {
    v1::JobHeader h = good;
    h.clear_isovalues();
    add("no isovalues", job_messages(h, &mesh), "no isovalues");
    h.add_isovalues(0.1);
    h.add_isovalues(NAN);
    add("NaN isovalue", job_messages(h, &mesh), "isovalue 1 is not finite");
  }
  {
    v1::JobHeader h = good;
    h.clear_field();
    add("field without kind", job_messages(h, &mesh), "no kind");
  }
  {
    v1::JobHeader h = good;
    h.clear_mesh();
    add("neither mesh nor mesh_id", job_messages(h, nullptr), "give mesh_id");
  }
  {
    v1::JobHeader h = good;
    h.clear_mesh();
    h.set_mesh_id(std::string(64, 'a'));
    add("unknown mesh id", job_messages(h, nullptr), "is not in this server's mesh cache",
        grpc::StatusCode::NOT_FOUND);
  }
  {
    v1::JobHeader h = good;
    h.mutable_options()->set_method(static_cast<v1::Method>(7));
    add("unknown method", job_messages(h, &mesh), "options.method");
    h = good;
    h.mutable_options()->set_samples(-1);
    add("negative samples", job_messages(h, &mesh), "options.samples is -1");
    h = good;
    h.mutable_options()->set_tolerance(-1);
    add("negative tolerance", job_messages(h, &mesh), "tolerance");
  }
  {
    FieldSpec spec;
    spec.kind = FieldSpec::Kind::vertex_values;
    spec.path = "values";
    spec.vertex_values = std::vector<double>(mesh.num_vertices(), 0.5);
    v1::JobHeader h = good;
    *h.mutable_field() = wire::field_description(spec);
    auto m = job_messages(h, &mesh, &spec);
    // Data before the mesh is complete.
    auto early = m;
    std::swap(early[2], early[3]);
    add("data before mesh", early, "before the mesh is complete");
    // A wrong count: 10 values short, the stream ends.
    auto short_data = m;
    short_data.back().mutable_data()->mutable_values()->Truncate(mesh.num_vertices() - 10);
    add("too few values", short_data, "VERTEX_VALUES: 32 of 42");
    auto too_many = m;
    too_many.back().mutable_data()->add_values(1.0);
    add("too many values", too_many, "overrun");
    auto nan_data = m;
    nan_data.back().mutable_data()->set_values(3, NAN);
    add("NaN value", nan_data, "VERTEX_VALUES value 3 is not finite");
    auto wrong_array = m;
    wrong_array.back().mutable_data()->set_array(v1::DataChunk::GRID_VALUES);
    add("wrong data array", wrong_array, "takes no GRID_VALUES");
  }
  {
    v1::JobHeader h = good;
    auto* g = h.mutable_field()->mutable_geodesic();
    g->add_source_vertices(99999);
    add("geodesic source out of range", job_messages(h, &mesh), "99999");
  }
  {
    v1::JobHeader h = good;
    auto* g = h.mutable_field()->mutable_grid();
    g->set_nx(2);
    g->set_ny(2);
    g->set_nz(2);
    g->set_spacing_x(1);
    g->set_spacing_y(1);
    g->set_spacing_z(1);
    h.set_normalize(true);
    add("normalize with a grid", job_messages(h, &mesh), "normalize moves the mesh");
  }
  {
    v1::JobHeader h = good;
    h.set_face_begin(50);
    h.set_face_end(10);
    add("bad face range", job_messages(h, &mesh), "face range");
  }
  {
    v1::JobHeader h = good;
    h.mutable_outputs()->set_picture(true);
    h.mutable_outputs()->mutable_picture_options()->set_width(20000);
    add("picture too wide", job_messages(h, &mesh), "at most 16384");
  }
  return cases;
}

TEST(server, BadInputGetsItsCodeAndTheServerKeepsServing) {
  ServerProcess server;
  auto stub = server.stub();
  for (const BadCase& c : bad_cases()) {
    JobReply r = run_job(*stub, c.messages, 60s);
    EXPECT_EQ(r.status.error_code(), c.code) << c.name << ": " << r.status.error_message();
    EXPECT_NE(r.status.error_message().find(c.message_part), std::string::npos)
        << c.name << ": '" << r.status.error_message() << "' should say '" << c.message_part << "'";
    EXPECT_FALSE(r.has_summary) << c.name;
  }
  // Still serving, and nothing held.
  const TriangleMesh mesh = make_icosphere(2);
  JobReply ok = run_job(*stub, job_messages(expression_header(mesh, "z", {0.3}), &mesh));
  EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
  EXPECT_FALSE(ok.polylines.empty());
  EXPECT_TRUE(server.wait_metric("isoslice_inflight_jobs", 0, 30s));
  EXPECT_TRUE(server.wait_metric("isoslice_inflight_bytes", 0, 30s));
  EXPECT_GE(server.metric("isoslice_jobs_total{code=\"INVALID_ARGUMENT\"}"), 20);
}

// Valid job streams with random damage (bytes of a message flipped,
// messages dropped, repeated or swapped), fixed seed: every call must end
// with a status that blames the input (never INTERNAL or a crash), and the
// server must still serve a good job afterwards.
TEST(server, RandomlyDamagedStreamsNeverCrashTheServer) {
  ServerProcess server({"--max_samples=40", "--max_isovalues=16", "--max_picture_pixels=40000",
                        "--max_inflight_bytes=20000000", "--max_faces=100000", "--max_vertices=100000"});
  auto stub = server.stub();
  const TriangleMesh mesh = make_icosphere(1);
  std::vector<std::vector<v1::JobInput>> seeds;
  seeds.push_back(job_messages(expression_header(mesh, "sin(3*x) + y*z", {-0.2, 0.3}), &mesh));
  {
    FieldSpec spec;
    spec.kind = FieldSpec::Kind::vertex_values;
    spec.vertex_values = std::vector<double>(mesh.num_vertices());
    for (size_t v = 0; v < mesh.num_vertices(); ++v) (*spec.vertex_values)[v] = mesh.vertex(v).x;
    v1::JobHeader h = expression_header(mesh, "", {0.1});
    *h.mutable_field() = wire::field_description(spec);
    h.mutable_outputs()->set_cut(true);
    seeds.push_back(job_messages(h, &mesh, &spec));
  }
  {
    v1::JobHeader h = expression_header(mesh, "", {0.4});
    h.mutable_field()->mutable_geodesic()->add_source_vertices(3);
    h.mutable_outputs()->set_picture(true);
    h.mutable_outputs()->mutable_picture_options()->set_width(64);
    h.mutable_outputs()->mutable_picture_options()->set_height(48);
    seeds.push_back(job_messages(h, &mesh));
  }
  // ISOSLICE_STREAM_ROUNDS / ISOSLICE_STREAM_SEED run longer searches by hand.
  const char* rounds_env = std::getenv("ISOSLICE_STREAM_ROUNDS");
  const char* seed_env = std::getenv("ISOSLICE_STREAM_SEED");
  const int rounds = rounds_env ? std::atoi(rounds_env) : 240;
  for (int kind = 0; kind < 3; ++kind) {
    FieldSpec spec;
    if (kind == 0) {
      spec.kind = FieldSpec::Kind::mesh_distance;
      spec.reference_mesh = make_torus(0.6, 0.2, 8, 6);
    } else if (kind == 1) {
      spec.kind = FieldSpec::Kind::point_cloud_distance;
      spec.points = std::vector<Vec3>{{0, 0, 1}, {0.5, 0.2, 0}, {-0.3, -0.8, 0.1}};
    } else {
      spec.kind = FieldSpec::Kind::grid;
      Grid3 g;
      g.origin = {-1, -1, -1};
      g.dims = {3, 3, 3};
      for (int i = 0; i < 27; ++i) g.values.push_back(static_cast<float>(i % 5) - 2.0f);
      spec.grid = g;
    }
    v1::JobHeader h = expression_header(mesh, "", {0.3});
    *h.mutable_field() = wire::field_description(spec);
    seeds.push_back(job_messages(h, &mesh, &spec));
  }
  std::mt19937 rng(seed_env ? std::atoi(seed_env) : 12345);
  std::map<grpc::StatusCode, int> codes;
  for (int round = 0; round < rounds; ++round) {
    std::vector<v1::JobInput> msgs = seeds[round % seeds.size()];
    const int damage = 1 + static_cast<int>(rng() % 3);
    for (int d = 0; d < damage && !msgs.empty(); ++d) {
      const size_t i = rng() % msgs.size();
      switch (rng() % 4) {
        case 0:
        case 1: {  // flip a few bytes of one message; keep it if it still parses
          std::string bytes = msgs[i].SerializeAsString();
          if (bytes.empty()) break;
          for (int k = 0; k < 1 + static_cast<int>(rng() % 4); ++k)
            bytes[rng() % bytes.size()] ^= static_cast<char>(1 + rng() % 255);
          v1::JobInput m;
          if (m.ParseFromString(bytes)) msgs[i] = m;
          break;
        }
        case 2: msgs.erase(msgs.begin() + i); break;
        default: msgs.insert(msgs.begin() + rng() % (msgs.size() + 1), msgs[i]); break;
      }
    }
    JobReply r = run_job(*stub, msgs, 60s);
    ++codes[r.status.error_code()];
    EXPECT_TRUE(r.status.ok() || r.status.error_code() == grpc::StatusCode::INVALID_ARGUMENT ||
                r.status.error_code() == grpc::StatusCode::NOT_FOUND ||
                r.status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED)
        << "round " << round << ": " << r.status.error_code() << " " << r.status.error_message() << "\n"
        << server.log().substr(server.log().size() > 3000 ? server.log().size() - 3000 : 0);
    if (r.status.error_code() == grpc::StatusCode::UNAVAILABLE) {
      // The first request of this round the server did not answer:
      std::string dump;
      for (const v1::JobInput& m : msgs) dump += m.ShortDebugString().substr(0, 600) + "\n";
      // The stream, for replaying: each message as a 4-byte length and its bytes.
      const std::string path = ::testing::TempDir() + "isoslice-stream-" + std::to_string(round) + ".bin";
      std::ofstream out(path, std::ios::binary);
      for (const v1::JobInput& m : msgs) {
        const std::string bytes = m.SerializeAsString();
        const uint32_t n = static_cast<uint32_t>(bytes.size());
        out.write(reinterpret_cast<const char*>(&n), 4);
        out << bytes;
      }
      ADD_FAILURE() << "the server went away on round " << round << " (stream in " << path << ") with:\n" << dump;
      break;
    }
    EXPECT_EQ(r.status.ok(), r.has_summary) << "round " << round;
  }
  EXPECT_GT(codes[grpc::StatusCode::OK], 0);
  EXPECT_GT(codes[grpc::StatusCode::INVALID_ARGUMENT], 0);
  JobReply ok = run_job(*stub, seeds[0]);
  EXPECT_TRUE(ok.status.ok()) << ok.status.error_message() << "\n" << server.log();
  EXPECT_TRUE(server.wait_metric("isoslice_inflight_jobs", 0, 30s));
  EXPECT_TRUE(server.wait_metric("isoslice_inflight_bytes", 0, 30s));
}

TEST(server, BadUploadsAreRefused) {
  ServerProcess server;
  auto stub = server.stub();
  {
    v1::UploadReply reply;
    grpc::ClientContext ctx;
    auto w = stub->UploadMesh(&ctx, &reply);
    v1::UploadInput in;
    *in.mutable_mesh() = v1::MeshChunk();
    w->Write(in);
    w->WritesDone();
    grpc::Status s = w->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("upload header"), std::string::npos) << s.error_message();
  }
  {
    TriangleMesh bad = make_icosphere(1);
    bad.triangles[0] = 1000;
    v1::UploadReply reply;
    grpc::Status s = upload(*stub, bad, reply);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("face 0 references vertex 1000"), std::string::npos) << s.error_message();
  }
  EXPECT_EQ(server.metric("isoslice_mesh_cache_entries"), 0);
}

// ---- Caps and admission --------------------------------------------------------------------

TEST(server, RequestsOverTheCapsAreRefused) {
  ServerProcess server({"--max_faces=1000", "--max_vertices=600", "--max_isovalues=3", "--max_samples=20",
                        "--max_inflight_bytes=300000", "--max_picture_pixels=10000"});
  auto stub = server.stub();
  const TriangleMesh small = make_icosphere(2);   // 320 faces, 162 vertices
  const TriangleMesh large = make_icosphere(3);   // 1280 faces, 642 vertices
  auto expect_exhausted = [&](const std::vector<v1::JobInput>& msgs, const std::string& flag) {
    JobReply r = run_job(*stub, msgs, 60s);
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << flag << ": " << r.status.error_message();
    EXPECT_NE(r.status.error_message().find("--" + flag), std::string::npos) << r.status.error_message();
  };
  expect_exhausted(job_messages(expression_header(large, "z", {0.1}), &large), "max_faces");
  v1::JobHeader h = expression_header(small, "z", {0.1});
  h.mutable_mesh()->set_num_vertices(700);
  expect_exhausted(job_messages(h, nullptr), "max_vertices");
  expect_exhausted(job_messages(expression_header(small, "z", {0.1, 0.2, 0.3, 0.4}), &small), "max_isovalues");
  h = expression_header(small, "z", {0.1});
  h.mutable_options()->set_samples(21);
  expect_exhausted(job_messages(h, &small), "max_samples");
  // plm_subdivisions has one cap, the core's, whatever --max_samples says:
  // 257 is INVALID_ARGUMENT from the header check, not from the core later.
  h = expression_header(small, "z", {0.1});
  h.mutable_options()->set_method(v1::PLM);
  h.mutable_options()->set_plm_subdivisions(kMaxPlmSubdivisions + 1);
  JobReply over_plm = run_job(*stub, job_messages(h, &small), 60s);
  EXPECT_EQ(over_plm.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << over_plm.status.error_message();
  EXPECT_NE(over_plm.status.error_message().find("header: options.plm_subdivisions is 257"), std::string::npos)
      << over_plm.status.error_message();
  h.mutable_options()->set_plm_subdivisions(kMaxPlmSubdivisions);  // over --max_samples=20, still admitted
  JobReply max_plm = run_job(*stub, job_messages(h, &small), 60s);
  EXPECT_TRUE(max_plm.status.ok()) << max_plm.status.error_message();
  h = expression_header(small, "z", {0.1});
  h.mutable_outputs()->set_picture(true);
  expect_exhausted(job_messages(h, &small), "max_picture_pixels");
  // Input bytes are judged from the header, before any data arrives: a grid
  // of 40^3 doubles is 512000 bytes.
  h = expression_header(small, "z", {0.1});
  auto* g = h.mutable_field()->mutable_grid();
  g->set_nx(40);
  g->set_ny(40);
  g->set_nz(40);
  expect_exhausted(job_messages(h, nullptr), "max_inflight_bytes");
  // Within the caps it works.
  JobReply ok = run_job(*stub, job_messages(expression_header(small, "z", {0.1, 0.2}), &small));
  EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
}

TEST(server, MessagesOverTheReceiveLimitAreRefused) {
  ServerProcess server({"--max_message_bytes=4194304"});
  // One chunk of 5 MB: over the limit, refused by gRPC before it is parsed.
  v1::JobHeader h;
  h.mutable_mesh()->set_num_vertices(250'000);
  h.mutable_field()->mutable_expression()->set_expression("z");
  h.add_isovalues(0.1);
  std::vector<v1::JobInput> msgs(2);
  *msgs[0].mutable_header() = h;
  v1::MeshChunk* c = msgs[1].mutable_mesh();
  c->set_array(v1::MeshChunk::POSITIONS);
  c->mutable_values_f64()->Resize(625'000, 0.5);
  JobReply r = run_job(*server.stub(), msgs, 60s);
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << r.status.error_message();
  // Chunked as the wire helpers do, a mesh of that size passes.
  const TriangleMesh mesh = make_icosphere(7);  // 163842 vertices
  JobReply ok = run_job(*server.stub(), job_messages(expression_header(mesh, "z", {0.1}), &mesh), 120s);
  EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
  EXPECT_TRUE(server.wait_metric("isoslice_inflight_jobs", 0, 30s));
}

TEST(server, AnyReceiveWindowGivesTheSameResult) {
  // A window far below one chunk (many flow-control updates per message) and
  // gRPC's own bandwidth-delay window: the upload completes either way.
  ServerProcess narrow({"--receive_window_bytes=65536"});
  ServerProcess bdp({"--receive_window_bytes=0"});
  const TriangleMesh mesh = make_icosphere(6);  // 81920 faces, about 2 MB on the wire
  const auto msgs = job_messages(expression_header(mesh, "x + 0.3*y*z", {0.0, 0.25}), &mesh);
  JobReply a = run_job(*narrow.stub(), msgs, 120s);
  JobReply b = run_job(*bdp.stub(), msgs, 120s);
  ASSERT_TRUE(a.status.ok()) << a.status.error_message();
  ASSERT_TRUE(b.status.ok()) << b.status.error_message();
  ASSERT_FALSE(a.polylines.empty());
  ASSERT_EQ(a.polylines.size(), b.polylines.size());
  for (size_t i = 0; i < a.polylines.size(); ++i)
    EXPECT_TRUE(a.polylines[i].points == b.polylines[i].points) << "polyline " << i;
}

/// A Run call whose header (and optionally mesh) is sent but the stream is
/// left open: admitted, holding its share, until finish().
class OpenJob {
 public:
  OpenJob(v1::Isoslice::Stub& stub, const std::vector<v1::JobInput>& msgs, size_t send = SIZE_MAX) : msgs_(msgs) {
    ctx_.set_deadline(std::chrono::system_clock::now() + 300s);
    stream_ = stub.Run(&ctx_);
    for (size_t i = 0; i < msgs_.size() && i < send; ++i) {
      stream_->Write(msgs_[i]);
      sent_ = i + 1;
    }
  }
  /// Sends the rest of the input and half-closes.
  void writes_done() {
    if (done_) return;
    for (size_t i = sent_; i < msgs_.size(); ++i) stream_->Write(msgs_[i]);
    stream_->WritesDone();
    done_ = true;
  }
  JobReply finish() {
    writes_done();
    JobReply r;
    v1::JobOutput out;
    while (stream_->Read(&out)) collect(out, msgs_[0].header().isovalues_size(), r);
    r.status = stream_->Finish();
    return r;
  }
  grpc::ClientContext& context() { return ctx_; }
  grpc::ClientReaderWriter<v1::JobInput, v1::JobOutput>& stream() { return *stream_; }

 private:
  std::vector<v1::JobInput> msgs_;
  grpc::ClientContext ctx_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::JobInput, v1::JobOutput>> stream_;
  size_t sent_ = 0;
  bool done_ = false;
};

// Polls until `metric` is above `value`.
bool wait_metric_above(const ServerProcess& server, const std::string& metric, double value,
                       std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (server.metric(metric) > value) return true;
    std::this_thread::sleep_for(20ms);
  }
  return false;
}

TEST(server, StalledInputHoldsNoJobSlotAndOnlyWhatItReceived) {
  const TriangleMesh mesh = make_icosphere(2);  // 162 * 24 + 320 * 12 = 7728 bytes
  ServerProcess server({"--max_concurrent_jobs=1", "--max_inflight_bytes=12000"});
  auto stub = server.stub();
  const auto msgs = job_messages(expression_header(mesh, "z", {0.2}), &mesh);
  ASSERT_GE(msgs.size(), 3u);  // header, positions, indices
  {
    // Header and positions, no half-close: the call holds the positions'
    // bytes, and no compute slot, so another job runs meanwhile.
    OpenJob stalled(*stub, msgs, 2);
    ASSERT_TRUE(wait_metric_above(server, "isoslice_inflight_bytes", 0, 30s)) << server.metrics();
    EXPECT_LT(server.metric("isoslice_inflight_bytes"), 7728);
    EXPECT_EQ(server.metric("isoslice_inflight_jobs"), 0);
    JobReply second = run_job(*stub, msgs, 60s);
    EXPECT_TRUE(second.status.ok()) << second.status.error_message();
    JobReply r = stalled.finish();
    EXPECT_TRUE(r.status.ok()) << r.status.error_message();
  }
  ASSERT_TRUE(server.wait_metric("isoslice_inflight_bytes", 0, 30s));
  // Stalled upload headers that together announce far more than the budget
  // hold nothing: a streamed job is still admitted.
  {
    std::vector<std::unique_ptr<grpc::ClientContext>> ctxs;
    std::vector<v1::UploadReply> replies(8);
    std::vector<std::unique_ptr<grpc::ClientWriter<v1::UploadInput>>> writers;
    for (int k = 0; k < 8; ++k) {
      ctxs.push_back(std::make_unique<grpc::ClientContext>());
      writers.push_back(stub->UploadMesh(ctxs.back().get(), &replies[k]));
      v1::UploadInput in;
      *in.mutable_header()->mutable_mesh() = wire::mesh_info(mesh);
      writers.back()->Write(in);
    }
    ASSERT_TRUE(server.wait_metric("isoslice_inflight_uploads", 8, 30s)) << server.metrics();
    EXPECT_EQ(server.metric("isoslice_inflight_bytes"), 0);
    JobReply job = run_job(*stub, msgs, 60s);
    EXPECT_TRUE(job.status.ok()) << job.status.error_message();
    // An upload that sent its whole mesh (not yet half-closed) does hold it:
    // then the job's input no longer fits.
    for (const v1::JobInput& m : msgs)
      if (m.has_mesh()) {
        v1::UploadInput in;
        *in.mutable_mesh() = m.mesh();
        writers[0]->Write(in);
      }
    ASSERT_TRUE(wait_metric_above(server, "isoslice_inflight_bytes", 7000, 30s)) << server.metrics();
    job = run_job(*stub, msgs, 60s);
    EXPECT_EQ(job.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << job.status.error_message();
    EXPECT_NE(job.status.error_message().find("--max_inflight_bytes"), std::string::npos) << job.status.error_message();
    for (auto& c : ctxs) c->TryCancel();
    for (auto& w : writers) w->Finish();
  }
  ASSERT_TRUE(server.wait_metric("isoslice_inflight_bytes", 0, 30s));
  EXPECT_TRUE(run_job(*stub, msgs).status.ok());
}

TEST(server, ComputingJobsTakeTheSlots) {
  ServerProcess server({"--max_concurrent_jobs=1"});
  auto stub = server.stub();
  const TriangleMesh small = make_icosphere(2);
  LongJob big;
  OpenJob running(*stub, big.messages());
  running.writes_done();
  ASSERT_TRUE(server.wait_metric("isoslice_inflight_jobs", 1, 60s)) << server.metrics();
  JobReply second = run_job(*stub, job_messages(expression_header(small, "z", {0.2}), &small), 60s);
  EXPECT_EQ(second.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << second.status.error_message();
  EXPECT_NE(second.status.error_message().find("--max_concurrent_jobs"), std::string::npos);
  running.context().TryCancel();
  running.finish();
}

TEST(server, IdleInputIsEndedAfterTheTimeout) {
  ServerProcess server({"--input_idle_timeout_seconds=0.5", "--max_concurrent_jobs=1"});
  auto stub = server.stub();
  const TriangleMesh mesh = make_icosphere(2);
  const auto msgs = job_messages(expression_header(mesh, "z", {0.2}), &mesh);
  OpenJob header_only(*stub, msgs, 1);
  OpenJob half_mesh(*stub, msgs, 2);
  grpc::ClientContext upload_ctx;
  upload_ctx.set_deadline(std::chrono::system_clock::now() + 60s);
  v1::UploadReply reply;
  auto upload = stub->UploadMesh(&upload_ctx, &reply);
  v1::UploadInput in;
  *in.mutable_header()->mutable_mesh() = wire::mesh_info(mesh);
  upload->Write(in);
  for (OpenJob* j : {&header_only, &half_mesh}) {
    // No half-close: the server ends the call by itself.
    v1::JobOutput out;
    while (j->stream().Read(&out)) {
    }
    const grpc::Status s = j->stream().Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << s.error_message();
    EXPECT_NE(s.error_message().find("--input_idle_timeout_seconds"), std::string::npos) << s.error_message();
  }
  const grpc::Status us = upload->Finish();
  EXPECT_EQ(us.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << us.error_message();
  EXPECT_NE(us.error_message().find("--input_idle_timeout_seconds"), std::string::npos) << us.error_message();
  // A well-formed job is unaffected, and the timeout does not apply once
  // the input is complete (the job may compute for longer).
  JobReply ok = run_job(*stub, msgs, 60s);
  EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
  EXPECT_TRUE(server.wait_metric("isoslice_inflight_bytes", 0, 30s));
}

TEST(server, OnePeerCannotOpenMoreThanItsShareOfCalls) {
  // The stub's calls all come from 127.0.0.1, one peer host. The idle
  // timeout is far off: a and b stay open however slow the machine.
  ServerProcess server({"--max_calls_per_peer=2", "--input_idle_timeout_seconds=600"});
  auto stub = server.stub();
  const TriangleMesh mesh = make_icosphere(2);
  const auto msgs = job_messages(expression_header(mesh, "z", {0.2}), &mesh);
  {
    // Each open call (a header, then nothing) is counted before the next
    // starts: gRPC may hand the server a call after one the client started
    // later (under TSan the third was then admitted and b refused).
    OpenJob a(*stub, msgs, 1);
    ASSERT_TRUE(server.wait_metric("isoslice_open_calls", 1, 60s)) << server.metrics();
    OpenJob b(*stub, msgs, 1);
    ASSERT_TRUE(server.wait_metric("isoslice_open_calls", 2, 60s)) << server.metrics();
    JobReply third = run_job(*stub, msgs, 60s);
    EXPECT_EQ(third.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << third.status.error_message();
    EXPECT_NE(third.status.error_message().find("--max_calls_per_peer"), std::string::npos)
        << third.status.error_message();
    // Another peer host is served meanwhile.
    auto other_channel = server.channel_from("127.0.0.2");
    ASSERT_TRUE(other_channel);
    auto other = v1::Isoslice::NewStub(other_channel);
    JobReply elsewhere = run_job(*other, msgs, 60s);
    EXPECT_TRUE(elsewhere.status.ok()) << elsewhere.status.error_message();
    EXPECT_EQ(server.metric("isoslice_open_calls"), 2) << server.metrics();  // a and b
    JobReply ra = a.finish(), rb = b.finish();
    EXPECT_TRUE(ra.status.ok()) << ra.status.error_message();
    EXPECT_TRUE(rb.status.ok()) << rb.status.error_message();
  }
  // A call stops counting before its status goes out.
  EXPECT_EQ(server.metric("isoslice_open_calls"), 0) << server.metrics();
  JobReply again = run_job(*stub, msgs, 60s);
  EXPECT_TRUE(again.status.ok()) << again.status.error_message();
}

TEST(server, CallsOneAfterAnotherStayWithinTheirPeersShare) {
  // A client that waits for each status before its next call has one call
  // open at a time, so --max_calls_per_peer=1 never refuses it. (The count
  // used to drop only once the server had cleaned the call up after its
  // status: a quarter of these calls were refused.)
  ServerProcess server({"--max_calls_per_peer=1"});
  auto stub = server.stub();
  const TriangleMesh mesh = make_icosphere(1);
  const auto msgs = job_messages(expression_header(mesh, "z", {0.2}), &mesh);
  std::vector<std::string> failed;
  for (int i = 0; i < 50; ++i) {
    JobReply r = run_job(*stub, msgs, 60s);
    if (!r.status.ok()) failed.push_back("job " + std::to_string(i) + ": " + r.status.error_message());
    v1::UploadReply reply;
    const grpc::Status u = upload(*stub, mesh, reply);
    if (!u.ok()) failed.push_back("upload " + std::to_string(i) + ": " + u.error_message());
  }
  EXPECT_TRUE(failed.empty()) << failed.size() << " of 100 calls failed, the first: " << failed.front();
  EXPECT_EQ(server.metric("isoslice_open_calls"), 0) << server.metrics();
}

TEST(server, OutputPointCapIsEnforcedWhileTheJobRuns) {
  ServerProcess server({"--max_output_points=2000"});
  auto stub = server.stub();
  TriangleMesh tri;
  tri.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  tri.triangles = {0, 1, 2};
  v1::JobHeader h = expression_header(tri, "x^2+y", {0.3});
  h.mutable_options()->set_tolerance(1e-10);  // about 33000 points in one face
  JobReply r = run_job(*stub, job_messages(h, &tri), 60s);
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << r.status.error_message();
  EXPECT_NE(r.status.error_message().find("--max_output_points"), std::string::npos) << r.status.error_message();
  h.mutable_options()->set_tolerance(1e-6);
  JobReply ok = run_job(*stub, job_messages(h, &tri), 60s);
  EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
}

TEST(server, FineToleranceSliceOfOneTriangleFinishes) {
  // Thousands of curve points in one face: the cut's triangulation was
  // cubic in them (82 s at 1e-8), and a face was one uncancellable batch.
  ServerProcess server;
  auto stub = server.stub();
  TriangleMesh tri;
  tri.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  tri.triangles = {0, 1, 2};
  v1::JobHeader h = expression_header(tri, "x^2+y", {0.3});
  h.mutable_options()->set_tolerance(1e-10);
  h.mutable_outputs()->set_cut(true);
  JobReply r = run_job(*stub, job_messages(h, &tri), 120s);
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
}

// ---- Cancellation -------------------------------------------------------------------------

// Waits for the first Progress of a running job.
bool wait_for_progress(grpc::ClientReaderWriter<v1::JobInput, v1::JobOutput>& stream) {
  v1::JobOutput out;
  while (stream.Read(&out))
    if (out.has_progress()) return true;
  return false;
}

TEST(server, CancelStopsTheWorkPromptly) {
  ServerProcess server;
  LongJob job;
  OpenJob run(*server.stub(), job.messages());
  run.writes_done();
  ASSERT_TRUE(wait_for_progress(run.stream())) << server.log();
  EXPECT_GT(server.metric("isoslice_busy_workers"), 0);
  run.context().TryCancel();
  // Every worker drops back to 0 within seconds, long before the job could
  // have finished, and the extraction never completed.
  EXPECT_TRUE(server.wait_metric("isoslice_busy_workers", 0, 10s)) << server.metrics();
  EXPECT_TRUE(server.wait_metric("isoslice_inflight_jobs", 0, 10s)) << server.metrics();
  EXPECT_EQ(server.metric("isoslice_faces_processed_total"), 0);
  EXPECT_TRUE(server.wait_metric("isoslice_jobs_total{code=\"CANCELLED\"}", 1, 10s)) << server.metrics();
  // Still serving.
  const TriangleMesh mesh = make_icosphere(2);
  EXPECT_TRUE(run_job(*server.stub(), job_messages(expression_header(mesh, "z", {0.3}), &mesh)).status.ok());
}

TEST(server, ShortDeadlineStopsTheWork) {
  ServerProcess server;
  LongJob job;
  JobReply r = run_job(*server.stub(), job.messages(), 3s);
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << r.status.error_message();
  EXPECT_TRUE(server.wait_metric("isoslice_busy_workers", 0, 10s)) << server.metrics();
  EXPECT_TRUE(server.wait_metric("isoslice_inflight_jobs", 0, 10s)) << server.metrics();
  EXPECT_EQ(server.metric("isoslice_faces_processed_total"), 0);
  // The server's status is DEADLINE_EXCEEDED (or CANCELLED if the client's
  // own deadline reset the stream first).
  const auto deadline = Clock::now() + 10s;
  auto ended = [&] {
    return server.metric("isoslice_jobs_total{code=\"DEADLINE_EXCEEDED\"}") +
           server.metric("isoslice_jobs_total{code=\"CANCELLED\"}");
  };
  while (ended() != 1 && Clock::now() < deadline) std::this_thread::sleep_for(20ms);
  EXPECT_EQ(ended(), 1) << server.metrics();
}

// ---- Shutdown -------------------------------------------------------------------------------

TEST(server, SigtermDrainsInFlightJobsThenExitsZero) {
  ServerProcess server({"--drain_seconds=120"});
  auto stub = server.stub();
  auto channel = server.channel();
  EXPECT_EQ(health_status(channel, ""), 1);
  EXPECT_EQ(health_status(channel, "isoslice.v1.Isoslice"), 1);

  const TriangleMesh mesh = make_icosphere(5);
  std::vector<double> isos;
  for (int i = 0; i < 30; ++i) isos.push_back(-0.9 + 0.06 * i);
  const auto msgs = job_messages(expression_header(mesh, "x*x + y - z", isos), &mesh);
  // One job still sending its input (so the drain cannot end before the
  // checks below), one computing.
  OpenJob sending(*stub, msgs, 2);
  OpenJob computing(*stub, msgs);
  computing.writes_done();
  ASSERT_TRUE(server.wait_metric("isoslice_inflight_jobs", 1, 30s)) << server.metrics();
  // The computing job holds its whole input; the other what it has sent.
  ASSERT_TRUE(wait_metric_above(server, "isoslice_inflight_bytes", double(wire::mesh_bytes(mesh)), 30s))
      << server.metrics();

  server.signal(SIGTERM);
  const auto deadline = Clock::now() + 30s;
  while (health_status(channel, "") != 2 && Clock::now() < deadline) std::this_thread::sleep_for(20ms);
  EXPECT_EQ(health_status(channel, ""), 2);
  EXPECT_EQ(health_status(channel, "isoslice.v1.Isoslice"), 2);
  JobReply refused = run_job(*stub, msgs, 60s);
  EXPECT_EQ(refused.status.error_code(), grpc::StatusCode::UNAVAILABLE) << refused.status.error_message();

  JobReply a = sending.finish();
  JobReply b = computing.finish();
  EXPECT_TRUE(a.status.ok()) << a.status.error_message() << "\n" << server.log();
  EXPECT_TRUE(b.status.ok()) << b.status.error_message() << "\n" << server.log();
  EXPECT_TRUE(a.has_summary && b.has_summary);
  expect_same_polylines(a.polylines, b.polylines);
  EXPECT_EQ(server.wait_exit(60s), 0) << server.log();
}

TEST(server, SigtermCancelsJobsStillRunningAfterTheGracePeriod) {
  ServerProcess server({"--drain_seconds=1"});
  LongJob job;
  OpenJob run(*server.stub(), job.messages());
  run.writes_done();
  ASSERT_TRUE(wait_for_progress(run.stream()));
  server.signal(SIGTERM);
  JobReply r = run.finish();
  EXPECT_FALSE(r.status.ok());
  EXPECT_FALSE(r.has_summary);
  EXPECT_EQ(server.wait_exit(60s), 0) << server.log();
}

// ---- Authentication and TLS ---------------------------------------------------------------

TEST(server, BearerTokenIsRequiredWhenConfigured) {
  char tmpl[] = "/tmp/isoslice-token-XXXXXX";
  const int fd = mkstemp(tmpl);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(write(fd, "s3cret\n", 7), 7);
  close(fd);
  ServerProcess server({std::string("--auth_token_file=") + tmpl});
  std::remove(tmpl);
  auto stub = server.stub();
  const TriangleMesh mesh = make_icosphere(2);
  const auto msgs = job_messages(expression_header(mesh, "z", {0.3}), &mesh);

  JobReply none = run_job(*stub, msgs, 60s);
  EXPECT_EQ(none.status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << none.status.error_message();
  JobReply wrong = run_job(*stub, msgs, 60s, {{"authorization", "Bearer nope"}});
  EXPECT_EQ(wrong.status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  JobReply right = run_job(*stub, msgs, 60s, {{"authorization", "Bearer s3cret"}, {"x-request-id", "req-42"}});
  EXPECT_TRUE(right.status.ok()) << right.status.error_message();
  EXPECT_EQ(right.summary.request_id(), "req-42");
  EXPECT_EQ(right.request_id, "req-42");

  for (bool with_token : {false, true}) {
    grpc::ClientContext ctx;
    if (with_token) ctx.AddMetadata("authorization", "Bearer s3cret");
    v1::ListFunctionsReply reply;
    grpc::Status s = stub->ListFunctions(&ctx, v1::ListFunctionsRequest(), &reply);
    EXPECT_EQ(s.error_code(), with_token ? grpc::StatusCode::OK : grpc::StatusCode::UNAUTHENTICATED);
  }
  v1::UploadReply reply;
  EXPECT_EQ(upload(*stub, mesh, reply).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  // Probes need no token.
  EXPECT_EQ(health_status(server.channel(), ""), 1);
  EXPECT_TRUE(server.wait_log("request_id=\"req-42\"")) << server.log();
}

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(server, MutualTlsAcceptsOnlyClientsWithACertificate) {
  if (std::system("command -v openssl > /dev/null 2>&1") != 0) GTEST_SKIP() << "no openssl command";
  char tmpl[] = "/tmp/isoslice-tls-XXXXXX";
  const std::string d = mkdtemp(tmpl);
  const std::string script =
      "cd " + d +
      " && openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=test-ca -keyout ca.key -out ca.pem"
      " && openssl req -newkey rsa:2048 -nodes -subj /CN=localhost -keyout server.key -out server.csr"
      " && printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\\n' > san.ext"
      " && openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 2 -extfile san.ext"
      " -out server.pem"
      " && openssl req -newkey rsa:2048 -nodes -subj /CN=client -keyout client.key -out client.csr"
      " && openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 2 -out client.pem";
  ASSERT_EQ(std::system(("(" + script + ") > /dev/null 2>&1").c_str()), 0);
  ServerProcess server({"--tls_cert=" + d + "/server.pem", "--tls_key=" + d + "/server.key",
                        "--tls_client_ca=" + d + "/ca.pem"});
  auto list = [&](std::shared_ptr<grpc::ChannelCredentials> creds) {
    auto stub = v1::Isoslice::NewStub(server.channel(creds));
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + 10s);
    v1::ListFunctionsReply reply;
    return stub->ListFunctions(&ctx, v1::ListFunctionsRequest(), &reply);
  };
  grpc::SslCredentialsOptions with_cert;
  with_cert.pem_root_certs = read_text(d + "/ca.pem");
  with_cert.pem_private_key = read_text(d + "/client.key");
  with_cert.pem_cert_chain = read_text(d + "/client.pem");
  grpc::Status ok = list(grpc::SslCredentials(with_cert));
  EXPECT_TRUE(ok.ok()) << ok.error_message() << "\n" << server.log();
  grpc::SslCredentialsOptions no_cert;
  no_cert.pem_root_certs = with_cert.pem_root_certs;
  EXPECT_FALSE(list(grpc::SslCredentials(no_cert)).ok());
  EXPECT_FALSE(list(grpc::InsecureChannelCredentials()).ok());
  std::error_code ec;
  std::filesystem::remove_all(d, ec);
}

// ---- Functions, metrics, logs ----------------------------------------------------------------

TEST(server, ListFunctionsNamesTheBuiltinsAndFieldKinds) {
  ServerProcess server;
  grpc::ClientContext ctx;
  v1::ListFunctionsReply reply;
  ASSERT_TRUE(server.stub()->ListFunctions(&ctx, v1::ListFunctionsRequest(), &reply).ok());
  ASSERT_EQ(static_cast<size_t>(reply.functions_size()), builtin_functions().size());
  for (size_t i = 0; i < builtin_functions().size(); ++i) {
    EXPECT_EQ(reply.functions(i).name(), builtin_functions()[i].name);
    EXPECT_EQ(reply.functions(i).expression(), builtin_functions()[i].expression);
    EXPECT_EQ(reply.functions(i).smooth(), builtin_functions()[i].smooth);
  }
  std::map<std::string, v1::FieldKind> kinds;
  for (const v1::FieldKind& k : reply.field_kinds()) kinds[k.name()] = k;
  ASSERT_EQ(kinds.size(), 6u);
  for (const char* name : {"expression", "vertex-values", "grid", "sdf", "udf", "geodesic"}) {
    ASSERT_TRUE(kinds.count(name)) << name;
    EXPECT_GT(kinds[name].parameters_size(), 0) << name;
  }
  EXPECT_EQ(kinds["sdf"].message(), "mesh_distance");
  EXPECT_EQ(kinds["sdf"].data_arrays_size(), 2);
  EXPECT_EQ(kinds["udf"].data_arrays(0), "POINTS");
  EXPECT_EQ(kinds["expression"].data_arrays_size(), 0);
}

TEST(server, HealthAndReflectionAreOn) {
  ServerProcess server;
  EXPECT_EQ(health_status(server.channel(), ""), 1);
  EXPECT_EQ(health_status(server.channel(), "isoslice.v1.Isoslice"), 1);
  const std::string services = reflection_services(server.channel());
  EXPECT_NE(services.find("isoslice.v1.Isoslice"), std::string::npos) << services;
  EXPECT_NE(services.find("grpc.health.v1.Health"), std::string::npos) << services;
  httplib::Client http("127.0.0.1", std::stoi(server.metrics_port()));
  auto res = http.Get("/healthz");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST(server, MetricsAndLogsDescribeEachJob) {
  ServerProcess server;
  const TriangleMesh mesh = make_icosphere(3);
  JobReply r = run_job(*server.stub(), job_messages(expression_header(mesh, "z", {0.3}), &mesh), 60s,
                       {{"x-request-id", "metrics-test"}});
  ASSERT_TRUE(r.status.ok());
  EXPECT_TRUE(server.wait_metric("isoslice_jobs_total{code=\"OK\"}", 1, 10s)) << server.metrics();
  EXPECT_EQ(server.metric("isoslice_faces_processed_total"), mesh.num_faces());
  EXPECT_EQ(server.metric("isoslice_job_seconds_count"), 1);
  EXPECT_EQ(server.metric("isoslice_job_seconds_bucket{le=\"+Inf\"}"), 1);
  EXPECT_GT(server.metric("isoslice_bytes_in_total"), static_cast<double>(mesh.positions.size() * 8));
  EXPECT_GT(server.metric("isoslice_bytes_out_total"), 0);
  EXPECT_EQ(server.metric("isoslice_busy_workers"), 0);
  EXPECT_EQ(server.metric("isoslice_queue_depth"), 0);
  EXPECT_EQ(server.metric("isoslice_serving"), 1);
  const std::string text = server.metrics();
  for (const char* name : {"# TYPE isoslice_jobs_total counter", "# TYPE isoslice_job_seconds histogram",
                           "# TYPE isoslice_busy_workers gauge", "isoslice_mesh_cache_bytes ",
                           "isoslice_inflight_jobs "})
    EXPECT_NE(text.find(name), std::string::npos) << name;
  ASSERT_TRUE(server.wait_log("request_id=\"metrics-test\"")) << server.log();
  const std::string log = server.log();
  EXPECT_NE(log.find("msg=started grpc=127.0.0.1:"), std::string::npos) << log;
  const size_t line = log.find("request_id=\"metrics-test\"");
  ASSERT_NE(line, std::string::npos) << log;
  const std::string job_line = log.substr(line, log.find('\n', line) - line);
  for (const std::string& part : {"faces=" + std::to_string(mesh.num_faces()),
                                 "vertices=" + std::to_string(mesh.num_vertices()), std::string("code=OK"),
                                 std::string("bytes_in="), std::string("seconds=")})
    EXPECT_NE(job_line.find(part), std::string::npos) << part << " in " << job_line;
}

}  // namespace
}  // namespace isoslice
