// isoslice-load: a load tester for isoslice servers, modelled on ghz and
// perf_analyzer. It sends a mix of jobs through the client library (so a
// target of several addresses is balanced with round_robin), closed loop
// (N workers) or open loop (a fixed rate), at one or several levels, and
// reports throughput, latency percentiles, time to first result and errors
// by status code as a table, JSON, CSV and a PNG plot.
//
// Exit codes: 0 the load ran; 2 bad flags, config or meshes, or a probe job
// (one per mix entry, before the load) refused as invalid; 1 the servers
// cannot be reached, a mesh cannot be uploaded, or a probe fails otherwise. Errors are one line on
// stderr, prefixed "isoslice-load: error: ".
#include <chrono>
#include <csignal>
#include <cstdio>
#include <exception>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "client/client.h"
#include "client/load/load_config.h"
#include "client/load/report.h"
#include "client/load/runner.h"
#include "core/errors.h"

namespace isoslice::load {
namespace {

/// Setup failed on the servers' side (exit code 1).
class RemoteError : public std::runtime_error {
 public:
  explicit RemoteError(const std::string& what) : std::runtime_error(what) {}
};

void on_sigint(int) {
  // A second Ctrl-C kills as usual.
  if (g_interrupted.exchange(true)) std::_Exit(130);
}

ClientOptions client_options(const LoadOptions& o, const std::string& target) {
  ClientOptions c;
  c.target = target;
  c.tls = o.tls;
  c.tls_root_ca_file = o.tls_ca;
  c.tls_cert_file = o.tls_cert;
  c.tls_key_file = o.tls_key;
  c.tls_server_name = o.tls_server_name;
  c.token = o.token;
  c.deadline_seconds = o.timeout_seconds;
  c.max_attempts = o.max_attempts;
  c.f32_positions = o.f32_positions;
  return c;
}

/// The target's addresses one by one, to upload a mesh to each replica: a
/// cached mesh lives on the server that received it, and round_robin would
/// send the upload to only one of them. A single entry (or a DNS name, or a
/// URI) stays whole.
std::vector<std::string> split_target(const std::string& target) {
  std::string prefix, list = target;
  for (const char* scheme : {"ipv4:", "ipv6:"})
    if (target.rfind(scheme, 0) == 0) {
      prefix = scheme;
      list = target.substr(prefix.size());
    }
  if (prefix.empty() && (target.find("://") != std::string::npos || target.rfind("unix:", 0) == 0)) return {target};
  std::vector<std::string> out;
  size_t start = 0;
  for (;;) {
    size_t comma = list.find(',', start);
    std::string one = list.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (!one.empty()) out.push_back(prefix + one);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

std::string status_text(const absl::Status& s) {
  return absl::StatusCodeToString(s.code()) + ": " + std::string(s.message());
}

int run(int argc, char** argv) {
  now_seconds();  // the run's origin
  std::optional<LoadOptions> parsed = parse_command_line(argc, argv);
  if (!parsed) return 0;
  const LoadOptions& o = *parsed;
  auto progress = [&](const std::string& line) {
    if (!o.quiet) std::cerr << "isoslice-load: " << line << std::endl;
  };

  // The mix, with each distinct mesh made once.
  std::vector<MixEntry> mix = o.config.empty() ? std::vector<MixEntry>{o.single} : read_mix_config(o.config);
  std::map<std::string, std::shared_ptr<const TriangleMesh>> meshes;
  std::vector<PreparedEntry> prepared;
  for (const MixEntry& e : mix) {
    auto& m = meshes[e.mesh];
    if (!m) {
      try {
        m = std::make_shared<const TriangleMesh>(make_load_mesh(e.mesh));
      } catch (const InvalidInput& ex) {
        throw UsageError(std::string("mesh ") + e.mesh + ": " + ex.what());
      } catch (const IoError& ex) {
        throw UsageError(std::string("mesh ") + e.mesh + ": " + ex.what());
      }
      if (m->num_faces() == 0) throw UsageError("mesh " + e.mesh + " has no faces");
    }
    PreparedEntry p;
    p.entry = e;
    p.mesh = m;
    p.faces = m->num_faces();
    p.vertices = m->num_vertices();
    prepared.push_back(std::move(p));
  }

  Client client(client_options(o, o.target));
  if (!client.status().ok()) {
    if (client.status().code() == absl::StatusCode::kInvalidArgument) throw UsageError(status_text(client.status()));
    throw RemoteError(status_text(client.status()));
  }
  {
    ClientOptions probe_opts = client_options(o, o.target);
    probe_opts.deadline_seconds = 10;
    Client probe(probe_opts);
    absl::StatusOr<bool> serving = probe.health();
    if (!serving.ok()) throw RemoteError("cannot reach " + o.target + ": " + status_text(serving.status()));
    if (!*serving) throw RemoteError(o.target + " is NOT_SERVING");
  }

  // Uploads for reuse=1, once per mesh and address.
  const double upload_start = now_seconds();
  std::map<std::string, std::string> mesh_ids;
  std::vector<std::string> addresses = split_target(o.target);
  for (PreparedEntry& p : prepared) {
    if (!p.entry.reuse) continue;
    auto it = mesh_ids.find(p.entry.mesh);
    if (it == mesh_ids.end()) {
      std::string id;
      for (const std::string& address : addresses) {
        Client one(client_options(o, address));
        absl::StatusOr<UploadResult> up = one.upload_mesh(*p.mesh, p.entry.mesh);
        if (!up.ok())
          throw RemoteError("upload of " + p.entry.mesh + " to " + address + ": " + status_text(up.status()));
        if (!id.empty() && id != up->mesh_id)
          throw RemoteError("replicas disagree on the id of " + p.entry.mesh + ": " + id + " vs " + up->mesh_id);
        id = up->mesh_id;
      }
      progress("uploaded " + p.entry.mesh + " to " + std::to_string(addresses.size()) + " address(es): " + id);
      it = mesh_ids.emplace(p.entry.mesh, id).first;
    }
    p.mesh_id = it->second;
  }
  const double upload_seconds = now_seconds() - upload_start;
  Workload workload(std::move(prepared));

  // One job per entry before the load: a mix the server refuses (a typo in
  // an expression, a mesh over a cap) fails here, once, instead of as a
  // level full of errors. With --verify its result becomes the reference.
  if (!o.no_probe)
    for (size_t i = 0; i < workload.entries().size(); ++i) {
      const std::string label = workload.entries()[i].entry.label();
      const JobRequest job = workload.request(i);
      absl::StatusOr<JobResult> r;
      for (int attempt = 0; attempt < 20; ++attempt) {
        r = client.run(job);
        // Busy (another load on the same server): wait for a free slot.
        if (r.ok() || r.status().code() != absl::StatusCode::kResourceExhausted ||
            r.status().message().find("max_concurrent_jobs") == std::string_view::npos)
          break;
        std::this_thread::sleep_for(std::chrono::milliseconds(250));
      }
      if (!r.ok()) {
        const std::string what = "mix entry '" + label + "': the probe job failed: " + status_text(r.status());
        switch (r.status().code()) {
          case absl::StatusCode::kInvalidArgument:
          case absl::StatusCode::kNotFound:
          case absl::StatusCode::kOutOfRange:
          case absl::StatusCode::kFailedPrecondition:
          case absl::StatusCode::kResourceExhausted: throw UsageError(what);
          default: throw RemoteError(what);
        }
      }
      if (o.verify) workload.check(i, fingerprint(*r));
      char line[300];
      std::snprintf(line, sizeof line, "probe %s: %llu polylines, %llu points, %.1f ms", label.c_str(),
                    static_cast<unsigned long long>(r->num_polylines), static_cast<unsigned long long>(r->points),
                    r->wire.seconds_total * 1e3);
      progress(line);
    }

  std::signal(SIGINT, on_sigint);

  const bool open = o.rate > 0;
  std::vector<double> levels = o.sweep;
  if (levels.empty()) levels.push_back(open ? o.rate : o.concurrency);
  std::vector<LevelResult> results;
  std::vector<LevelSummary> summaries;
  for (double level : levels) {
    LevelSpec spec;
    if (open) {
      spec.rate = level;
      char label[32];
      std::snprintf(label, sizeof label, "r=%g", level);
      spec.label = label;
    } else {
      spec.concurrency = static_cast<int>(level);
      spec.label = "c=" + std::to_string(spec.concurrency);
    }
    spec.max_outstanding = o.max_outstanding;
    spec.poisson = o.poisson;
    spec.late_seconds = o.late_ms / 1e3;
    spec.warmup_seconds = o.warmup_seconds;
    spec.duration_seconds = o.duration_seconds;
    spec.requests = o.requests;
    spec.grace_seconds = o.grace_seconds;
    spec.shed_backoff_seconds = o.shed_backoff_ms / 1e3;
    spec.verify = o.verify;
    spec.seed = o.seed;
    spec.server_pids = o.server_pids;
    progress(spec.label + ": running");
    results.push_back(run_level(client, workload, spec));
    summaries.push_back(summarize(results.back(), workload));
    const LevelSummary& s = summaries.back();
    char line[200];
    std::snprintf(line, sizeof line, "%s: %llu jobs, %.2f jobs/s, p99 %.2f ms, %llu errors (%llu shed)",
                  s.label.c_str(), static_cast<unsigned long long>(s.jobs), s.jobs_per_second,
                  s.latency.p99 * 1e3, static_cast<unsigned long long>(s.errors),
                  static_cast<unsigned long long>(s.shed));
    progress(line);
    if (g_interrupted) break;
  }

  RunInfo info;
  info.target = o.target;
  info.mode = open ? "open loop" : "closed loop";
  info.options = &o;
  info.workload = &workload;
  info.upload_seconds = upload_seconds;
  print_report(std::cout, info, summaries);
  std::cout.flush();

  auto write_text = [](const std::string& flag, const std::string& path, const std::string& text) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out << text;
    if (!out) throw IoError(flag + ": cannot write " + path);
  };
  if (!o.json.empty()) write_text("--json", o.json, report_json(info, summaries));
  if (!o.csv.empty()) write_text("--csv", o.csv, samples_csv(results, workload));
  if (!o.plot.empty()) {
    std::string what = workload.entries().size() == 1 ? workload.entries()[0].entry.label()
                                                        : std::to_string(workload.entries().size()) + "-entry mix";
    write_latency_plot(o.plot, "isoslice-load: " + what + " against " + o.target + ", " + info.mode, results,
                       summaries);
  }
  return 0;
}

}  // namespace
}  // namespace isoslice::load

int main(int argc, char** argv) {
  using namespace isoslice::load;
  try {
    return run(argc, argv);
  } catch (const UsageError& e) {
    std::fprintf(stderr, "isoslice-load: error: %s\n", e.what());
    return 2;
  } catch (const isoslice::IoError& e) {
    std::fprintf(stderr, "isoslice-load: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "isoslice-load: error: %s\n", e.what());
    return 1;
  }
}
