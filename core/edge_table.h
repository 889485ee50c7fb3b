// The unique edge table of a triangle soup, built once per mesh. Edge ids
// are canonical: every face refers to the same id for a shared edge, so
// values sampled on an edge are computed once and shared.
#pragma once

#include <algorithm>
#include <cassert>
#include <cstdint>
#include <span>
#include <vector>

#include "core/isolines.h"
#include "core/mesh.h"

namespace isoslice {

struct EdgeTableOptions {
  /// Keep face_edges (12 bytes a face). Without it face_edge() looks the
  /// edge up among its smaller vertex's edges, for callers that need the
  /// edges of a few faces only, and the build sorts the face edges in
  /// blocks of at most `block_entries`, so its scratch is bounded too.
  bool face_edges = true;
  size_t block_entries = size_t{1} << 20;
};

struct EdgeTable {
  std::vector<uint32_t> face_edges;    ///< 3 * F: edge of face f's local edge k, which runs
                                       ///< from corner k to corner (k+1)%3; kNoFace for
                                       ///< skipped (degenerate) faces. Empty unless
                                       ///< EdgeTableOptions::face_edges.
  std::vector<uint32_t> edge_corner;   ///< E: 3 * f + k for the smallest face f of the edge
                                       ///< and its local edge k. Edge ids are sorted by
                                       ///< (v0, v1); the vertices are read from the mesh
                                       ///< (a stored list would cost 8 bytes an edge).
  std::vector<uint32_t> vertex_face;   ///< V: smallest non-degenerate face using the
                                       ///< vertex, kNoFace if none.
  std::vector<uint32_t> first_edge;    ///< V + 1: the edges whose smaller vertex is v
                                       ///< are the ids in [first_edge[v], first_edge[v + 1]).
  std::vector<bool> degenerate;        ///< F: the face is skipped (zero area or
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
  /// The edge between vertices a and b, kNoFace if there is none: a scan
  /// of the smaller vertex's few edges.
  uint32_t find_edge(const TriangleMesh& mesh, uint32_t a, uint32_t b) const {
    assert(first_edge.size() > std::max(a, b) && "first_edge released: see index_by_vertex");
    const uint32_t lo = std::min(a, b), hi = std::max(a, b);
    for (uint32_t e = first_edge[lo]; e < first_edge[lo + 1]; ++e) {
      const uint32_t v1 = edge(mesh, e).v1;
      if (v1 >= hi) return v1 == hi ? e : kNoFace;
    }
    return kNoFace;
  }
  /// Edge of face f's local edge k (kNoFace if the face is degenerate),
  /// stored or looked up.
  uint32_t face_edge(const TriangleMesh& mesh, size_t f, int k) const {
    if (!face_edges.empty()) return face_edges[3 * f + k];
    if (degenerate[f]) return kNoFace;
    return find_edge(mesh, mesh.corner(f, k), mesh.corner(f, (k + 1) % 3));
  }
  /// Rebuilds first_edge from edge_corner, for a caller that released it
  /// (V ids) while it had no lookups to do.
  void index_by_vertex(const TriangleMesh& mesh);
  /// The whole edge list (8 bytes an edge), for results that keep it.
  std::vector<Edge> edge_list(const TriangleMesh& mesh) const;

  /// True if face f's local edge k runs from the edge's v1 to its v0.
  bool reversed(const TriangleMesh& mesh, size_t f, int k) const {
    return mesh.corner(f, k) > mesh.corner(f, (k + 1) % 3);
  }
};

/// Builds the edge table in O(F) (plus small per-vertex sorts), with about
/// 4 bytes a face edge of scratch besides the table (without face_edges, at
/// most block_entries of them, for two passes over the faces a block). A
/// face is degenerate if two corners coincide by index or its area is zero
/// relative to its longest edge; such faces get no edges and are counted. Throws InvalidInput if the
/// mesh has more than 2^32 / 3 - 1 faces (face edges are 32-bit ids).
EdgeTable build_edge_table(const TriangleMesh& mesh, const EdgeTableOptions& options = {});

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
/// cost 12 bytes an edge for the whole extraction. Needs table.face_edges.
EdgeFaces edge_faces(const EdgeTable& table, std::span<const uint32_t> edges);

/// The same over some faces only: face_ids[i]'s edges are face_edges[3 i ..
/// 3 i + 2] (face_ids increasing; empty: face i, as in EdgeTable).
EdgeFaces edge_faces(std::span<const uint32_t> face_edges, std::span<const uint32_t> face_ids,
                     std::span<const uint32_t> edges);

}  // namespace isoslice
