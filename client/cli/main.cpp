// isoslice: command-line front end.
//
// Arguments are parsed into a JobSpec first and only then run, so that a
// remote mode can send the same JobSpec to the server instead of calling
// run_local(). Exit codes: 0 success, 2 bad input (usage, files, mesh,
// expression), 1 internal error. Errors are one line on stderr, prefixed
// "isoslice: error: ".
#include <algorithm>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <functional>
#include <limits>
#include <memory>
#include <new>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <tuple>
#include <vector>

#include "core/errors.h"
#include "core/fields/builtins.h"
#include "core/fields/field_spec.h"
#include "core/cut_mesh.h"
#include "client/render.h"
#include "core/isolines.h"
#include "core/mesh.h"
#include "core/mesh_io.h"
#include "core/polyline_io.h"

#ifndef ISOSLICE_VERSION
#define ISOSLICE_VERSION "unknown"
#endif

namespace isoslice {
namespace {

/// A command line that cannot be run: maps to exit code 2 like InvalidInput.
class UsageError : public std::runtime_error {
 public:
  explicit UsageError(const std::string& what) : std::runtime_error(what) {}
};

constexpr const char* kMainHelp =
    "isoslice " ISOSLICE_VERSION
    ": exact isolines of functions on triangle meshes\n"
    "\n"
    "Usage:\n"
    "  isoslice extract --mesh FILE --field EXPR_OR_NAME --iso C[,C...] --out LINES.obj [options]\n"
    "  isoslice render  (--mesh FILE [--lines L.obj] | --slice DIR) --out PNG [--view V]\n"
    "  isoslice slice   --mesh FILE --field ... --iso C[,C...] --out-dir DIR [--format obj|ply|off]\n"
    "                   [--png PNG]   cut the mesh into the pieces between isovalues\n"
    "  isoslice functions      list the built-in functions\n"
    "  isoslice --help         this text ('isoslice extract --help' for the options)\n"
    "  isoslice --version\n"
    "\n"
    "Example:\n"
    "  isoslice extract --mesh bunny.off --normalize --field torus --iso 2,3,4 \\\n"
    "      --out bunny-torus.obj --stats bunny-torus.json\n"
    "\n"
    "Exit status: 0 success, 2 bad input, 1 internal error.\n";

constexpr const char* kExtractHelp =
    "Usage: isoslice extract --mesh FILE --field EXPR_OR_NAME --iso C[,C...] --out LINES.obj\n"
    "                        [options]\n"
    "\n"
    "Traces the isolines f = C of a function f on a triangle mesh, curved inside\n"
    "each triangle (power diagram of weighted edge samples, then refinement onto\n"
    "f = C), and writes them as OBJ polylines.\n"
    "\n"
    "Required:\n"
    "  --mesh FILE            Mesh to slice: .obj, .off, .ply or .stl.\n"
    "  --field EXPR_OR_NAME   A built-in name ('isoslice functions') or an expression\n"
    "                         in x, y, z, e.g. 'sqrt(x^2+y^2) - z'. Or, instead:\n"
    "  --field-vertex-values FILE  one value per mesh vertex, one per line\n"
    "                         (cubic inside faces; --interpolation linear for PLM's).\n"
    "  --field-grid FILE      a 3D grid (.grid header + raw float32, or raw NRRD);\n"
    "                         tricubic, or --interpolation linear.\n"
    "  --field-sdf MESH       signed distance to another mesh (--unsigned: |d|).\n"
    "  --field-udf POINTS     distance to a point cloud (.xyz or .ply).\n"
    "  --field-geodesic SRC   geodesic distance on the mesh from sources: vertex ids\n"
    "                         '12,57', or a file of 'v ID' / 'f FACE b0 b1 b2' lines;\n"
    "                         --geodesic exact (default) or heat.\n"
    "  --iso C[,C...]         Isovalues, comma-separated, e.g. --iso=-0.5,0.5,1.5.\n"
    "  --out LINES.obj        Output polylines: one 'o iso_<k>' group per isovalue.\n"
    "\n"
    "Options:\n"
    "  --method power|plm     power: the paper's method (default). plm: the piecewise-\n"
    "                         linear baseline, f sampled on a grid that splits each\n"
    "                         face's edges into K, interpolated linearly.\n"
    "  --samples N            power: Steiner points per edge besides its two vertices\n"
    "                         (default 10).\n"
    "  --plm-subdivisions K   plm: K (default 1: linear interpolation on the mesh).\n"
    "  --tolerance T          Add points until no segment is farther than T from the\n"
    "                         isoline (model units; default 0 = off).\n"
    "  --hidden-search M      power: look for isoline loops inside faces and curves\n"
    "                         dipping across an edge between samples. auto (default)\n"
    "                         searches faces whose corner values come within reach\n"
    "                         of C; full searches every face with interval bounds;\n"
    "                         off skips the search.\n"
    "  --threads T            Threads to use (default 0 = all). The output does not\n"
    "                         depend on it.\n"
    "  --normalize            Map the mesh uniformly into [-1,1]^3 first (centred, longest\n"
    "                         side spanning [-1,1]), as the paper does for its inputs\n"
    "                         and its functions (the built-ins) expect. The output is\n"
    "                         then in these coordinates.\n"
    "  --stats STATS.json     Also write counts, timings and errors as JSON.\n"
    "  slice only: --out-dir DIR (instead of --out) gets below/above (one isovalue) or\n"
    "  band-0..K, plus isolines.obj; --format obj|ply|off.\n"
    "  --png PNG              Also draw a picture (--view iso|front|back|top|bottom|left|\n"
    "                         right, --size WxH, --up z|y).\n"

    "  --quiet                Print nothing on success.\n"
    "  --help                 This text.\n"
    "\n"
    "Flags take their value as '--flag value' or '--flag=value'.\n";

/// Everything one extraction needs, independent of where it runs.
struct JobSpec {
  std::string mesh_path;
  std::string field;  ///< The field flag's value, as given (for stats and messages).
  FieldSpec field_spec;
  std::vector<std::string_view> field_flags;  ///< Which --field* flags were given.
  std::vector<double> isovalues;
  IsolineMethod method = IsolineMethod::power;
  int samples = IsolineOptions{}.samples;
  int plm_subdivisions = IsolineOptions{}.plm_subdivisions;
  double tolerance = 0;
  // Search for loops hidden inside faces: the default prefilters faces by a
  // Lipschitz estimate; "full" gives every face to the interval search.
  bool hidden_search = IsolineOptions{}.find_hidden_components;
  double hidden_search_reach = IsolineOptions{}.hidden_search_reach;
  unsigned threads = 0;
  bool normalize = false;
  std::string out_path;
  std::string stats_path;  ///< Empty: no stats file.
  std::string png_path;    ///< Empty: no picture.
  RenderOptions render;    ///< View, size and up axis of the picture.
  std::string out_dir;     ///< slice: output folder.
  std::string format = "obj";  ///< slice: obj, ply or off.
  bool slice = false;      ///< The command is slice (pieces) rather than extract.
  bool quiet = false;
};

// ---- Argument parsing ------------------------------------------------------

std::string in_quotes(std::string_view s) { return "'" + std::string(s) + "'"; }

double parse_finite_double(std::string_view flag, std::string_view text) {
  std::string_view t = text;
  if (!t.empty() && t.front() == '+') t.remove_prefix(1);  // from_chars rejects a leading '+'.
  double v = 0;
  auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (t.empty() || ec != std::errc() || end != t.data() + t.size() || !std::isfinite(v))
    throw UsageError(std::string(flag) + ": " + in_quotes(text) + " is not a finite number");
  return v;
}

long long parse_integer(std::string_view flag, std::string_view text, long long lo, long long hi) {
  long long v = 0;
  auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size())
    throw UsageError(std::string(flag) + ": " + in_quotes(text) + " is not an integer");
  if (v < lo || v > hi)
    throw UsageError(std::string(flag) + ": " + std::to_string(v) + " is out of range [" +
                     std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return v;
}

std::vector<double> parse_isovalues(std::string_view flag, std::string_view text) {
  std::vector<double> values;
  size_t start = 0;
  while (true) {
    size_t comma = text.find(',', start);
    std::string_view item =
        text.substr(start, comma == std::string_view::npos ? text.npos : comma - start);
    if (item.empty()) throw UsageError(std::string(flag) + ": empty value in " + in_quotes(text));
    values.push_back(parse_finite_double(flag, item));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return values;
}

// Upper limits of the algorithm's options are checked by extract_isolines;
// the CLI only keeps values representable.
constexpr long long kIntMax = std::numeric_limits<int>::max();

/// One `--name` flag of a subcommand.
struct FlagDef {
  std::string_view name;
  bool takes_value;
  std::function<void(JobSpec&, std::string_view value)> apply;
};

// A --field-* flag whose value names the field's data (a file, or for
// geodesics the sources).
FlagDef data_field_flag(std::string_view name, FieldSpec::Kind kind) {
  return {name, true, [name, kind](JobSpec& s, std::string_view v) {
            s.field = v;
            s.field_spec.kind = kind;
            (kind == FieldSpec::Kind::geodesic ? s.field_spec.sources : s.field_spec.path) = v;
            s.field_flags.push_back(name);
          }};
}

const std::vector<FlagDef>& extract_flags() {
  static const std::vector<FlagDef> flags = {
      {"--mesh", true, [](JobSpec& s, std::string_view v) { s.mesh_path = v; }},
      {"--field", true,
       [](JobSpec& s, std::string_view v) {
         s.field = v;
         s.field_spec.kind = FieldSpec::Kind::expression;
         s.field_spec.expression = v;
         s.field_flags.push_back("--field");
       }},
      data_field_flag("--field-vertex-values", FieldSpec::Kind::vertex_values),
      data_field_flag("--field-grid", FieldSpec::Kind::grid),
      data_field_flag("--field-sdf", FieldSpec::Kind::mesh_distance),
      data_field_flag("--field-udf", FieldSpec::Kind::point_cloud_distance),
      data_field_flag("--field-geodesic", FieldSpec::Kind::geodesic),
      {"--interpolation", true,
       [](JobSpec& s, std::string_view v) {
         if (v == "linear")
           s.field_spec.linear = true;
         else if (v == "cubic")
           s.field_spec.linear = false;
         else
           throw UsageError("--interpolation: " + in_quotes(v) + " is not one of cubic, linear");
       }},
      {"--unsigned", false, [](JobSpec& s, std::string_view) { s.field_spec.unsigned_distance = true; }},
      {"--geodesic", true,
       [](JobSpec& s, std::string_view v) {
         if (v == "exact")
           s.field_spec.heat = false;
         else if (v == "heat")
           s.field_spec.heat = true;
         else
           throw UsageError("--geodesic: " + in_quotes(v) + " is not one of exact, heat");
       }},
      {"--iso", true,
       [](JobSpec& s, std::string_view v) { s.isovalues = parse_isovalues("--iso", v); }},
      {"--out", true, [](JobSpec& s, std::string_view v) { s.out_path = v; }},
      {"--stats", true, [](JobSpec& s, std::string_view v) { s.stats_path = v; }},
      {"--png", true, [](JobSpec& s, std::string_view v) { s.png_path = v; }},
      {"--view", true, [](JobSpec& s, std::string_view v) { s.render.view = parse_view(v); }},
      {"--size", true,
       [](JobSpec& s, std::string_view v) {
         std::tie(s.render.width, s.render.height) = parse_render_size(v);
       }},
      {"--up", true, [](JobSpec& s, std::string_view v) { s.render.up = parse_up(v); }},
      {"--out-dir", true, [](JobSpec& s, std::string_view v) { s.out_dir = v; }},
      {"--format", true,
       [](JobSpec& s, std::string_view v) {
         if (v != "obj" && v != "ply" && v != "off")
           throw UsageError("--format: " + in_quotes(v) + " is not one of obj, ply, off");
         s.format = v;
       }},
      {"--samples", true,
       [](JobSpec& s, std::string_view v) {
         s.samples = static_cast<int>(parse_integer("--samples", v, 0, kIntMax));
       }},
      {"--method", true,
       [](JobSpec& s, std::string_view v) {
         if (v == "power")
           s.method = IsolineMethod::power;
         else if (v == "plm")
           s.method = IsolineMethod::plm;
         else
           throw UsageError("--method: " + in_quotes(v) + " is not one of power, plm");
       }},
      {"--plm-subdivisions", true,
       [](JobSpec& s, std::string_view v) {
         s.plm_subdivisions = static_cast<int>(parse_integer("--plm-subdivisions", v, 1, kIntMax));
       }},
      {"--tolerance", true,
       [](JobSpec& s, std::string_view v) {
         s.tolerance = parse_finite_double("--tolerance", v);
         if (s.tolerance < 0) throw UsageError("--tolerance: must be >= 0");
       }},
      {"--hidden-search", true,
       [](JobSpec& s, std::string_view v) {
         if (v == "auto") {
           s.hidden_search = true;
         } else if (v == "full") {
           s.hidden_search = true;
           s.hidden_search_reach = 0;
         } else if (v == "off") {
           s.hidden_search = false;
         } else {
           throw UsageError("--hidden-search: " + in_quotes(v) + " is not one of auto, full, off");
         }
       }},
      {"--threads", true,
       [](JobSpec& s, std::string_view v) {
         s.threads = static_cast<unsigned>(parse_integer("--threads", v, 0, 4096));
       }},
      {"--normalize", false, [](JobSpec& s, std::string_view) { s.normalize = true; }},
      {"--quiet", false, [](JobSpec& s, std::string_view) { s.quiet = true; }},
  };
  return flags;
}

/// Parses the arguments after "extract". Returns nullopt if --help was asked.
std::optional<JobSpec> parse_extract(const std::vector<std::string_view>& args,
                                     bool slice = false) {
  JobSpec spec;
  spec.slice = slice;
  std::vector<std::string_view> seen;
  for (size_t i = 0; i < args.size(); ++i) {
    std::string_view arg = args[i];
    if (arg == "--help" || arg == "-h") return std::nullopt;
    if (arg.substr(0, 2) != "--")
      throw UsageError("extract: unexpected argument " + in_quotes(arg) +
                       " (see 'isoslice extract --help')");
    size_t eq = arg.find('=');
    std::string_view name = arg.substr(0, eq);
    const FlagDef* flag = nullptr;
    for (const FlagDef& f : extract_flags())
      if (f.name == name) flag = &f;
    if (!flag)
      throw UsageError("extract: unknown flag " + in_quotes(name) +
                       " (see 'isoslice extract --help')");
    for (std::string_view s : seen)
      if (s == name) throw UsageError(std::string(name) + " given more than once");
    seen.push_back(name);

    std::string_view value;
    if (eq != std::string_view::npos) {
      if (!flag->takes_value) throw UsageError(std::string(name) + " takes no value");
      value = arg.substr(eq + 1);
    } else if (flag->takes_value) {
      // A following "--flag" is a forgotten value, not one; "-0.5" is a value.
      if (i + 1 >= args.size() || args[i + 1].substr(0, 2) == "--")
        throw UsageError(std::string(name) + " needs a value");
      value = args[++i];
    }
    if (flag->takes_value && value.empty())
      throw UsageError(std::string(name) + " needs a non-empty value");
    flag->apply(spec, value);
  }

  for (auto [value_missing, name] : {std::pair{spec.mesh_path.empty(), "--mesh FILE"},
                                     {spec.field_flags.empty(), "--field EXPR_OR_NAME (or another --field-* flag)"},
                                     {spec.isovalues.empty(), "--iso C[,C...]"},
                                     {slice ? spec.out_dir.empty() : spec.out_path.empty(),
                                      slice ? "--out-dir DIR" : "--out LINES.obj"}}) {
    if (value_missing)
      throw UsageError(std::string("extract: missing ") + name +
                       " (see 'isoslice extract --help')");
  }
  if (!slice && spec.out_path == spec.stats_path)
    throw UsageError("--out and --stats name the same file");
  if (slice && !spec.out_path.empty()) throw UsageError("slice writes to --out-dir, not --out");
  if (!slice && !spec.out_dir.empty()) throw UsageError("--out-dir belongs to 'isoslice slice'");
  if (spec.field_flags.size() > 1)
    throw UsageError(std::string(spec.field_flags[0]) + " and " + std::string(spec.field_flags[1]) +
                     " both give the field; use one");
  using Kind = FieldSpec::Kind;
  const Kind kind = spec.field_spec.kind;
  // Fields defined in space cannot follow a normalization of the mesh alone.
  if (spec.normalize && (kind == Kind::grid || kind == Kind::mesh_distance ||
                         kind == Kind::point_cloud_distance))
    throw UsageError(std::string("--normalize moves the mesh but not the data of ") +
                     std::string(spec.field_flags[0]) + "; give the mesh in the data's coordinates");
  // Each method has its own sampling flag; the other one would be ignored.
  auto given = [&](std::string_view flag) {
    return std::find(seen.begin(), seen.end(), flag) != seen.end();
  };
  if (spec.method == IsolineMethod::power && given("--plm-subdivisions"))
    throw UsageError("--plm-subdivisions needs --method plm");
  if (given("--interpolation") && kind != Kind::vertex_values && kind != Kind::grid)
    throw UsageError("--interpolation applies to --field-vertex-values and --field-grid");
  if (given("--unsigned") && kind != Kind::mesh_distance)
    throw UsageError("--unsigned applies to --field-sdf");
  if (given("--geodesic") && kind != Kind::geodesic)
    throw UsageError("--geodesic applies to --field-geodesic");
  if (spec.method == IsolineMethod::plm && given("--samples"))
    throw UsageError("--samples applies to --method power; plm uses --plm-subdivisions");
  return spec;
}

// ---- Running ---------------------------------------------------------------

/// Fails early, before the work, if an output file's directory does not exist.
void check_output_directory(std::string_view flag, const std::string& path) {
  std::filesystem::path dir = std::filesystem::path(path).parent_path();
  std::error_code ec;
  if (!dir.empty() && !std::filesystem::is_directory(dir, ec))
    throw UsageError(std::string(flag) + ": directory " + in_quotes(dir.string()) +
                     " does not exist");
}

bool is_identifier(std::string_view s) {
  if (s.empty() || std::isdigit(static_cast<unsigned char>(s[0]))) return false;
  for (char c : s)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_') return false;
  return true;
}

std::unique_ptr<Field> make_cli_field(const JobSpec& spec, const TriangleMesh& mesh) {
  if (spec.field_spec.kind != FieldSpec::Kind::expression) {
    try {
      return make_field(spec.field_spec, mesh);
    } catch (const InvalidInput& e) {
      throw InvalidInput(std::string(spec.field_flags[0]) + ": " + e.what());
    }
  }
  const std::string& text = spec.field_spec.expression;
  try {
    return make_expression_field(text);
  } catch (const InvalidInput& e) {
    // A lone unknown word is most likely a misspelt built-in name.
    if (is_identifier(text))
      throw InvalidInput("--field: " + in_quotes(text) +
                         " is not a built-in function (see 'isoslice functions') nor a valid "
                         "expression: " +
                         e.what());
    throw InvalidInput(std::string("--field: ") + e.what());
  }
}

/// What a run produced, wherever it ran.
struct JobOutcome {
  TriangleMesh mesh;              ///< As sliced (normalized if asked).
  std::unique_ptr<Field> field;
  IsolineResult result;
  StatsInfo info;
  double seconds_reading = 0;  ///< Mesh input and field setup.
};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

JobOutcome run_local(const JobSpec& spec) {
  auto t0 = std::chrono::steady_clock::now();
  // An expression first: a typo should not wait for a large mesh.
  std::unique_ptr<Field> field;
  if (spec.field_spec.kind == FieldSpec::Kind::expression) field = make_cli_field(spec, TriangleMesh{});
  TriangleMesh mesh = read_mesh(spec.mesh_path);
  if (spec.normalize) normalize_to_unit_cube(mesh);
  if (!field) field = make_cli_field(spec, mesh);

  IsolineOptions opts;
  opts.method = spec.method;
  opts.samples = spec.samples;
  opts.plm_subdivisions = spec.plm_subdivisions;
  opts.tolerance = spec.tolerance;
  opts.find_hidden_components = spec.hidden_search;
  opts.hidden_search_reach = spec.hidden_search_reach;
  opts.threads = spec.threads;

  JobOutcome out;
  out.seconds_reading = seconds_since(t0);
  out.result = extract_isolines(mesh, *field, spec.isovalues, opts);
  out.mesh = std::move(mesh);
  out.field = std::move(field);
  out.info.mesh = spec.mesh_path;
  out.info.field = spec.field;
  out.info.field_description = out.field->description();
  out.info.method = spec.method;
  out.info.samples = spec.samples;
  out.info.plm_subdivisions = spec.plm_subdivisions;
  out.info.tolerance = spec.tolerance;
  out.info.normalized = spec.normalize;
  return out;
}

void print_summary(const JobSpec& spec, const JobOutcome& job) {
  const IsolineStats& st = job.result.stats;
  std::printf("mesh    %s: %zu faces, %zu vertices%s\n", spec.mesh_path.c_str(), st.faces,
              st.vertices, spec.normalize ? " (normalized to [-1,1]^3)" : "");
  std::printf("field   %s\n", job.info.field_description.c_str());
  if (spec.method == IsolineMethod::plm)
    std::printf("method  plm, K = %d%s\n", spec.plm_subdivisions,
                spec.plm_subdivisions == 1 ? " (linear interpolation on the mesh)"
                                           : " (edges split into K)");
  else
    std::printf("method  power, %d samples per edge\n", spec.samples);
  std::printf("result  %zu crossed faces, %zu polylines (%zu closed), %zu points\n",
              st.crossed_faces, st.polylines, st.closed_polylines, st.points);
  std::printf("error   E_avg %.3g, E_max %.3g (|f - c| along the segments)\n", st.e_avg, st.e_max);
  std::printf("time    %.3f s extraction on %u threads, %.3f s reading\n", st.seconds.total,
              st.threads, job.seconds_reading);
  // Counts that mean part of the surface was not handled as asked.
  if (st.degenerate_faces)
    std::printf("note    %zu zero-area faces skipped\n", st.degenerate_faces);
  if (st.nan_points)
    std::printf("note    f is NaN or infinite at %zu samples; %zu faces skipped\n", st.nan_points,
                st.nan_faces.size());
  if (st.unconverged_points)
    std::printf("note    %zu points missed the refinement tolerance\n", st.unconverged_points);
  if (st.unresolved_regions)
    std::printf("note    %zu regions may hide unresolved isoline pieces\n", st.unresolved_regions);
  std::printf("wrote   %s%s%s\n", spec.out_path.c_str(), spec.stats_path.empty() ? "" : ", ",
              spec.stats_path.c_str());
}

int run_extract(const JobSpec& spec) {
  check_output_directory("--out", spec.out_path);
  if (!spec.stats_path.empty()) check_output_directory("--stats", spec.stats_path);
  JobOutcome job = run_local(spec);
  write_polylines_obj(job.result, spec.out_path);
  if (!spec.stats_path.empty()) write_stats_json(job.result, job.info, spec.stats_path);
  if (!spec.png_path.empty())
    render_png(RenderScene{&job.mesh, {}, job.result.polylines}, spec.png_path, spec.render);
  if (!spec.quiet) {
    print_summary(spec, job);
    if (!spec.png_path.empty()) std::printf("picture %s\n", spec.png_path.c_str());
  }
  return 0;
}

// slice: the pieces between isovalues, the isolines, and optionally a picture.
int run_slice(const JobSpec& spec) {
  std::error_code ec;
  std::filesystem::create_directories(spec.out_dir, ec);
  if (!std::filesystem::is_directory(spec.out_dir))
    throw IoError("--out-dir: cannot create " + in_quotes(spec.out_dir));
  if (!spec.stats_path.empty()) check_output_directory("--stats", spec.stats_path);
  JobOutcome job = run_local(spec);
  CutResult cut = cut_mesh(job.mesh, job.result, *job.field);
  const std::string dir = spec.out_dir + "/";
  std::vector<std::string> written;
  for (size_t b = 0; b < cut.bands.size(); ++b) {
    std::string name = cut.bands.size() == 2 ? (b == 0 ? "below" : "above")
                                             : "band-" + std::to_string(b);
    written.push_back(dir + name + "." + spec.format);
    write_mesh(cut.bands[b], written.back());
  }
  write_polylines_obj(job.result, dir + "isolines.obj");
  if (!spec.stats_path.empty()) write_stats_json(job.result, job.info, spec.stats_path);
  {
    // The cut's own figures next to the pieces.
    std::FILE* f = std::fopen((dir + "cut.json").c_str(), "w");
    if (!f) throw IoError("cannot write " + dir + "cut.json");
    const std::string text = cut_stats_json(cut, job.result.stats.seconds.total);
    bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
    ok = std::fclose(f) == 0 && ok;
    if (!ok) throw IoError("cannot write " + dir + "cut.json");
  }
  if (!spec.png_path.empty()) {
    RenderScene scene;
    for (const TriangleMesh& b : cut.bands) scene.bands.push_back(&b);
    scene.polylines = job.result.polylines;
    render_png(scene, spec.png_path, spec.render);
  }
  if (!spec.quiet) {
    print_summary(spec, job);
    const CutResult::Stats& cs = cut.stats;
    std::printf("cut     %zu faces in, %zu out (%zu split), min angle %.2f deg, area %.12g -> %.12g, "
                "%.3f s\n",
                cs.faces_in, cs.faces_out, cs.cut_faces, cs.min_angle_degrees, cs.area_in,
                cs.area_out, cs.seconds);
    for (const std::string& w : written) std::printf("wrote   %s\n", w.c_str());
    std::printf("wrote   %sisolines.obj, %scut.json\n", dir.c_str(), dir.c_str());
    if (!spec.png_path.empty()) std::printf("picture %s\n", spec.png_path.c_str());
  }
  return 0;
}

// render: a picture of a mesh with polylines, or of a slice folder.
int run_render(const std::vector<std::string_view>& args) {
  std::string mesh_path, lines_path, slice_dir, out_path;
  bool normalize = false;
  RenderOptions ro;
  for (size_t i = 0; i < args.size(); ++i) {
    std::string_view a = args[i];
    if (a == "--help" || a == "-h") {
      std::fputs(
          "Usage: isoslice render (--mesh FILE [--lines LINES.obj] | --slice DIR) --out PNG\n"
          "                       [--view iso|front|back|top|bottom|left|right] [--size WxH]\n"
          "                       [--up z|y] [--normalize]\n"
          "Draws a shaded mesh (or a slice folder's bands in distinct colours) with the\n"
          "isolines on top; lines behind the surface are dimmed. --normalize must match\n"
          "how the lines were extracted.\n",
          stdout);
      return 0;
    }
    size_t eq = a.find('=');
    std::string_view name = a.substr(0, eq);
    auto value = [&]() -> std::string {
      if (eq != std::string_view::npos) return std::string(a.substr(eq + 1));
      if (i + 1 >= args.size()) throw UsageError(std::string(name) + " needs a value");
      return std::string(args[++i]);
    };
    if (name == "--mesh") mesh_path = value();
    else if (name == "--lines") lines_path = value();
    else if (name == "--slice") slice_dir = value();
    else if (name == "--out") out_path = value();
    else if (name == "--view") ro.view = parse_view(value());
    else if (name == "--size") std::tie(ro.width, ro.height) = parse_render_size(value());
    else if (name == "--up") ro.up = parse_up(value());
    else if (name == "--normalize") normalize = true;
    else throw UsageError("render: unknown flag " + in_quotes(name) + " (see 'isoslice render --help')");
  }
  if (out_path.empty()) throw UsageError("render: missing --out PNG");
  if (mesh_path.empty() == slice_dir.empty())
    throw UsageError("render: give either --mesh FILE or --slice DIR");
  check_output_directory("--out", out_path);
  RenderScene scene;
  TriangleMesh mesh;
  std::vector<TriangleMesh> bands;
  if (!mesh_path.empty()) {
    mesh = read_mesh(mesh_path);
    if (normalize) normalize_to_unit_cube(mesh);
    scene.mesh = &mesh;
    if (!lines_path.empty()) scene.polylines = read_polylines_obj(lines_path).polylines;
  } else {
    for (const char* ext : {"obj", "ply", "off"}) {
      std::string below = slice_dir + "/below." + ext, above = slice_dir + "/above." + ext;
      if (std::filesystem::exists(below) && std::filesystem::exists(above)) {
        bands.push_back(read_mesh(below));
        bands.push_back(read_mesh(above));
        break;
      }
      for (int b = 0;; ++b) {
        std::string band = slice_dir + "/band-" + std::to_string(b) + "." + ext;
        if (!std::filesystem::exists(band)) break;
        bands.push_back(read_mesh(band));
      }
      if (!bands.empty()) break;
    }
    if (bands.empty())
      throw InvalidInput("render: " + in_quotes(slice_dir) + " holds no below/above or band-K mesh");
    for (const TriangleMesh& b : bands) scene.bands.push_back(&b);
    std::string lines = slice_dir + "/isolines.obj";
    if (std::filesystem::exists(lines)) scene.polylines = read_polylines_obj(lines).polylines;
  }
  render_png(scene, out_path, ro);
  std::printf("picture %s\n", out_path.c_str());
  return 0;
}

int run_functions() {
  for (const BuiltinFunction& f : builtin_functions()) {
    std::printf("%-12s %-10s %s\n", f.name.c_str(), f.smooth ? "smooth" : "non-smooth",
                f.expression.c_str());
    if (!f.description.empty()) std::printf("%-12s %-10s %s\n", "", "", f.description.c_str());
  }
  return 0;
}

int run(const std::vector<std::string_view>& args) {
  if (args.empty()) throw UsageError("missing command (see 'isoslice --help')");
  std::string_view cmd = args[0];
  std::vector<std::string_view> rest(args.begin() + 1, args.end());
  if (cmd == "--help" || cmd == "-h" || cmd == "help") {
    if (cmd == "help" && !rest.empty() && rest[0] == "extract") {
      std::fputs(kExtractHelp, stdout);
    } else {
      std::fputs(kMainHelp, stdout);
    }
    return 0;
  }
  if (cmd == "--version") {
    std::printf("isoslice %s\n", ISOSLICE_VERSION);
    return 0;
  }
  if (cmd == "extract") {
    std::optional<JobSpec> spec = parse_extract(rest);
    if (!spec) {
      std::fputs(kExtractHelp, stdout);
      return 0;
    }
    return run_extract(*spec);
  }
  if (cmd == "slice") {
    std::optional<JobSpec> spec = parse_extract(rest, true);
    if (!spec) {
      std::fputs(kExtractHelp, stdout);
      return 0;
    }
    return run_slice(*spec);
  }
  if (cmd == "render") return run_render(rest);
  if (cmd == "functions") {
    if (!rest.empty()) throw UsageError("functions: unexpected argument " + in_quotes(rest[0]));
    return run_functions();
  }
  if (cmd.substr(0, 1) == "-")
    throw UsageError("unknown option " + in_quotes(cmd) + " (see 'isoslice --help')");
  throw UsageError("unknown command " + in_quotes(cmd) + " (see 'isoslice --help')");
}

/// One line, however the message was composed.
std::string one_line(std::string_view what) {
  std::string s(what);
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

int fail(int code, std::string_view kind, std::string_view what) {
  std::fflush(stdout);
  std::fprintf(stderr, "isoslice: %.*s: %s\n", static_cast<int>(kind.size()), kind.data(),
               one_line(what).c_str());
  return code;
}

}  // namespace
}  // namespace isoslice

int main(int argc, char** argv) {
  using namespace isoslice;
  std::vector<std::string_view> args(argv + 1, argv + argc);
  try {
    return run(args);
  } catch (const UsageError& e) {
    return fail(2, "error", e.what());
  } catch (const InvalidInput& e) {
    return fail(2, "error", e.what());
  } catch (const IoError& e) {
    return fail(2, "error", e.what());
  } catch (const InternalError& e) {
    return fail(1, "internal error", e.what());
  } catch (const std::bad_alloc&) {
    return fail(1, "error", "out of memory");
  } catch (const std::exception& e) {
    // Library exceptions other than the typed ones (e.g. filesystem errors)
    // come from the environment or the input, not from a broken invariant.
    return fail(2, "error", e.what());
  } catch (...) {
    return fail(1, "internal error", "unknown exception");
  }
}
