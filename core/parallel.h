// One small thread pool and parallel_for. Work is split into fixed chunks
// that write to preallocated slots, so results never depend on the number of
// threads or on scheduling.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace isoslice {

/// A fixed set of worker threads. Several callers may run parallel_for on the
/// same pool at once (the server shares one pool across jobs).
class ThreadPool {
 public:
  /// threads == 0 means std::thread::hardware_concurrency().
  explicit ThreadPool(unsigned threads = 0);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  unsigned size() const { return static_cast<unsigned>(workers_.size()); }
  /// Workers currently running a task (for metrics).
  unsigned busy() const { return busy_.load(std::memory_order_relaxed); }

  /// Queues a task. Tasks must not throw (parallel_for wraps its own).
  void submit(std::function<void()> task);

 private:
  void worker_loop();
  std::vector<std::thread> workers_;
  std::vector<std::function<void()>> queue_;
  size_t queue_head_ = 0;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::atomic<unsigned> busy_{0};
  bool stop_ = false;
};

/// The process-wide default pool, created on first use with hardware threads.
ThreadPool& default_thread_pool();

/// Controls for one parallel_for call.
struct ParallelOptions {
  ThreadPool* pool = nullptr;                ///< nullptr: default_thread_pool().
  unsigned max_threads = 0;                  ///< 0: all of the pool; 1: run inline.
  size_t grain = 256;                        ///< Indices per chunk (>= 1).
  const std::atomic<bool>* cancel = nullptr;  ///< Checked between chunks; throws Cancelled.
};

/// Calls body(begin, end) over [0, n) in chunks of `grain`, on up to
/// max_threads threads including the caller, and returns when all chunks are
/// done. Ranges below one grain run inline. The first exception thrown by a
/// body is rethrown here after the other chunks stop; if `cancel` becomes
/// true, remaining chunks are skipped and Cancelled is thrown.
void parallel_for(size_t n, const std::function<void(size_t begin, size_t end)>& body,
                  const ParallelOptions& opts = {});

}  // namespace isoslice
