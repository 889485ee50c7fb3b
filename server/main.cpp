// isoslice-server: the isoslice.v1 gRPC service.
//
// Startup: flags, then SIGTERM/SIGINT are blocked in every thread and taken
// by sigwait on one thread (no async-signal handler at all), then the pool,
// the service, health checking, reflection and the metrics port.
// Shutdown on the first SIGTERM or SIGINT: NOT_SERVING in the health
// service, new calls get UNAVAILABLE, in-flight jobs have --drain_seconds
// to finish (a second signal cuts that short), the rest are cancelled, and
// the process exits 0.
#include <absl/flags/flag.h>
#include <absl/flags/parse.h>
#include <absl/flags/usage.h>
#include <absl/flags/usage_config.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <pthread.h>
#include <signal.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>

#include "core/allocator.h"
#include "core/isolines.h"
#include "core/parallel.h"
#include "server/admission.h"
#include "server/mesh_cache.h"
#include "server/metrics.h"
#include "server/service.h"

ABSL_FLAG(std::string, listen, "127.0.0.1:50051",
          "gRPC address, HOST:PORT (0.0.0.0:50051 for every interface, port 0 for any free port)");
ABSL_FLAG(std::string, metrics_listen, "127.0.0.1:9090",
          "Prometheus /metrics and /healthz HTTP address, HOST:PORT; empty = off");
ABSL_FLAG(uint32_t, metrics_threads, 2, "Threads answering complete metrics HTTP requests");
ABSL_FLAG(uint32_t, metrics_max_connections, 256,
          "Metrics HTTP connections open at once; one more closes the one waiting longest for its request");
ABSL_FLAG(uint32_t, metrics_max_queued_requests, 64, "Complete metrics requests waiting for a thread; more get 503");
ABSL_FLAG(double, metrics_timeout_seconds, 5,
          "A metrics request must arrive whole, and its response be written, within this (not per read)");
ABSL_FLAG(double, metrics_keep_alive_seconds, 5, "How long a kept-alive metrics connection may wait for its next request");
ABSL_FLAG(uint32_t, metrics_keep_alive_max_requests, 100, "Requests per kept-alive metrics connection");
ABSL_FLAG(std::string, port_file, "",
          "After binding, write 'grpc=PORT' and 'metrics=PORT' lines to this file (for port 0)");
ABSL_FLAG(uint32_t, workers, 0, "Threads of the worker pool all jobs share; 0 = hardware threads");
ABSL_FLAG(uint32_t, max_concurrent_jobs, 4, "Jobs admitted at once; more get RESOURCE_EXHAUSTED");
ABSL_FLAG(uint64_t, max_inflight_bytes, uint64_t{4} << 30,
          "Input bytes (meshes and field data) held across all calls: what each has received, and a "
          "job's whole announced input once it computes; a header announcing more than is free is refused");
ABSL_FLAG(uint32_t, max_concurrent_uploads, 16, "UploadMesh calls receiving at once; more get RESOURCE_EXHAUSTED");
ABSL_FLAG(uint32_t, max_calls_per_peer, 128,
          "Run and UploadMesh calls one peer host (address without port) may have open at once");
ABSL_FLAG(double, input_idle_timeout_seconds, 30,
          "A call whose input sees no message for this long before it is complete is ended with "
          "DEADLINE_EXCEEDED; 0 = never");
ABSL_FLAG(uint64_t, max_faces, 20'000'000, "Faces per mesh");
ABSL_FLAG(uint64_t, max_vertices, 20'000'000, "Vertices per mesh");
ABSL_FLAG(uint64_t, max_isovalues, 4096, "Isovalues per job");
ABSL_FLAG(uint64_t, max_samples, 1000,
          "Samples per edge (power) per job, at most 1000 (plm_subdivisions has the core's fixed cap, 256)");
ABSL_FLAG(uint64_t, max_sample_points, 64'000'000,
          "Field samples per job, estimated as vertices + 3 x faces x samples (+ PLM's interior nodes)");
ABSL_FLAG(uint64_t, max_picture_pixels, 64'000'000, "Pixels of a requested picture");
ABSL_FLAG(uint64_t, max_output_points, 10'000'000,
          "Curve points (crossings and interior points) a job may make over all its isovalues; the job "
          "gets RESOURCE_EXHAUSTED as soon as a stage would make more (a fine --tolerance, say); 0 = no cap");
ABSL_FLAG(uint32_t, max_message_bytes, 8u << 20,
          "Largest message received (>= 4 MiB); clients send chunks of ~1 MiB, messages of at most 4 MiB");
ABSL_FLAG(uint32_t, receive_window_bytes, 2u << 20,
          "Flow-control window of each call's input: the most a client may send ahead of the server "
          "reading it. 0 = gRPC's own window, grown to the link's bandwidth-delay product: faster over "
          "long fat links, but a fast client's whole upload can then sit in the server's memory");
ABSL_FLAG(uint64_t, mesh_cache_bytes, uint64_t{1} << 30, "Memory for meshes stored by UploadMesh (LRU)");
ABSL_FLAG(uint32_t, drain_seconds, 20, "On SIGTERM, how long in-flight jobs may still run");
ABSL_FLAG(uint32_t, max_connection_age_seconds, 0,
          "Close connections after this long so clients rebalance across replicas; 0 = never");
ABSL_FLAG(uint32_t, max_connection_age_grace_seconds, 30,
          "Time calls on an aged connection get to finish");
ABSL_FLAG(std::string, tls_cert, "", "PEM server certificate (chain); with --tls_key turns TLS on");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls_cert");
ABSL_FLAG(std::string, tls_client_ca, "",
          "PEM CA bundle; clients must present a certificate it signed (mutual TLS)");
ABSL_FLAG(std::string, auth_token, "",
          "Require 'authorization: Bearer TOKEN' metadata on isoslice.v1 calls (health and "
          "reflection stay open for probes)");
ABSL_FLAG(std::string, auth_token_file, "", "Read the bearer token from this file (trailing whitespace dropped)");
ABSL_FLAG(std::string, log_level, "info", "trace, debug, info, warn, error or off");

#ifndef ISOSLICE_VERSION
#define ISOSLICE_VERSION "unknown"
#endif

namespace {

using namespace isoslice;
using namespace isoslice::server;

constexpr const char* kServiceName = "isoslice.v1.Isoslice";

std::string read_file(const std::string& flag, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("--" + flag + ": cannot read " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Signals arrive here only: they are blocked everywhere and taken by sigwait.
struct Signals {
  std::mutex mutex;
  std::condition_variable cv;
  int count = 0;
  int last = 0;

  void wait_loop(sigset_t set) {
    for (;;) {
      int sig = 0;
      if (sigwait(&set, &sig) != 0) continue;
      std::lock_guard<std::mutex> lock(mutex);
      ++count;
      last = sig;
      cv.notify_all();
    }
  }
  int last_signal() {
    std::lock_guard<std::mutex> lock(mutex);
    return last;
  }
  int wait_for(int n, std::chrono::steady_clock::time_point deadline) {
    std::unique_lock<std::mutex> lock(mutex);
    cv.wait_until(lock, deadline, [&] { return count >= n; });
    return count;
  }
};

void write_port_file(const std::string& path, int grpc_port, int metrics_port) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << "grpc=" << grpc_port << "\n";
    if (metrics_port > 0) out << "metrics=" << metrics_port << "\n";
    if (!out) throw std::runtime_error("--port_file: cannot write " + tmp);
  }
  std::filesystem::rename(tmp, path);  // readers never see a partial file
}

std::chrono::milliseconds flag_millis(double seconds, const char* flag) {
  if (!(seconds > 0 && seconds <= 3600))
    throw std::invalid_argument(std::string(flag) + " must be in (0, 3600] seconds");
  return std::chrono::milliseconds(static_cast<int64_t>(std::llround(seconds * 1000)));
}

// The metrics HTTP server's limits from their flags; throws for values
// out of range.
MetricsHttpOptions metrics_http_options() {
  MetricsHttpOptions o;
  o.threads = absl::GetFlag(FLAGS_metrics_threads);
  o.max_connections = absl::GetFlag(FLAGS_metrics_max_connections);
  o.max_queued_requests = absl::GetFlag(FLAGS_metrics_max_queued_requests);
  o.read_timeout = o.write_timeout = flag_millis(absl::GetFlag(FLAGS_metrics_timeout_seconds), "--metrics_timeout_seconds");
  o.keep_alive_timeout = flag_millis(absl::GetFlag(FLAGS_metrics_keep_alive_seconds), "--metrics_keep_alive_seconds");
  o.keep_alive_max_requests = absl::GetFlag(FLAGS_metrics_keep_alive_max_requests);
  if (o.threads == 0 || o.max_connections == 0 || o.max_queued_requests == 0 || o.keep_alive_max_requests == 0)
    throw std::invalid_argument(
        "--metrics_threads, --metrics_max_connections, --metrics_max_queued_requests and "
        "--metrics_keep_alive_max_requests must be >= 1");
  return o;
}

int run() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);  // before any thread starts: they inherit it
  static Signals signals;  // outlives run(): the sigwait thread never ends
  std::thread([set] { signals.wait_loop(set); }).detach();

  auto logger = spdlog::stderr_logger_mt("isoslice");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("ts=%Y-%m-%dT%H:%M:%S.%e%z level=%l %v");
  const std::string level = absl::GetFlag(FLAGS_log_level);
  if (spdlog::level::from_str(level) == spdlog::level::off && level != "off")
    throw std::invalid_argument("--log_level: '" + level + "' is not one of trace, debug, info, warn, error, off");
  spdlog::set_level(spdlog::level::from_str(level));

  std::string token = absl::GetFlag(FLAGS_auth_token);
  if (!absl::GetFlag(FLAGS_auth_token_file).empty()) {
    if (!token.empty()) throw std::invalid_argument("give --auth_token or --auth_token_file, not both");
    token = read_file("auth_token_file", absl::GetFlag(FLAGS_auth_token_file));
    while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back()))) token.pop_back();
    if (token.empty()) throw std::invalid_argument("--auth_token_file: the file is empty");
  }
  const std::string cert = absl::GetFlag(FLAGS_tls_cert), key = absl::GetFlag(FLAGS_tls_key),
                    client_ca = absl::GetFlag(FLAGS_tls_client_ca);
  if (cert.empty() != key.empty()) throw std::invalid_argument("--tls_cert and --tls_key go together");
  if (!client_ca.empty() && cert.empty()) throw std::invalid_argument("--tls_client_ca needs --tls_cert and --tls_key");
  if (absl::GetFlag(FLAGS_max_concurrent_jobs) == 0) throw std::invalid_argument("--max_concurrent_jobs must be >= 1");
  if (absl::GetFlag(FLAGS_max_samples) > static_cast<uint64_t>(kMaxSamples))
    throw std::invalid_argument("--max_samples is " + std::to_string(absl::GetFlag(FLAGS_max_samples)) +
                                ": the extraction takes at most " + std::to_string(kMaxSamples));
  {
    const double idle = absl::GetFlag(FLAGS_input_idle_timeout_seconds);
    if (!(idle >= 0 && idle <= 86400))
      throw std::invalid_argument("--input_idle_timeout_seconds must be in [0, 86400]");
  }
  metrics_http_options();  // throws for values out of range, before anything starts
  if (absl::GetFlag(FLAGS_max_calls_per_peer) == 0) throw std::invalid_argument("--max_calls_per_peer must be >= 1");
  if (absl::GetFlag(FLAGS_max_message_bytes) < (4u << 20))
    throw std::invalid_argument("--max_message_bytes must be at least 4 MiB (what isoslice.proto promises)");

  std::shared_ptr<grpc::ServerCredentials> creds;
  if (cert.empty()) {
    creds = grpc::InsecureServerCredentials();
  } else {
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({read_file("tls_key", key), read_file("tls_cert", cert)});
    if (!client_ca.empty()) {
      ssl.pem_root_certs = read_file("tls_client_ca", client_ca);
      ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    }
    creds = grpc::SslServerCredentials(ssl);
  }

  ThreadPool pool(absl::GetFlag(FLAGS_workers));
  Metrics metrics;
  Admission::Caps caps;
  caps.max_jobs = absl::GetFlag(FLAGS_max_concurrent_jobs);
  caps.max_bytes = absl::GetFlag(FLAGS_max_inflight_bytes);
  caps.max_uploads = absl::GetFlag(FLAGS_max_concurrent_uploads);
  caps.max_calls_per_peer = absl::GetFlag(FLAGS_max_calls_per_peer);
  Admission admission(caps);
  MeshCache cache(absl::GetFlag(FLAGS_mesh_cache_bytes));
  ServiceOptions opts;
  opts.limits.max_faces = absl::GetFlag(FLAGS_max_faces);
  opts.limits.max_vertices = absl::GetFlag(FLAGS_max_vertices);
  opts.limits.max_isovalues = absl::GetFlag(FLAGS_max_isovalues);
  opts.limits.max_samples = absl::GetFlag(FLAGS_max_samples);
  opts.limits.max_sample_points = absl::GetFlag(FLAGS_max_sample_points);
  opts.limits.max_picture_pixels = absl::GetFlag(FLAGS_max_picture_pixels);
  opts.limits.max_output_points = absl::GetFlag(FLAGS_max_output_points);
  opts.max_concurrent_jobs = absl::GetFlag(FLAGS_max_concurrent_jobs);
  opts.auth_token = token;
  opts.input_idle_timeout = std::chrono::milliseconds(
      static_cast<int64_t>(std::llround(absl::GetFlag(FLAGS_input_idle_timeout_seconds) * 1000)));
  IsosliceService service(opts, pool, admission, cache, metrics);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int grpc_port = 0;
  const std::string listen = absl::GetFlag(FLAGS_listen);
  builder.AddListeningPort(listen, creds, &grpc_port);
  builder.RegisterService(&service);
  builder.SetMaxReceiveMessageSize(static_cast<int>(absl::GetFlag(FLAGS_max_message_bytes)));
  // Reads of at most 512 KiB: gRPC sizes a connection's read buffer by its
  // recent reads (up to 4 MiB) and keeps it while the job runs.
  builder.AddChannelArgument(GRPC_ARG_TCP_MAX_READ_CHUNK_SIZE, 512 * 1024);
  if (const uint32_t window = absl::GetFlag(FLAGS_receive_window_bytes); window > 0) {
    builder.AddChannelArgument(GRPC_ARG_HTTP2_BDP_PROBE, 0);
    builder.AddChannelArgument(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, static_cast<int>(std::min<uint32_t>(window, INT32_MAX)));
  }
  // Pings on connections with calls notice clients that vanished without a
  // reset, so their jobs are cancelled; clients may ping every 10 s.
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 60'000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 20'000);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10'000);
  if (const uint32_t age = absl::GetFlag(FLAGS_max_connection_age_seconds); age > 0) {
    builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_MS, static_cast<int>(std::min<uint64_t>(age * 1000ull, INT32_MAX)));
    builder.AddChannelArgument(
        GRPC_ARG_MAX_CONNECTION_AGE_GRACE_MS,
        static_cast<int>(std::min<uint64_t>(absl::GetFlag(FLAGS_max_connection_age_grace_seconds) * 1000ull, INT32_MAX)));
  }
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || grpc_port == 0) throw std::runtime_error("cannot listen on " + listen);
  grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService();
  if (!health) throw std::runtime_error("the gRPC health service did not start");
  health->SetServingStatus("", true);
  health->SetServingStatus(kServiceName, true);

  std::unique_ptr<MetricsHttpServer> http;
  if (const std::string m = absl::GetFlag(FLAGS_metrics_listen); !m.empty())
    http = std::make_unique<MetricsHttpServer>(
        m, [&] { return metrics.render(service.gauges()); }, [&] { return !admission.draining(); },
        metrics_http_options());
  if (!absl::GetFlag(FLAGS_port_file).empty())
    write_port_file(absl::GetFlag(FLAGS_port_file), grpc_port, http ? http->port() : 0);

  const std::string grpc_host = listen.substr(0, listen.rfind(':'));
  const std::string metrics_at =
      http ? absl::GetFlag(FLAGS_metrics_listen).substr(0, absl::GetFlag(FLAGS_metrics_listen).rfind(':')) + ":" +
                 std::to_string(http->port())
           : "off";
  spdlog::info(
      "msg=started grpc={}:{} metrics={} workers={} max_concurrent_jobs={} max_inflight_bytes={} "
      "tls={} mtls={} auth={} max_connection_age_seconds={}",
      grpc_host, grpc_port, metrics_at, pool.size(), opts.max_concurrent_jobs,
      absl::GetFlag(FLAGS_max_inflight_bytes), cert.empty() ? "off" : "on", client_ca.empty() ? "off" : "on",
      token.empty() ? "off" : "bearer", absl::GetFlag(FLAGS_max_connection_age_seconds));

  signals.wait_for(1, std::chrono::steady_clock::time_point::max());
  const auto drain = std::chrono::seconds(absl::GetFlag(FLAGS_drain_seconds));
  spdlog::info("msg=draining signal={} live_calls={} drain_seconds={}", signals.last_signal(), service.live_calls(),
               drain.count());
  admission.start_draining();
  health->SetServingStatus("", false);
  health->SetServingStatus(kServiceName, false);
  // Wait for every isoslice call to end: jobs that compute, jobs still
  // receiving input, and finished ones still sending their last messages.
  const auto deadline = std::chrono::steady_clock::now() + drain;
  while (service.live_calls() > 0 && std::chrono::steady_clock::now() < deadline) {
    const auto tick = std::min(deadline, std::chrono::steady_clock::now() + std::chrono::milliseconds(50));
    if (signals.wait_for(2, tick) >= 2) break;  // asked twice: stop now
  }
  const bool idle = service.live_calls() == 0;
  if (!idle) spdlog::warn("msg=drain_incomplete live_calls={} (cancelling them)", service.live_calls());
  // Whatever still runs is cancelled after a second (its reactor finishes,
  // core stops between batches); the transport gets that long to flush.
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
  server->Wait();
  if (http) http->stop();
  spdlog::info("msg=stopped");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "isoslice-server [--flags]: the isoslice.v1 gRPC service (exact isolines and mesh slicing).\n"
      "Health (grpc.health.v1) and reflection are on; metrics at http://METRICS_LISTEN/metrics.\n"
      "SIGTERM drains: NOT_SERVING, new calls UNAVAILABLE, in-flight jobs get --drain_seconds.");
  // --help lists this file's flags (absl matches files by program name otherwise).
  absl::FlagsUsageConfig usage;
  usage.contains_help_flags = [](absl::string_view file) {
    return file.find("server/main.cpp") != absl::string_view::npos;
  };
  usage.contains_helpshort_flags = usage.contains_help_flags;
  usage.version_string = [] { return std::string("isoslice-server " ISOSLICE_VERSION "\n"); };
  absl::SetFlagsUsageConfig(usage);
  absl::ParseCommandLine(argc, argv);
  isoslice::retain_freed_memory();  // one job after another: reuse, do not refault
  try {
    return run();
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "isoslice-server: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "isoslice-server: error: %s\n", e.what());
    return 1;
  }
}
