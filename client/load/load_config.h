// isoslice-load's inputs: the command line and the job mix.
//
// A mix is a list of job templates, each drawn with probability proportional
// to its weight. It comes from --config FILE, one entry per line:
//
//   # weight, then the job; a value with spaces goes in double quotes
//   weight=3 mesh=data/meshes/bunny00.off normalize=1 field=torus iso=2,3 samples=10
//   weight=1 mesh=icosphere:4 field="sin(6*x) + z" iso=0 reuse=1
//
// Keys left out take the defaults below (field z, iso 0: the slice z = 0).
//
// or, without a config, from the single-job flags (--mesh, --field, ...).
// A mesh is a file (.obj, .off, .ply, .stl) or a generated shape (see
// make_load_mesh), so a load needs no files.
#pragma once

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "core/isolines.h"
#include "core/mesh.h"

namespace isoslice::load {

/// A command line or config that cannot be run (exit code 2).
class UsageError : public std::runtime_error {
 public:
  explicit UsageError(const std::string& what) : std::runtime_error(what) {}
};

/// One job template of the mix. Keys of the config line in brackets.
struct MixEntry {
  double weight = 1;                    ///< [weight] Relative frequency, > 0.
  std::string mesh;                     ///< [mesh] File or generated shape, as written.
  std::string field = "z";              ///< [field] Built-in name or expression in x, y, z.
  std::vector<double> isovalues = {0};  ///< [iso] Comma-separated.
  IsolineMethod method = IsolineMethod::power;  ///< [method] power or plm.
  std::optional<int> samples;           ///< [samples] power: Steiner points per edge (server default).
  std::optional<int> plm_subdivisions;  ///< [subdivisions] plm: K (server default).
  double tolerance = 0;                 ///< [tolerance] Model units; 0 = off.
  bool normalize = false;               ///< [normalize] 0/1: map the mesh into [-1,1]^3.
  bool cut = false;                     ///< [cut] 0/1: also cut the mesh into bands.
  bool polylines = true;                ///< [polylines] 0/1: send the polylines back.
  bool reuse = false;                   ///< [reuse] 0/1: upload the mesh once, jobs name its id.
  std::string name;                     ///< [name] Label in reports; default from mesh and field.

  /// The label used in tables: `name`, or "MESH FIELD@ISO".
  std::string label() const;
};

/// Parses one config line of `key=value` pairs (unknown keys, bad values and
/// a missing mesh are errors). `where` ("FILE:LINE") prefixes messages.
/// Throws UsageError.
MixEntry parse_mix_line(std::string_view line, const std::string& where);

/// Reads a config file: one MixEntry per non-empty line, '#' starts a
/// comment outside quotes. Throws UsageError (also for a file without
/// entries or that cannot be read).
std::vector<MixEntry> read_mix_config(const std::string& path);

/// A mesh spec: "icosphere:S" (20 * 4^S faces, radius 1),
/// "torus:NUxNV" (R = 0.6, r = 0.25, 2 * NU * NV faces),
/// "grid:NXxNY" (the square [-1,1]^2 at z = 0, 2 * NX * NY faces),
/// "cone:SEGMENTSxRINGS" (open cone of height 1 over the unit circle),
/// or a mesh file. Throws UsageError for a malformed shape, and the mesh
/// reader's IoError / InvalidInput for files.
TriangleMesh make_load_mesh(const std::string& spec);

/// "1,4,16" -> {1, 4, 16}; also "-0.5,0.5". Throws UsageError naming `what`.
std::vector<double> parse_number_list(std::string_view text, const std::string& what);

/// Everything the command line says.
struct LoadOptions {
  // Where and how to connect.
  std::string target = "127.0.0.1:50051";  ///< HOST:PORT[,HOST:PORT...] or a gRPC target URI.
  bool tls = false;
  std::string tls_ca, tls_cert, tls_key, tls_server_name;
  std::string token;             ///< Bearer token (--token, or read from --token-file).
  double timeout_seconds = 0;    ///< Per-job deadline; 0 = none.
  int max_attempts = 4;          ///< Attempts per call (the client retries UNAVAILABLE only).
  bool f32_positions = false;    ///< Stream meshes as float32.

  // The load.
  int concurrency = 1;           ///< Closed loop: workers, each with one job in flight.
  double rate = 0;               ///< Open loop: jobs/s offered; 0 = closed loop.
  int max_outstanding = 64;      ///< Open loop: jobs in flight at most; arrivals beyond are dropped.
  bool poisson = false;          ///< Open loop: exponential gaps instead of even spacing.
  double late_ms = 10;           ///< Open loop: a job sent later than this after its slot is "late".
  double duration_seconds = 0;   ///< Per level, after the warmup; 0 = until --requests (or 10 s).
  uint64_t requests = 0;         ///< Per level, measured jobs; 0 = until --duration.
  double warmup_seconds = 1;     ///< Per level, excluded from the statistics.
  double grace_seconds = 60;     ///< After a level ends, how long jobs in flight may still finish.
  double shed_backoff_ms = 0;    ///< Closed loop: a worker's pause after RESOURCE_EXHAUSTED.
  std::vector<double> sweep;     ///< Levels: concurrencies (or rates with --rate); empty = one.
  uint64_t seed = 1;             ///< Of the mix's random draws.

  // The mix.
  std::string config;            ///< --config FILE; else the single entry below.
  MixEntry single;
  bool verify = false;           ///< Compare each result with the entry's first.
  bool no_probe = false;         ///< Skip the one job per entry run before the load.

  std::vector<int> server_pids;  ///< --server-pid: local servers to watch in /proc.

  // Output.
  std::string json, plot, csv;
  bool quiet = false;
};

/// Parses argv. Returns nullopt after printing --help. Throws UsageError.
std::optional<LoadOptions> parse_command_line(int argc, char** argv);

/// The --help text.
const char* load_help();

}  // namespace isoslice::load
