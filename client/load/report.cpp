#include "client/load/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <sstream>

#include "absl/status/status.h"

namespace isoslice::load {
namespace {

std::string code_name(absl::StatusCode code) { return absl::StatusCodeToString(code); }

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

/// Milliseconds with three significant digits or so.
std::string ms(double seconds) {
  const double v = seconds * 1e3;
  if (v < 10) return fmt("%.2f", v);
  if (v < 100) return fmt("%.1f", v);
  return fmt("%.0f", v);
}

std::string rate_text(double v) {
  if (v < 10) return fmt("%.2f", v);
  if (v < 1000) return fmt("%.1f", v);
  return fmt("%.0f", v);
}

std::string json_string(std::string_view s) {
  std::string out = "\"";
  for (char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20)
          out += fmt("\\u%04x", static_cast<unsigned char>(c));
        else
          out += c;
    }
  }
  return out + "\"";
}

std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

std::string json_distribution(const Distribution& d) {
  std::ostringstream o;
  o << "{\"count\": " << d.count << ", \"min\": " << json_number(d.min) << ", \"mean\": " << json_number(d.mean)
    << ", \"p50\": " << json_number(d.p50) << ", \"p90\": " << json_number(d.p90)
    << ", \"p99\": " << json_number(d.p99) << ", \"p999\": " << json_number(d.p999)
    << ", \"max\": " << json_number(d.max) << "}";
  return o.str();
}

std::string with_thousands(uint64_t n) {
  const std::string digits = std::to_string(n);
  std::string s;
  for (size_t i = 0; i < digits.size(); ++i) {
    if (i > 0 && (digits.size() - i) % 3 == 0) s += ',';
    s += digits[i];
  }
  return s;
}

}  // namespace

double percentile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return 0;
  const double rank = std::ceil(q * static_cast<double>(sorted.size()));
  const size_t i = rank < 1 ? 0 : static_cast<size_t>(rank) - 1;
  return sorted[std::min(i, sorted.size() - 1)];
}

Distribution distribution(std::vector<double> v) {
  Distribution d;
  if (v.empty()) return d;
  std::sort(v.begin(), v.end());
  d.count = v.size();
  d.min = v.front();
  d.max = v.back();
  d.mean = std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
  d.p50 = percentile(v, 0.50);
  d.p90 = percentile(v, 0.90);
  d.p99 = percentile(v, 0.99);
  d.p999 = percentile(v, 0.999);
  return d;
}

LevelSummary summarize(const LevelResult& level, const Workload& workload) {
  LevelSummary s;
  const LevelSpec& spec = level.spec;
  s.label = spec.label;
  s.concurrency = spec.rate > 0 ? 0 : spec.concurrency;
  s.rate = spec.rate;
  s.seconds = level.measure_end - level.measure_begin;
  s.dropped = level.dropped;
  s.late = level.late;
  s.cancelled_at_end = level.cancelled_at_end;
  s.interrupted = level.interrupted;
  const double wall = level.measure_end - level.origin;
  if (wall > 0) s.client_cpu_cores = level.client_cpu_seconds / wall;
  s.server_watched = !spec.server_pids.empty();
  if (wall > 0) s.server_cpu_cores = level.server_cpu_seconds / wall;
  s.server_peak_rss = level.server_peak_rss;
  s.server_vm_hwm = level.server_vm_hwm;
  const size_t n_entries = workload.entries().size();
  std::vector<std::vector<double>> entry_latency(n_entries);
  std::vector<uint64_t> entry_errors(n_entries, 0);
  std::vector<double> latency, first, intended;
  uint64_t faces = 0, sent = 0, received = 0;
  for (const Sample& x : level.samples) {
    if (x.warmup) {
      ++s.warmup_jobs;
      continue;
    }
    ++s.jobs;
    sent += x.bytes_sent;
    received += x.bytes_received;
    if (x.code != absl::StatusCode::kOk || x.mismatch) {
      ++s.errors;
      ++entry_errors[x.entry];
      if (x.mismatch) {
        ++s.mismatches;
        ++s.errors_by_code["MISMATCH"];
      } else {
        ++s.errors_by_code[code_name(x.code)];
        if (x.code == absl::StatusCode::kResourceExhausted) ++s.shed;
      }
      continue;
    }
    ++s.ok;
    if (x.peer >= 0) ++s.ok_by_peer[level.peers[static_cast<size_t>(x.peer)]];
    if (x.attempts > 1) ++s.retried;
    faces += x.faces;
    latency.push_back(x.latency);
    entry_latency[x.entry].push_back(x.latency);
    if (x.to_first_result >= 0) first.push_back(x.to_first_result);
    if (spec.rate > 0) intended.push_back(x.start + x.latency - x.intended);
  }
  for (const auto& [code, msg] : level.first_messages) s.error_messages[code_name(code)] = msg;
  if (s.mismatches) s.error_messages["MISMATCH"] = "result differs from the first result of its mix entry";
  if (s.seconds > 0) {
    s.jobs_per_second = static_cast<double>(s.ok) / s.seconds;
    s.faces_per_second = static_cast<double>(faces) / s.seconds;
    s.mb_sent_per_second = static_cast<double>(sent) / 1e6 / s.seconds;
    s.mb_received_per_second = static_cast<double>(received) / 1e6 / s.seconds;
  }
  s.latency = distribution(std::move(latency));
  s.to_first_result = distribution(std::move(first));
  s.from_intended = distribution(std::move(intended));
  if (n_entries > 1)
    for (size_t i = 0; i < n_entries; ++i) {
      LevelSummary::Entry e;
      e.label = workload.entries()[i].entry.label();
      e.ok = entry_latency[i].size();
      e.errors = entry_errors[i];
      e.latency = distribution(std::move(entry_latency[i]));
      s.entries.push_back(std::move(e));
    }
  return s;
}

void print_report(std::ostream& out, const RunInfo& info, const std::vector<LevelSummary>& levels) {
  const LoadOptions& o = *info.options;
  const bool open = o.rate > 0;
  out << "isoslice-load  target " << info.target << "  " << info.mode;
  if (open) out << (o.poisson ? ", Poisson arrivals" : ", even arrivals") << ", at most " << o.max_outstanding
                << " in flight";
  out << "\n";
  out << "per level: ";
  if (o.duration_seconds > 0) out << fmt("%g", o.duration_seconds) << " s";
  if (o.duration_seconds > 0 && o.requests > 0) out << " or ";
  if (o.requests > 0) out << o.requests << " jobs";
  out << " after " << fmt("%g", o.warmup_seconds) << " s warmup" << (o.verify ? ", results verified" : "");
  if (o.shed_backoff_ms > 0 && !open) out << ", " << fmt("%g", o.shed_backoff_ms) << " ms pause after a shed job";
  out << "\n";
  out << "mix:\n";
  for (const PreparedEntry& p : info.workload->entries()) {
    out << "  " << p.entry.label() << "  (" << with_thousands(p.faces) << " faces, "
        << (p.mesh_id.empty() ? "streamed" : "uploaded once") << ", weight " << fmt("%g", p.entry.weight) << ")\n";
  }
  out << "\n";

  char line[512];
  if (open)
    std::snprintf(line, sizeof line, "%-8s %8s %8s %7s %6s ", "level", "offered", "dropped", "late", "jobs");
  else
    std::snprintf(line, sizeof line, "%-8s %6s ", "level", "jobs");
  out << line;
  std::snprintf(line, sizeof line, "%8s %9s %7s %7s %7s %7s %7s %7s %7s %7s %7s %7s %6s %6s\n", "jobs/s",
                "Mfaces/s", "MB/s", "p50", "p90", "p99", "p99.9", "min", "mean", "max", "ttfr50", "ttfr99",
                "shed", "errors");
  out << line;
  for (const LevelSummary& s : levels) {
    if (open)
      std::snprintf(line, sizeof line, "%-8s %8s %8llu %7llu %6llu ", s.label.c_str(), rate_text(s.rate).c_str(),
                    static_cast<unsigned long long>(s.dropped), static_cast<unsigned long long>(s.late),
                    static_cast<unsigned long long>(s.jobs));
    else
      std::snprintf(line, sizeof line, "%-8s %6llu ", s.label.c_str(), static_cast<unsigned long long>(s.jobs));
    out << line;
    const Distribution& l = s.latency;
    const Distribution& f = s.to_first_result;
    auto lat = [&](double v, uint64_t count) { return count ? ms(v) : std::string("-"); };
    std::snprintf(line, sizeof line, "%8s %9s %7s %7s %7s %7s %7s %7s %7s %7s %7s %7s %6llu %6llu%s\n",
                  rate_text(s.jobs_per_second).c_str(), fmt("%.3f", s.faces_per_second / 1e6).c_str(),
                  rate_text(s.mb_sent_per_second + s.mb_received_per_second).c_str(), lat(l.p50, l.count).c_str(),
                  lat(l.p90, l.count).c_str(), lat(l.p99, l.count).c_str(), lat(l.p999, l.count).c_str(),
                  lat(l.min, l.count).c_str(), lat(l.mean, l.count).c_str(), lat(l.max, l.count).c_str(),
                  lat(f.p50, f.count).c_str(), lat(f.p99, f.count).c_str(),
                  static_cast<unsigned long long>(s.shed), static_cast<unsigned long long>(s.errors),
                  s.interrupted ? "  (interrupted)" : "");
    out << line;
  }
  out << "latency in ms over successful jobs (run() call to return); ttfr = time to the first result "
         "message; MB/s = sent + received (10^6 bytes)\n";
  out << "load generator CPU (cores):";
  for (const LevelSummary& s : levels) out << "  " << s.label << " " << fmt("%.2f", s.client_cpu_cores);
  out << "\n";
  if (!levels.empty() && levels.front().server_watched) {
    out << "server CPU (cores) / peak RSS / VmHWM (MB):";
    for (const LevelSummary& s : levels)
      out << "  " << s.label << " " << fmt("%.2f", s.server_cpu_cores) << " / "
          << fmt("%.0f", static_cast<double>(s.server_peak_rss) / 1e6) << " / "
          << fmt("%.0f", static_cast<double>(s.server_vm_hwm) / 1e6);
    out << "\n";
  }

  bool any_errors = false;
  for (const LevelSummary& s : levels) any_errors = any_errors || !s.errors_by_code.empty();
  if (any_errors) {
    out << "\nerrors by status code:\n";
    for (const LevelSummary& s : levels)
      for (const auto& [code, n] : s.errors_by_code) {
        out << "  " << s.label << "  " << code << (code == "RESOURCE_EXHAUSTED" ? " (shed)" : "") << ": " << n;
        auto m = s.error_messages.find(code);
        if (m != s.error_messages.end()) out << "  \"" << m->second.substr(0, 160) << "\"";
        out << "\n";
      }
  }
  bool any_extra = false;
  for (const LevelSummary& s : levels) any_extra = any_extra || s.retried || s.cancelled_at_end;
  if (any_extra) {
    out << "\n";
    for (const LevelSummary& s : levels) {
      if (s.retried) out << "  " << s.label << "  " << s.retried << " jobs succeeded after a retry\n";
      if (s.cancelled_at_end)
        out << "  " << s.label << "  " << s.cancelled_at_end
            << " jobs in flight at the end were cancelled (" << (s.interrupted ? "interrupt" : "--grace")
            << "); not counted\n";
    }
  }
  bool several_peers = false;
  for (const LevelSummary& s : levels) several_peers = several_peers || s.ok_by_peer.size() > 1;
  if (several_peers) {
    out << "\nsuccessful jobs by server:\n";
    for (const LevelSummary& s : levels) {
      out << "  " << s.label;
      for (const auto& [peer, n] : s.ok_by_peer) out << "  " << peer << " " << n;
      out << "\n";
    }
  }
  bool per_entry = false;
  for (const LevelSummary& s : levels) per_entry = per_entry || !s.entries.empty();
  if (per_entry) {
    out << "\nper mix entry (ok, errors, latency p50 / p99 ms):\n";
    for (const LevelSummary& s : levels)
      for (const LevelSummary::Entry& e : s.entries)
        out << "  " << s.label << "  " << e.label << ": " << e.ok << " ok, " << e.errors << " errors, "
            << (e.latency.count ? ms(e.latency.p50) + " / " + ms(e.latency.p99) : std::string("-")) << "\n";
  }
}

std::string report_json(const RunInfo& info, const std::vector<LevelSummary>& levels) {
  const LoadOptions& o = *info.options;
  std::ostringstream j;
  j << "{\n";
  j << "  \"tool\": \"isoslice-load\",\n";
  j << "  \"target\": " << json_string(info.target) << ",\n";
  j << "  \"mode\": " << json_string(o.rate > 0 ? "open" : "closed") << ",\n";
  j << "  \"duration_seconds\": " << json_number(o.duration_seconds) << ",\n";
  j << "  \"requests\": " << o.requests << ",\n";
  j << "  \"warmup_seconds\": " << json_number(o.warmup_seconds) << ",\n";
  j << "  \"verify\": " << (o.verify ? "true" : "false") << ",\n";
  j << "  \"upload_seconds\": " << json_number(info.upload_seconds) << ",\n";
  j << "  \"mix\": [";
  const auto& entries = info.workload->entries();
  for (size_t i = 0; i < entries.size(); ++i) {
    const PreparedEntry& p = entries[i];
    const MixEntry& e = p.entry;
    j << (i ? ",\n    " : "\n    ") << "{\"label\": " << json_string(e.label()) << ", \"mesh\": " << json_string(e.mesh)
      << ", \"faces\": " << p.faces << ", \"vertices\": " << p.vertices << ", \"field\": " << json_string(e.field)
      << ", \"isovalues\": [";
    for (size_t k = 0; k < e.isovalues.size(); ++k) j << (k ? ", " : "") << json_number(e.isovalues[k]);
    j << "], \"method\": " << json_string(e.method == IsolineMethod::plm ? "plm" : "power");
    if (e.samples) j << ", \"samples\": " << *e.samples;
    if (e.plm_subdivisions) j << ", \"subdivisions\": " << *e.plm_subdivisions;
    j << ", \"normalize\": " << (e.normalize ? "true" : "false") << ", \"cut\": " << (e.cut ? "true" : "false")
      << ", \"polylines\": " << (e.polylines ? "true" : "false") << ", \"weight\": " << json_number(e.weight)
      << ", \"mesh_id\": " << json_string(p.mesh_id) << "}";
  }
  j << "\n  ],\n";
  j << "  \"levels\": [";
  for (size_t i = 0; i < levels.size(); ++i) {
    const LevelSummary& s = levels[i];
    j << (i ? ",\n" : "\n") << "    {\n";
    j << "      \"label\": " << json_string(s.label) << ",\n";
    if (s.rate > 0)
      j << "      \"rate\": " << json_number(s.rate) << ",\n";
    else
      j << "      \"concurrency\": " << s.concurrency << ",\n";
    j << "      \"seconds\": " << json_number(s.seconds) << ",\n";
    j << "      \"jobs\": " << s.jobs << ",\n";
    j << "      \"ok\": " << s.ok << ",\n";
    j << "      \"errors\": " << s.errors << ",\n";
    j << "      \"shed\": " << s.shed << ",\n";
    j << "      \"mismatches\": " << s.mismatches << ",\n";
    j << "      \"retried\": " << s.retried << ",\n";
    if (s.rate > 0) {
      j << "      \"dropped\": " << s.dropped << ",\n";
      j << "      \"late\": " << s.late << ",\n";
    }
    j << "      \"cancelled_at_end\": " << s.cancelled_at_end << ",\n";
    j << "      \"warmup_jobs\": " << s.warmup_jobs << ",\n";
    j << "      \"interrupted\": " << (s.interrupted ? "true" : "false") << ",\n";
    j << "      \"client_cpu_cores\": " << json_number(s.client_cpu_cores) << ",\n";
    if (s.server_watched)
      j << "      \"server\": {\"cpu_cores\": " << json_number(s.server_cpu_cores)
        << ", \"peak_rss_bytes\": " << s.server_peak_rss << ", \"vm_hwm_bytes\": " << s.server_vm_hwm << "},\n";
    j << "      \"jobs_per_second\": " << json_number(s.jobs_per_second) << ",\n";
    j << "      \"faces_per_second\": " << json_number(s.faces_per_second) << ",\n";
    j << "      \"mb_sent_per_second\": " << json_number(s.mb_sent_per_second) << ",\n";
    j << "      \"mb_received_per_second\": " << json_number(s.mb_received_per_second) << ",\n";
    j << "      \"latency_seconds\": " << json_distribution(s.latency) << ",\n";
    j << "      \"first_result_seconds\": " << json_distribution(s.to_first_result) << ",\n";
    if (s.rate > 0) j << "      \"from_slot_seconds\": " << json_distribution(s.from_intended) << ",\n";
    j << "      \"errors_by_code\": {";
    size_t k = 0;
    for (const auto& [code, n] : s.errors_by_code) j << (k++ ? ", " : "") << json_string(code) << ": " << n;
    j << "},\n";
    j << "      \"error_messages\": {";
    k = 0;
    for (const auto& [code, m] : s.error_messages) j << (k++ ? ", " : "") << json_string(code) << ": " << json_string(m);
    j << "},\n";
    j << "      \"ok_by_peer\": {";
    k = 0;
    for (const auto& [peer, n] : s.ok_by_peer) j << (k++ ? ", " : "") << json_string(peer) << ": " << n;
    j << "},\n";
    j << "      \"entries\": [";
    for (size_t e = 0; e < s.entries.size(); ++e)
      j << (e ? ", " : "") << "{\"label\": " << json_string(s.entries[e].label) << ", \"ok\": " << s.entries[e].ok
        << ", \"errors\": " << s.entries[e].errors << ", \"latency_seconds\": " << json_distribution(s.entries[e].latency)
        << "}";
    j << "]\n    }";
  }
  j << "\n  ]\n}\n";
  return j.str();
}

std::string samples_csv(const std::vector<LevelResult>& levels, const Workload& workload) {
  std::ostringstream c;
  c << "level,entry,warmup,intended_s,start_s,latency_s,first_result_s,code,mismatch,attempts,faces,polylines,points,"
       "bytes_sent,bytes_received,peer\n";
  for (const LevelResult& l : levels)
    for (const Sample& s : l.samples) {
      std::string label = workload.entries()[s.entry].entry.label();
      std::replace(label.begin(), label.end(), ',', ';');
      c << l.spec.label << "," << label << "," << (s.warmup ? 1 : 0) << "," << fmt("%.6f", s.intended) << ","
        << fmt("%.6f", s.start) << "," << fmt("%.6f", s.latency) << ","
        << (s.to_first_result >= 0 ? fmt("%.6f", s.to_first_result) : std::string()) << "," << code_name(s.code)
        << "," << (s.mismatch ? 1 : 0) << "," << s.attempts << "," << s.faces << "," << s.polylines << ","
        << s.points << "," << s.bytes_sent << "," << s.bytes_received << ","
        << (s.peer >= 0 ? l.peers[static_cast<size_t>(s.peer)] : std::string()) << "\n";
    }
  return c.str();
}

}  // namespace isoslice::load
