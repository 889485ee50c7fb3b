// The load itself: a level is one closed-loop (N workers, each with one job
// in flight) or open-loop (jobs sent on a fixed schedule) run against a
// Client, recording one Sample per job.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "client/client.h"
#include "client/load/load_config.h"
#include "core/mesh.h"

namespace isoslice::load {

/// A mix entry made ready to send: its mesh in memory, or the id of the
/// uploaded copy, and (with --verify) the first result to compare against.
struct PreparedEntry {
  MixEntry entry;
  std::shared_ptr<const TriangleMesh> mesh;
  std::string mesh_id;  ///< Set when entry.reuse: jobs name it instead of streaming.
  uint64_t faces = 0, vertices = 0;
};

/// What --verify compares: a job's result, reduced.
struct Fingerprint {
  uint64_t polylines = 0, closed = 0, points = 0, bands = 0, band_faces = 0;
  uint64_t hash = 0;  ///< FNV-1a of every polyline's iso, closed flag and point bits.
  bool operator==(const Fingerprint&) const = default;
};

Fingerprint fingerprint(const JobResult& r);

/// The mix, shared by every worker. Thread-safe.
class Workload {
 public:
  explicit Workload(std::vector<PreparedEntry> entries);
  const std::vector<PreparedEntry>& entries() const { return entries_; }
  /// Entry for a uniform draw u in [0, 1), by weight.
  size_t pick(double u) const;
  /// The job for entry i.
  JobRequest request(size_t i) const;
  /// With --verify: the first fingerprint of entry i becomes its reference;
  /// later ones must equal it. Returns false on a mismatch.
  bool check(size_t i, const Fingerprint& f);

 private:
  std::vector<PreparedEntry> entries_;
  std::vector<double> cumulative_;
  std::mutex mutex_;
  std::vector<std::optional<Fingerprint>> reference_;
};

/// One level of the load.
struct LevelSpec {
  int concurrency = 1;       ///< Closed loop (rate == 0).
  double rate = 0;           ///< Open loop: jobs/s; > 0 selects it.
  int max_outstanding = 64;  ///< Open loop.
  bool poisson = false;
  double late_seconds = 0.01;
  double warmup_seconds = 1;
  double duration_seconds = 10;  ///< 0 = no time bound (then requests > 0).
  uint64_t requests = 0;         ///< 0 = no count bound.
  double grace_seconds = 60;
  double shed_backoff_seconds = 0;  ///< Closed loop: pause of a worker after RESOURCE_EXHAUSTED.
  bool verify = false;
  uint64_t seed = 1;
  std::string label;  ///< "c=4" or "r=20/s".
  /// Local server processes to watch (CPU, memory), from /proc; may be empty.
  std::vector<int> server_pids;
};

/// One job as it happened. Times in seconds since the run's origin.
struct Sample {
  double intended = 0;  ///< Open loop: its slot in the schedule; closed loop: = start.
  double start = 0;     ///< When run() was called.
  double latency = 0;   ///< run() call to its return.
  double to_first_result = -1;  ///< From the last attempt's start; < 0 if none arrived.
  absl::StatusCode code = absl::StatusCode::kOk;
  bool mismatch = false;  ///< --verify found a different result (code stays kOk).
  bool warmup = false;    ///< Started before the level's measurement window.
  uint32_t entry = 0;
  int attempts = 0;
  uint64_t faces = 0, bytes_sent = 0, bytes_received = 0;
  uint64_t polylines = 0, points = 0;
  int32_t peer = -1;  ///< Index into LevelResult::peers of the server that answered; -1 unknown.
};

struct LevelResult {
  LevelSpec spec;
  std::vector<Sample> samples;  ///< Warmup and measured, in start order.
  double origin = 0;            ///< Level start (since the run's origin).
  double measure_begin = 0;     ///< Warmup end.
  double measure_end = 0;       ///< Last measured job's return (or measure_begin).
  uint64_t dropped = 0;         ///< Open loop: arrivals with no free slot.
  uint64_t late = 0;            ///< Open loop: measured jobs sent late.
  uint64_t cancelled_at_end = 0;  ///< Still running after the grace period, cancelled, not counted.
  std::vector<std::pair<absl::StatusCode, std::string>> first_messages;  ///< One message per error code.
  std::vector<std::string> peers;  ///< Servers that answered ("ipv4:127.0.0.1:50051"), first seen first.
  bool interrupted = false;     ///< Stopped early by SIGINT.
  double client_cpu_seconds = 0;  ///< User + system CPU of this process during the level.
  /// With server_pids, summed over them: CPU during the level, the largest
  /// resident set seen (sampled every 50 ms) and VmHWM (lifetime peak) at
  /// its end. Bytes; zero when unknown. The kernel refreshes VmHWM lazily
  /// (from per-thread counters, and only on some unmap paths), so a sampled
  /// peak can exceed it: read the larger of the two as the peak.
  double server_cpu_seconds = 0;
  uint64_t server_peak_rss = 0, server_vm_hwm = 0;
};

/// Seconds since the run's origin (the first call of this).
double now_seconds();

/// Set from a signal handler; a level stops issuing and cancels what is in
/// flight when it turns true.
extern std::atomic<bool> g_interrupted;

/// Runs one level. Never throws for job failures: they are samples.
LevelResult run_level(Client& client, Workload& workload, const LevelSpec& spec);

}  // namespace isoslice::load
