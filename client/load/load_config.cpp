#include "client/load/load_config.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>

#include "core/mesh_io.h"
#include "core/shapes.h"

namespace isoslice::load {
namespace {

std::string trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return std::string(s.substr(b, e - b));
}

double parse_double(std::string_view text, const std::string& what) {
  std::string s = trim(text);
  if (s.empty()) throw UsageError(what + ": expected a number, got nothing");
  char* end = nullptr;
  errno = 0;
  double v = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size() || errno == ERANGE || !std::isfinite(v))
    throw UsageError(what + ": '" + s + "' is not a finite number");
  return v;
}

int64_t parse_int(std::string_view text, const std::string& what, int64_t lo, int64_t hi) {
  std::string s = trim(text);
  int64_t v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (s.empty() || ec != std::errc() || p != s.data() + s.size())
    throw UsageError(what + ": '" + s + "' is not an integer");
  if (v < lo || v > hi)
    throw UsageError(what + ": " + s + " is out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return v;
}

bool parse_bool(std::string_view text, const std::string& what) {
  std::string s = trim(text);
  if (s == "1" || s == "true" || s == "yes" || s == "on") return true;
  if (s == "0" || s == "false" || s == "no" || s == "off") return false;
  throw UsageError(what + ": '" + s + "' is not 0 or 1");
}

IsolineMethod parse_method(std::string_view text, const std::string& what) {
  if (text == "power") return IsolineMethod::power;
  if (text == "plm") return IsolineMethod::plm;
  throw UsageError(what + ": '" + std::string(text) + "' is not power or plm");
}

/// "AxB" -> {A, B}, each in [1, hi].
std::pair<int, int> parse_pair(std::string_view text, const std::string& what, int hi) {
  size_t x = text.find('x');
  if (x == std::string_view::npos) throw UsageError(what + ": expected AxB, got '" + std::string(text) + "'");
  return {static_cast<int>(parse_int(text.substr(0, x), what, 1, hi)),
          static_cast<int>(parse_int(text.substr(x + 1), what, 1, hi))};
}

std::string format_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

/// Splits a config line into key=value tokens. Values may be double-quoted
/// (with \" and \\ inside); '#' outside quotes ends the line.
std::vector<std::pair<std::string, std::string>> tokenize(std::string_view line, const std::string& where) {
  std::vector<std::pair<std::string, std::string>> out;
  size_t i = 0;
  const size_t n = line.size();
  while (i < n) {
    while (i < n && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    if (i == n || line[i] == '#') break;
    size_t eq = i;
    while (eq < n && line[eq] != '=' && !std::isspace(static_cast<unsigned char>(line[eq]))) ++eq;
    if (eq == n || line[eq] != '=')
      throw UsageError(where + ": expected key=value, got '" + std::string(line.substr(i, eq - i)) + "'");
    std::string key(line.substr(i, eq - i));
    if (key.empty()) throw UsageError(where + ": '=' without a key");
    i = eq + 1;
    std::string value;
    if (i < n && line[i] == '"') {
      ++i;
      bool closed = false;
      while (i < n) {
        char c = line[i++];
        if (c == '"') {
          closed = true;
          break;
        }
        if (c == '\\' && i < n) c = line[i++];
        value += c;
      }
      if (!closed) throw UsageError(where + ": unterminated quote in the value of " + key);
      if (i < n && !std::isspace(static_cast<unsigned char>(line[i])) && line[i] != '#')
        throw UsageError(where + ": text right after the closing quote of " + key);
    } else {
      while (i < n && !std::isspace(static_cast<unsigned char>(line[i])) && line[i] != '#') value += line[i++];
    }
    out.emplace_back(std::move(key), std::move(value));
  }
  return out;
}

}  // namespace

std::string MixEntry::label() const {
  if (!name.empty()) return name;
  std::string s = mesh + " " + field + "@";
  for (size_t i = 0; i < isovalues.size(); ++i) {
    if (i) s += ',';
    s += format_number(isovalues[i]);
  }
  return s;
}

std::vector<double> parse_number_list(std::string_view text, const std::string& what) {
  std::vector<double> out;
  size_t start = 0;
  for (;;) {
    size_t comma = text.find(',', start);
    out.push_back(parse_double(text.substr(start, comma == std::string_view::npos ? text.npos : comma - start), what));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return out;
}

MixEntry parse_mix_line(std::string_view line, const std::string& where) {
  MixEntry e;
  bool have_mesh = false;
  std::map<std::string, int> seen;
  for (auto& [key, value] : tokenize(line, where)) {
    const std::string what = where + ": " + key;
    if (seen[key]++) throw UsageError(what + " given twice");
    if (key == "weight") {
      e.weight = parse_double(value, what);
      if (!(e.weight > 0)) throw UsageError(what + " must be > 0");
    } else if (key == "mesh") {
      if (value.empty()) throw UsageError(what + " is empty");
      e.mesh = value;
      have_mesh = true;
    } else if (key == "field") {
      if (value.empty()) throw UsageError(what + " is empty");
      e.field = value;
    } else if (key == "iso") {
      e.isovalues = parse_number_list(value, what);
    } else if (key == "method") {
      e.method = parse_method(value, what);
    } else if (key == "samples") {
      e.samples = static_cast<int>(parse_int(value, what, 0, 1'000'000));
    } else if (key == "subdivisions") {
      e.plm_subdivisions = static_cast<int>(parse_int(value, what, 1, 1'000'000));
    } else if (key == "tolerance") {
      e.tolerance = parse_double(value, what);
      if (e.tolerance < 0) throw UsageError(what + " must be >= 0");
    } else if (key == "normalize") {
      e.normalize = parse_bool(value, what);
    } else if (key == "cut") {
      e.cut = parse_bool(value, what);
    } else if (key == "polylines") {
      e.polylines = parse_bool(value, what);
    } else if (key == "reuse") {
      e.reuse = parse_bool(value, what);
    } else if (key == "name") {
      e.name = value;
    } else {
      throw UsageError(where + ": unknown key '" + key +
                       "' (weight mesh field iso method samples subdivisions tolerance normalize cut "
                       "polylines reuse name)");
    }
  }
  if (!have_mesh) throw UsageError(where + ": no mesh=...");
  return e;
}

std::vector<MixEntry> read_mix_config(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw UsageError("--config: cannot read " + path);
  std::vector<MixEntry> out;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    std::string where = path + ":" + std::to_string(number);
    if (tokenize(line, where).empty()) continue;
    out.push_back(parse_mix_line(line, where));
  }
  if (out.empty()) throw UsageError("--config: " + path + " has no entries");
  return out;
}

TriangleMesh make_load_mesh(const std::string& spec) {
  size_t colon = spec.find(':');
  if (colon != std::string::npos) {
    const std::string kind = spec.substr(0, colon);
    const std::string_view arg = std::string_view(spec).substr(colon + 1);
    const std::string what = "mesh " + spec;
    if (kind == "icosphere") return make_icosphere(static_cast<int>(parse_int(arg, what, 0, 9)));
    if (kind == "torus") {
      auto [nu, nv] = parse_pair(arg, what, 100'000);
      if (uint64_t(nu) * uint64_t(nv) > 50'000'000) throw UsageError(what + ": too many faces");
      return make_torus(0.6, 0.25, nu, nv);
    }
    if (kind == "grid") {
      auto [nx, ny] = parse_pair(arg, what, 100'000);
      if (uint64_t(nx) * uint64_t(ny) > 50'000'000) throw UsageError(what + ": too many faces");
      return make_grid(-1, -1, 1, 1, nx, ny);
    }
    if (kind == "cone") {
      auto [segments, rings] = parse_pair(arg, what, 100'000);
      if (uint64_t(segments) * uint64_t(rings) > 50'000'000) throw UsageError(what + ": too many faces");
      return make_open_cone(1.0, segments, rings);
    }
    // Anything else with a colon is a path (C:\..., file:name.off).
  }
  return read_mesh(spec);
}

// ---------------------------------------------------------------------------
// Command line

const char* load_help() {
  return R"(isoslice-load: load tester for isoslice servers (like ghz / perf_analyzer)

Usage:
  isoslice-load --target HOST:PORT[,HOST:PORT...] (--config FILE | --mesh SPEC [job flags])
                [--concurrency N | --rate R] [--duration S | --requests N] [--warmup S]
                [--sweep L1,L2,...] [--verify] [--json FILE] [--plot FILE.png] [--csv FILE]

Connection:
  --target T          servers: HOST:PORT, several comma-separated (balanced with
                      round_robin), or a gRPC target URI (default 127.0.0.1:50051)
  --tls               use TLS (also implied by --tls-ca / --tls-cert)
  --tls-ca FILE       PEM roots that verify the server
  --tls-cert FILE     PEM client certificate (mutual TLS), with --tls-key FILE
  --tls-server-name N name to verify instead of the target's host
  --token TOKEN       bearer token; --token-file FILE reads it from a file
  --timeout S         deadline per job, seconds (default 0 = none)
  --max-attempts N    attempts per call; the client retries UNAVAILABLE only (default 4)
  --f32               stream mesh positions as float32

Load (each level of a sweep runs the whole schedule):
  --concurrency N     closed loop: N workers, one job in flight each (default 1)
  --rate R            open loop: offer R jobs/s; at most --max-outstanding in flight
                      (default 64), arrivals beyond that are dropped and counted;
                      a job sent more than --late-ms (default 10) after its slot is
                      counted late; --poisson draws exponential gaps
  --duration S        seconds per level after the warmup (default 10 unless --requests)
  --requests N        measured jobs per level (with --duration: whichever comes first)
  --warmup S          seconds per level before measuring (default 1)
  --grace S           after a level, how long jobs in flight may finish before they
                      are cancelled (default 60)
  --shed-backoff-ms M closed loop: a worker whose job was shed (RESOURCE_EXHAUSTED)
                      waits M ms before its next job, as a polite client would
                      (default 0: at once, which floods an overloaded server)
  --sweep L1,L2,...   run one level per value: concurrencies, or rates with --rate
  --seed N            seed of the mix's random draws (default 1)

Jobs:
  --config FILE       a mix, one job per line of key=value pairs:
                        weight=3 mesh=data/meshes/bunny00.off normalize=1 field=torus iso=2,3
                        weight=1 mesh=icosphere:4 field="sin(6*x) + z" iso=0 reuse=1
                      keys: weight mesh field iso method samples subdivisions tolerance
                      normalize cut polylines reuse name ('#' comments)
  or one job:
  --mesh SPEC         a mesh file, or icosphere:S (20*4^S faces), torus:NUxNV
                      (2*NU*NV faces), grid:NXxNY, cone:SEGMENTSxRINGS
  --field F           built-in name or expression in x, y, z (default z)
  --iso C[,C...]      isovalues (default 0; --iso=-1,1 for negative ones)
  --method power|plm  --samples N  --subdivisions K  --tolerance T
  --normalize         map the mesh into [-1,1]^3 on the server
  --cut               also cut the mesh into bands
  --no-polylines      only the summary comes back
  --reuse             upload the mesh once (to every address of the target), jobs name its id
  --name LABEL        label in the reports
  --verify            check every result against the first of its mix entry (polyline
                      and point counts, and a hash of every point); mismatches are errors
  --no-probe          skip the one job per mix entry run before the load (it makes a
                      mix the server refuses fail at once, exit 2, and is --verify's
                      reference)

Output:
  a table on stdout (one row per level); latency is over successful jobs
  --json FILE         the same figures as JSON
  --plot FILE.png     latency percentile curves and latency over time (cairo)
  --csv FILE          one line per job
  --server-pid P[,P]  servers running on this machine: report their CPU (cores used),
                      peak resident set and VmHWM per level, from /proc
  --quiet             no progress lines on stderr
  --help

Exit status: 0 when the load ran (whatever the jobs' outcome); 2 for bad
flags, config or meshes, or a probe job the server refuses as invalid; 1 when
the servers cannot be reached, a mesh cannot be uploaded or the probe fails
otherwise.
)";
}

std::optional<LoadOptions> parse_command_line(int argc, char** argv) {
  LoadOptions o;
  bool have_single = false, have_token_file = false;
  std::string token_file;
  std::map<std::string, int> seen;

  struct Flag {
    bool takes_value;
    std::function<void(const std::string& name, const std::string& value)> set;
  };
  auto value_flag = [](auto fn) { return Flag{true, fn}; };
  auto switch_flag = [](auto fn) { return Flag{false, [fn](const std::string&, const std::string&) { fn(); }}; };
  auto positive_int = [](const std::string& name, const std::string& v, int64_t hi) {
    return parse_int(v, "--" + name, 1, hi);
  };
  auto seconds = [](const std::string& name, const std::string& v) {
    double s = parse_double(v, "--" + name);
    if (s < 0) throw UsageError("--" + name + " must be >= 0");
    return s;
  };
  auto single = [&]() -> MixEntry& {
    have_single = true;
    return o.single;
  };

  const std::map<std::string, Flag> flags = {
      {"target", value_flag([&](auto&, auto& v) { o.target = v; })},
      {"tls", switch_flag([&] { o.tls = true; })},
      {"tls-ca", value_flag([&](auto&, auto& v) { o.tls_ca = v; })},
      {"tls-cert", value_flag([&](auto&, auto& v) { o.tls_cert = v; })},
      {"tls-key", value_flag([&](auto&, auto& v) { o.tls_key = v; })},
      {"tls-server-name", value_flag([&](auto&, auto& v) { o.tls_server_name = v; })},
      {"token", value_flag([&](auto&, auto& v) { o.token = v; })},
      {"token-file", value_flag([&](auto&, auto& v) {
         token_file = v;
         have_token_file = true;
       })},
      {"timeout", value_flag([&](auto& n, auto& v) { o.timeout_seconds = seconds(n, v); })},
      {"max-attempts", value_flag([&](auto& n, auto& v) { o.max_attempts = int(positive_int(n, v, 100)); })},
      {"f32", switch_flag([&] { o.f32_positions = true; })},
      {"concurrency", value_flag([&](auto& n, auto& v) { o.concurrency = int(positive_int(n, v, 4096)); })},
      {"rate", value_flag([&](auto& n, auto& v) {
         o.rate = parse_double(v, "--" + n);
         if (!(o.rate > 0)) throw UsageError("--rate must be > 0");
       })},
      {"max-outstanding", value_flag([&](auto& n, auto& v) { o.max_outstanding = int(positive_int(n, v, 4096)); })},
      {"poisson", switch_flag([&] { o.poisson = true; })},
      {"late-ms", value_flag([&](auto& n, auto& v) { o.late_ms = seconds(n, v); })},
      {"duration", value_flag([&](auto& n, auto& v) { o.duration_seconds = seconds(n, v); })},
      {"requests", value_flag([&](auto& n, auto& v) { o.requests = uint64_t(positive_int(n, v, int64_t{1} << 40)); })},
      {"warmup", value_flag([&](auto& n, auto& v) { o.warmup_seconds = seconds(n, v); })},
      {"grace", value_flag([&](auto& n, auto& v) { o.grace_seconds = seconds(n, v); })},
      {"shed-backoff-ms", value_flag([&](auto& n, auto& v) { o.shed_backoff_ms = seconds(n, v); })},
      {"sweep", value_flag([&](auto& n, auto& v) {
         o.sweep = parse_number_list(v, "--" + n);
         for (double x : o.sweep)
           if (!(x > 0)) throw UsageError("--sweep: every level must be > 0");
       })},
      {"seed", value_flag([&](auto& n, auto& v) { o.seed = uint64_t(parse_int(v, "--" + n, 0, INT64_MAX)); })},
      {"config", value_flag([&](auto&, auto& v) { o.config = v; })},
      {"mesh", value_flag([&](auto&, auto& v) { single().mesh = v; })},
      {"field", value_flag([&](auto&, auto& v) { single().field = v; })},
      {"iso", value_flag([&](auto& n, auto& v) { single().isovalues = parse_number_list(v, "--" + n); })},
      {"method", value_flag([&](auto& n, auto& v) { single().method = parse_method(v, "--" + n); })},
      {"samples", value_flag([&](auto& n, auto& v) { single().samples = int(parse_int(v, "--" + n, 0, 1'000'000)); })},
      {"subdivisions",
       value_flag([&](auto& n, auto& v) { single().plm_subdivisions = int(positive_int(n, v, 1'000'000)); })},
      {"tolerance", value_flag([&](auto& n, auto& v) { single().tolerance = seconds(n, v); })},
      {"normalize", switch_flag([&] { single().normalize = true; })},
      {"cut", switch_flag([&] { single().cut = true; })},
      {"no-polylines", switch_flag([&] { single().polylines = false; })},
      {"reuse", switch_flag([&] { single().reuse = true; })},
      {"name", value_flag([&](auto&, auto& v) { single().name = v; })},
      {"verify", switch_flag([&] { o.verify = true; })},
      {"no-probe", switch_flag([&] { o.no_probe = true; })},
      {"json", value_flag([&](auto&, auto& v) { o.json = v; })},
      {"plot", value_flag([&](auto&, auto& v) { o.plot = v; })},
      {"csv", value_flag([&](auto&, auto& v) { o.csv = v; })},
      {"quiet", switch_flag([&] { o.quiet = true; })},
      {"server-pid", value_flag([&](auto& n, auto& v) {
         for (double pid : parse_number_list(v, "--" + n)) {
           if (pid != std::floor(pid) || pid < 1 || pid > INT32_MAX) throw UsageError("--server-pid: bad pid");
           if (!std::filesystem::exists("/proc/" + std::to_string(static_cast<int>(pid)) + "/stat"))
             throw UsageError("--server-pid: no process " + std::to_string(static_cast<int>(pid)));
           o.server_pids.push_back(static_cast<int>(pid));
         }
       })},
  };

  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::fputs(load_help(), stdout);
      return std::nullopt;
    }
    if (arg.rfind("--", 0) != 0) throw UsageError("unexpected argument '" + arg + "' (see --help)");
    std::string name = arg.substr(2), value;
    bool inline_value = false;
    if (size_t eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name.resize(eq);
      inline_value = true;
    }
    for (char& c : name)
      if (c == '_') c = '-';  // --max_outstanding as the server spells its flags
    auto it = flags.find(name);
    if (it == flags.end()) throw UsageError("unknown flag --" + name + " (see --help)");
    if (seen[name]++) throw UsageError("--" + name + " given twice");
    if (it->second.takes_value) {
      if (!inline_value) {
        if (i + 1 >= argc) throw UsageError("--" + name + " needs a value");
        value = argv[++i];
      }
    } else if (inline_value) {
      throw UsageError("--" + name + " takes no value");
    }
    it->second.set(name, value);
  }

  if (have_token_file) {
    if (!o.token.empty()) throw UsageError("give --token or --token-file, not both");
    std::ifstream in(token_file);
    if (!in) throw UsageError("--token-file: cannot read " + token_file);
    std::stringstream ss;
    ss << in.rdbuf();
    o.token = trim(ss.str());
  }
  if (!o.config.empty() && have_single)
    throw UsageError("--config and the single-job flags (--mesh, --field, ...) exclude each other");
  if (o.config.empty() && o.single.mesh.empty()) throw UsageError("give --config FILE or --mesh SPEC (see --help)");
  if (seen.count("concurrency") && o.rate > 0) throw UsageError("give --concurrency or --rate, not both");
  if (seen.count("max-outstanding") && o.rate == 0) throw UsageError("--max-outstanding needs --rate");
  if (o.duration_seconds == 0 && o.requests == 0) o.duration_seconds = 10;
  if (o.rate == 0 && !o.sweep.empty())
    for (double c : o.sweep)
      if (c != std::floor(c) || c > 4096) throw UsageError("--sweep: concurrencies must be integers in [1, 4096]");
  if (!o.tls_key.empty() && o.tls_cert.empty()) throw UsageError("--tls-key needs --tls-cert");
  // Outputs are written after the load: a typo in their folder should not
  // cost a whole run.
  for (auto [flag, path] : {std::pair{"--json", &o.json}, {"--plot", &o.plot}, {"--csv", &o.csv}}) {
    if (path->empty()) continue;
    const std::filesystem::path dir = std::filesystem::path(*path).parent_path();
    std::error_code ec;
    if (!dir.empty() && !std::filesystem::is_directory(dir, ec))
      throw UsageError(std::string(flag) + ": folder " + dir.string() + " does not exist");
  }
  return o;
}

}  // namespace isoslice::load
