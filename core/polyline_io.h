// Writing isolines and their statistics: OBJ polylines and a stats JSON.
//
// OBJ conventions (what write_polylines_obj emits and read_polylines_obj
// expects):
//   # isoslice polylines: <n> isovalues, <m> polylines, <p> points
//   o iso_<k>                  one group per isovalue k, in order, even if empty
//   # isovalue <k> = <c>
//   v x y z                    the group's points, polyline by polyline
//   l i j ...                  one line per polyline, 1-based global indices;
//                              a closed polyline repeats its first index last
// Numbers are written in shortest round-trip form (std::to_chars), so reading
// the file back gives the same doubles. The output depends only on the
// result, so equal results give byte-identical files.
#pragma once

#include <string>
#include <vector>

#include "core/cut_mesh.h"
#include "core/isolines.h"

namespace isoslice {

/// The OBJ text of r.polylines (conventions above). Polylines of isovalue k
/// go to group iso_k in the order they appear in r.polylines.
/// Throws InvalidInput if a polyline's iso index is not below r.isovalues.size().
std::string polylines_obj_string(const IsolineResult& r);

/// Writes polylines_obj_string(r) to `path`. Throws IoError if the file cannot
/// be written, InvalidInput as polylines_obj_string.
void write_polylines_obj(const IsolineResult& r, const std::string& path);

/// Polylines read back from an OBJ file.
struct PolylineFile {
  /// Isovalues from the `# isovalue k = c` comments, indexed by k; NaN for an
  /// index named by a group but without such a comment.
  std::vector<double> isovalues;
  /// In file order. `iso` comes from the enclosing `o iso_<k>` group (0 before
  /// any group); a line whose last index repeats its first is a closed
  /// polyline, and the repeated index is dropped. `faces`
  /// stays empty: OBJ does not carry it.
  std::vector<Polyline> polylines;
};

/// Parses OBJ polyline text. Accepts `v`, `l` (with `v/vt` forms and negative
/// relative indices), `o`/`g` and comments, and ignores other statements.
/// Throws InvalidInput naming the line for malformed numbers or indices out
/// of range.
PolylineFile parse_polylines_obj(const std::string& text);

/// Reads and parses a file written by write_polylines_obj (or any OBJ with
/// `l` elements). Throws IoError if it cannot be read, InvalidInput as
/// parse_polylines_obj.
PolylineFile read_polylines_obj(const std::string& path);

/// What the stats JSON records about the job besides the result itself.
struct StatsInfo {
  std::string mesh;               ///< Mesh file path or other description.
  std::string field;              ///< The field as the user gave it (name or expression).
  std::string field_description;  ///< Field::description(), e.g. the expanded expression.
  IsolineMethod method = IsolineMethod::power;
  int samples = 0;           ///< Steiner points per edge (power only; written only then).
  int plm_subdivisions = 1;  ///< Edge subdivisions (plm only; written only then).
  double tolerance = 0;      ///< Geometric tolerance (0 = off).
  bool normalized = false;   ///< Mesh mapped into [-1, 1]^3 before extraction.
};

/// Longest nan_faces list written out; the full count is always written.
inline constexpr size_t kStatsMaxNanFaces = 1000;

/// The name of a method as the CLI and the stats JSON spell it: "power", "plm".
const char* method_name(IsolineMethod method);

/// A JSON object with the job (StatsInfo), every IsolineStats count, the
/// timings under "seconds", the errors, the isovalues and per-isovalue counts
/// under "per_isovalue". nan_faces is cut to the first kStatsMaxNanFaces
/// entries (nan_faces_total has the count). Non-finite numbers are written as
/// null; strings are escaped, and invalid UTF-8 becomes U+FFFD. Ends with a
/// newline.
std::string stats_json(const IsolineResult& r, const StatsInfo& info);

/// Writes stats_json(r, info) to `path`. Throws IoError on failure.
void write_stats_json(const IsolineResult& r, const StatsInfo& info, const std::string& path);

/// The cut's figures as `isoslice slice` writes them to cut.json: faces in
/// and out, split and skipped faces, bands, minimum angle, areas, and the
/// cut's time next to the extraction's. Ends with a newline.
std::string cut_stats_json(const CutResult& cut, double extraction_seconds);

}  // namespace isoslice
