// Ends calls whose input stream sits idle: a client that sends a header and
// then nothing (or stops mid-mesh) must not hold the server's resources
// forever. gRPC's callback API has no read timeout of its own.
#pragma once

#include <grpcpp/support/status.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace isoslice::server {

/// The input side of a call, as the watchdog sees it.
class WatchedInput {
 public:
  WatchedInput() { touch(); }
  virtual ~WatchedInput() = default;
  /// A message arrived.
  void touch();
  /// The input ended (complete, failed or cancelled): no longer watched.
  void close_input() { input_closed_.store(true); }
  bool input_closed() const { return input_closed_.load(); }
  /// No message for `timeout` while the input is open.
  bool idle(std::chrono::steady_clock::duration timeout, std::chrono::steady_clock::time_point now) const;
  /// Ends the call with `status` (called by the watchdog's thread).
  virtual void end_idle(grpc::Status status) = 0;

 private:
  std::atomic<int64_t> last_ns_{0};
  std::atomic<bool> input_closed_{false};
};

/// One thread that scans the watched calls a few times per timeout and ends
/// those idle past it with DEADLINE_EXCEEDED, naming the flag.
class IdleWatchdog {
 public:
  /// timeout 0 = off (watch() does nothing).
  explicit IdleWatchdog(std::chrono::milliseconds timeout);
  ~IdleWatchdog();
  IdleWatchdog(const IdleWatchdog&) = delete;
  IdleWatchdog& operator=(const IdleWatchdog&) = delete;

  void watch(std::weak_ptr<WatchedInput> call);
  std::chrono::milliseconds timeout() const { return timeout_; }

 private:
  void loop();
  const std::chrono::milliseconds timeout_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<std::weak_ptr<WatchedInput>> calls_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace isoslice::server
