#include "client/load/runner.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <limits>
#include <random>
#include <stop_token>
#include <thread>

#include <fstream>
#include <sstream>

#include <sys/resource.h>
#include <unistd.h>

namespace isoslice::load {

std::atomic<bool> g_interrupted{false};

namespace {

using Clock = std::chrono::steady_clock;

const Clock::time_point& origin() {
  static const Clock::time_point t0 = Clock::now();
  return t0;
}

Clock::time_point to_time_point(double seconds) {
  return origin() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

constexpr uint64_t kFnvOffset = 1469598103934665603ull, kFnvPrime = 1099511628211ull;

void fnv(uint64_t& h, const void* data, size_t n) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * kFnvPrime;
}

}  // namespace

double process_cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  auto sec = [](const timeval& t) { return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_usec) * 1e-6; };
  return sec(u.ru_utime) + sec(u.ru_stime);
}

/// utime + stime of a process, seconds; 0 if it cannot be read.
double pid_cpu_seconds(int pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // The command name in parentheses may hold spaces: fields count from its ')'.
  const size_t close = text.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream fields(text.substr(close + 2));
  std::string f;
  unsigned long long utime = 0, stime = 0;
  for (int i = 3; i <= 15 && fields >> f; ++i) {
    if (i == 14) utime = std::stoull(f);
    if (i == 15) stime = std::stoull(f);
  }
  return static_cast<double>(utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

/// A "VmRSS:" / "VmHWM:" line of /proc/PID/status, bytes; 0 if missing.
uint64_t pid_status_bytes(int pid, const std::string& key) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(key, 0) == 0) return std::stoull(line.substr(key.size())) * 1024;  // kB
  return 0;
}

double servers_cpu(const std::vector<int>& pids) {
  double sum = 0;
  for (int pid : pids) sum += pid_cpu_seconds(pid);
  return sum;
}

uint64_t servers_bytes(const std::vector<int>& pids, const std::string& key) {
  uint64_t sum = 0;
  for (int pid : pids) sum += pid_status_bytes(pid, key);
  return sum;
}

double now_seconds() { return std::chrono::duration<double>(Clock::now() - origin()).count(); }

Fingerprint fingerprint(const JobResult& r) {
  Fingerprint f;
  f.polylines = r.num_polylines;
  f.closed = r.closed_polylines;
  f.points = r.points;
  f.bands = r.bands.size();
  for (const TriangleMesh& b : r.bands) f.band_faces += b.num_faces();
  uint64_t h = kFnvOffset;
  for (const Polyline& p : r.polylines) {
    uint32_t head[2] = {p.iso, p.closed ? 1u : 0u};
    fnv(h, head, sizeof head);
    // Exact bits: the server's output is deterministic, on every replica.
    fnv(h, p.points.data(), p.points.size() * sizeof(Vec3));
  }
  f.hash = h;
  return f;
}

Workload::Workload(std::vector<PreparedEntry> entries)
    : entries_(std::move(entries)), reference_(entries_.size()) {
  double sum = 0;
  for (const PreparedEntry& e : entries_) cumulative_.push_back(sum += e.entry.weight);
  for (double& c : cumulative_) c /= sum;
}

size_t Workload::pick(double u) const {
  auto it = std::upper_bound(cumulative_.begin(), cumulative_.end(), u);
  return std::min<size_t>(static_cast<size_t>(it - cumulative_.begin()), entries_.size() - 1);
}

JobRequest Workload::request(size_t i) const {
  const PreparedEntry& p = entries_[i];
  const MixEntry& e = p.entry;
  JobRequest job;
  if (p.mesh_id.empty())
    job.mesh = p.mesh.get();
  else
    job.mesh_id = p.mesh_id;
  job.mesh_name = e.mesh;
  job.field.kind = FieldSpec::Kind::expression;
  job.field.expression = e.field;
  job.isovalues = e.isovalues;
  job.method = e.method;
  job.samples = e.samples;
  job.plm_subdivisions = e.plm_subdivisions;
  job.tolerance = e.tolerance;
  job.normalize = e.normalize;
  job.want_polylines = e.polylines;
  job.want_cut = e.cut;
  return job;
}

bool Workload::check(size_t i, const Fingerprint& f) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!reference_[i]) {
    reference_[i] = f;
    return true;
  }
  return *reference_[i] == f;
}

namespace {

/// State shared by a level's threads.
struct LevelState {
  Client& client;
  Workload& workload;
  const LevelSpec& spec;
  std::vector<JobRequest> requests;  // One per entry, shared read-only by every call.
  double measure_begin = 0, end_time = 0;
  std::stop_source cancel;
  std::atomic<bool> stop_issuing{false};
  std::atomic<uint64_t> late{0}, cancelled{0};
  std::mutex messages_mutex;
  std::vector<std::pair<absl::StatusCode, std::string>> first_messages;
  std::mutex peers_mutex;
  std::vector<std::string> peers;

  int32_t peer_index(const std::string& peer) {
    if (peer.empty()) return -1;
    std::lock_guard<std::mutex> lock(peers_mutex);
    for (size_t i = 0; i < peers.size(); ++i)
      if (peers[i] == peer) return static_cast<int32_t>(i);
    peers.push_back(peer);
    return static_cast<int32_t>(peers.size() - 1);
  }

  LevelState(Client& c, Workload& w, const LevelSpec& s) : client(c), workload(w), spec(s) {
    for (size_t i = 0; i < w.entries().size(); ++i) requests.push_back(w.request(i));
  }

  /// Runs one job and appends its sample (unless we cancelled it at the
  /// end). Returns its status code.
  absl::StatusCode run_job(size_t entry, double intended, std::vector<Sample>& out) {
    Sample s;
    s.entry = static_cast<uint32_t>(entry);
    s.intended = intended;
    s.start = now_seconds();
    s.warmup = intended < measure_begin;
    absl::StatusOr<JobResult> r = client.run(requests[entry], {}, cancel.get_token());
    s.latency = now_seconds() - s.start;
    if (r.ok()) {
      s.faces = r->num_faces;
      s.attempts = r->wire.attempts;
      s.bytes_sent = r->wire.bytes_sent;
      s.bytes_received = r->wire.bytes_received;
      s.peer = peer_index(r->peer);
      s.polylines = r->num_polylines;
      s.points = r->points;
      if (r->wire.seconds_to_first_result > 0) s.to_first_result = r->wire.seconds_to_first_result;
      if (spec.verify) s.mismatch = !workload.check(entry, fingerprint(*r));
    } else {
      s.code = r.status().code();
      if (s.code == absl::StatusCode::kCancelled && cancel.stop_requested()) {
        ++cancelled;
        return s.code;
      }
      std::lock_guard<std::mutex> lock(messages_mutex);
      bool known = false;
      for (auto& [code, msg] : first_messages) known = known || code == s.code;
      if (!known) first_messages.emplace_back(s.code, std::string(r.status().message()));
    }
    if (!s.warmup && spec.rate > 0 && s.start - s.intended > spec.late_seconds) ++late;
    out.push_back(s);
    return s.code;
  }
};

/// Waits for `done` to turn true; past end_time + grace (or on SIGINT)
/// stops the level and cancels the jobs in flight.
template <class Done>
void supervise(LevelState& st, Done done, bool& interrupted) {
  while (!done()) {
    const double t = now_seconds();
    if (g_interrupted.load()) interrupted = true;
    if (interrupted || t > st.end_time + st.spec.grace_seconds) {
      st.stop_issuing = true;
      st.cancel.request_stop();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

void run_closed(LevelState& st, std::vector<std::vector<Sample>>& per_thread, bool& interrupted) {
  const LevelSpec& spec = st.spec;
  std::atomic<uint64_t> issued{0};
  std::atomic<int> running{spec.concurrency};
  per_thread.resize(spec.concurrency);
  std::vector<std::jthread> workers;
  for (int w = 0; w < spec.concurrency; ++w) {
    workers.emplace_back([&, w] {
      std::mt19937_64 rng(spec.seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(w));
      std::uniform_real_distribution<double> unit(0.0, 1.0);
      while (!st.stop_issuing.load()) {
        const double t = now_seconds();
        if (t >= st.end_time) break;
        if (t >= st.measure_begin && spec.requests > 0 && issued.fetch_add(1) >= spec.requests) break;
        const absl::StatusCode code = st.run_job(st.workload.pick(unit(rng)), t, per_thread[w]);
        if (code == absl::StatusCode::kResourceExhausted && spec.shed_backoff_seconds > 0) {
          const double until = now_seconds() + spec.shed_backoff_seconds;
          while (!st.stop_issuing.load() && now_seconds() < until)
            std::this_thread::sleep_for(std::chrono::microseconds(
                static_cast<int64_t>(std::min(0.02, std::max(0.0, until - now_seconds())) * 1e6)));
        }
      }
      --running;
    });
  }
  supervise(st, [&] { return running.load() == 0; }, interrupted);
}

void run_open(LevelState& st, std::vector<std::vector<Sample>>& per_thread, bool& interrupted,
              uint64_t& dropped) {
  const LevelSpec& spec = st.spec;
  struct Slot {
    double intended;
    size_t entry;
  };
  std::mutex mutex;
  std::condition_variable cv;
  std::deque<Slot> queue;
  int busy = 0;
  bool closed = false;
  std::atomic<int> running{spec.max_outstanding};
  per_thread.resize(spec.max_outstanding);
  std::vector<std::jthread> workers;
  for (int w = 0; w < spec.max_outstanding; ++w) {
    workers.emplace_back([&, w] {
      for (;;) {
        Slot slot;
        {
          std::unique_lock<std::mutex> lock(mutex);
          cv.wait(lock, [&] { return closed || !queue.empty(); });
          if (queue.empty()) break;
          slot = queue.front();
          queue.pop_front();
          ++busy;
        }
        st.run_job(slot.entry, slot.intended, per_thread[w]);
        std::lock_guard<std::mutex> lock(mutex);
        --busy;
      }
      --running;
    });
  }

  // The schedule, on this thread: slot k at origin + k / rate (or Poisson).
  std::mt19937_64 rng(spec.seed * 0x9E3779B97F4A7C15ull);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::exponential_distribution<double> gap(spec.rate);
  uint64_t measured = 0;
  double next = now_seconds();
  for (;;) {
    if (g_interrupted.load()) {
      interrupted = true;
      break;
    }
    if (next >= st.end_time) break;
    const bool warm = next < st.measure_begin;
    if (!warm && spec.requests > 0 && measured >= spec.requests) break;
    std::this_thread::sleep_until(to_time_point(next));
    const size_t entry = st.workload.pick(unit(rng));
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (busy + static_cast<int>(queue.size()) < spec.max_outstanding) {
        queue.push_back({next, entry});
        cv.notify_one();
      } else if (!warm) {
        ++dropped;
      }
    }
    if (!warm) ++measured;
    next += spec.poisson ? gap(rng) : 1.0 / spec.rate;
  }
  {
    std::lock_guard<std::mutex> lock(mutex);
    closed = true;
    if (interrupted) queue.clear();
  }
  cv.notify_all();
  // The schedule is over: the grace period counts from now.
  st.end_time = std::min(st.end_time, now_seconds());
  supervise(st, [&] { return running.load() == 0; }, interrupted);
}

}  // namespace

LevelResult run_level(Client& client, Workload& workload, const LevelSpec& spec) {
  LevelResult res;
  res.spec = spec;
  LevelState st(client, workload, spec);
  const double cpu_start = process_cpu_seconds();
  const double server_cpu_start = servers_cpu(spec.server_pids);
  std::atomic<bool> level_done{false};
  std::jthread sampler;
  if (!spec.server_pids.empty())
    sampler = std::jthread([&] {
      while (!level_done.load()) {
        res.server_peak_rss = std::max(res.server_peak_rss, servers_bytes(spec.server_pids, "VmRSS:"));
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
    });
  res.origin = now_seconds();
  res.measure_begin = st.measure_begin = res.origin + spec.warmup_seconds;
  st.end_time = spec.duration_seconds > 0 ? res.measure_begin + spec.duration_seconds
                                          : std::numeric_limits<double>::infinity();
  std::vector<std::vector<Sample>> per_thread;
  if (spec.rate > 0)
    run_open(st, per_thread, res.interrupted, res.dropped);
  else
    run_closed(st, per_thread, res.interrupted);

  for (auto& v : per_thread) res.samples.insert(res.samples.end(), v.begin(), v.end());
  std::sort(res.samples.begin(), res.samples.end(),
            [](const Sample& a, const Sample& b) { return a.start < b.start; });
  res.measure_end = res.measure_begin;
  for (const Sample& s : res.samples)
    if (!s.warmup) res.measure_end = std::max(res.measure_end, s.start + s.latency);
  res.client_cpu_seconds = process_cpu_seconds() - cpu_start;
  level_done = true;
  if (sampler.joinable()) sampler.join();
  if (!spec.server_pids.empty()) {
    res.server_cpu_seconds = servers_cpu(spec.server_pids) - server_cpu_start;
    res.server_vm_hwm = servers_bytes(spec.server_pids, "VmHWM:");
  }
  res.late = st.late.load();
  res.cancelled_at_end = st.cancelled.load();
  res.first_messages = std::move(st.first_messages);
  res.peers = std::move(st.peers);
  return res;
}

}  // namespace isoslice::load
