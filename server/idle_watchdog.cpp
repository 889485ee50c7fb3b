#include "server/idle_watchdog.h"

#include <algorithm>
#include <cstdio>
#include <string>

namespace isoslice::server {

namespace {
int64_t now_ns(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
}
}  // namespace

void WatchedInput::touch() { last_ns_.store(now_ns(std::chrono::steady_clock::now())); }

bool WatchedInput::idle(std::chrono::steady_clock::duration timeout,
                        std::chrono::steady_clock::time_point now) const {
  if (input_closed()) return false;
  return now_ns(now) - last_ns_.load() > std::chrono::duration_cast<std::chrono::nanoseconds>(timeout).count();
}

IdleWatchdog::IdleWatchdog(std::chrono::milliseconds timeout) : timeout_(timeout) {
  if (timeout_.count() > 0) thread_ = std::thread([this] { loop(); });
}

IdleWatchdog::~IdleWatchdog() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void IdleWatchdog::watch(std::weak_ptr<WatchedInput> call) {
  if (timeout_.count() <= 0) return;
  std::lock_guard<std::mutex> lock(mutex_);
  calls_.push_back(std::move(call));
}

void IdleWatchdog::loop() {
  // A call is ended between timeout and timeout + one scan period.
  const auto period = std::clamp(timeout_ / 4, std::chrono::milliseconds(20), std::chrono::milliseconds(1000));
  const double seconds = std::chrono::duration<double>(timeout_).count();
  char text[32];
  std::snprintf(text, sizeof text, "%g", seconds);
  const std::string message = std::string("no input message for ") + text +
                              " s before the input was complete (--input_idle_timeout_seconds); the call is "
                              "ended: send the header, every chunk and the half-close without pausing";
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_) {
    cv_.wait_for(lock, period, [&] { return stop_; });
    if (stop_) break;
    const auto now = std::chrono::steady_clock::now();
    std::vector<std::shared_ptr<WatchedInput>> idle;
    calls_.erase(std::remove_if(calls_.begin(), calls_.end(),
                                [&](const std::weak_ptr<WatchedInput>& w) {
                                  std::shared_ptr<WatchedInput> c = w.lock();
                                  if (!c || c->input_closed()) return true;
                                  if (!c->idle(timeout_, now)) return false;
                                  idle.push_back(std::move(c));
                                  return true;
                                }),
                 calls_.end());
    // Ended outside the lock: ending a call may take the call's own locks.
    lock.unlock();
    for (const auto& c : idle) {
      c->close_input();
      c->end_idle({grpc::StatusCode::DEADLINE_EXCEEDED, message});
    }
    idle.clear();
    lock.lock();
  }
}

}  // namespace isoslice::server
