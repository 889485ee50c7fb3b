#include "core/parallel.h"

#include <algorithm>
#include <exception>
#include <memory>

#include "core/errors.h"

namespace isoslice {

ThreadPool::ThreadPool(unsigned threads) {
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  workers_.reserve(threads);
  for (unsigned i = 0; i < threads; ++i) workers_.emplace_back([this] { worker_loop(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  for (auto& w : workers_) w.join();
}

void ThreadPool::submit(std::function<void()> task) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(task));
  }
  cv_.notify_one();
}

void ThreadPool::worker_loop() {
  for (;;) {
    std::function<void()> task;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait(lock, [this] { return stop_ || queue_head_ < queue_.size(); });
      if (queue_head_ == queue_.size()) return;  // stop_ and drained
      task = std::move(queue_[queue_head_++]);
      if (queue_head_ == queue_.size()) {
        queue_.clear();
        queue_head_ = 0;
      }
    }
    busy_.fetch_add(1, std::memory_order_relaxed);
    task();
    busy_.fetch_sub(1, std::memory_order_relaxed);
  }
}

ThreadPool& default_thread_pool() {
  static ThreadPool pool(0);
  return pool;
}

namespace {

// Shared state of one parallel_for: chunks are claimed by an atomic counter,
// so any thread (caller or worker) can run any chunk. A helper registers in
// `running` before it claims a chunk, so the caller waits only for helpers
// that may be inside `body`, not for helpers the scheduler has not started
// yet: on a busy machine that wake-up can take longer than the whole loop.
// A helper that starts after every chunk is claimed touches only this state.
struct ForState {
  size_t n = 0, grain = 1, chunks = 0;
  const std::function<void(size_t, size_t)>* body = nullptr;
  const std::atomic<bool>* cancel = nullptr;
  std::atomic<size_t> next{0};
  std::atomic<size_t> running{0};  // helpers between registering and finishing
  std::atomic<bool> failed{false};
  std::exception_ptr error;
  std::mutex mutex;
  std::condition_variable done_cv;

  void run_chunks() {
    for (;;) {
      if (failed.load(std::memory_order_relaxed)) return;
      // Nothing left: return before the cancel check, so that a helper that
      // registered after the caller's last claim never records an error.
      if (next.load() >= chunks) return;
      if (cancel && cancel->load(std::memory_order_relaxed)) {
        record(std::make_exception_ptr(Cancelled()));
        return;
      }
      // seq_cst: orders a helper's registration before its claim, and the
      // caller's last claim before its check of `running`.
      size_t c = next.fetch_add(1);
      if (c >= chunks) return;
      size_t b = c * grain, e = std::min(n, b + grain);
      try {
        (*body)(b, e);
      } catch (...) {
        record(std::current_exception());
        return;
      }
    }
  }
  void record(std::exception_ptr ep) {
    std::lock_guard<std::mutex> lock(mutex);
    if (!error) error = ep;
    failed.store(true, std::memory_order_relaxed);
  }
};

}  // namespace

void parallel_for(size_t n, const std::function<void(size_t, size_t)>& body,
                  const ParallelOptions& opts) {
  if (n == 0) return;
  size_t grain = std::max<size_t>(1, opts.grain);
  ThreadPool& pool = opts.pool ? *opts.pool : default_thread_pool();
  size_t chunks = (n + grain - 1) / grain;
  // The caller works too, so a pool of n workers is used by n - 1 of them
  // plus the caller: n threads on n cores.
  unsigned threads = opts.max_threads == 0 ? pool.size() : opts.max_threads;
  size_t helpers = std::min<size_t>(threads > 0 ? threads - 1 : 0, chunks - 1);
  helpers = std::min<size_t>(helpers, pool.size());

  auto state = std::make_shared<ForState>();
  state->n = n;
  state->grain = grain;
  state->chunks = chunks;
  state->body = &body;
  state->cancel = opts.cancel;
  for (size_t h = 0; h < helpers; ++h) {
    pool.submit([state] {
      if (state->next.load() >= state->chunks) return;  // started late: nothing left
      state->running.fetch_add(1);
      state->run_chunks();
      std::lock_guard<std::mutex> lock(state->mutex);
      state->running.fetch_sub(1);
      state->done_cv.notify_all();
    });
  }
  state->run_chunks();
  // Claim whatever is left (after an error or a cancel), so that no helper
  // registering from now on can start a chunk.
  state->next.fetch_add(chunks);
  {
    // Wait for registered helpers: they may still be running a chunk that uses `body`.
    std::unique_lock<std::mutex> lock(state->mutex);
    state->done_cv.wait(lock, [&] { return state->running.load() == 0; });
  }
  if (state->error) std::rethrow_exception(state->error);
}

}  // namespace isoslice
