// Prometheus metrics in the text exposition format, served on their own
// HTTP port (cpp-httplib) at GET /metrics, with GET /healthz for plain HTTP
// probes.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

namespace isoslice::server {

/// Counters and the job latency histogram. Thread-safe.
class Metrics {
 public:
  /// A job (Run call) ended with this status code after `seconds`.
  void job_done(const char* code, double seconds);
  /// An UploadMesh call ended with this status code.
  void upload_done(const char* code);
  void add_faces(uint64_t n) { faces_.fetch_add(n, std::memory_order_relaxed); }
  void add_bytes_in(uint64_t n) { bytes_in_.fetch_add(n, std::memory_order_relaxed); }
  void add_bytes_out(uint64_t n) { bytes_out_.fetch_add(n, std::memory_order_relaxed); }

  /// Gauges read at scrape time.
  struct Gauges {
    uint64_t queue_depth = 0;     ///< Admitted jobs not computing yet (receiving input, waiting).
    uint64_t busy_workers = 0;    ///< Pool workers running a task plus job drivers computing.
    uint64_t workers = 0;         ///< Pool size.
    uint64_t inflight_jobs = 0;   ///< Admitted jobs.
    uint64_t inflight_uploads = 0;
    uint64_t open_calls = 0;      ///< Run and UploadMesh calls counted for --max_calls_per_peer.
    uint64_t inflight_bytes = 0;  ///< Input bytes held by admitted jobs and uploads.
    uint64_t mesh_cache_bytes = 0, mesh_cache_entries = 0;
    bool serving = true;          ///< False while draining.
  };

  /// The text exposition of everything.
  std::string render(const Gauges& g) const;

  /// Upper bounds of the job_seconds buckets (+Inf implied).
  static constexpr std::array<double, 12> kBuckets = {0.01, 0.05, 0.1, 0.25, 0.5, 1,
                                                      2.5,  5,    10,  30,   60,  300};

 private:
  mutable std::mutex mutex_;
  std::map<std::string, uint64_t> jobs_by_code_, uploads_by_code_;
  std::array<uint64_t, kBuckets.size() + 1> bucket_counts_{};
  double seconds_sum_ = 0;
  uint64_t seconds_count_ = 0;
  std::atomic<uint64_t> faces_{0}, bytes_in_{0}, bytes_out_{0};
};

/// How the metrics port treats its clients. A connection gets no thread
/// while its request arrives: one thread watches every waiting connection
/// and hands it to a worker only once the whole request head is there, so
/// a client that trickles or stalls holds a socket until its deadline, never
/// a worker, and cannot delay anyone else's scrape.
struct MetricsHttpOptions {
  /// Threads answering complete requests (rendering is microseconds).
  unsigned threads = 2;
  /// Connections open at once, wherever they are (waiting for a request,
  /// queued, answered). One beyond it closes the connection that has waited
  /// longest for its request (503), or itself (503) if none is waiting.
  size_t max_connections = 256;
  /// Complete requests waiting for a thread; beyond it 503 and closed.
  size_t max_queued_requests = 64;
  /// The whole request, head and body, must arrive within this of the
  /// connection's start (of the first byte of a kept-alive connection's next
  /// request); else 408 and closed. Not per read: a byte a second does not
  /// extend it.
  std::chrono::milliseconds read_timeout{5000};
  /// Writing the response, in total; else the connection is closed.
  std::chrono::milliseconds write_timeout{5000};
  /// How long a kept-alive connection may wait for its next request.
  std::chrono::milliseconds keep_alive_timeout{5000};
  /// Requests per connection; the last response says Connection: close.
  size_t keep_alive_max_requests = 100;
  /// Request line plus headers; a longer head gets 431 and is closed.
  size_t max_request_head_bytes = 8192;
  /// Request bodies (the endpoints take none); a longer one gets 413.
  size_t max_body_bytes = 4096;
  /// The listening socket's accept queue (httplib's own is 5, so a burst of
  /// connects waits for SYN retransmits of 1 s while the accept thread is
  /// not scheduled).
  int listen_backlog = 128;
};

class MetricsFrontend;

/// The HTTP endpoint. Binds in the constructor (port 0 picks a free port)
/// and serves on its own threads until stop() or destruction.
class MetricsHttpServer {
 public:
  /// `listen` is "HOST:PORT" ("[::]:9090" for IPv6). Throws
  /// std::runtime_error if it cannot bind, std::invalid_argument for
  /// options of 0 (threads, max_connections, max_queued_requests,
  /// keep_alive_max_requests).
  MetricsHttpServer(const std::string& listen, std::function<std::string()> metrics,
                    std::function<bool()> serving, const MetricsHttpOptions& options = {});
  ~MetricsHttpServer();
  int port() const { return port_; }
  /// Stops accepting, closes every connection, joins the threads. Idempotent.
  void stop();

 private:
  std::unique_ptr<MetricsFrontend> http_;
  std::thread thread_;  // httplib's accept loop
  int port_ = 0;
};

/// Splits "HOST:PORT" or "[V6]:PORT". Throws std::invalid_argument.
std::pair<std::string, int> split_host_port(const std::string& address);

}  // namespace isoslice::server
