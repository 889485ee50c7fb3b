// Figures of a level (throughput, latency percentiles, errors by status
// code) and their outputs: the table on stdout, JSON, CSV and the PNG plot.
#pragma once

#include <cstdint>
#include <map>
#include <ostream>
#include <string>
#include <vector>

#include "client/load/load_config.h"
#include "client/load/runner.h"

namespace isoslice::load {

/// Order statistics of a set of durations, seconds. Percentiles are nearest
/// rank: p99 is the smallest value at or above 99% of the samples. All zero
/// (and count 0) for an empty set.
struct Distribution {
  uint64_t count = 0;
  double min = 0, mean = 0, p50 = 0, p90 = 0, p99 = 0, p999 = 0, max = 0;
};

/// The value at or above fraction q of `sorted` (ascending, non-empty).
double percentile(const std::vector<double>& sorted, double q);

Distribution distribution(std::vector<double> values);

/// The figures of the measured jobs of one level.
struct LevelSummary {
  std::string label;
  int concurrency = 0;  ///< Closed loop; 0 for open loop.
  double rate = 0;      ///< Open loop: offered jobs/s.
  double seconds = 0;   ///< Measurement window: warmup end to the last measured job's return.
  uint64_t jobs = 0;    ///< Measured jobs that returned (ok or not).
  uint64_t ok = 0;      ///< Of which succeeded (and matched, with --verify).
  uint64_t errors = 0;  ///< Failed or mismatched, shed load included.
  uint64_t shed = 0;    ///< RESOURCE_EXHAUSTED.
  uint64_t mismatches = 0;  ///< --verify found a different result.
  uint64_t retried = 0;     ///< Succeeded after more than one attempt.
  uint64_t dropped = 0, late = 0;  ///< Open loop.
  uint64_t cancelled_at_end = 0;
  uint64_t warmup_jobs = 0;
  std::map<std::string, uint64_t> errors_by_code;  ///< "RESOURCE_EXHAUSTED" -> n, "MISMATCH" -> n.
  std::map<std::string, std::string> error_messages;  ///< One server message per code.
  std::map<std::string, uint64_t> ok_by_peer;  ///< Successful jobs per server that answered.
  double jobs_per_second = 0;  ///< Successful jobs / seconds.
  double faces_per_second = 0;
  double mb_sent_per_second = 0, mb_received_per_second = 0;  ///< MB = 10^6 bytes, wire stats.
  Distribution latency;          ///< run() call to return, successful jobs.
  Distribution to_first_result;  ///< Successful jobs whose reply had a result message.
  Distribution from_intended;    ///< Open loop: slot to return (queueing included).
  /// Per mix entry (only when the mix has several): ok jobs and latency.
  struct Entry {
    std::string label;
    uint64_t ok = 0, errors = 0;
    Distribution latency;
  };
  std::vector<Entry> entries;
  bool interrupted = false;
  /// The load generator's own CPU (user + system) per wall second of the
  /// level, warmup included: on a shared machine, what it took from the server.
  double client_cpu_cores = 0;
  /// With --server-pid: the servers' CPU per wall second of the level (2.0 =
  /// both cores of this machine), peak resident set and VmHWM, bytes.
  bool server_watched = false;
  double server_cpu_cores = 0;
  uint64_t server_peak_rss = 0, server_vm_hwm = 0;
};

LevelSummary summarize(const LevelResult& level, const Workload& workload);

/// What the header lines and the JSON say about the run as a whole.
struct RunInfo {
  std::string target;
  std::string mode;  ///< "closed loop" or "open loop".
  const LoadOptions* options = nullptr;
  const Workload* workload = nullptr;
  double upload_seconds = 0;
};

/// The human table: a header, one row per level, then errors by code.
void print_report(std::ostream& out, const RunInfo& info, const std::vector<LevelSummary>& levels);

/// The same figures as one JSON object (seconds for durations).
std::string report_json(const RunInfo& info, const std::vector<LevelSummary>& levels);

/// One CSV line per job, warmup included (flagged).
std::string samples_csv(const std::vector<LevelResult>& levels, const Workload& workload);

/// Draws the PNG: latency against percentile (one curve per level) and
/// latency over time (one dot per job, failures marked). Throws IoError if
/// cairo cannot write the file.
void write_latency_plot(const std::string& path, const std::string& title,
                        const std::vector<LevelResult>& levels, const std::vector<LevelSummary>& summaries);

}  // namespace isoslice::load
