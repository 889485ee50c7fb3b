// The stages of the isoline extraction, in the order extract_isolines
// (core/isolines.cpp) runs them, each in a file of its own in core/isolines/.
// They share the context of core/isolines/context.h. Private: not part of
// the API, but the stages' own tests reach them here.
//
//   sampling.cpp         step 1: f at the vertices and Steiner points, once
//   plm_face.cpp         the PLM baseline's interior grid values, and its faces
//   crossings.cpp        step 2: one canonical crossing per sign change on an edge
//   face_selection.cpp   the faces an isovalue crosses, or may hide a loop in
//   hidden_loops.cpp     the search for loops inside one-sign faces
//   power_face.cpp       step 3: a face's boundary, site weights, power diagram, pieces
//   refinement.cpp       step 4: points onto f = c inside their face (Eq. 6)
//   singular_points.cpp  step 5: corners and cusps at their tangents' meeting (Eq. 7)
//   tolerance.cpp        the geometric tolerance mode
//   chaining.cpp         edges at the isovalue, and pieces joined into polylines
//   statistics.cpp       output counts, E_avg, E_max and the distance bound
#pragma once

#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "core/isolines/context.h"

namespace isoslice::isolines_detail {

// ---------------------------------------------------------------------------
// Before step 1, in the driver (core/isolines.cpp).

// The extraction's threads, the distance refinement aims at, and the samples
// per edge.
void set_up_extraction(Extraction& ex, IsolineStats& st);

// The mesh's edge table (a property of the mesh alone), and the edges of the
// shard's faces, the only ones sampled.
void build_topology(Extraction& ex, IsolineStats& st);

// ---------------------------------------------------------------------------
// Step 1, sampling.cpp.

// Samples f in two passes so that memory stays proportional to the curve,
// not to the mesh. Pass 1 evaluates every Steiner point in small per-thread
// batches and keeps only each edge's value range (and whether f turns
// toward an isovalue between two samples). A face is active if the range of
// its edges contains an isovalue; pass 2 evaluates and stores the samples of
// the edges of active faces. Inactive edges keep no samples: no isovalue
// lies within their range, so they carry no crossing.
void sample_field(Extraction& ex, std::span<const double> isovalues, size_t& nan_points);

// Finds isoline crossings that the uniform samples step over: where f along
// an edge turns between two samples (its derivative changes sign), the
// extremum is estimated from the cubic Hermite interpolant of the two
// samples' values and slopes, evaluated, and added as a sample when some
// isovalue separates it from both neighbours. Two rounds catch a second dip
// inside the first. Returns the number of samples added.
size_t add_hidden_crossing_samples(Extraction& ex, std::span<const double> isovalues);

// Per face: 1 if an edge of the face has a NaN sample (such faces are
// skipped). Lists those faces of the shard's range in `nan_faces`, in order.
std::vector<uint8_t> mark_nan_faces(const Extraction& ex, std::vector<uint32_t>& nan_faces);

// Power, once the samples are taken: the active edges' ends and faces
// replace the edge table, whose other edges are not looked at again.
void compact_edges(Extraction& ex);

// Power, before the isovalues, once the vertex gradients are compacted:
// vertex values are read again only at the corners of faces with an active
// edge (every face that can be crossed, lie at an isovalue, or hold a vertex
// at one) and of the faces the hidden-loop search may probe. Every other
// face has all its samples on one side of every isovalue, and the face
// classification skips it before reading a value. A shard keeps every
// value: it lists the vertices at an isovalue of the whole mesh.
void compact_vertex_values(Extraction& ex);

// What the per-face stages read besides the samples.
struct FaceSamples {
  std::vector<uint8_t> nan;          // per face: skipped for a NaN sample (empty without NaN)
  std::vector<double> plm_interior;  // PLM: f at every face's interior grid nodes, face by face
  size_t plm_per_face = 0;           // PLM: interior grid nodes per face (0 for power)
};

// PLM (plm_face.cpp): f at the interior grid nodes of every face, `per_face`
// of them a face, face by face.
std::vector<double> sample_plm_interior(Extraction& ex, size_t per_face);

// Step 1 as the driver runs it (core/isolines.cpp): sample_field, the
// hidden-crossing samples, the NaN faces, the compactions, and PLM's
// interior values.
FaceSamples take_samples(Extraction& ex, std::span<const double> isovalues, IsolineStats& st);

// ---------------------------------------------------------------------------
// Step 2, crossings.cpp.

// The canonical crossings of isovalue c: one per vertex at c (in vertex
// order, the first ids), then one per sign change between consecutive
// nonzero samples along an active edge, found by safeguarded Newton
// iteration on the edge (power) or linear interpolation (PLM).
IsoCrossings find_crossings(Extraction& ex, double c);

// ---------------------------------------------------------------------------
// The faces to trace, face_selection.cpp and hidden_loops.cpp.

// The faces of the shard in range for isovalue c, by the signs of their
// boundary samples (PLM: and of their interior grid nodes).
struct FaceKinds {
  std::vector<uint32_t> crossed;  // both signs
  std::vector<uint32_t> probe;    // one sign, may hide a loop
  size_t at_isovalue = 0;         // entirely at c
};
FaceKinds classify_faces(const Extraction& ex, double c, const FaceSamples& fs);

// The hidden-loop search over the probe faces (FaceKinds::probe).
struct HiddenLoops {
  std::vector<std::vector<HiddenSite>> sites;  // per probe: the points of the other sign found
  std::vector<uint8_t> unresolved;             // per probe: neither found nor ruled out
};
HiddenLoops search_hidden_loops(const Extraction& ex, std::span<const uint32_t> probe, double c);

// Searches face f, whose boundary samples all have sign `boundary_sign`, for
// points of the opposite sign: a sub-triangle is ruled out when interval
// arithmetic over its bounding box excludes c, otherwise its centroid is
// sampled and, if that does not settle it, it is split in four, down to
// `depth` levels. `undecided` is set when some part could not be decided
// (depth exhausted, or a bound that does not tighten).
void search_hidden_loop(const Extraction& ex, uint32_t f, double c, int boundary_sign, Vec3 a,
                        Vec3 b, Vec3 d, int depth, double parent_width,
                        std::vector<HiddenSite>& found, bool& undecided);

// The faces step 3 traces, in face order: the crossed faces and the probes
// in which a loop was found.
struct FacesToTrace {
  std::vector<uint32_t> faces;
  std::vector<int32_t> loop;  // per face: index into HiddenLoops::sites, or -1
};
FacesToTrace faces_to_trace(const FaceKinds& kinds, const HiddenLoops& loops);

// The driver's part (core/isolines.cpp): the faces of isovalue c that step 3
// traces, the crossed ones and the one-sign faces in which the hidden-loop
// search finds a loop (`loops`). Counts the faces at c and the unresolved
// probes in `st`.
FacesToTrace select_faces(const Extraction& ex, double c, const FaceSamples& fs, HiddenLoops& loops,
                          IsolineStats& st);

// ---------------------------------------------------------------------------
// Step 3, power_face.cpp (and the PLM baseline's faces, plm_face.cpp).

// Builds the ccw boundary of face f: corners, Steiner samples and crossings.
// Then the sites (the nonzero samples, w.site_item) and one event per gap
// whose sites differ in sign (w.events, w.gap_event).
void build_boundary(const Extraction& ex, const IsoCrossings& cr, size_t f, double c,
                    FaceWork& w);

// Pairs each start event with the next end event in ccw order. Used when the
// power diagram cannot be used; the pieces get their geometry from refinement.
void pair_adjacent(const FaceWork& w, std::vector<std::pair<int, int>>& pairs);

// Radius (estimated distance to the isoline) of every boundary site, from
// its sample's |f - c| and tangential gradient (Eq. 4).
// pos2: the sites' positions in fr's 2D frame, in site order.
void site_radii(const Extraction& ex, const FaceFrame& fr, FaceWork& w, double c,
                std::span<const Vec2> pos2, std::vector<double>& radius);

// The pieces of isovalue c in face f: the chains of the power diagram of the
// boundary sites (and of the interior sites `hidden`, from the hidden-loop
// search) between positive and negative sites, mapped onto the face's
// events by the hull edges they enter and leave by. Where that mapping
// fails, adjacent events are paired and each piece gets its midpoint.
void power_face(const Extraction& ex, const IsoCrossings& cr, size_t f, double c, uint32_t iso,
                std::span<const HiddenSite> hidden, FaceWork& w, FaceResult& out);

// The PLM baseline in the same frame: marching triangles on the K-grid,
// chains mapped onto the canonical crossings by the gap they enter.
void plm_face(const Extraction& ex, const IsoCrossings& cr, size_t f, double c, uint32_t iso,
              std::span<const double> interior_values, FaceWork& w, FaceResult& out);

// The driver's part (core/isolines.cpp): step 3 in every face to trace, in
// parallel (power_face, or plm_face); their pieces, in face order.
std::vector<CurvePiece> trace_faces(Extraction& ex, const IsoCrossings& cr, double c, uint32_t iso,
                                    const FacesToTrace& trace, const HiddenLoops& loops,
                                    const FaceSamples& fs, IsolineStats& st);

// ---------------------------------------------------------------------------
// Step 4, refinement.cpp.

// Moves every point onto f = c along the tangential gradient, staying in its
// face, until |f - c| <= tolerance. Steps that do not reduce |f - c| are
// halved. Returns the number of points that missed the tolerance.
size_t refine_points(Extraction& ex, std::vector<RefinePoint>& pts, double c);

// Refines every interior point of every piece onto f = c (Eq. 6).
// Then every piece is cleaned (clean_piece) and loses its fold-backs.
size_t refine_pieces(Extraction& ex, std::vector<CurvePiece>& pieces,
                     const std::vector<Crossing>& crossings, double c);

// All points of a piece in order, crossings included.
std::vector<Vec3> piece_points(const CurvePiece& p, const std::vector<Crossing>& crossings);

// Drops interior points that refinement pushed onto the face boundary (the
// curve meets the boundary only at crossings) and points that coincide with
// their predecessor; both would fold the polyline back on itself.
void clean_piece(const TriangleMesh& mesh, const std::vector<Crossing>& crossings,
                 CurvePiece& p);

// Refinement moves each point on its own, so two neighbours can swap their
// order along the curve, and the polyline then runs back a little and on
// again (a needle for any cut along it). Before corners are placed a smooth
// piece never turns back, so a point where the polyline reverses (its two
// segments point against each other) is dropped, until none is left.
void remove_fold_backs(const std::vector<Crossing>& crossings, CurvePiece& p);

// ---------------------------------------------------------------------------
// Step 5, singular_points.cpp.

// Intersection of the lines {x : (x - a) . na = 0} and {x : (x - b) . nb = 0}
// in the 2D frame; false if they are parallel.
bool tangent_intersection(Vec2 a, Vec2 na, Vec2 b, Vec2 nb, Vec2& x);

// The result of placing one corner.
struct CornerPlacement {
  bool found = false;      // a point on f = c between the two branches
  bool singular = false;   // the branches keep their angle up to the point
  Vec3 corner;
  std::vector<Vec3> branch_a, branch_b;  // points approaching it, outermost first
};

// Places a corner of the curve in face f exactly (Eq. 7): the corner lies
// on the tangents of both its branches. Branch points a and b are moved
// toward the tangent intersection and projected back onto f = c until the
// intersection stops moving. On a smooth curve the same iteration converges
// to an ordinary curve point, which is kept but not counted as singular.
// a3, b3: points of the two branches in face f; cos_limit: the cosine of
// the turn that counts as a corner.
CornerPlacement place_corner(Extraction& ex, uint32_t f, double c, Vec3 a3, Vec3 b3,
                             double cos_limit);

// Finds segments across which the curve's tangent turns sharply (a corner,
// a cusp, or a bend the vertices do not resolve) and inserts the point where
// the branch tangents meet, with the branch points that led there. Returns
// the number of true corners placed.
size_t place_singular_points(Extraction& ex, std::vector<CurvePiece>& pieces,
                             const std::vector<Crossing>& crossings, double c);

// Steps 4 and 5 as the driver runs them (core/isolines.cpp), on one
// isovalue's pieces: their points onto f = c (Eq. 6), corners and cusps
// (Eq. 7), then the tolerance mode. `points_before`: the curve points made
// before these pieces' interiors, for the point cap.
void refine_isovalue(Extraction& ex, std::vector<CurvePiece>& pieces, const IsoCrossings& cr,
                     double c, size_t points_before, IsolineStats& st);

// ---------------------------------------------------------------------------
// The tolerance mode, tolerance.cpp.

// Tolerance mode: bisects segments until the first-order distance estimate
// |f - c| / |grad_t f| at every sample point of every segment is <= tol.
// `points_before`: curve points made so far, for the point cap.
void enforce_tolerance(Extraction& ex, std::vector<CurvePiece>& pieces,
                       const std::vector<Crossing>& crossings, double c, size_t points_before);

// ---------------------------------------------------------------------------
// Chaining, chaining.cpp.

// Edges lying entirely at the isovalue between f > c and f < c become pieces
// along the edge, oriented like the face on their positive side.
void zero_edge_pieces(const Extraction& ex, const IsoCrossings& cr, double c, uint32_t iso,
                      std::vector<CurvePiece>& out);

// Isovalue iso's pieces and edges at c join the result: its crossings are
// appended (their ids become global), the pieces are chained into
// polylines by crossing index, and kept only with IsolineOptions::keep_pieces.
void chain_isovalue(const Extraction& ex, const IsoCrossings& cr, double c, uint32_t iso,
                    std::vector<CurvePiece>& pieces, IsolineResult& result);

// ---------------------------------------------------------------------------
// Statistics, statistics.cpp.

// The counts of the output: crossings, polylines, closed ones and points.
void count_output(IsolineResult& result);

// E_avg, E_max and the distance bound over points along every segment.
// The points go through in batches of a whole number of evaluation chunks,
// so memory stays small and every point is evaluated exactly as in one batch.
void error_statistics(Extraction& ex, const IsolineResult& r, IsolineStats& st);

}  // namespace isoslice::isolines_detail
