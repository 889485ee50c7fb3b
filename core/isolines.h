// Exact isolines of a surface function (the paper's Sections 3.1-3.5) and
// the piecewise-linear baseline.
//
// For each isovalue c the curve {f = c} is traced triangle by triangle:
//  1. f is sampled once at the mesh vertices and at `samples` Steiner points
//     per edge; the samples are shared by every face of the edge.
//  2. Each sign change along an edge gives one canonical crossing, found by
//     safeguarded Newton iteration on the edge and referenced by index by all
//     faces of the edge. A vertex with |f - c| <= zero_tolerance is one
//     crossing shared by all its faces.
//  3. In each crossed face, the boundary samples become weighted sites
//     (w = (f - c)^2 / |grad_t f|^2, paper Eq. 4) of a 2D power diagram; the
//     diagram's edges between positive and negative sites give the curve's
//     interior vertices, and the boundary crossings its ends.
//  4. Interior vertices move onto f = c along the tangential gradient (Eq. 6),
//     staying inside their triangle.
//  5. Where the curve turns sharply or the gradient vanishes or blows up
//     (cusps, corners), the vertex is placed at the intersection of the
//     tangents of its two branches (Eq. 7), converging onto the corner.
//  6. Pieces join across faces by crossing index into polylines, oriented
//     with f > c on the left seen from the face normal.
//
// Pieces the Steiner samples cannot see (find_hidden_components):
//  - A curve that leaves and re-enters an edge between two samples: where f
//    along the edge turns between two samples (its slope changes sign), the
//    turning point of the cubic Hermite interpolant is sampled and kept if it
//    lies across an isovalue. Found whenever the dip reaches across c at the
//    interpolant's turning point; a dip missed there is not reported.
//  - A loop inside one face: faces whose boundary has one sign are searched
//    when some corner comes within hidden_search_reach * edge * |grad f| of c
//    (a Lipschitz prefilter; 0 searches every face). The search uses the
//    field's interval bound (Field::range) over the face's box, subdivided
//    hidden_search_depth times, sampling the centroid of every part it cannot
//    rule out. With a bounded field and reach 0 this is guaranteed: a loop is
//    found, or its face is ruled out, or the face is counted in
//    stats.unresolved_regions (also when the bound does not tighten as the
//    parts shrink). Fields without bounds (geodesics) are not
//    searched for such loops.
//
// Degenerate cases:
//  - Zero-area faces (repeated or collinear corners) are skipped and counted.
//  - A vertex exactly at c is one crossing shared by all its faces.
//  - A face entirely at c (all samples within zero_tolerance) produces no
//    curve of its own and is counted in faces_at_isovalue; an edge entirely at
//    c that separates f > c from f < c is output as a segment along the edge.
//  - A site with vanishing tangential gradient uses the slope along its edge
//    for its distance estimate, and is left out if that vanishes too.
//  - Points where f is NaN are counted; faces touching them are skipped and
//    listed in the stats.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "core/field.h"
#include "core/mesh.h"
#include "core/vec.h"

namespace isoslice {

class ThreadPool;

enum class IsolineMethod {
  power,  ///< The paper's power-diagram method with refinement.
  plm,    ///< Piecewise-linear baseline: linear interpolation of sampled values.
};

/// Phases reported to a progress callback.
enum class IsolinePhase { sampling, crossings, power_diagram, refinement, chaining, done };
const char* phase_name(IsolinePhase phase);

/// The largest IsolineOptions::samples the extraction accepts.
inline constexpr int kMaxSamples = 1000;
/// The largest IsolineOptions::plm_subdivisions (K); PLM's interior grid
/// grows as K^2 a face.
inline constexpr int kMaxPlmSubdivisions = 256;

struct IsolineOptions {
  IsolineMethod method = IsolineMethod::power;  ///< Algorithm.
  int samples = 10;                 ///< Steiner points per edge, besides its two vertices (>= 0).
  double refine_tolerance = 1e-6;   ///< Target |f - c| for refined vertices (field units).
  int max_refine_iterations = 30;   ///< Eq. 6 iterations per vertex.
  double zero_tolerance = 1e-12;    ///< |f - c| at or below this counts as "at c" (field units).
  double tolerance = 0;             ///< Geometric tolerance mode: if > 0, points are added until
                                    ///< no part of a segment is farther than this from the
                                    ///< isoline (model units). 0 = off.
  int max_tolerance_rounds = 12;    ///< Bisection rounds of the tolerance mode.
  size_t max_points = 0;            ///< Cap on the curve points (crossings and interior points)
                                    ///< over all isovalues: LimitExceeded as soon as a stage
                                    ///< would make more. 0 = no cap.
  bool singular_points = true;      ///< Place cusps and corners exactly (Eq. 7).
  double corner_angle_degrees = 35; ///< A turn sharper than this marks a corner candidate.
  bool find_hidden_components = true;  ///< Look for loops inside triangles and curves that
                                       ///< leave and re-enter an edge between two samples.
  int hidden_search_depth = 8;      ///< Subdivision depth of that search. Parts that the
                                    ///< bound cannot decide are thin strips along the
                                    ///< curve, so each level adds few: 8 levels cost 1-60%
                                    ///< more bounds than 4 and decide nearly every face
                                    ///< that 4 left unresolved (holes.off: 146 -> 0).
  double hidden_search_reach = 4;   ///< Faces whose corners all differ from c by more than
                                    ///< reach * longest edge * max |grad f| at the corners are
                                    ///< not searched. 0 = search every face (slower; then the
                                    ///< interval bound alone decides).
  int plm_subdivisions = 1;         ///< PLM: each edge split into this many segments
                                    ///< (1 <= K <= kMaxPlmSubdivisions); K = 1 is plain
                                    ///< linear interpolation on the mesh.
  int site_stride = 1;              ///< In faces with one curve piece, keep every n-th boundary
                                    ///< site besides those next to the crossings (1 = all).
  double min_point_spacing = 0.035; ///< Power-diagram vertices closer than this fraction of
                                    ///< their face's longest edge are thinned out (0 = keep all).
  int error_samples_per_segment = 8;  ///< Points per output segment for E_avg / E_max.
  /// Fill IsolineResult::edges, the mesh's whole edge list (8 bytes an
  /// edge). Cutting the mesh needs it; polylines and pieces do not.
  bool edge_list = true;
  /// Keep IsolineResult::pieces once they are chained into polylines.
  /// Cutting the mesh and merging shards read them; polylines do not.
  bool keep_pieces = true;
  /// Without edge_list, meshes of at least this many faces keep only the
  /// active edges and the vertex gradients read again once they are sampled
  /// (a pass over the faces buys about 14 bytes a vertex and 4 an edge).
  size_t compact_from_faces = size_t{1} << 18;
  /// Shard of a sharded job (core/shards.h): only faces in [face_begin,
  /// face_end) get curve pieces, and only their edges are sampled. Crossings
  /// stay canonical per edge, so shards over a partition of the faces merge
  /// into exactly the unsharded result. Clamped to the number of faces.
  size_t face_begin = 0;
  size_t face_end = static_cast<size_t>(-1);
  unsigned threads = 0;             ///< 0 = all threads of the pool; 1 = run inline.
  ThreadPool* pool = nullptr;       ///< nullptr = the process-wide default pool.
  const std::atomic<bool>* cancel = nullptr;  ///< If set and becomes true: throws Cancelled.
  /// Called from the calling thread between batches: phase, work done, work total.
  std::function<void(IsolinePhase, size_t, size_t)> progress;
};

/// A point where the isoline meets the mesh edge graph. Crossings are shared
/// by every face of their edge (or vertex) and referenced by index.
struct Crossing {
  Vec3 position;          ///< Model space.
  uint32_t edge = 0;      ///< Edge id (index into IsolineResult::edges), or kNoFace if a vertex.
  uint32_t vertex = 0;    ///< Mesh vertex id if edge == kNoFace.
  double t = 0;           ///< Parameter along the edge from edges[edge].v0 (0..1).
};

/// The curve inside one face (or along one edge at c): from crossing `begin`
/// to crossing `end`, through `interior` points, with f > c on its left seen
/// from the face normal. Closed loops inside a face have begin == end ==
/// kNoFace and repeat nothing: the loop closes from the last point to the first.
struct CurvePiece {
  uint32_t face = 0;          ///< Face the piece lies in (kNoFace for an edge-at-c piece).
  uint32_t iso = 0;           ///< Index into the isovalues.
  uint32_t begin = kNoFace;   ///< Crossing index where the piece starts.
  uint32_t end = kNoFace;     ///< Crossing index where it ends.
  uint32_t edge = kNoFace;    ///< Edge-at-c pieces (face == kNoFace): the edge it runs along.
  std::vector<Vec3> interior; ///< Points strictly between begin and end, in order.
};

/// One polyline of the output. Closed polylines do not repeat their first point.
struct Polyline {
  uint32_t iso = 0;            ///< Index into the isovalues.
  bool closed = false;         ///< True for a loop.
  std::vector<Vec3> points;    ///< Model space, in order, f > c on the left.
  std::vector<uint32_t> faces; ///< faces[i]: face of segment points[i] -> points[i+1]
                               ///< (the closing segment last for loops); kNoFace along an
                               ///< edge at c.
};

/// Undirected mesh edge, v0 < v1.
struct Edge {
  uint32_t v0 = 0, v1 = 0;
};

struct IsolineStats {
  size_t faces = 0, vertices = 0, edges = 0;
  size_t degenerate_faces = 0;   ///< Zero-area faces skipped.
  size_t nan_points = 0;         ///< Sample points where f was NaN or infinite.
  std::vector<uint32_t> nan_faces;  ///< Faces skipped because of them (sorted).
  size_t crossed_faces = 0;      ///< Face-isovalue pairs with a curve piece.
  size_t faces_at_isovalue = 0;  ///< Faces lying entirely at an isovalue.
  size_t crossings = 0;
  size_t polylines = 0, closed_polylines = 0, points = 0;
  size_t singular_points = 0;    ///< Corners and cusps placed by Eq. 7.
  size_t hidden_components = 0;  ///< Pieces found only by the hidden-component search.
  size_t unresolved_regions = 0; ///< Faces the loop search could neither rule out nor resolve.
  size_t unconverged_points = 0; ///< Refined points that missed refine_tolerance.
  size_t field_evaluations = 0;
  unsigned threads = 1;
  double e_avg = 0, e_max = 0;   ///< |f - c| over points along the output segments (paper 4.1).
  double distance_bound = 0;     ///< Estimated max distance of a segment from the isoline
                                 ///< (first order: |f - c| / |grad_t f| along segments).
  /// In-process compute time per phase. topology: validation and the edge
  /// table (a property of the mesh alone); total includes every phase.
  /// triangulation_cpu: CPU time inside CGAL's Regular_triangulation_2
  /// (inserting the sites and releasing the triangulation), summed over the
  /// threads; the power_diagram phase's wall time includes it.
  struct Seconds {
    double topology = 0, sampling = 0, crossings = 0, power_diagram = 0, refinement = 0, chaining = 0,
           total = 0, triangulation_cpu = 0;
  } seconds;
};

struct IsolineResult {
  std::vector<double> isovalues;   ///< As given.
  std::vector<Edge> edges;         ///< The unique edge table crossings refer to (empty
                                   ///< unless IsolineOptions::edge_list).
  std::vector<Crossing> crossings; ///< Canonical crossings, all isovalues.
  std::vector<uint32_t> crossing_iso;  ///< Isovalue index of each crossing.
  std::vector<CurvePiece> pieces;  ///< Per-face curves, sorted by (iso, face) (empty
                                   ///< unless IsolineOptions::keep_pieces).
  std::vector<Polyline> polylines; ///< Chained curves, sorted by isovalue, deterministic.
  IsolineStats stats;
};

/// Extracts the isolines f = c for every c in `isovalues` on `mesh`.
/// f is sampled once and reused for all isovalues. The result is
/// bit-identical for any thread count.
/// Throws InvalidInput for an invalid mesh (see validate_mesh), an empty or
/// non-finite isovalue list, or out-of-range options; Cancelled if
/// opts.cancel becomes true.
IsolineResult extract_isolines(const TriangleMesh& mesh, const Field& field,
                               std::span<const double> isovalues,
                               const IsolineOptions& opts = {});

}  // namespace isoslice
