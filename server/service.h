// The isoslice.v1.Isoslice service on gRPC's callback API.
//
// Reactors only do I/O: they read messages, assemble the input with the
// wire helpers, check the header against the caps and the admission
// budget, and write queued outputs one at a time. The computation runs on
// job-driver threads (one per admitted job, at most --max_concurrent_jobs),
// which call core with the process-wide ThreadPool. A client cancel or
// deadline finishes the call at once and sets the job's cancel flag, which
// core checks between batches.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "isoslice/v1/isoslice.grpc.pb.h"
#include "server/admission.h"
#include "server/idle_watchdog.h"
#include "server/mesh_cache.h"
#include "server/metrics.h"

namespace isoslice {
class ThreadPool;
}

namespace isoslice::server {

/// A few threads running posted tasks in order; joined on destruction after
/// the queue is drained.
class TaskThreads {
 public:
  explicit TaskThreads(unsigned threads);
  ~TaskThreads();
  void post(std::function<void()> task);

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> queue_;
  bool stop_ = false;
  std::vector<std::thread> threads_;
};

struct ServiceOptions {
  Limits limits;
  size_t max_concurrent_jobs = 4;
  /// Required "authorization: Bearer TOKEN" metadata; empty = no check.
  std::string auth_token;
  /// A Run or UploadMesh call whose input sees no message for this long
  /// before it is complete is ended (--input_idle_timeout_seconds); 0 = never.
  std::chrono::milliseconds input_idle_timeout{30'000};
};

class IsosliceService final : public v1::Isoslice::CallbackService {
 public:
  IsosliceService(const ServiceOptions& opts, ThreadPool& pool, Admission& admission,
                  MeshCache& cache, Metrics& metrics);
  ~IsosliceService() override;

  grpc::ServerBidiReactor<v1::JobInput, v1::JobOutput>* Run(grpc::CallbackServerContext* ctx) override;
  grpc::ServerReadReactor<v1::UploadInput>* UploadMesh(grpc::CallbackServerContext* ctx,
                                                       v1::UploadReply* reply) override;
  grpc::ServerUnaryReactor* ListFunctions(grpc::CallbackServerContext* ctx,
                                          const v1::ListFunctionsRequest* request,
                                          v1::ListFunctionsReply* reply) override;

  /// The gauges for a metrics scrape.
  Metrics::Gauges gauges() const;

  // For the reactors.
  const ServiceOptions& options() const { return opts_; }
  ThreadPool& pool() { return pool_; }
  Admission& admission() { return admission_; }
  MeshCache& cache() { return cache_; }
  Metrics& metrics() { return metrics_; }
  TaskThreads& drivers() { return drivers_; }
  TaskThreads& uploads() { return uploads_; }
  IdleWatchdog& watchdog() { return watchdog_; }
  std::atomic<int64_t>& computing() { return computing_; }
  std::atomic<int64_t>& running_jobs() { return running_jobs_; }
  /// Run and UploadMesh calls not yet done (OnDone), for the drain.
  int64_t live_calls() const { return live_calls_.load(); }
  std::atomic<int64_t>& live_call_count() { return live_calls_; }
  /// The call carries the bearer token (or none is required).
  bool authorized(const grpc::CallbackServerContext* ctx) const;

 private:
  ServiceOptions opts_;
  ThreadPool& pool_;
  Admission& admission_;
  MeshCache& cache_;
  Metrics& metrics_;
  std::atomic<int64_t> computing_{0}, running_jobs_{0}, live_calls_{0};
  TaskThreads drivers_;
  TaskThreads uploads_;  // validation, hashing and caching of uploaded meshes
  IdleWatchdog watchdog_;
};

/// The x-request-id metadata (cut to 128 printable characters), or a new
/// random id.
std::string request_id(const grpc::CallbackServerContext* ctx);

/// The UNAUTHENTICATED status every service method answers without the token.
grpc::Status unauthenticated();

}  // namespace isoslice::server
