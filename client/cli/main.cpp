// isoslice: command-line front end.
//
// Arguments are parsed into a JobSpec first and only then run: in process
// (run_local), or with --server sent to an isoslice server (run_remote),
// which computes the same result, so both write byte-identical files. Exit
// codes: 0 success, 2 bad input (usage, files, mesh, expression; a server's
// INVALID_ARGUMENT and NOT_FOUND), 1 internal error and other server
// failures. Errors are one line on stderr, prefixed "isoslice: error: ".
#include <algorithm>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <memory>
#include <new>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <tuple>
#include <vector>

#include <unistd.h>

#include "client/client.h"
#include "render/render.h"
#include "core/allocator.h"
#include "core/cut_mesh.h"
#include "core/errors.h"
#include "core/fields/builtins.h"
#include "core/fields/field_spec.h"
#include "core/fields/geodesic.h"
#include "core/fields/grid.h"
#include "core/fields/point_cloud_distance.h"
#include "core/fields/vertex_values.h"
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

/// A call to the server failed: exit code 2 for the caller's mistakes
/// (INVALID_ARGUMENT, NOT_FOUND), 1 otherwise.
class RemoteError : public std::runtime_error {
 public:
  RemoteError(const std::string& what, int exit_code) : std::runtime_error(what), exit_code(exit_code) {}
  int exit_code;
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
    "  isoslice functions [--server HOST:PORT]   list the built-in functions\n"
    "  isoslice health --server HOST:PORT [--service NAME]   is the server SERVING?\n"
    "  isoslice --help         this text ('isoslice extract --help' for the options)\n"
    "  isoslice --version\n"
    "\n"
    "extract and slice run in this process, or with --server HOST:PORT[,HOST:PORT...]\n"
    "on isoslice servers, with the same output files.\n"
    "\n"
    "Example:\n"
    "  isoslice extract --mesh bunny.off --normalize --field torus --iso 2,3,4 \\\n"
    "      --out bunny-torus.obj --stats bunny-torus.json\n"
    "\n"
    "Exit status: 0 success, 2 bad input, 1 internal error (or, for health, not serving).\n";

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
    "                         depend on it. Local runs only.\n"
    "  --normalize            Map the mesh uniformly into [-1,1]^3 first (centred, longest\n"
    "                         side spanning [-1,1]), as the paper does for its inputs\n"
    "                         and its functions (the built-ins) expect. The output is\n"
    "                         then in these coordinates.\n"
    "  --stats STATS.json     Also write counts, timings and errors as JSON.\n"
    "  slice only: --out-dir DIR (instead of --out) gets below/above (one isovalue) or\n"
    "  band-0..K, plus isolines.obj; --format obj|ply|off. --seam-mesh also writes\n"
    "  DIR/seam-mesh.FORMAT, all bands in one mesh with the seams duplicated, with the\n"
    "  band of each face (PLY: face property 'band'; OBJ: groups band_K) and\n"
    "  DIR/seam-mesh-bands.txt, one band per face per line, for any format.\n"
    "  --png PNG              Also draw a picture (--view iso|front|back|top|bottom|left|\n"
    "                         right, --size WxH, --up z|y).\n"

    "  --quiet                Print nothing on success.\n"
    "  --help                 This text.\n"
    "\n"
    "On a server (the output files are the same; stats and cut.json differ in timings):\n"
    "  --server TARGET        HOST:PORT, several HOST:PORT,HOST:PORT (calls balanced\n"
    "                         round robin, failed ones retried on the others), or a gRPC\n"
    "                         target such as dns:///NAME:PORT.\n"
    "  --mesh-id ID           Use a mesh uploaded before (instead of --mesh).\n"
    "  --upload               Upload --mesh to the server's cache first, print its id,\n"
    "                         then run the job on it.\n"
    "  --token TOKEN          Bearer token for a server started with --auth_token;\n"
    "  --token-file FILE      or read it from FILE.\n"
    "  --tls                  Use TLS (system roots); implied by the next three.\n"
    "  --tls-ca FILE          PEM root certificates to verify the server with.\n"
    "  --tls-cert FILE        PEM client certificate and --tls-key FILE its key\n"
    "  --tls-key FILE         (mutual TLS).\n"
    "  --tls-server-name N    Verify the server's certificate for name N.\n"
    "  --deadline SECONDS     Give up after this long (default: no limit).\n"
    "  --request-id ID        Tag the job in the server's logs (x-request-id).\n"
    "  --shards N             extract: split the faces into N ranges that run as N\n"
    "                         concurrent jobs, spread over the --server replicas, and\n"
    "                         merge them; the output is the same as one job's\n"
    "                         (default 1; N > 1 needs --mesh FILE, not with slice).\n"
    "  A progress bar is drawn on stderr when it is a terminal (not with --quiet).\n"
    "\n"
    "Flags take their value as '--flag value' or '--flag=value'.\n";

constexpr const char* kHealthHelp =
    "Usage: isoslice health --server TARGET [--service NAME] [--deadline SECONDS]\n"
    "                       [--token T | --token-file F] [--tls] [--tls-ca F]\n"
    "                       [--tls-cert F --tls-key F] [--tls-server-name N]\n"
    "Asks the server's grpc.health.v1 service whether it is serving: the whole\n"
    "server (default) or --service isoslice.v1.Isoslice. Prints the status; exit 0\n"
    "when SERVING, 1 otherwise, 2 for a usage error. Default deadline 10 s.\n";

constexpr const char* kFunctionsHelp =
    "Usage: isoslice functions [--server TARGET [connection flags as for health]]\n"
    "Lists the built-in functions: name, smoothness, expression and description;\n"
    "with --server, those of the server.\n";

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
  bool seam_mesh = false;  ///< slice: also write the bands joined into one seam mesh.
  bool quiet = false;

  // Network mode (--server): where and how to connect, and the mesh cache.
  std::string server;      ///< Empty: run in process.
  std::string mesh_id;     ///< A mesh cached on the server instead of --mesh.
  bool upload = false;     ///< Upload --mesh first, then run by its id.
  std::string token, token_file;
  bool tls = false;
  std::string tls_ca, tls_cert, tls_key, tls_server_name;
  double deadline = 0;     ///< Seconds; 0 = none.
  std::string request_id;
  int shards = 1;          ///< Face-range shards run as concurrent jobs (extract --server).
  std::string service;     ///< health: the service to ask about.
  std::vector<std::string_view> seen;  ///< Every flag given, for the checks after parsing.
  bool given(std::string_view flag) const {
    return std::find(seen.begin(), seen.end(), flag) != seen.end();
  }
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

/// The flags that say how to reach a server (extract, slice, health, functions).
std::vector<FlagDef> connection_flags() {
  return {
      {"--server", true, [](JobSpec& s, std::string_view v) { s.server = v; }},
      {"--token", true, [](JobSpec& s, std::string_view v) { s.token = v; }},
      {"--token-file", true, [](JobSpec& s, std::string_view v) { s.token_file = v; }},
      {"--tls", false, [](JobSpec& s, std::string_view) { s.tls = true; }},
      {"--tls-ca", true, [](JobSpec& s, std::string_view v) { s.tls_ca = v; }},
      {"--tls-cert", true, [](JobSpec& s, std::string_view v) { s.tls_cert = v; }},
      {"--tls-key", true, [](JobSpec& s, std::string_view v) { s.tls_key = v; }},
      {"--tls-server-name", true, [](JobSpec& s, std::string_view v) { s.tls_server_name = v; }},
      {"--deadline", true,
       [](JobSpec& s, std::string_view v) {
         s.deadline = parse_finite_double("--deadline", v);
         if (s.deadline <= 0) throw UsageError("--deadline: must be > 0 seconds");
       }},
      {"--request-id", true, [](JobSpec& s, std::string_view v) { s.request_id = v; }},
  };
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
      {"--seam-mesh", false, [](JobSpec& s, std::string_view) { s.seam_mesh = true; }},
      {"--mesh-id", true, [](JobSpec& s, std::string_view v) { s.mesh_id = v; }},
      {"--upload", false, [](JobSpec& s, std::string_view) { s.upload = true; }},
      {"--shards", true,
       [](JobSpec& s, std::string_view v) {
         s.shards = static_cast<int>(parse_integer("--shards", v, 1, 4096));
       }},
  };
  static const std::vector<FlagDef> all = [] {
    std::vector<FlagDef> v = flags;
    for (FlagDef& f : connection_flags()) v.push_back(std::move(f));
    return v;
  }();
  return all;
}

/// Parses `--flag value` / `--flag=value` arguments of `command` into `spec`.
/// Returns false if --help was asked.
bool parse_flags(std::string_view command, const std::vector<std::string_view>& args,
                 const std::vector<FlagDef>& flags, JobSpec& spec) {
  for (size_t i = 0; i < args.size(); ++i) {
    std::string_view arg = args[i];
    if (arg == "--help" || arg == "-h") return false;
    if (arg.substr(0, 2) != "--")
      throw UsageError(std::string(command) + ": unexpected argument " + in_quotes(arg) +
                       " (see 'isoslice " + std::string(command) + " --help')");
    size_t eq = arg.find('=');
    std::string_view name = arg.substr(0, eq);
    const FlagDef* flag = nullptr;
    for (const FlagDef& f : flags)
      if (f.name == name) flag = &f;
    if (!flag)
      throw UsageError(std::string(command) + ": unknown flag " + in_quotes(name) +
                       " (see 'isoslice " + std::string(command) + " --help')");
    if (spec.given(name)) throw UsageError(std::string(name) + " given more than once");
    spec.seen.push_back(name);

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
  return true;
}

/// Connection flags only make sense with a server, and mutual TLS needs both files.
void check_connection_flags(const JobSpec& spec) {
  if (spec.server.empty()) {
    for (std::string_view f : {"--token", "--token-file", "--tls", "--tls-ca", "--tls-cert", "--tls-key",
                               "--tls-server-name", "--deadline", "--request-id", "--mesh-id",
                               "--upload"})
      if (spec.given(f)) throw UsageError(std::string(f) + " needs --server HOST:PORT");
    return;
  }
  if (spec.given("--token") && spec.given("--token-file"))
    throw UsageError("--token and --token-file both give the token; use one");
  if (spec.given("--tls-cert") != spec.given("--tls-key"))
    throw UsageError("--tls-cert and --tls-key go together (mutual TLS)");
}

/// Parses the arguments after "extract". Returns nullopt if --help was asked.
std::optional<JobSpec> parse_extract(const std::vector<std::string_view>& args,
                                     bool slice = false) {
  JobSpec spec;
  spec.slice = slice;
  if (!parse_flags("extract", args, extract_flags(), spec)) return std::nullopt;
  check_connection_flags(spec);
  const bool remote = !spec.server.empty();
  if (remote && spec.given("--threads"))
    throw UsageError("--threads applies to local runs; the server chooses its workers");
  if (spec.given("--mesh") && spec.given("--mesh-id"))
    throw UsageError("--mesh and --mesh-id both give the mesh; use one");
  if (spec.upload && !spec.given("--mesh")) throw UsageError("--upload needs --mesh FILE");
  if (spec.shards > 1) {
    if (!remote) throw UsageError("--shards N needs --server: the shards run as jobs on servers");
    if (slice) throw UsageError("--shards: the cut is not sharded; run slice without it");
    if (!spec.given("--mesh"))
      throw UsageError("--shards N needs --mesh FILE: its faces are split");
    if (spec.upload)
      throw UsageError("--shards uploads the mesh to every replica itself; leave out --upload");
  }

  for (auto [value_missing, name] : {std::pair{spec.mesh_path.empty() && spec.mesh_id.empty(),
                                               remote ? "--mesh FILE (or --mesh-id ID)" : "--mesh FILE"},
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
  if (!slice && spec.seam_mesh) throw UsageError("--seam-mesh belongs to 'isoslice slice'");
  if (!slice && spec.given("--format")) throw UsageError("--format belongs to 'isoslice slice'");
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
  auto given = [&](std::string_view flag) { return spec.given(flag); };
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

// edge_list: keep the mesh's edge list and the curve pieces in the result,
// which only the cut reads.
JobOutcome run_local(const JobSpec& spec, bool edge_list) {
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
  opts.edge_list = edge_list;
  opts.keep_pieces = edge_list;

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
  // slice names its own files (out_path is empty there).
  std::string written = spec.out_path;
  if (!spec.stats_path.empty()) written += (written.empty() ? "" : ", ") + spec.stats_path;
  if (!written.empty()) std::printf("wrote   %s\n", written.c_str());
}

// ---- Network mode ------------------------------------------------------------

/// Writes `text` to `path` as is. Throws IoError naming the path.
void write_text_file(const std::string& path, const std::string& text) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) throw IoError("cannot write " + path);
  bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  ok = std::fclose(f) == 0 && ok;
  if (!ok) throw IoError("cannot write " + path);
}

std::string read_text_file(const std::string& path, std::string_view flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(std::string(flag) + ": cannot read " + in_quotes(path));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// The message for a failed call, with the exit code its status deserves.
[[noreturn]] void throw_remote(const absl::Status& s, const std::string& server) {
  const std::string msg(s.message());
  switch (s.code()) {
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kNotFound:
      throw RemoteError(msg, 2);  // the server says what and where
    case absl::StatusCode::kUnavailable:
      throw RemoteError("cannot reach server at " + server + ": " + msg, 1);
    case absl::StatusCode::kDeadlineExceeded:
      throw RemoteError("server at " + server + ": deadline exceeded (--deadline): " + msg, 1);
    case absl::StatusCode::kUnauthenticated:
      throw RemoteError("server at " + server + " refused the call (UNAUTHENTICATED; --token?): " + msg, 1);
    default:
      throw RemoteError("server at " + server + ": " + absl::StatusCodeToString(s.code()) + ": " + msg, 1);
  }
}

std::unique_ptr<Client> connect(const JobSpec& spec) {
  ClientOptions o;
  o.target = spec.server;
  o.token = spec.token;
  if (!spec.token_file.empty()) {
    o.token = read_text_file(spec.token_file, "--token-file");
    while (!o.token.empty() && std::isspace(static_cast<unsigned char>(o.token.back()))) o.token.pop_back();
    if (o.token.empty()) throw UsageError("--token-file: " + in_quotes(spec.token_file) + " is empty");
  }
  o.tls = spec.tls;
  o.tls_root_ca_file = spec.tls_ca;
  o.tls_cert_file = spec.tls_cert;
  o.tls_key_file = spec.tls_key;
  o.tls_server_name = spec.tls_server_name;
  o.deadline_seconds = spec.deadline;
  auto client = std::make_unique<Client>(o);
  // A target or TLS file we cannot use is the caller's to fix.
  if (!client->status().ok()) throw UsageError("--server: " + std::string(client->status().message()));
  return client;
}

/// A bar on stderr fed by the server's Progress messages; nothing unless
/// enabled (stderr is a terminal and not --quiet).
class ProgressBar {
 public:
  explicit ProgressBar(bool enabled) : enabled_(enabled) {}
  ~ProgressBar() { clear(); }
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  void update(std::string_view phase, uint64_t done, uint64_t total) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    if (phase == phase_ && done < total && now - last_ < std::chrono::milliseconds(50)) return;
    phase_ = phase;
    last_ = now;
    constexpr int kWidth = 32;
    const double frac = total ? std::min(1.0, static_cast<double>(done) / static_cast<double>(total)) : 0;
    const int filled = static_cast<int>(frac * kWidth + 0.5);
    std::string bar(filled, '#');
    bar.append(kWidth - filled, '.');
    std::fprintf(stderr, "\r%-13.13s [%s] %3d%%", phase_.c_str(), bar.c_str(),
                 static_cast<int>(frac * 100 + 0.5));
    std::fflush(stderr);
    shown_ = true;
  }

  void clear() {
    if (!shown_) return;
    std::fputs("\r\033[K", stderr);
    std::fflush(stderr);
    shown_ = false;
  }

 private:
  bool enabled_;
  bool shown_ = false;
  std::string phase_;
  std::chrono::steady_clock::time_point last_{};
};

// Geodesic sources come inline ("12,57" or "v 12") or from a file, as in core.
std::string geodesic_source_text(const std::string& sources) {
  std::ifstream in(sources);
  if (!in) return sources;
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// The number of values in a vertex values file (lines with a number once
/// '#' comments and blanks are dropped), for a mesh known only by its id;
/// read_vertex_values then checks every line, and the server the count.
size_t count_value_lines(const std::string& path) {
  std::ifstream in(path);
  size_t n = 0;
  std::string line;
  while (std::getline(in, line)) {
    line = line.substr(0, line.find('#'));
    if (line.find_first_not_of(" \t\r\v\f") != std::string::npos) ++n;
  }
  return n;
}

/// Reads the field's data files into `field`'s in-memory members, which the
/// client sends; `path` stays as the data's name. `mesh` is null for a mesh
/// known only by its id.
void load_field_data(const JobSpec& spec, FieldSpec& field, const TriangleMesh* mesh) {
  using Kind = FieldSpec::Kind;
  try {
    switch (field.kind) {
      case Kind::expression:
        break;
      case Kind::vertex_values:
        field.vertex_values =
            read_vertex_values(field.path, mesh ? mesh->num_vertices() : count_value_lines(field.path));
        break;
      case Kind::grid:
        field.grid = read_grid(field.path);
        break;
      case Kind::mesh_distance: {
        TriangleMesh ref = read_mesh(field.path);
        field.reference_mesh = TriangleMesh{std::move(ref.positions), std::move(ref.triangles), {}, {}, {}};
        break;
      }
      case Kind::point_cloud_distance:
        field.points = read_point_cloud(field.path);
        break;
      case Kind::geodesic:
        field.geodesic_sources = parse_geodesic_sources(geodesic_source_text(field.sources));
        break;
    }
  } catch (const InvalidInput& e) {
    throw InvalidInput(std::string(spec.field_flags[0]) + ": " + e.what());
  }
}

PictureRequest::View picture_view(RenderOptions::View v) {
  using V = RenderOptions::View;
  using P = PictureRequest::View;
  switch (v) {
    case V::iso: return P::iso;
    case V::front: return P::front;
    case V::back: return P::back;
    case V::top: return P::top;
    case V::bottom: return P::bottom;
    case V::left: return P::left;
    case V::right: return P::right;
  }
  return P::iso;
}

/// What a job on the server produced, with the local mesh if there is one.
struct RemoteOutcome {
  TriangleMesh mesh;       ///< As the server sliced it (normalized if asked); empty with --mesh-id.
  bool have_mesh = false;
  JobResult result;
  std::optional<UploadResult> upload;
  double seconds_reading = 0;  ///< Mesh and field data read locally.
  double seconds_total = 0;    ///< Reading, upload and the job.
};

RemoteOutcome run_remote(const JobSpec& spec) {
  const auto t0 = std::chrono::steady_clock::now();
  std::unique_ptr<Client> client = connect(spec);
  RemoteOutcome out;
  JobRequest job;
  if (!spec.mesh_path.empty()) {
    out.mesh = read_mesh(spec.mesh_path);
    out.have_mesh = true;
  }
  job.field = spec.field_spec;
  load_field_data(spec, job.field, out.have_mesh ? &out.mesh : nullptr);
  out.seconds_reading = seconds_since(t0);

  ProgressBar bar(!spec.quiet && isatty(STDERR_FILENO));
  auto show = [&bar](std::string_view phase, uint64_t done, uint64_t total) { bar.update(phase, done, total); };
  if (spec.upload) {
    absl::StatusOr<UploadResult> up = client->upload_mesh(out.mesh, spec.mesh_path, show);
    if (!up.ok()) throw_remote(up.status(), spec.server);
    out.upload = *up;
    job.mesh_id = up->mesh_id;
  } else if (!spec.mesh_id.empty()) {
    job.mesh_id = spec.mesh_id;
  } else {
    job.mesh = &out.mesh;
  }
  job.mesh_name = spec.mesh_path.empty() ? spec.mesh_id : spec.mesh_path;
  job.isovalues = spec.isovalues;
  job.method = spec.method;
  if (spec.method == IsolineMethod::power)
    job.samples = spec.samples;
  else
    job.plm_subdivisions = spec.plm_subdivisions;
  job.tolerance = spec.tolerance;
  job.hidden_search = !spec.hidden_search               ? HiddenSearch::off
                      : spec.hidden_search_reach == 0 ? HiddenSearch::full
                                                      : HiddenSearch::automatic;
  job.normalize = spec.normalize;
  job.want_cut = spec.slice;
  // Pictures are drawn here from the results, with the code local runs use,
  // unless only the server has the mesh.
  job.want_picture = !spec.png_path.empty() && !spec.slice && !out.have_mesh;
  job.picture = {picture_view(spec.render.view), spec.render.width, spec.render.height,
                 spec.render.up == RenderOptions::Up::y};
  job.request_id = spec.request_id;

  absl::StatusOr<JobResult> r =
      spec.shards > 1 ? client->run_sharded(job, spec.shards, show) : client->run(job, show);
  bar.clear();
  if (!r.ok()) throw_remote(r.status(), spec.server);
  out.result = std::move(*r);
  if (out.have_mesh && spec.normalize) normalize_to_unit_cube(out.mesh);
  out.seconds_total = seconds_since(t0);
  return out;
}

/// A number member of the stats JSON (one member per line), or nullopt.
std::optional<double> json_number(const std::string& json, std::string_view key) {
  const std::string needle = "\"" + std::string(key) + "\": ";
  size_t at = json.find(needle);
  if (at == std::string::npos) return std::nullopt;
  const char* begin = json.c_str() + at + needle.size();
  char* end = nullptr;
  double v = std::strtod(begin, &end);
  if (end == begin) return std::nullopt;
  return v;
}

size_t json_count(const std::string& json, std::string_view key) {
  std::optional<double> v = json_number(json, key);
  return v && *v > 0 ? static_cast<size_t>(*v) : 0;
}

IsolineResult polylines_of(JobResult& r) {
  IsolineResult out;
  out.isovalues = r.isovalues;
  out.polylines = std::move(r.polylines);
  return out;
}

void print_remote_summary(const JobSpec& spec, const RemoteOutcome& job, const std::string& written) {
  const JobResult& r = job.result;
  const std::string& stats = r.stats_json;
  const std::string mesh = spec.mesh_path.empty() ? "mesh " + spec.mesh_id : spec.mesh_path;
  std::printf("mesh    %s: %llu faces, %llu vertices%s\n", mesh.c_str(),
              static_cast<unsigned long long>(r.num_faces),
              static_cast<unsigned long long>(r.num_vertices),
              spec.normalize ? " (normalized to [-1,1]^3)" : "");
  if (job.upload)
    std::printf("upload  mesh id %s (%s, %llu bytes on the server; sent %llu messages, %llu bytes, "
                "in %.3f s)\n",
                job.upload->mesh_id.c_str(), job.upload->already_cached ? "already cached" : "stored",
                static_cast<unsigned long long>(job.upload->bytes),
                static_cast<unsigned long long>(job.upload->wire.messages_sent),
                static_cast<unsigned long long>(job.upload->wire.bytes_sent), job.upload->wire.seconds_total);
  std::printf("field   %s\n", r.field_description.c_str());
  if (spec.method == IsolineMethod::plm)
    std::printf("method  plm, K = %d%s\n", spec.plm_subdivisions,
                spec.plm_subdivisions == 1 ? " (linear interpolation on the mesh)"
                                           : " (edges split into K)");
  else
    std::printf("method  power, %d samples per edge\n", spec.samples);
  std::printf("result  %llu crossed faces, %llu polylines (%llu closed), %llu points\n",
              static_cast<unsigned long long>(r.crossed_faces),
              static_cast<unsigned long long>(r.num_polylines),
              static_cast<unsigned long long>(r.closed_polylines),
              static_cast<unsigned long long>(r.points));
  std::printf("error   E_avg %.3g, E_max %.3g (|f - c| along the segments)\n", r.e_avg, r.e_max);
  std::printf("time    %.3f s extraction on %zu server threads, %.3f s end to end, %.3f s reading\n",
              r.seconds_extraction, json_count(stats, "threads"), job.seconds_total,
              job.seconds_reading);
  const WireStats& w = r.wire;
  std::printf(
      "server  %s, request %s: sent %llu messages (%llu bytes), received %llu (%llu bytes), "
      "first result after %.3f s%s\n",
      spec.server.c_str(), r.request_id.c_str(), static_cast<unsigned long long>(w.messages_sent),
      static_cast<unsigned long long>(w.bytes_sent),
      static_cast<unsigned long long>(w.messages_received),
      static_cast<unsigned long long>(w.bytes_received), w.seconds_to_first_result,
      w.attempts > 1 && r.shards.empty() ? (", " + std::to_string(w.attempts) + " attempts").c_str()
                                         : "");
  if (!r.shards.empty()) {
    // Where the shards ran: each replica with its count, and the slowest.
    std::vector<std::pair<std::string, int>> on;
    double slowest = 0;
    int calls = 0;
    for (const ShardReport& s : r.shards) {
      calls += s.attempts;
      std::string peer = s.peer;
      for (std::string_view scheme : {"ipv4:", "ipv6:"})
        if (peer.rfind(scheme, 0) == 0) peer.erase(0, scheme.size());
      auto it = std::find_if(on.begin(), on.end(), [&](const auto& p) { return p.first == peer; });
      if (it == on.end())
        on.push_back({peer, 1});
      else
        ++it->second;
      slowest = std::max(slowest, s.seconds);
    }
    std::string where;
    for (const auto& [peer, n] : on)
      where += (where.empty() ? "" : ", ") + peer + " x" + std::to_string(n);
    const std::string retried = calls > static_cast<int>(r.shards.size())
                                    ? ", " + std::to_string(calls) + " calls with retries"
                                    : "";
    std::printf("shards  %zu on %zu replica%s (%s)%s, slowest %.3f s\n", r.shards.size(), on.size(),
                on.size() == 1 ? "" : "s", where.c_str(), retried.c_str(), slowest);
  }
  if (size_t n = json_count(stats, "degenerate_faces")) std::printf("note    %zu zero-area faces skipped\n", n);
  if (size_t n = json_count(stats, "nan_points"))
    std::printf("note    f is NaN or infinite at %zu samples; %zu faces skipped\n", n,
                json_count(stats, "nan_faces_total"));
  if (size_t n = json_count(stats, "unconverged_points"))
    std::printf("note    %zu points missed the refinement tolerance\n", n);
  if (size_t n = json_count(stats, "unresolved_regions"))
    std::printf("note    %zu regions may hide unresolved isoline pieces\n", n);
  if (!written.empty()) std::printf("wrote   %s\n", written.c_str());
}

int run_extract_remote(const JobSpec& spec) {
  check_output_directory("--out", spec.out_path);
  if (!spec.stats_path.empty()) check_output_directory("--stats", spec.stats_path);
  if (!spec.png_path.empty()) check_output_directory("--png", spec.png_path);
  RemoteOutcome job = run_remote(spec);
  IsolineResult lines = polylines_of(job.result);
  write_polylines_obj(lines, spec.out_path);
  if (!spec.stats_path.empty()) write_text_file(spec.stats_path, job.result.stats_json);
  if (!spec.png_path.empty()) {
    if (job.have_mesh) {
      render_png(RenderScene{&job.mesh, {}, lines.polylines}, spec.png_path, spec.render);
    } else {
      if (job.result.png.empty()) throw RemoteError("server at " + spec.server + " sent no picture", 1);
      write_text_file(spec.png_path, job.result.png);
    }
  }
  if (!spec.quiet) {
    print_remote_summary(spec, job,
                         spec.out_path + (spec.stats_path.empty() ? "" : ", " + spec.stats_path));
    if (!spec.png_path.empty()) std::printf("picture %s\n", spec.png_path.c_str());
  }
  return 0;
}

// The pieces of a slice into --out-dir (below/above or band-K) and, with
// --seam-mesh, the bands joined into one mesh with its face labels. Both
// local and remote slices write through here, so their files match.
std::vector<std::string> write_bands(const JobSpec& spec, const std::vector<TriangleMesh>& bands) {
  const std::string dir = spec.out_dir + "/";
  std::vector<std::string> written;
  for (size_t b = 0; b < bands.size(); ++b) {
    std::string name = bands.size() == 2 ? (b == 0 ? "below" : "above") : "band-" + std::to_string(b);
    written.push_back(dir + name + "." + spec.format);
    write_mesh(bands[b], written.back());
  }
  if (spec.seam_mesh) {
    SeamMesh seams = join_bands(bands);
    MeshWriteOptions opts;
    opts.face_labels = seams.face_band;
    opts.face_label_name = "band";
    written.push_back(dir + "seam-mesh." + spec.format);
    write_mesh(seams.mesh, written.back(), opts);
    written.push_back(dir + "seam-mesh-bands.txt");
    write_face_labels(seams.face_band, written.back());
  }
  return written;
}

int run_slice_remote(const JobSpec& spec) {
  std::error_code ec;
  std::filesystem::create_directories(spec.out_dir, ec);
  if (!std::filesystem::is_directory(spec.out_dir))
    throw IoError("--out-dir: cannot create " + in_quotes(spec.out_dir));
  if (!spec.stats_path.empty()) check_output_directory("--stats", spec.stats_path);
  if (!spec.png_path.empty()) check_output_directory("--png", spec.png_path);
  RemoteOutcome job = run_remote(spec);
  const std::vector<TriangleMesh>& bands = job.result.bands;
  const std::string dir = spec.out_dir + "/";
  std::vector<std::string> written = write_bands(spec, bands);
  IsolineResult lines = polylines_of(job.result);
  write_polylines_obj(lines, dir + "isolines.obj");
  if (!spec.stats_path.empty()) write_text_file(spec.stats_path, job.result.stats_json);
  write_text_file(dir + "cut.json", job.result.cut_json);
  if (!spec.png_path.empty()) {
    RenderScene scene;
    for (const TriangleMesh& b : bands) scene.bands.push_back(&b);
    scene.polylines = lines.polylines;
    render_png(scene, spec.png_path, spec.render);
  }
  if (!spec.quiet) {
    print_remote_summary(spec, job, spec.stats_path);
    const std::string& cut = job.result.cut_json;
    std::printf("cut     %zu faces in, %zu out (%zu split), min angle %.2f deg, area %.12g -> %.12g, "
                "%.3f s\n",
                json_count(cut, "faces_in"), json_count(cut, "faces_out"), json_count(cut, "cut_faces"),
                json_number(cut, "min_angle_degrees").value_or(0), json_number(cut, "area_in").value_or(0),
                json_number(cut, "area_out").value_or(0), job.result.seconds_cut);
    for (const std::string& w : written) std::printf("wrote   %s\n", w.c_str());
    std::printf("wrote   %sisolines.obj, %scut.json\n", dir.c_str(), dir.c_str());
    if (!spec.png_path.empty()) std::printf("picture %s\n", spec.png_path.c_str());
  }
  return 0;
}

int run_extract(const JobSpec& spec) {
  if (!spec.server.empty()) return run_extract_remote(spec);
  check_output_directory("--out", spec.out_path);
  if (!spec.stats_path.empty()) check_output_directory("--stats", spec.stats_path);
  JobOutcome job = run_local(spec, /*edge_list=*/false);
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
  if (!spec.server.empty()) return run_slice_remote(spec);
  std::error_code ec;
  std::filesystem::create_directories(spec.out_dir, ec);
  if (!std::filesystem::is_directory(spec.out_dir))
    throw IoError("--out-dir: cannot create " + in_quotes(spec.out_dir));
  if (!spec.stats_path.empty()) check_output_directory("--stats", spec.stats_path);
  JobOutcome job = run_local(spec, /*edge_list=*/true);
  CutOptions cut_opts;
  cut_opts.threads = spec.threads;
  CutResult cut = cut_mesh(job.mesh, job.result, *job.field, cut_opts);
  const std::string dir = spec.out_dir + "/";
  std::vector<std::string> written = write_bands(spec, cut.bands);
  write_polylines_obj(job.result, dir + "isolines.obj");
  if (!spec.stats_path.empty()) write_stats_json(job.result, job.info, spec.stats_path);
  // The cut's own figures next to the pieces.
  write_text_file(dir + "cut.json", cut_stats_json(cut, job.result.stats.seconds.total));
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

void print_function(const std::string& name, bool smooth, const std::string& expression,
                    const std::string& description) {
  std::printf("%-12s %-10s %s\n", name.c_str(), smooth ? "smooth" : "non-smooth", expression.c_str());
  if (!description.empty()) std::printf("%-12s %-10s %s\n", "", "", description.c_str());
}

// functions: the built-ins, of this build or of a server.
int run_functions(const std::vector<std::string_view>& args) {
  JobSpec spec;
  if (!parse_flags("functions", args, connection_flags(), spec)) {
    std::fputs(kFunctionsHelp, stdout);
    return 0;
  }
  check_connection_flags(spec);
  if (spec.server.empty()) {
    for (const BuiltinFunction& f : builtin_functions())
      print_function(f.name, f.smooth, f.expression, f.description);
    return 0;
  }
  if (!spec.given("--deadline")) spec.deadline = 10;
  absl::StatusOr<FunctionList> list = connect(spec)->list_functions();
  if (!list.ok()) throw_remote(list.status(), spec.server);
  for (const RemoteFunction& f : list->functions)
    print_function(f.name, f.smooth, f.expression, f.description);
  return 0;
}

// health: grpc.health.v1 Check. Exit 0 only when SERVING.
int run_health(const std::vector<std::string_view>& args) {
  JobSpec spec;
  std::vector<FlagDef> flags = connection_flags();
  flags.push_back({"--service", true, [](JobSpec& s, std::string_view v) { s.service = v; }});
  if (!parse_flags("health", args, flags, spec)) {
    std::fputs(kHealthHelp, stdout);
    return 0;
  }
  if (spec.server.empty()) throw UsageError("health: missing --server HOST:PORT (see 'isoslice health --help')");
  check_connection_flags(spec);
  if (!spec.given("--deadline")) spec.deadline = 10;
  absl::StatusOr<bool> serving = connect(spec)->health(spec.service);
  const std::string what = spec.service.empty() ? "" : " service " + in_quotes(spec.service);
  if (!serving.ok()) {
    if (serving.status().code() == absl::StatusCode::kNotFound)
      throw RemoteError("server at " + spec.server + " does not know" + what + ": " +
                            std::string(serving.status().message()),
                        1);
    try {
      throw_remote(serving.status(), spec.server);
    } catch (const RemoteError& e) {
      throw RemoteError(e.what(), 1);  // any failure is "not healthy", not bad input
    }
  }
  if (*serving) {
    std::printf("SERVING\n");
    return 0;
  }
  std::printf("NOT_SERVING\n");
  throw RemoteError("server at " + spec.server + what + " is NOT_SERVING", 1);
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
  if (cmd == "functions") return run_functions(rest);
  if (cmd == "health") return run_health(rest);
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
  retain_freed_memory();  // the cut reuses what the extraction freed
  std::vector<std::string_view> args(argv + 1, argv + argc);
  try {
    return run(args);
  } catch (const UsageError& e) {
    return fail(2, "error", e.what());
  } catch (const RemoteError& e) {
    return fail(e.exit_code, "error", e.what());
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
