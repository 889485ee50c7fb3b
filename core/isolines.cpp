// The driver: extract_isolines runs the stages of core/isolines/stages.h in
// the paper's order, the sampling once and then the others per isovalue.

#include "core/isolines.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include "core/isolines/stages.h"
#include "core/plm.h"

namespace isoslice {

const char* phase_name(IsolinePhase phase) {
  switch (phase) {
    case IsolinePhase::sampling: return "sampling";
    case IsolinePhase::crossings: return "crossings";
    case IsolinePhase::power_diagram: return "power_diagram";
    case IsolinePhase::refinement: return "refinement";
    case IsolinePhase::chaining: return "chaining";
    case IsolinePhase::done: return "done";
  }
  return "unknown";
}

namespace isolines_detail {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// InvalidInput for an empty or non-finite isovalue list, or options out of range.
void check_options(const IsolineOptions& o, std::span<const double> isovalues) {
  if (isovalues.empty()) throw InvalidInput("isovalues: at least one is required");
  for (size_t i = 0; i < isovalues.size(); ++i)
    if (!std::isfinite(isovalues[i]))
      throw InvalidInput("isovalue " + std::to_string(i) + " is not finite");
  if (o.face_begin > o.face_end)
    throw InvalidInput("face range: begin " + std::to_string(o.face_begin) + " is after end " +
                       std::to_string(o.face_end));
  if (o.samples < 0 || o.samples > kMaxSamples)
    throw InvalidInput("samples: " + std::to_string(o.samples) + " is outside [0, " +
                       std::to_string(kMaxSamples) + "]");
  if (o.method == IsolineMethod::plm &&
      (o.plm_subdivisions < 1 || o.plm_subdivisions > kMaxPlmSubdivisions))
    throw InvalidInput("plm_subdivisions: " + std::to_string(o.plm_subdivisions) +
                       " is outside [1, " + std::to_string(kMaxPlmSubdivisions) + "]");
  if (!(o.refine_tolerance > 0)) throw InvalidInput("refine_tolerance must be positive");
  if (!(o.tolerance >= 0) || !std::isfinite(o.tolerance))
    throw InvalidInput("tolerance must be a finite number >= 0");
  if (!(o.zero_tolerance >= 0)) throw InvalidInput("zero_tolerance must be >= 0");
}

// Curve points strictly inside the pieces (their crossings counted apart).
size_t interior_points(const std::vector<CurvePiece>& pieces) {
  size_t n = 0;
  for (const CurvePiece& p : pieces) n += p.interior.size();
  return n;
}

}  // namespace

void set_up_extraction(Extraction& ex, IsolineStats& st) {
  const TriangleMesh& mesh = ex.mesh;
  const IsolineOptions& opts = ex.opts;
  ex.par.pool = opts.pool;
  ex.par.max_threads = opts.threads;
  ex.par.cancel = opts.cancel;
  ThreadPool& pool = opts.pool ? *opts.pool : default_thread_pool();
  st.threads = opts.threads == 0 ? pool.size() : std::min<unsigned>(opts.threads, pool.size() + 1);

  ex.nv = mesh.num_vertices();
  {
    Box3 box = bounding_box(mesh);
    ex.distance_target = 1e-12 * std::max(norm(box.hi - box.lo), 1e-300);
  }
  ex.per_edge = opts.method == IsolineMethod::plm ? opts.plm_subdivisions - 1 : opts.samples;
}

void build_topology(Extraction& ex, IsolineStats& st) {
  const TriangleMesh& mesh = ex.mesh;
  const IsolineOptions& opts = ex.opts;
  // Power looks up the edges of the few faces that need them; PLM samples
  // every edge, so it keeps them all.
  EdgeTableOptions table_options;
  table_options.face_edges = opts.method == IsolineMethod::plm;
  ex.et = build_edge_table(mesh, table_options);
  st.faces = mesh.num_faces();
  st.vertices = ex.nv;
  st.edges = ex.num_edges = ex.et.num_edges();
  ex.compact = opts.method == IsolineMethod::power && !opts.edge_list && mesh.num_faces() >= opts.compact_from_faces;
  st.degenerate_faces = ex.et.num_degenerate;
  ex.face_begin = std::min(opts.face_begin, mesh.num_faces());
  ex.face_end = std::min(opts.face_end, mesh.num_faces());
  if (ex.face_begin > 0 || ex.face_end < mesh.num_faces()) {
    ex.edge_in_range.assign(ex.num_edges, 0);
    for (size_t f = ex.face_begin; f < ex.face_end; ++f)
      if (!ex.et.degenerate[f])
        for (int k = 0; k < 3; ++k) ex.edge_in_range[ex.et.face_edge(mesh, f, k)] = 1;
  }
}

FaceSamples take_samples(Extraction& ex, std::span<const double> isovalues, IsolineStats& st) {
  const IsolineOptions& opts = ex.opts;
  FaceSamples fs;
  sample_field(ex, isovalues, st.nan_points);
  if (opts.method == IsolineMethod::power && opts.find_hidden_components)
    st.hidden_components += add_hidden_crossing_samples(ex, isovalues);
  // NaN samples disable their edges and faces.
  if (st.nan_points) fs.nan = mark_nan_faces(ex, st.nan_faces);

  // Likewise, only the active edges are looked at again.
  if (ex.compact) {
    compact_edges(ex);
    compact_vertex_values(ex);
  }

  // PLM: values at the interior grid nodes of every face, once.
  fs.plm_per_face =
      opts.method == IsolineMethod::plm ? plm_interior_node_count(opts.plm_subdivisions) : 0;
  if (fs.plm_per_face > 0) fs.plm_interior = sample_plm_interior(ex, fs.plm_per_face);
  return fs;
}

FacesToTrace select_faces(const Extraction& ex, double c, const FaceSamples& fs, HiddenLoops& loops,
                          IsolineStats& st) {
  const FaceKinds kinds = classify_faces(ex, c, fs);
  st.faces_at_isovalue += kinds.at_isovalue;
  loops = search_hidden_loops(ex, kinds.probe, c);
  for (uint8_t u : loops.unresolved) st.unresolved_regions += u;
  return faces_to_trace(kinds, loops);
}

std::vector<CurvePiece> trace_faces(Extraction& ex, const IsoCrossings& cr, double c, uint32_t iso,
                                    const FacesToTrace& trace, const HiddenLoops& loops,
                                    const FaceSamples& fs, IsolineStats& st) {
  const IsolineOptions& opts = ex.opts;
  const std::vector<uint32_t>& cand = trace.faces;
  const std::vector<double>& plm_interior = fs.plm_interior;
  const size_t plm_per_face = fs.plm_per_face;
  std::vector<FaceResult> face_results(cand.size());
  ex.report(IsolinePhase::power_diagram, 0, cand.size());
  parallel_for(
      cand.size(),
      [&](size_t b, size_t e) {
        // Per thread, kept across chunks and jobs (a chunk's first faces
        // would otherwise allocate all of it again): it only grows to the
        // largest face's boundary. No chunk runs inside another.
        thread_local FaceWork w;
        for (size_t i = b; i < e; ++i) {
          uint32_t f = cand[i];
          if (opts.method == IsolineMethod::plm) {
            plm_face(ex, cr, f, c, iso,
                     std::span<const double>(plm_interior).subspan(f * plm_per_face, plm_per_face),
                     w, face_results[i]);
          } else {
            std::span<const HiddenSite> hidden;
            if (trace.loop[i] >= 0) hidden = loops.sites[trace.loop[i]];
            power_face(ex, cr, f, c, iso, hidden, w, face_results[i]);
          }
        }
      },
      ParallelOptions{opts.pool, opts.threads, 16, opts.cancel});
  std::vector<CurvePiece> pieces;
  for (FaceResult& fr : face_results) {
    if (!fr.pieces.empty()) ++st.crossed_faces;
    if (opts.method == IsolineMethod::power) st.hidden_components += fr.interior_loops;
    st.seconds.triangulation_cpu += fr.triangulation_seconds;
    for (CurvePiece& p : fr.pieces) pieces.push_back(std::move(p));
  }
  return pieces;
}

void refine_isovalue(Extraction& ex, std::vector<CurvePiece>& pieces, const IsoCrossings& cr,
                     double c, size_t points_before, IsolineStats& st) {
  const IsolineOptions& opts = ex.opts;
  st.unconverged_points += refine_pieces(ex, pieces, cr.crossings, c);
  if (opts.singular_points) st.singular_points += place_singular_points(ex, pieces, cr.crossings, c);
  if (opts.tolerance > 0) enforce_tolerance(ex, pieces, cr.crossings, c, points_before);
}

}  // namespace isolines_detail

IsolineResult extract_isolines(const TriangleMesh& mesh, const Field& field,
                               std::span<const double> isovalues, const IsolineOptions& opts) {
  using namespace isolines_detail;
  const auto t_start = Clock::now();
  check_options(opts, isovalues);
  validate_mesh(mesh);
  check_coordinate_range(mesh);

  IsolineResult result;
  result.isovalues.assign(isovalues.begin(), isovalues.end());
  IsolineStats& st = result.stats;
  size_t points_made = 0;  // crossings and interior curve points, for opts.max_points
  Extraction ex(mesh, field, opts);
  set_up_extraction(ex, st);

  auto t0 = Clock::now();
  build_topology(ex, st);
  st.seconds.topology = seconds_since(t0);

  // Step 1: f at the vertices and the Steiner points, once for all isovalues.
  t0 = Clock::now();
  ex.report(IsolinePhase::sampling, 0, 1);
  FaceSamples fs = take_samples(ex, isovalues, st);
  st.seconds.sampling = seconds_since(t0);

  for (uint32_t iso = 0; iso < isovalues.size(); ++iso) {
    const double c = isovalues[iso];
    // Step 2: the canonical crossings, one per sign change along an edge.
    t0 = Clock::now();
    ex.report(IsolinePhase::crossings, iso, isovalues.size());
    IsoCrossings cr = find_crossings(ex, c);
    st.seconds.crossings += seconds_since(t0);

    // Step 3: the power diagram of each face the curve passes through.
    t0 = Clock::now();
    HiddenLoops loops;
    const FacesToTrace trace = select_faces(ex, c, fs, loops, st);
    std::vector<CurvePiece> pieces = trace_faces(ex, cr, c, iso, trace, loops, fs, st);
    points_made += cr.crossings.size();
    const size_t iso_points_start = points_made;  // this isovalue's interior points come after
    points_made += interior_points(pieces);
    check_point_cap(opts, points_made, "the extraction");
    st.seconds.power_diagram += seconds_since(t0);

    // Steps 4 and 5: onto f = c, and the singular points placed exactly.
    t0 = Clock::now();
    ex.report(IsolinePhase::refinement, iso, isovalues.size());
    if (opts.method == IsolineMethod::power) {
      refine_isovalue(ex, pieces, cr, c, iso_points_start, st);
      // Refinement and corner placement add points too.
      points_made = iso_points_start + interior_points(pieces);
    }
    st.seconds.refinement += seconds_since(t0);

    // The pieces join across faces into polylines.
    t0 = Clock::now();
    ex.report(IsolinePhase::chaining, iso, isovalues.size());
    chain_isovalue(ex, cr, c, iso, pieces, result);
    st.seconds.chaining += seconds_since(t0);
  }
  // The extraction's arrays go before the result's edge list is written
  // and before the error statistics, which would add to their peak.
  ex.release_samples();
  std::vector<uint8_t>().swap(ex.edge_in_range);
  fs = FaceSamples();
  if (opts.edge_list) result.edges = ex.et.edge_list(mesh);
  ex.et = EdgeTable();
  count_output(result);
  st.seconds.total = seconds_since(t_start);
  // Error statistics are measurement, not part of the extraction's time.
  error_statistics(ex, result, st);
  st.field_evaluations = ex.evaluations.load();
  ex.report(IsolinePhase::done, 1, 1);
  return result;
}

}  // namespace isoslice
