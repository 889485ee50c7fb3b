// The unique edge table of a triangle soup, built once per mesh. Edge ids
// are canonical: every face refers to the same id for a shared edge, so
// values sampled on an edge are computed once and shared.
#pragma once

#include <cstdint>
#include <vector>

#include "core/isolines.h"
#include "core/mesh.h"

namespace isoslice {

struct EdgeTable {
  std::vector<Edge> edges;             ///< Unique edges, v0 < v1, sorted by (v0, v1).
  std::vector<uint32_t> face_edges;    ///< 3 * F: edge of face f's local edge k, which runs
                                       ///< from corner k to corner (k+1)%3; kNoFace for
                                       ///< skipped (degenerate) faces.
  std::vector<uint32_t> edge_face_offsets;  ///< E + 1: faces of edge e are
  std::vector<uint32_t> edge_faces;         ///< edge_faces[offsets[e] .. offsets[e+1]).
  std::vector<uint32_t> vertex_face;   ///< V: smallest non-degenerate face using the
                                       ///< vertex, kNoFace if none.
  std::vector<uint8_t> degenerate;     ///< F: 1 if the face is skipped (zero area or
                                       ///< repeated corner).
  size_t num_degenerate = 0;

  /// True if face f's local edge k runs from the edge's v1 to its v0.
  bool reversed(const TriangleMesh& mesh, size_t f, int k) const {
    return mesh.corner(f, k) > mesh.corner(f, (k + 1) % 3);
  }
  size_t num_edge_faces(uint32_t e) const {
    return edge_face_offsets[e + 1] - edge_face_offsets[e];
  }
};

/// Builds the edge table in O(F) (plus small per-vertex sorts). A face is
/// degenerate if two corners coincide by index or its area is zero relative
/// to its longest edge; such faces get no edges and are counted.
EdgeTable build_edge_table(const TriangleMesh& mesh);

}  // namespace isoslice
