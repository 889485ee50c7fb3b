// The unique edge table of a triangle soup, built once per mesh. Edge ids
// are canonical: every face refers to the same id for a shared edge, so
// values sampled on an edge are computed once and shared.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "core/isolines.h"
#include "core/mesh.h"

namespace isoslice {

struct EdgeTable {
  std::vector<uint32_t> face_edges;    ///< 3 * F: edge of face f's local edge k, which runs
                                       ///< from corner k to corner (k+1)%3; kNoFace for
                                       ///< skipped (degenerate) faces.
  std::vector<uint32_t> edge_corner;   ///< E: 3 * f + k for the smallest face f of the edge
                                       ///< and its local edge k. Edge ids are sorted by
                                       ///< (v0, v1); the vertices are read from the mesh
                                       ///< (a stored list would cost 8 bytes an edge).
  std::vector<uint32_t> vertex_face;   ///< V: smallest non-degenerate face using the
                                       ///< vertex, kNoFace if none.
  std::vector<uint8_t> degenerate;     ///< F: 1 if the face is skipped (zero area or
                                       ///< repeated corner).
  size_t num_degenerate = 0;

  size_t num_edges() const { return edge_corner.size(); }
  /// Smallest face of edge e. All faces of a few edges: edge_faces().
  uint32_t edge_face(size_t e) const { return edge_corner[e] / 3; }
  /// Edge e's vertices, v0 < v1.
  Edge edge(const TriangleMesh& mesh, size_t e) const {
    const uint32_t h = edge_corner[e], f = h / 3;
    const int k = static_cast<int>(h % 3);
    const uint32_t a = mesh.corner(f, k), b = mesh.corner(f, (k + 1) % 3);
    return a < b ? Edge{a, b} : Edge{b, a};
  }
  /// The whole edge list (8 bytes an edge), for results that keep it.
  std::vector<Edge> edge_list(const TriangleMesh& mesh) const;

  /// True if face f's local edge k runs from the edge's v1 to its v0.
  bool reversed(const TriangleMesh& mesh, size_t f, int k) const {
    return mesh.corner(f, k) > mesh.corner(f, (k + 1) % 3);
  }
};

/// Builds the edge table in O(F) (plus small per-vertex sorts), with about
/// 4 bytes a face edge of scratch besides the table. A face is degenerate if
/// two corners coincide by index or its area is zero relative to its longest
/// edge; such faces get no edges and are counted. Throws InvalidInput if the
/// mesh has more than 2^32 / 3 - 1 faces (face edges are 32-bit ids).
EdgeTable build_edge_table(const TriangleMesh& mesh);

/// The faces of some edges, CSR over the edges asked for: the faces of the
/// i-th are faces[offsets[i] .. offsets[i + 1]), in increasing order.
struct EdgeFaces {
  std::vector<uint32_t> offsets;  ///< size + 1.
  std::vector<uint32_t> faces;
  size_t count(size_t i) const { return offsets[i + 1] - offsets[i]; }
};

/// The faces of `edges` (edge ids, increasing, no repeats) in one pass over
/// the faces: O(F + E) time, about E bytes besides the result. Meant for the
/// few edges that need all their faces; a mesh-wide table of them would
/// cost 12 bytes an edge for the whole extraction.
EdgeFaces edge_faces(const EdgeTable& table, std::span<const uint32_t> edges);

/// The same over some faces only: face_ids[i]'s edges are face_edges[3 i ..
/// 3 i + 2] (face_ids increasing; empty: face i, as in EdgeTable).
EdgeFaces edge_faces(std::span<const uint32_t> face_edges, std::span<const uint32_t> face_ids,
                     std::span<const uint32_t> edges);

}  // namespace isoslice
