#include "server/metrics.h"

#include <httplib.h>

#include <charconv>
#include <stdexcept>

namespace isoslice::server {

void Metrics::job_done(const char* code, double seconds) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++jobs_by_code_[code];
  size_t b = 0;
  while (b < kBuckets.size() && seconds > kBuckets[b]) ++b;
  ++bucket_counts_[b];
  seconds_sum_ += seconds;
  ++seconds_count_;
}

void Metrics::upload_done(const char* code) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++uploads_by_code_[code];
}

namespace {

std::string number(double v) {
  char buf[64];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  return ec == std::errc() ? std::string(buf, end) : "NaN";
}

void header(std::string& out, const char* name, const char* type, const char* help) {
  out += "# HELP ";
  out += name;
  out += ' ';
  out += help;
  out += "\n# TYPE ";
  out += name;
  out += ' ';
  out += type;
  out += '\n';
}

void sample(std::string& out, const char* name, uint64_t value) {
  out += name;
  out += ' ';
  out += std::to_string(value);
  out += '\n';
}

}  // namespace

std::string Metrics::render(const Gauges& g) const {
  std::string out;
  std::lock_guard<std::mutex> lock(mutex_);
  header(out, "isoslice_jobs_total", "counter", "Run calls finished, by gRPC status code.");
  if (jobs_by_code_.empty()) out += "isoslice_jobs_total{code=\"OK\"} 0\n";
  for (const auto& [code, n] : jobs_by_code_)
    out += "isoslice_jobs_total{code=\"" + code + "\"} " + std::to_string(n) + "\n";
  header(out, "isoslice_uploads_total", "counter", "UploadMesh calls finished, by gRPC status code.");
  if (uploads_by_code_.empty()) out += "isoslice_uploads_total{code=\"OK\"} 0\n";
  for (const auto& [code, n] : uploads_by_code_)
    out += "isoslice_uploads_total{code=\"" + code + "\"} " + std::to_string(n) + "\n";

  header(out, "isoslice_job_seconds", "histogram", "Run call duration, header to status.");
  uint64_t cumulative = 0;
  for (size_t b = 0; b < kBuckets.size(); ++b) {
    cumulative += bucket_counts_[b];
    out += "isoslice_job_seconds_bucket{le=\"" + number(kBuckets[b]) + "\"} " +
           std::to_string(cumulative) + "\n";
  }
  cumulative += bucket_counts_.back();
  out += "isoslice_job_seconds_bucket{le=\"+Inf\"} " + std::to_string(cumulative) + "\n";
  out += "isoslice_job_seconds_sum " + number(seconds_sum_) + "\n";
  out += "isoslice_job_seconds_count " + std::to_string(seconds_count_) + "\n";

  header(out, "isoslice_faces_processed_total", "counter", "Mesh faces of completed extractions.");
  sample(out, "isoslice_faces_processed_total", faces_.load());
  header(out, "isoslice_bytes_in_total", "counter", "Bytes of request messages received.");
  sample(out, "isoslice_bytes_in_total", bytes_in_.load());
  header(out, "isoslice_bytes_out_total", "counter", "Bytes of response messages sent.");
  sample(out, "isoslice_bytes_out_total", bytes_out_.load());

  header(out, "isoslice_queue_depth", "gauge", "Admitted jobs not computing yet (input arriving or waiting).");
  sample(out, "isoslice_queue_depth", g.queue_depth);
  header(out, "isoslice_busy_workers", "gauge", "Pool workers running a task plus job threads computing.");
  sample(out, "isoslice_busy_workers", g.busy_workers);
  header(out, "isoslice_workers", "gauge", "Threads of the worker pool (--workers).");
  sample(out, "isoslice_workers", g.workers);
  header(out, "isoslice_inflight_jobs", "gauge", "Admitted Run calls.");
  sample(out, "isoslice_inflight_jobs", g.inflight_jobs);
  header(out, "isoslice_inflight_uploads", "gauge", "Admitted UploadMesh calls.");
  sample(out, "isoslice_inflight_uploads", g.inflight_uploads);
  header(out, "isoslice_inflight_bytes", "gauge", "Input bytes reserved by admitted calls.");
  sample(out, "isoslice_inflight_bytes", g.inflight_bytes);
  header(out, "isoslice_mesh_cache_bytes", "gauge", "Bytes of meshes in the UploadMesh cache.");
  sample(out, "isoslice_mesh_cache_bytes", g.mesh_cache_bytes);
  header(out, "isoslice_mesh_cache_entries", "gauge", "Meshes in the UploadMesh cache.");
  sample(out, "isoslice_mesh_cache_entries", g.mesh_cache_entries);
  header(out, "isoslice_serving", "gauge", "1 while accepting jobs, 0 while draining.");
  sample(out, "isoslice_serving", g.serving ? 1 : 0);
  return out;
}

std::pair<std::string, int> split_host_port(const std::string& address) {
  std::string host, port;
  if (!address.empty() && address[0] == '[') {
    size_t close = address.find(']');
    if (close == std::string::npos || close + 1 >= address.size() || address[close + 1] != ':')
      throw std::invalid_argument("'" + address + "' is not [HOST]:PORT");
    host = address.substr(1, close - 1);
    port = address.substr(close + 2);
  } else {
    size_t colon = address.rfind(':');
    if (colon == std::string::npos) throw std::invalid_argument("'" + address + "' is not HOST:PORT");
    host = address.substr(0, colon);
    port = address.substr(colon + 1);
  }
  int p = -1;
  auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), p);
  if (host.empty() || port.empty() || ec != std::errc() || end != port.data() + port.size() || p < 0 ||
      p > 65535)
    throw std::invalid_argument("'" + address + "' is not HOST:PORT with a port in 0..65535");
  return {host, p};
}

MetricsHttpServer::MetricsHttpServer(const std::string& listen, std::function<std::string()> metrics,
                                     std::function<bool()> serving)
    : http_(std::make_unique<httplib::Server>()) {
  auto [host, port] = split_host_port(listen);
  http_->Get("/metrics", [metrics](const httplib::Request&, httplib::Response& res) {
    res.set_content(metrics(), "text/plain; version=0.0.4; charset=utf-8");
  });
  http_->Get("/healthz", [serving](const httplib::Request&, httplib::Response& res) {
    const bool ok = serving();
    res.status = ok ? 200 : 503;
    res.set_content(ok ? "SERVING\n" : "NOT_SERVING\n", "text/plain");
  });
  if (port == 0) {
    port_ = http_->bind_to_any_port(host);
    if (port_ <= 0) throw std::runtime_error("metrics: cannot bind " + listen);
  } else {
    if (!http_->bind_to_port(host, port)) throw std::runtime_error("metrics: cannot bind " + listen);
    port_ = port;
  }
  thread_ = std::thread([this] { http_->listen_after_bind(); });
}

void MetricsHttpServer::stop() {
  if (http_) http_->stop();
  if (thread_.joinable()) thread_.join();
}

MetricsHttpServer::~MetricsHttpServer() { stop(); }

}  // namespace isoslice::server
