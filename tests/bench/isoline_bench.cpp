// isoslice-bench: accuracy and per-phase timing of extract_isolines on the
// paper's Table 2 / Table 3 style cases, printed as Markdown tables.
//
// Every timing is a median over --repeat runs made in this process, each
// configuration run back to back after one warm-up run. E_avg / E_max come from the
// core's own statistics (|f - c| along the output segments, paper 4.1).
//
// Usage: isoslice-bench [--data DIR] [--threads T] [--repeat N] [--quick]
//                       [--cases all|table2|table3|speed|large|fields|cut] [--json FILE]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "core/allocator.h"
#include "core/cut_mesh.h"
#include "core/fields/builtins.h"
#include "core/fields/geodesic.h"
#include "core/fields/grid.h"
#include "core/fields/mesh_distance.h"
#include "core/fields/point_cloud_distance.h"
#include "core/fields/vertex_values.h"
#include "core/shapes.h"
#include "core/isolines.h"
#include "core/mesh.h"
#include "core/mesh_io.h"
#include "core/parallel.h"

namespace {

using namespace isoslice;
using Clock = std::chrono::steady_clock;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------
// Command line.

struct Args {
  std::string data = "data/meshes";
  unsigned threads = 0;
  int repeat = 5;
  bool repeat_given = false;
  bool quick = false;
  std::string cases = "all";
  std::string json;
};

[[noreturn]] void usage(const char* msg) {
  if (msg) std::fprintf(stderr, "isoslice-bench: %s\n", msg);
  std::fprintf(stderr,
               "usage: isoslice-bench [--data DIR] [--threads T] [--repeat N] [--quick]\n"
               "                      [--cases all|table2|table3|speed|large|fields|cut] [--json FILE]\n");
  std::exit(msg ? 2 : 0);
}

Args parse_args(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    std::string s = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) usage(("missing value after " + s).c_str());
      return argv[++i];
    };
    auto number = [&](long lo, long hi) -> long {
      std::string v = value();
      char* end = nullptr;
      long n = std::strtol(v.c_str(), &end, 10);
      if (v.empty() || *end != '\0' || n < lo || n > hi)
        usage((s + ": expected an integer in [" + std::to_string(lo) + ", " +
               std::to_string(hi) + "], got '" + v + "'")
                  .c_str());
      return n;
    };
    if (s == "--data") {
      a.data = value();
    } else if (s == "--threads") {
      a.threads = static_cast<unsigned>(number(0, 1024));
    } else if (s == "--repeat") {
      a.repeat = static_cast<int>(number(1, 1000));
      a.repeat_given = true;
    } else if (s == "--quick") {
      a.quick = true;
    } else if (s == "--cases") {
      a.cases = value();
      if (a.cases != "all" && a.cases != "table2" && a.cases != "table3" && a.cases != "speed" &&
          a.cases != "large" && a.cases != "fields" && a.cases != "cut")
        usage(("--cases: unknown group '" + a.cases + "'").c_str());
    } else if (s == "--json") {
      a.json = value();
    } else if (s == "-h" || s == "--help") {
      usage(nullptr);
    } else {
      usage(("unknown argument '" + s + "'").c_str());
    }
  }
  // Quick mode is for CI smoke runs: one repeat unless asked otherwise.
  if (a.quick && !a.repeat_given) a.repeat = 1;
  return a;
}

// ---------------------------------------------------------------------------
// Cases.

struct Case {
  std::string mesh;   // file name under --data
  std::string func;   // built-in name
  double c = 0;
  double paper_emax = kNaN;  // paper's Table 2 "Ours" E_max x1e3 (N = 10), if any
  std::string paper_model;   // e.g. "Bunny 7K"
};

// Paper Table 2, E_max x1e3 of "Ours" at N = 10, in the order
// ellipsoid 0.01 0.02 0.03, torus 2 3 4, bean -0.5 0.5 1.5.
struct PaperRow {
  const char* mesh;
  const char* model;
  double emax[9];
};
constexpr PaperRow kPaperTable2[] = {
    {"bear.off", "Bear 20K",
     {0.316, 0.501, 0.761, 40.500, 27.440, 34.651, 67.876, 122.883, 125.117}},
    {"bunny00.off", "Bunny 7K",
     {0.610, 0.758, 1.250, 65.239, 79.194, 77.771, 170.530, 200.465, 225.476}},
};
struct FuncValues {
  const char* func;
  double c[3];
};
constexpr FuncValues kTable2Funcs[] = {
    {"ellipsoid", {0.01, 0.02, 0.03}},
    {"torus", {2, 3, 4}},
    {"bean", {-0.5, 0.5, 1.5}},
};

std::vector<Case> table2_cases(bool quick) {
  std::vector<Case> out;
  for (const PaperRow& pr : kPaperTable2) {
    if (quick && std::string(pr.mesh) != "bear.off") continue;
    for (int fi = 0; fi < 3; ++fi)
      for (int ci = 0; ci < 3; ++ci) {
        if (quick && ci != 1) continue;  // middle isovalue only
        out.push_back({pr.mesh, kTable2Funcs[fi].func, kTable2Funcs[fi].c[ci], pr.emax[3 * fi + ci],
                       pr.model});
      }
  }
  return out;
}

// Paper Table 3 style: non-closed meshes, the non-smooth / singular
// functions, all at c = 0.
std::vector<Case> table3_cases(bool quick) {
  std::vector<Case> out;
  const char* meshes[] = {"holes.off", "elephant-with-holes.off"};
  const char* funcs[] = {"klein", "conic", "quatrefoil", "mobius"};
  for (const char* m : meshes) {
    if (quick && std::string(m) != "holes.off") continue;
    for (const char* f : funcs) out.push_back({m, f, 0.0, kNaN, ""});
  }
  return out;
}

// Speed target: 25-40K face meshes, N = 10.
std::vector<Case> speed_cases(bool quick) {
  std::vector<Case> out;
  const char* meshes[] = {"bear.off", "fandisk_large.off", "man.off"};
  const std::pair<const char*, double> funcs[] = {{"ellipsoid", 0.02}, {"torus", 3}, {"bean", 0.5}};
  for (const char* m : meshes) {
    if (quick && std::string(m) != "bear.off") continue;
    for (const auto& [f, c] : funcs) out.push_back({m, f, c, kNaN, ""});
  }
  return out;
}

// ---------------------------------------------------------------------------
// Resources loaded once.

struct Resources {
  std::string dir;
  std::map<std::string, TriangleMesh> meshes;
  std::map<std::string, std::unique_ptr<ExpressionField>> fields;

  const TriangleMesh& mesh(const std::string& name) {
    auto it = meshes.find(name);
    if (it != meshes.end()) return it->second;
    TriangleMesh m = read_mesh(dir + "/" + name);
    normalize_to_unit_cube(m);  // the paper's [-1, 1]^3
    return meshes.emplace(name, std::move(m)).first->second;
  }
  const Field& field(const std::string& name) {
    auto it = fields.find(name);
    if (it != fields.end()) return *it->second;
    return *fields.emplace(name, make_expression_field(name)).first->second;
  }
};

// ---------------------------------------------------------------------------
// Measurement.

double median(std::vector<double> v) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// One configuration of one case, accumulating its repeated runs.
struct Run {
  std::string label;  // "power", "power tol=1e-4", "plm", "plm matched"
  IsolineOptions opts;
  IsolineStats last;  // stats of the last run (counts, errors: deterministic)
  std::vector<double> topology, sampling, crossings, power_diagram, refinement, chaining, total;
  std::vector<double> triangulation_cpu;  // CGAL's share, CPU seconds over all threads
  std::string error;  // non-empty if extraction threw

  bool ok() const { return error.empty() && !total.empty(); }
  void clear_times() {
    for (auto* v : {&topology, &sampling, &crossings, &power_diagram, &refinement, &chaining, &total,
                    &triangulation_cpu})
      v->clear();
  }
  void add(const IsolineStats& s) {
    last = s;
    topology.push_back(s.seconds.topology);
    sampling.push_back(s.seconds.sampling);
    crossings.push_back(s.seconds.crossings);
    power_diagram.push_back(s.seconds.power_diagram);
    triangulation_cpu.push_back(s.seconds.triangulation_cpu);
    refinement.push_back(s.seconds.refinement);
    chaining.push_back(s.seconds.chaining);
    total.push_back(s.seconds.total);
  }
};

// Runs one extraction and records it; exceptions become the run's error so
// one broken case does not stop the benchmark.
void run_once(Run& r, const TriangleMesh& mesh, const Field& field, double c) {
  if (!r.error.empty()) return;
  try {
    const double iso[] = {c};
    IsolineResult res = extract_isolines(mesh, field, iso, r.opts);
    r.add(res.stats);
  } catch (const std::exception& e) {
    r.error = e.what();
  }
}

Run make_run(std::string label, IsolineOptions opts) {
  Run r;
  r.label = std::move(label);
  r.opts = std::move(opts);
  return r;
}

IsolineOptions power_opts(int n, unsigned threads, double tolerance = 0) {
  IsolineOptions o;
  o.method = IsolineMethod::power;
  o.samples = n;
  o.tolerance = tolerance;
  o.threads = threads;
  return o;
}

IsolineOptions plm_opts(int k, unsigned threads) {
  IsolineOptions o;
  o.method = IsolineMethod::plm;
  o.plm_subdivisions = k;
  o.threads = threads;
  return o;
}

// The Steiner points of the sampling phase: V vertices, then N points per
// unique edge at t = (j + 1) / (N + 1), each with a face it lies on.
struct SteinerPoints {
  std::vector<Vec3> points;
  std::vector<uint32_t> faces;
  size_t vertices = 0, edges = 0;
};

SteinerPoints steiner_points(const TriangleMesh& mesh, int n) {
  SteinerPoints sp;
  const size_t nv = mesh.num_vertices(), nf = mesh.num_faces();
  // (v0 << 32 | v1, face) for every face side; sorting groups shared edges.
  std::vector<std::pair<uint64_t, uint32_t>> sides;
  sides.reserve(3 * nf);
  std::vector<uint32_t> vertex_face(nv, kNoFace);
  for (size_t f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      uint32_t a = mesh.corner(f, k), b = mesh.corner(f, (k + 1) % 3);
      if (vertex_face[a] == kNoFace) vertex_face[a] = static_cast<uint32_t>(f);
      if (a == b) continue;  // repeated corner: no edge
      if (a > b) std::swap(a, b);
      sides.emplace_back((uint64_t(a) << 32) | b, static_cast<uint32_t>(f));
    }
  }
  std::sort(sides.begin(), sides.end());
  std::vector<std::pair<uint64_t, uint32_t>> edges;
  for (const auto& s : sides)
    if (edges.empty() || edges.back().first != s.first) edges.push_back(s);

  sp.vertices = nv;
  sp.edges = edges.size();
  sp.points.reserve(nv + edges.size() * n);
  sp.faces.reserve(sp.points.capacity());
  for (size_t v = 0; v < nv; ++v) {
    sp.points.push_back(mesh.vertex(v));
    sp.faces.push_back(vertex_face[v]);
  }
  for (const auto& [key, face] : edges) {
    Vec3 p0 = mesh.vertex(key >> 32), p1 = mesh.vertex(key & 0xffffffffu);
    for (int j = 0; j < n; ++j) {
      sp.points.push_back(lerp(p0, p1, double(j + 1) / double(n + 1)));
      sp.faces.push_back(face);
    }
  }
  return sp;
}

// Seconds to evaluate value + gradient at every point, in batches of 1024
// on the default pool, as the core's sampling phase does.
double time_sampling(const Field& field, const SteinerPoints& sp, std::vector<double>& values,
                     std::vector<Vec3>& grads, unsigned threads) {
  values.resize(sp.points.size());
  grads.resize(sp.points.size());
  std::span<const Vec3> pts(sp.points);
  std::span<const uint32_t> faces(sp.faces);
  std::span<double> vals(values);
  std::span<Vec3> grs(grads);
  ParallelOptions p;
  p.max_threads = threads;
  p.grain = 1024;
  auto t0 = Clock::now();
  parallel_for(
      pts.size(),
      [&](size_t b, size_t e) {
        field.evaluate(pts.subspan(b, e - b), faces.subspan(b, e - b), vals.subspan(b, e - b),
                       grs.subspan(b, e - b));
      },
      p);
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// ---------------------------------------------------------------------------
// Tables: kept as cells so the same data prints as Markdown and JSON.

struct Cell {
  std::string text;
  std::optional<double> number;  // set for numeric cells (JSON keeps full precision)
};

struct Table {
  std::string title;
  std::vector<std::string> headers;
  std::vector<std::vector<Cell>> rows;
  std::vector<std::string> notes;
};

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

Cell text(std::string s) { return {std::move(s), std::nullopt}; }
Cell count(size_t n) { return {std::to_string(n), double(n)}; }
Cell integer(long n) { return {std::to_string(n), double(n)}; }
Cell ms(double seconds) {
  if (!std::isfinite(seconds)) return text("-");
  return {fmt("%.2f", seconds * 1e3), seconds * 1e3};
}
// An error already scaled by 1e3: 3 decimals like the paper, but small
// values keep 3 significant digits instead of printing 0.000.
Cell scaled(double v) {
  if (!std::isfinite(v)) return text("-");
  if (v == 0) return {"0", 0.0};
  if (std::abs(v) >= 0.01) return {fmt("%.3f", v), v};
  return {fmt("%.3g", v), v};
}
Cell sci(double v) {
  if (!std::isfinite(v)) return text("-");
  return {fmt("%.2e", v), v};
}
Cell ratio(double v) {
  if (std::isnan(v)) return text("-");
  if (std::isinf(v)) return text("inf");
  return {fmt(v >= 100 ? "%.0f" : (v >= 10 ? "%.1f" : "%.2f"), v), v};
}

void print_table(FILE* out, const Table& t) {
  std::vector<size_t> width(t.headers.size());
  for (size_t i = 0; i < t.headers.size(); ++i) width[i] = t.headers[i].size();
  for (const auto& r : t.rows)
    for (size_t i = 0; i < r.size() && i < width.size(); ++i)
      width[i] = std::max(width[i], r[i].text.size());
  auto line = [&](const std::vector<std::string>& cells) {
    std::fprintf(out, "|");
    for (size_t i = 0; i < width.size(); ++i) {
      const std::string s = i < cells.size() ? cells[i] : "";
      std::fprintf(out, " %-*s |", static_cast<int>(width[i]), s.c_str());
    }
    std::fprintf(out, "\n");
  };
  std::fprintf(out, "## %s\n\n", t.title.c_str());
  line(t.headers);
  std::fprintf(out, "|");
  for (size_t w : width) std::fprintf(out, "%s|", std::string(w + 2, '-').c_str());
  std::fprintf(out, "\n");
  for (const auto& r : t.rows) {
    std::vector<std::string> cells;
    for (const Cell& c : r) cells.push_back(c.text);
    line(cells);
  }
  if (!t.notes.empty()) std::fprintf(out, "\n");
  for (const std::string& n : t.notes) std::fprintf(out, "%s\n", n.c_str());
  std::fprintf(out, "\n");
  std::fflush(out);
}

std::string json_string(const std::string& s) {
  std::string o = "\"";
  for (char ch : s) {
    unsigned char u = static_cast<unsigned char>(ch);
    if (ch == '"' || ch == '\\') {
      o += '\\';
      o += ch;
    } else if (u < 0x20) {
      o += fmt("\\u%04x", u);
    } else {
      o += ch;
    }
  }
  return o + "\"";
}

std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  return fmt("%.17g", v);
}

bool write_json(const std::string& path, const Args& args, const std::vector<Table>& tables) {
  std::ofstream o(path);
  if (!o) return false;
  o << "{\n  \"config\": {\"data\": " << json_string(args.data) << ", \"threads\": " << args.threads
    << ", \"repeat\": " << args.repeat << ", \"quick\": " << (args.quick ? "true" : "false")
    << ", \"cases\": " << json_string(args.cases) << "},\n  \"tables\": [";
  for (size_t ti = 0; ti < tables.size(); ++ti) {
    const Table& t = tables[ti];
    o << (ti ? "," : "") << "\n    {\"title\": " << json_string(t.title) << ", \"rows\": [";
    for (size_t ri = 0; ri < t.rows.size(); ++ri) {
      o << (ri ? "," : "") << "\n      {";
      for (size_t i = 0; i < t.rows[ri].size() && i < t.headers.size(); ++i) {
        const Cell& c = t.rows[ri][i];
        o << (i ? ", " : "") << json_string(t.headers[i]) << ": "
          << (c.number ? json_number(*c.number) : json_string(c.text));
      }
      o << "}";
    }
    o << "\n    ], \"notes\": [";
    for (size_t ni = 0; ni < t.notes.size(); ++ni)
      o << (ni ? ", " : "") << json_string(t.notes[ni]);
    o << "]}";
  }
  o << "\n  ]\n}\n";
  return static_cast<bool>(o);
}

std::string num_label(double c) {
  std::string s = fmt("%g", c);
  return s;
}

// ---------------------------------------------------------------------------
// Benchmark driver.

constexpr int kPlmSearch[] = {2, 3, 4, 6, 8, 12, 16, 24, 32};

struct CaseResult {
  Case cs;
  size_t faces = 0;
  std::vector<Run> runs;     // see the order in bench_case
  int matched_k = 0;         // 0: no K in kPlmSearch reached power N=10's E_max
  std::string plm_search;    // "K=2: 1.23, K=3: ..." (E_max x1e3)
  SteinerPoints steiner;     // N = 10
  std::vector<double> sampling_alone;  // seconds, one per repeat
  std::string error;         // mesh or field could not be loaded
};

// Indices into CaseResult::runs.
enum RunIndex { kPow5, kPow10, kPow20, kTol4, kTol5, kTol6, kPlm1, kPlmMatched, kRunCount };

class Bench {
 public:
  explicit Bench(const Args& a) : args_(a) { res_.dir = a.data; }

  CaseResult bench_case(const Case& cs) {
    CaseResult cr;
    cr.cs = cs;
    const TriangleMesh* mesh = nullptr;
    const Field* field = nullptr;
    try {
      mesh = &res_.mesh(cs.mesh);
      field = &res_.field(cs.func);
    } catch (const std::exception& e) {
      cr.error = e.what();
      return cr;
    }
    cr.faces = mesh->num_faces();
    const unsigned t = args_.threads;
    cr.runs.resize(kRunCount);
    cr.runs[kPow5] = make_run("power", power_opts(5, t));
    cr.runs[kPow10] = make_run("power", power_opts(10, t));
    cr.runs[kPow20] = make_run("power", power_opts(20, t));
    cr.runs[kTol4] = make_run("power tol=1e-4", power_opts(10, t, 1e-4));
    cr.runs[kTol5] = make_run("power tol=1e-5", power_opts(10, t, 1e-5));
    cr.runs[kTol6] = make_run("power tol=1e-6", power_opts(10, t, 1e-6));
    cr.runs[kPlm1] = make_run("plm", plm_opts(1, t));
    cr.runs[kPlmMatched] = make_run("plm matched", plm_opts(1, t));

    // Each configuration runs back to back: one warm-up, then the timed
    // repeats. (Round-robin across configurations let the allocations of a
    // large run, e.g. PLM K=24, slow the next configuration's first phase.)
    std::vector<double> vals;
    std::vector<Vec3> grads;
    cr.steiner = steiner_points(*mesh, 10);  // sampling-alone timing, N = 10
    for (int i = 0; i < kPlmMatched; ++i) {
      Run& r = cr.runs[i];
      run_once(r, *mesh, *field, cs.c);  // warm-up; its counts and errors are kept
      r.clear_times();
      for (int k = 0; k < args_.repeat; ++k) run_once(r, *mesh, *field, cs.c);
      if (i == kPow10) {
        time_sampling(*field, cr.steiner, vals, grads, t);  // warm-up
        for (int k = 0; k < args_.repeat; ++k)
          cr.sampling_alone.push_back(time_sampling(*field, cr.steiner, vals, grads, t));
      }
    }
    progress(cs, "power and PLM K=1 done");

    // Smallest K whose E_max reaches power N=10's (E_max is deterministic:
    // one run per K); the last probe is the matched run's warm-up.
    Run& matched = cr.runs[kPlmMatched];
    if (cr.runs[kPow10].ok()) {
      const double target = cr.runs[kPow10].last.e_max;
      for (int k : kPlmSearch) {
        Run probe = make_run("plm", plm_opts(k, t));
        run_once(probe, *mesh, *field, cs.c);
        matched = probe;
        matched.label = "plm matched";
        cr.plm_search += (cr.plm_search.empty() ? "" : ", ") + std::string("K=") +
                         std::to_string(k) + ": " +
                         (probe.ok() ? scaled(probe.last.e_max * 1e3).text : "error");
        if (!probe.ok()) break;
        if (probe.last.e_max <= target) {
          cr.matched_k = k;
          break;
        }
      }
      matched.clear_times();
      for (int k = 0; k < args_.repeat; ++k) run_once(matched, *mesh, *field, cs.c);
    } else {
      matched.error = "power N=10 failed";
    }
    progress(cs, ("PLM search: " + cr.plm_search).c_str());
    progress(cs, "done");
    return cr;
  }

  // The speed ratio on a large generated mesh with a sparse curve: a torus
  // of 1M faces (quick: 250K) and f = sin(3x) + cos(3y) - z at c = 0, as
  // the service's benchmarks use, extracted as the CLI does (no edge list,
  // no pieces). Extraction and eval-only alternate run by run.
  CaseResult bench_large() {
    CaseResult cr;
    const int nu = args_.quick ? 500 : 1000, nv = nu / 2;
    cr.cs.mesh = "torus " + std::to_string(nu) + "x" + std::to_string(nv) + " (generated)";
    cr.cs.func = "sin(3*x) + cos(3*y) - z";
    cr.cs.c = 0;
    const TriangleMesh mesh = make_torus(0.6, 0.25, nu, nv);
    const Field& field = res_.field(cr.cs.func);
    cr.faces = mesh.num_faces();
    cr.runs.resize(kRunCount);
    IsolineOptions o = power_opts(10, args_.threads);
    o.edge_list = false;
    o.keep_pieces = false;
    Run& r = cr.runs[kPow10] = make_run("power", o);
    cr.steiner = steiner_points(mesh, 10);
    std::vector<double> vals;
    std::vector<Vec3> grads;
    run_once(r, mesh, field, cr.cs.c);  // warm-up
    time_sampling(field, cr.steiner, vals, grads, args_.threads);
    r.clear_times();
    for (int k = 0; k < args_.repeat; ++k) {
      run_once(r, mesh, field, cr.cs.c);
      cr.sampling_alone.push_back(time_sampling(field, cr.steiner, vals, grads, args_.threads));
    }
    progress(cr.cs, "done");
    return cr;
  }

  // Speed target: median of >= 7 runs after one warm-up, 1 and 2 threads.
  struct SpeedRow {
    Case cs;
    size_t faces = 0;
    unsigned threads = 0;
    Run run;
  };
  std::vector<SpeedRow> bench_speed(const Case& cs) {
    std::vector<SpeedRow> rows;
    const TriangleMesh* mesh = nullptr;
    const Field* field = nullptr;
    try {
      mesh = &res_.mesh(cs.mesh);
      field = &res_.field(cs.func);
    } catch (const std::exception& e) {
      SpeedRow r{cs, 0, 0, {}};
      r.run.error = e.what();
      rows.push_back(std::move(r));
      return rows;
    }
    const int reps = args_.quick && !args_.repeat_given ? 3 : std::max(7, args_.repeat);
    for (unsigned t : {1u, 2u}) {
      SpeedRow r{cs, mesh->num_faces(), t, make_run("power", power_opts(10, t))};
      run_once(r.run, *mesh, *field, cs.c);  // warm-up
      r.run.clear_times();
      rows.push_back(std::move(r));
    }
    // Alternate the thread counts run by run.
    for (int i = 0; i < reps; ++i)
      for (SpeedRow& r : rows) run_once(r.run, *mesh, *field, cs.c);
    progress(cs, "speed done");
    return rows;
  }

 private:
  void progress(const Case& cs, const char* what) {
    std::fprintf(stderr, "[bench] %s %s c=%g: %s\n", cs.mesh.c_str(), cs.func.c_str(), cs.c, what);
  }
  Args args_;
  Resources res_;
};

std::string run_param(const Run& r) {
  if (r.opts.method == IsolineMethod::plm) return "K=" + std::to_string(r.opts.plm_subdivisions);
  return "N=" + std::to_string(r.opts.samples);
}

// Table 1 (+ tolerance rows): one block of rows per case.
Table accuracy_table(const std::string& title, const std::vector<CaseResult>& results,
                     bool with_paper) {
  Table t;
  t.title = title;
  t.headers = {"mesh", "function", "c", "method", "N or K", "faces", "crossed faces", "points",
               "ms sampling", "ms crossings", "ms power_diagram", "ms refinement", "ms chaining",
               "ms total", "E_avg x1e3", "E_max x1e3"};
  if (with_paper) {
    t.headers.push_back("paper E_max x1e3");
    t.headers.push_back("paper/ours");
  }
  t.headers.push_back("dist bound");
  for (const CaseResult& cr : results) {
    std::vector<Cell> head = {text(cr.cs.mesh), text(cr.cs.func), {num_label(cr.cs.c), cr.cs.c}};
    if (!cr.error.empty()) {
      std::vector<Cell> row = head;
      row.push_back(text("error: " + cr.error));
      t.rows.push_back(row);
      continue;
    }
    for (int i = 0; i < kRunCount; ++i) {
      const Run& r = cr.runs[i];
      std::vector<Cell> row = head;
      std::string label = r.label;
      if (i == kPlmMatched && cr.matched_k == 0 && r.ok()) label = "plm matched (none<=32)";
      row.push_back(text(label));
      row.push_back(text(run_param(r)));
      row.push_back(count(cr.faces));
      if (!r.ok()) {
        row.push_back(text("error: " + r.error));
        t.rows.push_back(row);
        continue;
      }
      const IsolineStats& s = r.last;
      row.push_back(count(s.crossed_faces));
      row.push_back(count(s.points));
      row.push_back(ms(median(r.sampling)));
      row.push_back(ms(median(r.crossings)));
      row.push_back(ms(median(r.power_diagram)));
      row.push_back(ms(median(r.refinement)));
      row.push_back(ms(median(r.chaining)));
      row.push_back(ms(median(r.total)));
      row.push_back(scaled(s.e_avg * 1e3));
      row.push_back(scaled(s.e_max * 1e3));
      if (with_paper) {
        if (i == kPow10 && std::isfinite(cr.cs.paper_emax)) {
          row.push_back(scaled(cr.cs.paper_emax));
          double ours = s.e_max * 1e3;
          row.push_back(ratio(ours > 0 ? cr.cs.paper_emax / ours
                                       : std::numeric_limits<double>::infinity()));
        } else {
          row.push_back(text(""));
          row.push_back(text(""));
        }
      }
      row.push_back(sci(s.distance_bound));
      t.rows.push_back(row);
    }
  }
  return t;
}

Table sampling_table(const std::vector<CaseResult>& results,
                     const std::string& title = "sampling alone (N=10) vs total extraction (power N=10)") {
  Table t;
  t.title = title;
  t.headers = {"mesh", "function", "c", "V", "E", "crossed faces", "points (V+N*E)", "ms eval only",
               "ms core sampling phase", "ms topology", "ms total", "total/eval",
               "(total - topology)/eval", "target <= 3", "ms CGAL RT2 (CPU)",
               "floor (eval + RT2/threads)/eval"};
  for (const CaseResult& cr : results) {
    if (!cr.error.empty() || !cr.runs[kPow10].ok()) continue;
    const Run& r = cr.runs[kPow10];
    double eval = median(cr.sampling_alone), total = median(r.total);
    double topo = median(r.topology);
    double q = total / eval, q_no_topology = (total - topo) / eval;
    const double rt2 = median(r.triangulation_cpu);
    const double floor_q = (eval + rt2 / std::max(1u, r.last.threads)) / eval;
    t.rows.push_back({text(cr.cs.mesh), text(cr.cs.func), {num_label(cr.cs.c), cr.cs.c},
                      count(cr.steiner.vertices), count(cr.steiner.edges),
                      count(r.last.crossed_faces), count(cr.steiner.points.size()), ms(eval), ms(median(r.sampling)),
                      ms(topo), ms(total), ratio(q), ratio(q_no_topology),
                      text(q_no_topology <= 3 ? "yes" : "NO"), ms(rt2), ratio(floor_q)});
  }
  t.notes.push_back(
      "eval only: value+gradient at the V + N*E Steiner points, 1024 points per parallel_for "
      "batch on the default pool, from an edge table the benchmark built beforehand. The "
      "target compares it with the extraction less its topology phase (mesh validation and "
      "edge table), which the eval-only figure does not include either; total/eval is the "
      "ratio with topology included.");
  t.notes.push_back(
      "ms CGAL RT2: CPU time inside CGAL's Regular_triangulation_2 (inserting each crossed "
      "face's sites, releasing the triangulation), summed over the threads. The extraction "
      "evaluates f at every point the eval-only figure does and triangulates every crossed "
      "face, so (eval + RT2 / threads) / eval bounds its ratio from below, whatever the rest "
      "of the pipeline costs.");
  return t;
}

Table plm_table(const std::vector<CaseResult>& results) {
  Table t;
  t.title = "PLM vs power at matched accuracy";
  t.headers = {"mesh", "function", "c", "power N=10 ms", "power E_max x1e3", "PLM K",
               "PLM ms", "PLM E_max x1e3", "PLM/power time", "PLM search (K: E_max x1e3)"};
  for (const CaseResult& cr : results) {
    if (!cr.error.empty()) continue;
    const Run& p = cr.runs[kPow10];
    const Run& m = cr.runs[kPlmMatched];
    if (!p.ok()) continue;
    std::vector<Cell> row = {text(cr.cs.mesh), text(cr.cs.func), {num_label(cr.cs.c), cr.cs.c},
                             ms(median(p.total)), scaled(p.last.e_max * 1e3)};
    if (!m.ok()) {
      row.push_back(text("error: " + m.error));
    } else {
      row.push_back(cr.matched_k ? integer(cr.matched_k)
                                 : text(">32 (K=" + std::to_string(m.opts.plm_subdivisions) + ")"));
      row.push_back(ms(median(m.total)));
      row.push_back(scaled(m.last.e_max * 1e3));
      row.push_back(ratio(median(m.total) / median(p.total)));
    }
    while (row.size() < t.headers.size() - 1) row.push_back(text(""));
    row.push_back(text(cr.plm_search));
    t.rows.push_back(row);
  }
  t.notes.push_back(
      "PLM K: smallest K in {2,3,4,6,8,12,16,24,32} with E_max <= power N=10's E_max; "
      "'>32' means none reached it (the K=32 run is shown).");
  return t;
}

Table speed_table(const std::vector<Bench::SpeedRow>& rows, int reps) {
  Table t;
  t.title = "speed target (power N=10, in-process total)";
  t.headers = {"mesh", "faces", "function", "c", "threads", "crossed faces", "points",
               "runs", "median ms total", "min ms total", "median ms sampling", "target < 60 ms (2 threads)"};
  for (const auto& r : rows) {
    std::vector<Cell> row = {text(r.cs.mesh), count(r.faces), text(r.cs.func),
                             {num_label(r.cs.c), r.cs.c}, integer(r.threads)};
    if (!r.run.ok()) {
      row.push_back(text("error: " + r.run.error));
      t.rows.push_back(row);
      continue;
    }
    double med = median(r.run.total);
    double mn = *std::min_element(r.run.total.begin(), r.run.total.end());
    row.push_back(count(r.run.last.crossed_faces));
    row.push_back(count(r.run.last.points));
    row.push_back(count(r.run.total.size()));
    row.push_back(ms(med));
    row.push_back(ms(mn));
    row.push_back(ms(median(r.run.sampling)));
    row.push_back(text(r.threads == 2 ? (med * 1e3 < 60 ? "yes" : "NO") : ""));
    t.rows.push_back(row);
  }
  t.notes.push_back("Median over " + std::to_string(reps) +
                    " runs per row after one warm-up run; the 1- and 2-thread runs alternate. "
                    "Hardware threads on this machine: " +
                    std::to_string(std::thread::hardware_concurrency()) + ".");
  return t;
}

// Things worth a look, found by simple consistency checks.
std::vector<std::string> observations(const std::vector<CaseResult>& results) {
  std::vector<std::string> out;
  for (const CaseResult& cr : results) {
    std::string where = cr.cs.mesh + " " + cr.cs.func + " c=" + num_label(cr.cs.c);
    if (!cr.error.empty()) {
      out.push_back(where + ": could not load: " + cr.error);
      continue;
    }
    std::string unconverged;  // one line per case, not per run
    for (const Run& r : cr.runs) {
      std::string what = where + " " + r.label + " " + run_param(r);
      if (!r.error.empty()) {
        out.push_back(what + ": threw: " + r.error);
        continue;
      }
      if (!r.ok()) continue;
      const IsolineStats& s = r.last;
      if (s.unconverged_points)
        unconverged += (unconverged.empty() ? "" : ", ") + r.label +
                       " " + run_param(r) + ": " + std::to_string(s.unconverged_points);
      if (s.unresolved_regions)
        out.push_back(what + ": " + std::to_string(s.unresolved_regions) + " unresolved regions");
      if (s.nan_points) out.push_back(what + ": " + std::to_string(s.nan_points) + " NaN samples");
      if (r.opts.tolerance > 0 && s.distance_bound > r.opts.tolerance)
        out.push_back(what + ": distance bound " + sci(s.distance_bound).text +
                      " exceeds the tolerance " + sci(r.opts.tolerance).text + " (" +
                      std::to_string(s.points) + " points)");
      if (s.points == 0) out.push_back(what + ": no output points");
    }
    if (!unconverged.empty())
      out.push_back(where + ": refined points missing refine_tolerance (unconverged_points): " +
                    unconverged);
    const Run& p10 = cr.runs[kPow10];
    const Run& p20 = cr.runs[kPow20];
    const Run& l1 = cr.runs[kPlm1];
    if (p10.ok() && l1.ok() && p10.last.e_max > l1.last.e_max)
      out.push_back(where + ": power N=10 E_max " + scaled(p10.last.e_max * 1e3).text +
                    " x1e-3 is worse than plain linear PLM K=1's " +
                    scaled(l1.last.e_max * 1e3).text);
    if (p10.ok() && p20.ok() && p20.last.e_max > 1.5 * p10.last.e_max)
      out.push_back(where + ": E_max grows from N=10 (" + scaled(p10.last.e_max * 1e3).text +
                    ") to N=20 (" + scaled(p20.last.e_max * 1e3).text + ") x1e-3");
    if (p10.ok() && p20.ok() && p20.last.distance_bound > 2 * p10.last.distance_bound)
      out.push_back(where + ": distance bound grows from N=10 (" + sci(p10.last.distance_bound).text +
                    ") to N=20 (" + sci(p20.last.distance_bound).text + ")");
    if (p10.ok() && (p10.last.crossed_faces != l1.last.crossed_faces) && l1.ok()) {
      // Power may find more (curves between samples); far fewer is odd.
      if (p10.last.crossed_faces * 10 < l1.last.crossed_faces * 9)
        out.push_back(where + ": power N=10 crosses " + std::to_string(p10.last.crossed_faces) +
                      " faces, PLM K=1 " + std::to_string(l1.last.crossed_faces));
    }
  }
  return out;
}

}  // namespace

// One row per field kind on a real mesh: build time, extraction time (its
// sampling phase is where the field is queried) and errors, both |f - c| of
// the field itself and, where the field samples a known function, of that
// function (what a user of sampled data cares about).
Table fields_table(const Args& args) {
  Table t;
  t.title = "field kinds (power N=10, elephant.off normalized)";
  t.headers = {"field", "c", "ms build", "ms total", "ms sampling (queries)", "points",
               "E_avg x1e3", "E_max x1e3", "E_max vs truth x1e3"};
  TriangleMesh mesh = read_mesh(args.data + "/elephant.off");
  normalize_to_unit_cube(mesh);
  auto truth = make_expression_field("sin(3*x)*cos(2*y) + z");
  auto seconds = [](auto t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  // E_max of the known function along the output segments.
  auto emax_truth = [&](const IsolineResult& r, const Field& f) {
    double e = 0;
    for (const Polyline& pl : r.polylines) {
      const size_t n = pl.points.size(), nseg = pl.closed ? n : n - 1;
      for (size_t j = 0; j < nseg; ++j)
        for (int i = 0; i < 8; ++i) {
          Vec3 p = lerp(pl.points[j], pl.points[(j + 1) % n], i / 8.0);
          double v;
          Vec3 g;
          f.evaluate({&p, 1}, {}, {&v, 1}, {&g, 1});
          e = std::max(e, std::abs(v - r.isovalues[pl.iso]));
        }
    }
    return e;
  };
  auto row = [&](const std::string& name, double c, double build, const Field& f,
                 const Field* known) {
    IsolineOptions opts;
    opts.threads = args.threads;
    const double iso[] = {c};
    IsolineResult r = extract_isolines(mesh, f, iso, opts);  // warm-up
    std::vector<double> tot, samp;
    for (int k = 0; k < std::max(1, args.quick ? 1 : args.repeat); ++k) {
      r = extract_isolines(mesh, f, iso, opts);
      tot.push_back(r.stats.seconds.total);
      samp.push_back(r.stats.seconds.sampling);
    }
    t.rows.push_back({text(name), {num_label(c), c}, ms(build), ms(median(tot)), ms(median(samp)),
                      count(r.stats.points), scaled(r.stats.e_avg * 1e3),
                      scaled(r.stats.e_max * 1e3),
                      known ? scaled(emax_truth(r, *known) * 1e3) : text("-")});
  };
  row("expression (truth)", 0.3, 0, *truth, truth.get());
  // Per-vertex samples of the known function.
  std::vector<double> values(mesh.num_vertices());
  std::vector<Vec3> exact_gradients(mesh.num_vertices());
  for (size_t v = 0; v < mesh.num_vertices(); ++v) {
    Vec3 p = mesh.vertex(v);
    truth->evaluate({&p, 1}, {}, {&values[v], 1}, {&exact_gradients[v], 1});
  }
  for (auto interp : {VertexValuesOptions::Interpolation::linear,
                      VertexValuesOptions::Interpolation::cubic}) {
    VertexValuesOptions o;
    o.interpolation = interp;
    auto t0 = std::chrono::steady_clock::now();
    VertexValuesField f(mesh, values, {}, o);
    double build = seconds(t0);
    row(interp == VertexValuesOptions::Interpolation::linear ? "vertex values, linear"
                                                             : "vertex values, cubic",
        0.3, build, f, truth.get());
  }
  {
    // The same samples with the true gradients: what the estimate could reach.
    VertexValuesField f(mesh, values, exact_gradients);
    row("vertex values, cubic, given gradients", 0.3, 0, f, truth.get());
  }
  // A 64^3 grid of the known function over the mesh's box.
  {
    Box3 box = bounding_box(mesh);
    Grid3 grid;
    const int n = 64;
    grid.dims = {size_t(n), size_t(n), size_t(n)};
    grid.origin = box.lo;
    grid.spacing = {(box.hi.x - box.lo.x) / (n - 1), (box.hi.y - box.lo.y) / (n - 1),
                    (box.hi.z - box.lo.z) / (n - 1)};
    grid.values.resize(size_t(n) * n * n);
    for (int k = 0; k < n; ++k)
      for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
          Vec3 p{grid.origin.x + i * grid.spacing.x, grid.origin.y + j * grid.spacing.y,
                 grid.origin.z + k * grid.spacing.z};
          double v;
          Vec3 g;
          truth->evaluate({&p, 1}, {}, {&v, 1}, {&g, 1});
          grid.values[(size_t(k) * n + j) * n + i] = static_cast<float>(v);
        }
    for (auto interp : {GridOptions::Interpolation::trilinear, GridOptions::Interpolation::tricubic}) {
      GridOptions o;
      o.interpolation = interp;
      auto t0 = std::chrono::steady_clock::now();
      GridField f(grid, o);
      double build = seconds(t0);
      row(interp == GridOptions::Interpolation::trilinear ? "grid 64^3, trilinear"
                                                         : "grid 64^3, tricubic",
          0.3, build, f, truth.get());
    }
  }
  // Distances to a sphere of radius 0.5: as a mesh (signed) and as points.
  auto sphere_distance = make_expression_field("sqrt(x^2+y^2+z^2) - 0.5");
  {
    TriangleMesh sphere = make_icosphere(5, 0.5);
    auto t0 = std::chrono::steady_clock::now();
    MeshDistanceField f(sphere);
    double build = seconds(t0);
    row("sdf to an icosphere (20K faces)", 0.05, build, f, sphere_distance.get());
    std::vector<Vec3> pts;
    for (size_t v = 0; v < sphere.num_vertices(); ++v) pts.push_back(sphere.vertex(v));
    t0 = std::chrono::steady_clock::now();
    PointCloudDistanceField u(pts);
    build = seconds(t0);
    row("udf to its 10K vertices", 0.05, build, u, nullptr);
  }
  for (auto method : {GeodesicOptions::Method::exact, GeodesicOptions::Method::heat}) {
    GeodesicOptions o;
    o.method = method;
    GeodesicSource s;
    s.kind = GeodesicSource::Kind::vertex;
    s.vertex = 0;
    auto t0 = std::chrono::steady_clock::now();
    GeodesicDistanceField f(mesh, {s}, o);
    double build = seconds(t0);
    row(method == GeodesicOptions::Method::exact ? "geodesic, exact" : "geodesic, heat", 0.5,
        build, f, nullptr);
  }
  t.notes.push_back(
      "Truth: sin(3x) cos(2y) + z, sampled at the vertices or on the grid; E_max vs truth is "
      "|truth - c| along the output, i.e. how well sampled data recovers the real isoline.");
  t.notes.push_back(
      "sdf truth: the distance to the exact sphere, which the 20K-face icosphere approximates "
      "to about 1e-4. Geodesic: 'ms sampling' is the time of the exact distance queries.");
  return t;
}

// Slicing (issue 4): cut time next to extraction time on real meshes, for
// Table 1 functions at 1, 3 and 10 isovalues spread over the field's range
// on the mesh; triangle counts, minimum angle and area error.
Table cut_table(const Args& args) {
  Table t;
  t.title = "slicing: cut vs extraction (power, N=10)";
  t.headers = {"mesh", "faces", "function", "isovalues", "ms extract", "ms cut", "cut/extract",
               "faces out", "split faces", "min angle deg", "area rel. error", "skipped"};
  std::vector<std::string> meshes = {"bear.off", "bunny00.off"};
  if (args.quick) meshes = {"bear.off"};
  const char* funcs[] = {"ellipsoid", "torus", "bean", "crosstorus"};
  const int reps = std::max(3, args.repeat);
  for (const std::string& name : meshes) {
    TriangleMesh mesh;
    try {
      mesh = read_mesh(args.data + "/" + name);
    } catch (const std::exception& e) {
      std::printf("cut table: %s\n", e.what());
      continue;
    }
    normalize_to_unit_cube(mesh);
    for (const char* fn : funcs) {
      auto field = make_expression_field(fn);
      // The field's range over the vertices; isovalues at interior quantiles.
      std::vector<Vec3> pts(mesh.num_vertices()), grads(pts.size());
      std::vector<uint32_t> faces(pts.size(), 0);
      std::vector<double> vals(pts.size());
      for (size_t v = 0; v < pts.size(); ++v) pts[v] = mesh.vertex(v);
      field->evaluate(pts, faces, vals, grads);
      std::sort(vals.begin(), vals.end());
      for (int n_iso : {1, 3, 10}) {
        std::vector<double> iso;
        for (int k = 0; k < n_iso; ++k)
          iso.push_back(vals[static_cast<size_t>((k + 0.5) / n_iso * (vals.size() - 1))]);
        std::vector<double> te, tc;
        CutResult cut;
        try {
          for (int r = 0; r < reps; ++r) {
            IsolineOptions opts;
            opts.threads = args.threads;
            IsolineResult res = extract_isolines(mesh, *field, iso, opts);
            cut = cut_mesh(mesh, res, *field);
            te.push_back(res.stats.seconds.total);
            tc.push_back(cut.stats.seconds);
          }
        } catch (const std::exception& e) {
          t.rows.push_back({text(name), count(mesh.num_faces()), text(fn), integer(n_iso),
                            text(std::string("error: ") + e.what())});
          continue;
        }
        const auto& cs = cut.stats;
        const double e_med = median(te), c_med = median(tc);
        t.rows.push_back({text(name), count(mesh.num_faces()), text(fn), integer(n_iso), ms(e_med),
                          ms(c_med), ratio(c_med / e_med), count(cs.faces_out), count(cs.cut_faces),
                          {fmt("%.3g", cs.min_angle_degrees), cs.min_angle_degrees},
                          sci(std::abs(cs.area_out - cs.area_in) / cs.area_in),
                          count(cs.skipped_faces)});
      }
    }
  }
  t.notes.push_back("Medians of " + std::to_string(reps) +
                    " runs, extraction and cut measured side by side in each run. Target: "
                    "cut/extract <= 1 (cutting adds at most the extraction's time).");
  t.notes.push_back("Isovalues at the (k+0.5)/n quantiles of f over the mesh's vertices.");
  return t;
}

int main(int argc, char** argv) {
  // As the server and the CLI do: repeated runs reuse freed memory rather
  // than faulting it in again (costly on VMs, see core/allocator.h).
  isoslice::retain_freed_memory();
  Args args = parse_args(argc, argv);
  Bench bench(args);
  const bool do2 = args.cases == "all" || args.cases == "table2";
  const bool do3 = args.cases == "all" || args.cases == "table3";
  const bool dos = args.cases == "all" || args.cases == "speed";
  const bool dol = args.cases == "all" || args.cases == "large";
  const bool dof = args.cases == "all" || args.cases == "fields";
  const bool doc = args.cases == "all" || args.cases == "cut";

  std::printf("# isoslice benchmark\n\n");
  std::printf("repeat=%d (medians), threads=%u (0 = all: %u hardware threads), quick=%s, cases=%s, "
              "data=%s. Meshes normalized into [-1,1]^3. E_avg/E_max: |f - c| over 8 points "
              "per output segment, x1e3 as in the paper. Freed memory is kept for reuse "
              "(retain_freed_memory, as in the server and the CLI).\n\n",
              args.repeat, args.threads, std::thread::hardware_concurrency(),
              args.quick ? "yes" : "no", args.cases.c_str(), args.data.c_str());
  std::fflush(stdout);

  std::vector<Table> tables;
  std::vector<CaseResult> all;
  if (do2) {
    std::vector<CaseResult> res;
    for (const Case& cs : table2_cases(args.quick)) res.push_back(bench.bench_case(cs));
    Table t = accuracy_table("accuracy and time per phase: Table 2 cases", res, true);
    t.notes.push_back(
        "Paper E_max: the paper's Table 2 'Ours' (N=10), shown on the power N=10 row; "
        "paper/ours > 1 means our E_max is smaller.");
    t.notes.push_back(
        "Our meshes are not the paper's: bunny00.off has 75.4K faces (paper: Bunny 7K), "
        "bear.off 27.6K (paper: Bear 20K), so errors are not directly comparable (finer "
        "triangles give shorter segments and smaller chord errors).");
    t.notes.push_back(
        "dist bound: the core's first-order estimate of the largest distance of a segment from "
        "the isoline (model units, mesh in [-1,1]^3).");
    print_table(stdout, t);
    tables.push_back(std::move(t));
    all.insert(all.end(), std::make_move_iterator(res.begin()), std::make_move_iterator(res.end()));
  }
  if (do3) {
    std::vector<CaseResult> res;
    for (const Case& cs : table3_cases(args.quick)) res.push_back(bench.bench_case(cs));
    Table t = accuracy_table("accuracy and time per phase: Table 3 cases (non-closed meshes, c=0)",
                             res, false);
    t.notes.push_back(
        "The paper's Table 3 uses N=20 on Holes 26K / Beetle 38K; our holes.off has 8.3K faces "
        "and elephant-with-holes.off 4.5K, so only the trends compare.");
    print_table(stdout, t);
    tables.push_back(std::move(t));
    all.insert(all.end(), std::make_move_iterator(res.begin()), std::make_move_iterator(res.end()));
  }
  if (!all.empty()) {
    Table s = sampling_table(all);
    print_table(stdout, s);
    tables.push_back(std::move(s));
    Table p = plm_table(all);
    print_table(stdout, p);
    tables.push_back(std::move(p));
  }
  if (dos) {
    std::vector<Bench::SpeedRow> rows;
    for (const Case& cs : speed_cases(args.quick)) {
      auto r = bench.bench_speed(cs);
      rows.insert(rows.end(), r.begin(), r.end());
    }
    const int reps = args.quick && !args.repeat_given ? 3 : std::max(7, args.repeat);
    Table t = speed_table(rows, reps);
    print_table(stdout, t);
    tables.push_back(std::move(t));
  }
  if (dol) {
    Table t = sampling_table({bench.bench_large()},
                             "sampling alone vs total extraction on a large mesh (power N=10)");
    t.notes.push_back(
        "A sparse curve on a large mesh (under 1% of the faces crossed): the evaluation "
        "dominates, where on bear.off (2-3% crossed) and holes.off (up to 6%) CGAL's "
        "triangulations do. "
        "Extracted without the edge list and the pieces, as the CLI and the service do.");
    print_table(stdout, t);
    tables.push_back(std::move(t));
  }
  if (dof) {
    try {
      Table t = fields_table(args);
      print_table(stdout, t);
      tables.push_back(std::move(t));
    } catch (const std::exception& e) {
      std::printf("fields table: %s\n\n", e.what());
    }
  }
  if (doc) {
    Table t = cut_table(args);
    print_table(stdout, t);
    tables.push_back(std::move(t));
  }
  if (!all.empty()) {
    Table o;
    o.title = "observations";
    o.headers = {"#", "observation"};
    std::vector<std::string> obs = observations(all);
    for (size_t i = 0; i < obs.size(); ++i) o.rows.push_back({count(i + 1), text(obs[i])});
    if (obs.empty()) o.notes.push_back("No consistency check fired.");
    print_table(stdout, o);
    tables.push_back(std::move(o));
  }
  if (!args.json.empty() && !write_json(args.json, args, tables)) {
    std::fprintf(stderr, "isoslice-bench: cannot write %s\n", args.json.c_str());
    return 1;
  }
  return 0;
}
