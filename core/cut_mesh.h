// Slicing a mesh along its exact, curved isolines (issue 4, core part).
//
// Every face that an isoline crosses is split along all of its curve pieces
// (any number of isovalues and pieces per face): in the face's local 2D frame
// a constrained Delaunay triangulation is built with the face boundary
// (corners and every crossing on its edges, in order) and each piece's
// polyline as constraints. Its regions (triangles joined across
// unconstrained edges) are each assigned to one band: from the orientation
// of an adjacent piece (f > c on its left seen from the face normal), with
// the field at the region's largest triangle's centroid as a check and as the
// fallback for regions no piece bounds.
//
// Conformity: a crossing on a mesh edge is one output vertex shared by every
// face of that edge, and every face whose edges carry crossings is
// retriangulated with them, so there are no T-junctions and no cracks. A
// crossing at a mesh vertex is that vertex itself. Interior curve points are
// vertices of their face only.
//
// Vertex numbering: each band is its own TriangleMesh with compact vertex
// ids. Its vertices are, in this order, the original vertices it uses (in
// increasing original id), then the crossings it uses (in crossing order),
// then interior curve points and other new points. band_original_vertex maps
// band vertex ids back to original ids (kNoFace for new vertices). Faces not
// crossed are copied unchanged (same corners, same order) to the band of their
// values.
//
// Attributes (normals, uvs, colors): original vertices keep theirs; a
// crossing on edge (v0, v1) at t gets the linear interpolation; a point inside
// a face gets the barycentric interpolation in that face. Interpolated normals
// are renormalized.
//
// Robustness: every face is processed on its own, so open, non-manifold and
// inconsistently oriented input is fine. Faces entirely at an isovalue (no
// piece of their own) go to the band of their centroid value. Zero-area faces
// without crossings are copied; zero-area faces with crossings on their edges,
// faces whose value is NaN, and faces whose constraints CGAL rejects (never
// seen; stats.failed_faces) are dropped and counted in skipped_faces. A face
// whose rounded crossings break its boundary in its own 2D frame (crossings
// within rounding of a sharp corner) is triangulated in the reference
// triangle instead, where they lie exactly on their edges
// (stats.reference_frame_faces). A face whose pieces meet each other more
// than 64 times plus once per 8 curve points, pieces folding over each other
// where the samples do not resolve the field, stops the cut with
// LimitExceeded.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/field.h"
#include "core/isolines.h"
#include "core/mesh.h"

namespace isoslice {

struct CutOptions {
  bool seam_mesh = false;          ///< Also build CutResult::seam_mesh and seam_face_band.
  bool check_with_field = true;    ///< Evaluate the field once per region to check the band
                                   ///< derived from the piece orientation (counted in
                                   ///< stats.band_mismatches). Regions no piece bounds are
                                   ///< always decided by the field.
  double interior_margin = 1e-9;   ///< Interior curve points are kept at least this
                                   ///< barycentric distance inside their face.
  double min_angle_degrees = 20;   ///< Quality: thinner triangles of a split face get a
                                   ///< Steiner point at their circumcentre when it lies
                                   ///< strictly inside the face and encroaches no boundary
                                   ///< or curve segment (which are never split). 0 = off.
                                   ///< Not applied to faces with more than 64 curve points
                                   ///< (a fine tolerance), where each candidate would cost
                                   ///< time in proportion to the face's whole triangulation.
  double steiner_budget = 1.0;     ///< At most this many Steiner points per vertex of a
                                   ///< split face's triangulation.
  int refine_passes = 3;           ///< Rounds of that refinement (each inserts the
                                   ///< circumcentres of all thin triangles at once).
  unsigned threads = 0;            ///< 0 = all threads of the pool; 1 = run inline. The
                                   ///< output does not depend on it.
  ThreadPool* pool = nullptr;      ///< nullptr = the process-wide default pool.
  const std::atomic<bool>* cancel = nullptr;  ///< If set and becomes true: throws Cancelled
                                              ///< (checked between blocks of faces, and every
                                              ///< 256 triangulation steps inside a face).
};

struct CutResult {
  /// bands[b]: the faces with c_{b-1} <= f <= c_b for the sorted, distinct
  /// isovalues c_0 < ... < c_{k-1} (c_{-1} = -inf, c_k = +inf). For one
  /// isovalue: bands[0] = below, bands[1] = above.
  std::vector<TriangleMesh> bands;
  /// band_original_vertex[b][v]: the input vertex of band vertex v, or
  /// kNoFace for a vertex the cut created.
  std::vector<std::vector<uint32_t>> band_original_vertex;
  /// Sorted distinct isovalues; band b lies between sorted_isovalues[b-1] and [b].
  std::vector<double> sorted_isovalues;
  /// If CutOptions::seam_mesh: join_bands(bands), all bands in one mesh with
  /// the seams duplicated, and the band of each face.
  TriangleMesh seam_mesh;
  std::vector<uint32_t> seam_face_band;

  struct Stats {
    size_t faces_in = 0;        ///< Input faces.
    size_t faces_out = 0;       ///< Output triangles over all bands.
    size_t cut_faces = 0;       ///< Input faces retriangulated (pieces or crossings on edges).
    size_t skipped_faces = 0;   ///< Dropped: zero area with crossings, or NaN value.
    size_t regions = 0;         ///< Regions of the retriangulated faces.
    size_t band_mismatches = 0; ///< Regions whose orientation band the field disagrees with.
    size_t constraint_vertices = 0;  ///< Vertices created where constraints met (should be 0).
    size_t steiner_points = 0;  ///< Quality points added inside split faces.
    size_t failed_faces = 0;    ///< Split faces dropped because CGAL rejected their
                                ///< constraints (also in skipped_faces; should be 0).
    size_t reference_frame_faces = 0;  ///< Split faces triangulated in the reference
                                       ///< triangle: rounding broke their boundary in
                                       ///< their own frame (crossings at sharp corners).
    double min_angle_degrees = 0;    ///< Smallest angle over the output triangles.
    double area_in = 0, area_out = 0;
    double seconds = 0;         ///< Wall time of cut_mesh.
  } stats;
};

/// One mesh from the bands, each band's vertices and faces appended in band
/// order: a vertex on a seam appears once per band that uses it, so the seam
/// is an open boundary in the result (the form UV unwrapping, simulation and
/// toolpath tools ask for). Attributes are kept when every band has them.
struct SeamMesh {
  TriangleMesh mesh;
  std::vector<uint32_t> face_band;  ///< Band of each face of mesh.
};
SeamMesh join_bands(const std::vector<TriangleMesh>& bands);

/// Cuts `mesh` along the curve pieces of `isolines` (which must come from
/// extract_isolines on this mesh) into one mesh per band. `field` is the
/// field the isolines were extracted from; it decides the band of uncrossed
/// faces and checks the others. Throws InvalidInput for an invalid mesh or
/// isolines that do not fit it; Cancelled if opts.cancel becomes true.
CutResult cut_mesh(const TriangleMesh& mesh, const IsolineResult& isolines, const Field& field,
                   const CutOptions& opts = {});

}  // namespace isoslice
