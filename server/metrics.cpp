#include "server/metrics.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <httplib.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <set>
#include <stdexcept>
#include <unordered_map>
#include <vector>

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
  header(out, "isoslice_open_calls", "gauge",
         "Run and UploadMesh calls counted for --max_calls_per_peer, all peers.");
  sample(out, "isoslice_open_calls", g.open_calls);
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

// ---- The HTTP endpoint -------------------------------------------------------------
//
// cpp-httplib (Debian 12 has 0.11.4) gives every accepted connection a
// thread of its pool (8) for as long as the connection lasts, queues the
// rest without a bound, and its read timeout is per recv: a client sending
// a byte a second holds a thread forever. So httplib keeps only the parts
// it does well here, its accept loop, the parsing and the routing
// (Server::process_request, on a Stream of ours), and the connections are
// handled as follows:
//   - httplib's accept loop hands each socket to process_and_close_socket,
//     overridden to pass it to one "gate" thread without blocking;
//   - the gate watches every connection waiting for a request (epoll,
//     non-blocking reads into a buffer of its own) and hands a connection
//     to a worker only when the whole request head is there; a request not
//     there by its deadline gets 408, an oversized head 431, and a
//     connection beyond max_connections closes the one that has waited
//     longest for its request;
//   - a few workers answer complete requests, from the buffer and then the
//     socket with deadlines (so a trickled body or a reader that does not
//     read ends on time), and give a kept-alive connection back to the gate.
// A slow client therefore holds a socket for at most its deadline, never a
// worker, and a fresh client's request is answered as soon as it arrives.

namespace {

using Clock = std::chrono::steady_clock;

/// Runs httplib's connection task at once on the accept thread: the task is
/// process_and_close_socket, which only hands the socket to the gate.
class InlineTaskQueue : public httplib::TaskQueue {
 public:
  void enqueue(std::function<void()> fn) override { fn(); }
  void shutdown() override {}
};

/// Waits until fd is ready for `events` or `deadline`; true if ready.
bool wait_fd(int fd, short events, Clock::time_point deadline) {
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
    if (left <= 0) return false;
    pollfd p{fd, events, 0};
    const int n = ::poll(&p, 1, static_cast<int>(std::min<long long>(left, 1000)));
    if (n > 0) return true;  // ready, or an error/hangup the next call reports
    if (n < 0 && errno != EINTR) return false;
  }
}

void address_of(int fd, bool peer, std::string& ip, int& port) {
  sockaddr_storage addr{};
  socklen_t len = sizeof addr;
  ip.clear();
  port = 0;
  if ((peer ? ::getpeername(fd, reinterpret_cast<sockaddr*>(&addr), &len)
            : ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len)) != 0)
    return;
  char host[INET6_ADDRSTRLEN] = {};
  if (addr.ss_family == AF_INET) {
    const auto* a = reinterpret_cast<const sockaddr_in*>(&addr);
    ::inet_ntop(AF_INET, &a->sin_addr, host, sizeof host);
    port = ntohs(a->sin_port);
  } else if (addr.ss_family == AF_INET6) {
    const auto* a = reinterpret_cast<const sockaddr_in6*>(&addr);
    ::inet_ntop(AF_INET6, &a->sin6_addr, host, sizeof host);
    port = ntohs(a->sin6_port);
  }
  ip = host;
}

/// A connection's request as httplib reads it: first the bytes the gate
/// already received, then the socket, each read and write bounded by the
/// request's deadlines. Reads never go beyond what httplib asks for, so
/// the bytes of a next request stay in the buffer or the socket. It notes
/// failed reads and writes and the response's status, which decide whether
/// the connection may serve another request.
class DeadlineStream : public httplib::Stream {
 public:
  DeadlineStream(int fd, std::string& buffer, Clock::time_point read_deadline, Clock::time_point write_deadline)
      : fd_(fd), buffer_(buffer), read_deadline_(read_deadline), write_deadline_(write_deadline) {}

  bool is_readable() const override { return pos_ < buffer_.size() || wait_fd(fd_, POLLIN, read_deadline_); }
  bool is_writable() const override { return wait_fd(fd_, POLLOUT, write_deadline_); }

  ssize_t read(char* ptr, size_t size) override {
    if (pos_ < buffer_.size()) {
      const size_t n = std::min(size, buffer_.size() - pos_);
      std::memcpy(ptr, buffer_.data() + pos_, n);
      pos_ += n;
      return static_cast<ssize_t>(n);
    }
    for (;;) {
      const ssize_t n = ::recv(fd_, ptr, size, 0);
      if (n > 0) return n;
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK) && wait_fd(fd_, POLLIN, read_deadline_)) continue;
      failed_ = true;  // closed, reset or past the deadline
      return n < 0 ? -1 : 0;
    }
  }

  ssize_t write(const char* ptr, size_t size) override {
    for (;;) {
      const ssize_t n = ::send(fd_, ptr, size, MSG_NOSIGNAL);
      if (n >= 0) {
        if (status_line_.size() < 12) status_line_.append(ptr, std::min<size_t>(12 - status_line_.size(), n));
        return n;
      }
      if (errno == EINTR) continue;
      if ((errno != EAGAIN && errno != EWOULDBLOCK) || !wait_fd(fd_, POLLOUT, write_deadline_)) {
        failed_ = true;
        return -1;
      }
    }
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override { address_of(fd_, true, ip, port); }
  void get_local_ip_and_port(std::string& ip, int& port) const override { address_of(fd_, false, ip, port); }
  socket_t socket() const override { return fd_; }

  /// Drops the bytes httplib has read from the buffer.
  void consume() { buffer_.erase(0, pos_); }
  /// A read or write failed (closed, reset, deadline).
  bool failed() const { return failed_; }
  /// The status of the response written ("HTTP/1.1 NNN"), 0 if none.
  int status() const {
    return status_line_.size() == 12 && status_line_.compare(0, 5, "HTTP/") == 0 ? std::atoi(status_line_.c_str() + 9)
                                                                                 : 0;
  }

 private:
  int fd_;
  std::string& buffer_;
  size_t pos_ = 0;
  Clock::time_point read_deadline_, write_deadline_;
  bool failed_ = false;
  std::string status_line_;  // The first 12 bytes written.
};

bool head_complete(const std::string& buffer) { return buffer.find("\r\n\r\n") != std::string::npos; }

/// Best effort, never blocking: a short error response before closing.
void send_status(int fd, const char* status_line) {
  std::string text = std::string("HTTP/1.1 ") + status_line +
                     "\r\nConnection: close\r\nContent-Length: 0\r\n\r\n";
  (void)!::send(fd, text.data(), text.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
}

}  // namespace

class MetricsFrontend final : public httplib::Server {
 public:
  explicit MetricsFrontend(const MetricsHttpOptions& options) : options_(options) {
    if (options_.threads == 0 || options_.max_connections == 0 || options_.max_queued_requests == 0 ||
        options_.keep_alive_max_requests == 0)
      throw std::invalid_argument(
          "metrics: threads, max_connections, max_queued_requests and keep_alive_max_requests must be >= 1");
    new_task_queue = [] { return new InlineTaskQueue; };
    // httplib's own read/write/keep-alive settings govern only its
    // connection loop, which process_and_close_socket replaces; the body
    // limit is applied by process_request.
    set_payload_max_length(options_.max_body_bytes);
  }

  ~MetricsFrontend() override { shutdown(); }

  /// Starts the gate and the workers (after binding, before the accept loop).
  void start() {
    if (::listen(svr_sock_, options_.listen_backlog) != 0)  // again: Linux takes the new backlog
      throw std::runtime_error(std::string("metrics: listen: ") + std::strerror(errno));
    epoll_ = ::epoll_create1(EPOLL_CLOEXEC);
    wake_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    if (epoll_ < 0 || wake_ < 0) throw std::runtime_error("metrics: cannot create epoll or eventfd");
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.fd = wake_;
    ::epoll_ctl(epoll_, EPOLL_CTL_ADD, wake_, &ev);
    gate_ = std::thread([this] { gate_loop(); });
    for (unsigned i = 0; i < options_.threads; ++i) workers_.emplace_back([this] { worker_loop(); });
  }

  /// Closes every connection and joins the threads; after the accept loop
  /// has ended (Server::stop). Idempotent.
  void shutdown() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stopping_ && !gate_.joinable() && workers_.empty()) return;
      stopping_ = true;
      for (int fd : active_) ::shutdown(fd, SHUT_RDWR);  // a worker blocked on one returns now
    }
    wake();
    work_cv_.notify_all();
    if (gate_.joinable()) gate_.join();
    for (std::thread& t : workers_) t.join();
    workers_.clear();
    for (Conn& c : incoming_) close_conn(c.fd);
    incoming_.clear();
    for (Conn& c : queue_) close_conn(c.fd);
    queue_.clear();
    if (wake_ >= 0) ::close(wake_);
    if (epoll_ >= 0) ::close(epoll_);
    wake_ = epoll_ = -1;
  }

 private:
  struct Conn {
    int fd = -1;
    std::string buffer;           // Received, not yet consumed by httplib.
    size_t served = 0;            // Requests answered on this connection.
    Clock::time_point since;      // Entered the gate (eviction order: oldest first).
    Clock::time_point started;    // Start of the current request (its read deadline counts from here).
    Clock::time_point deadline;   // Closed if the request head is not complete by then.
    bool idle = false;            // Kept alive, waiting for the first byte of its next request.
  };

  // httplib::Server's private virtual, called by its accept loop for every
  // accepted socket; here it only hands the socket to the gate.
  bool process_and_close_socket(socket_t sock) override {
    const int flags = ::fcntl(sock, F_GETFL, 0);
    ::fcntl(sock, F_SETFL, flags | O_NONBLOCK);
    // The gate enforces max_connections by evicting; this hard cap only
    // stops a flood the gate has not caught up with from using up fds.
    if (open_.fetch_add(1) >= 2 * options_.max_connections) {
      close_conn(sock);
      return false;
    }
    Conn c;
    c.fd = sock;
    c.since = c.started = Clock::now();
    c.deadline = c.started + options_.read_timeout;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stopping_) {
        close_conn(sock);
        return false;
      }
      incoming_.push_back(std::move(c));
    }
    wake();
    return true;
  }

  void wake() {
    if (wake_ >= 0) {
      const uint64_t one = 1;
      (void)!::write(wake_, &one, sizeof one);
    }
  }

  void close_conn(int fd) {
    ::close(fd);
    open_.fetch_sub(1);
  }

  // ---- gate thread ----

  void gate_loop() {
    std::vector<epoll_event> events(64);
    for (;;) {
      int timeout_ms = 1000;
      const auto now = Clock::now();
      for (const auto& [fd, c] : pending_) {
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(c.deadline - now).count() + 1;
        timeout_ms = static_cast<int>(std::clamp<long long>(left, 0, timeout_ms));
      }
      const int n = ::epoll_wait(epoll_, events.data(), static_cast<int>(events.size()), timeout_ms);
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (stopping_) break;
      }
      for (int i = 0; i < n; ++i) {
        if (events[i].data.fd == wake_) {
          uint64_t count;
          (void)!::read(wake_, &count, sizeof count);
          take_incoming();
        } else {
          on_readable(events[i].data.fd);
        }
      }
      expire();
    }
    for (auto& [fd, c] : pending_) close_conn(fd);
    pending_.clear();
  }

  void take_incoming() {
    std::vector<Conn> batch;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      batch.swap(incoming_);
    }
    for (Conn& c : batch) {
      if (c.served == 0) {
        // A new connection: beyond the cap, close the one that has waited
        // longest for its request (a slow client, most likely).
        while (open_.load() > options_.max_connections && !pending_.empty()) {
          auto oldest = pending_.begin();
          for (auto it = pending_.begin(); it != pending_.end(); ++it)
            if (it->second.since < oldest->second.since) oldest = it;
          drop(oldest->first, "503 Service Unavailable");
        }
        if (open_.load() > options_.max_connections) {
          send_status(c.fd, "503 Service Unavailable");
          close_conn(c.fd);
          continue;
        }
      }
      if (head_complete(c.buffer)) {
        dispatch(std::move(c));
        continue;
      }
      epoll_event ev{};
      ev.events = EPOLLIN | EPOLLRDHUP;
      ev.data.fd = c.fd;
      if (::epoll_ctl(epoll_, EPOLL_CTL_ADD, c.fd, &ev) != 0) {
        close_conn(c.fd);
        continue;
      }
      const int fd = c.fd;
      pending_[fd] = std::move(c);
    }
  }

  void on_readable(int fd) {
    auto it = pending_.find(fd);
    if (it == pending_.end()) return;
    Conn& c = it->second;
    bool eof = false;
    char buf[4096];
    for (;;) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n > 0) {
        if (c.idle) {
          c.idle = false;
          c.started = Clock::now();
          c.deadline = c.started + options_.read_timeout;
        }
        c.buffer.append(buf, static_cast<size_t>(n));
        if (head_complete(c.buffer)) break;
        if (c.buffer.size() > options_.max_request_head_bytes) {
          drop(fd, "431 Request Header Fields Too Large");
          return;
        }
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) break;
      eof = true;  // closed or reset
      break;
    }
    if (head_complete(c.buffer)) {  // also after a half-close that follows a request
      ::epoll_ctl(epoll_, EPOLL_CTL_DEL, fd, nullptr);
      Conn ready = std::move(c);
      pending_.erase(it);
      dispatch(std::move(ready));
    } else if (eof) {
      drop(fd, nullptr);
    }
  }

  void expire() {
    const auto now = Clock::now();
    std::vector<std::pair<int, bool>> late;
    for (const auto& [fd, c] : pending_)
      if (c.deadline <= now) late.emplace_back(fd, c.idle);
    for (auto [fd, idle] : late) drop(fd, idle ? nullptr : "408 Request Timeout");
  }

  /// Closes a pending connection, with a short response if `status`.
  void drop(int fd, const char* status) {
    ::epoll_ctl(epoll_, EPOLL_CTL_DEL, fd, nullptr);
    pending_.erase(fd);
    if (status) send_status(fd, status);
    close_conn(fd);
  }

  void dispatch(Conn c) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!stopping_ && queue_.size() < options_.max_queued_requests) {
        queue_.push_back(std::move(c));
        work_cv_.notify_one();
        return;
      }
    }
    send_status(c.fd, "503 Service Unavailable");
    close_conn(c.fd);
  }

  // ---- workers ----

  void worker_loop() {
    for (;;) {
      Conn c;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        work_cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
        if (stopping_) return;
        c = std::move(queue_.front());
        queue_.pop_front();
        active_.insert(c.fd);
      }
      const bool keep = serve(c);
      bool readmit = false;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        active_.erase(c.fd);
        if (keep && !stopping_) {
          c.since = Clock::now();
          if (c.buffer.empty()) {
            c.idle = true;
            c.deadline = c.since + options_.keep_alive_timeout;
          } else {  // the next request has begun (pipelined)
            c.idle = false;
            c.started = c.since;
            c.deadline = c.started + options_.read_timeout;
          }
          incoming_.push_back(std::move(c));
          readmit = true;
        }
      }
      if (readmit)
        wake();
      else
        close_conn(c.fd);
    }
  }

  /// Answers one request; true to keep the connection for the next one.
  bool serve(Conn& c) {
    DeadlineStream stream(c.fd, c.buffer, c.started + options_.read_timeout,
                          Clock::now() + options_.write_timeout);
    const bool last = c.served + 1 >= options_.keep_alive_max_requests;
    bool closed = false, ok = false;
    try {
      ok = process_request(stream, last, closed, nullptr);
    } catch (...) {
      ok = false;
    }
    stream.consume();
    ++c.served;
    // After an error response (400 for a request that did not parse or a
    // body cut off by the deadline, 413, ...) the rest of the stream cannot
    // be trusted: close.
    const int status = stream.status();
    return ok && !closed && !last && !stream.failed() && status >= 200 && status < 400;
  }

  const MetricsHttpOptions options_;
  int epoll_ = -1, wake_ = -1;
  std::thread gate_;
  std::vector<std::thread> workers_;
  std::atomic<size_t> open_{0};              // Connections not closed yet, wherever they are.
  std::unordered_map<int, Conn> pending_;    // Gate thread only.
  std::mutex mutex_;                         // Guards the members below.
  std::condition_variable work_cv_;
  bool stopping_ = false;
  std::vector<Conn> incoming_;               // New and kept-alive connections for the gate.
  std::deque<Conn> queue_;                   // Complete requests for the workers.
  std::set<int> active_;                     // Connections a worker is answering.
};

MetricsHttpServer::MetricsHttpServer(const std::string& listen, std::function<std::string()> metrics,
                                     std::function<bool()> serving, const MetricsHttpOptions& options)
    : http_(std::make_unique<MetricsFrontend>(options)) {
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
  http_->start();
  thread_ = std::thread([this] { http_->listen_after_bind(); });
  // httplib's Server::stop() does nothing before the accept loop has
  // started: wait for it (briefly), so that an early stop() is not lost.
  for (int i = 0; i < 5000 && !http_->is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
}

void MetricsHttpServer::stop() {
  if (!http_) return;
  http_->stop();  // closes the listening socket: the accept loop ends
  if (thread_.joinable()) thread_.join();
  http_->shutdown();
}

MetricsHttpServer::~MetricsHttpServer() { stop(); }

}  // namespace isoslice::server
