// The edge table against a brute-force map of every face edge.
#include "core/edge_table.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <numeric>
#include <utility>
#include <vector>

#include "core/shapes.h"

namespace isoslice {
namespace {

// (v0, v1) with v0 < v1 -> the faces using it, increasing.
std::map<std::pair<uint32_t, uint32_t>, std::vector<uint32_t>> brute_force(const TriangleMesh& m,
                                                                          const EdgeTable& t) {
  std::map<std::pair<uint32_t, uint32_t>, std::vector<uint32_t>> faces;
  for (uint32_t f = 0; f < m.num_faces(); ++f) {
    if (t.degenerate[f]) continue;
    for (int k = 0; k < 3; ++k) {
      uint32_t a = m.corner(f, k), b = m.corner(f, (k + 1) % 3);
      faces[{std::min(a, b), std::max(a, b)}].push_back(f);
    }
  }
  return faces;
}

// A torus with a non-manifold fin on one edge and two degenerate faces.
TriangleMesh fin_mesh() {
  TriangleMesh m = make_torus(1.0, 0.3, 12, 8);
  const uint32_t a = m.corner(0, 0), b = m.corner(0, 1);
  const uint32_t apex = static_cast<uint32_t>(m.num_vertices());
  m.positions.insert(m.positions.end(), {0.0, 0.0, 2.0});
  m.triangles.insert(m.triangles.end(), {a, b, apex, b, b, apex, a, apex, apex});
  return m;
}

// Every edge is a unique face edge with its smallest face, in (v0, v1)
// order, and every face edge names its edge.
void expect_matches_brute_force(const TriangleMesh& m, const EdgeTable& t,
                                const EdgeTableOptions& options = {}) {
  const auto expected = brute_force(m, t);
  ASSERT_EQ(t.num_edges(), expected.size());
  const std::vector<Edge> list = t.edge_list(m);
  ASSERT_EQ(list.size(), expected.size());
  size_t e = 0;
  for (const auto& [key, faces] : expected) {  // map order is (v0, v1) order
    EXPECT_EQ(t.edge(m, e).v0, key.first);
    EXPECT_EQ(t.edge(m, e).v1, key.second);
    EXPECT_EQ(list[e].v0, key.first);
    EXPECT_EQ(list[e].v1, key.second);
    EXPECT_EQ(t.edge_face(e), faces.front()) << "edge " << e;
    // edge_corner names a face edge of the edge's smallest face.
    EXPECT_EQ(t.face_edge(m, t.edge_corner[e] / 3, static_cast<int>(t.edge_corner[e] % 3)), e);
    EXPECT_EQ(t.find_edge(m, key.second, key.first), e);
    ++e;
  }
  // first_edge: the edges of each smaller vertex, in order.
  ASSERT_EQ(t.first_edge.size(), m.num_vertices() + 1);
  EXPECT_EQ(t.first_edge.front(), 0u);
  EXPECT_EQ(t.first_edge.back(), t.num_edges());
  for (uint32_t v = 0; v < m.num_vertices(); ++v)
    for (uint32_t e = t.first_edge[v]; e < t.first_edge[v + 1]; ++e) EXPECT_EQ(t.edge(m, e).v0, v);
  EXPECT_EQ(t.face_edges.size(), options.face_edges ? 3 * m.num_faces() : 0u);
  for (uint32_t f = 0; f < m.num_faces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const uint32_t id = t.face_edge(m, f, k);
      if (t.degenerate[f]) {
        EXPECT_EQ(id, kNoFace);
        continue;
      }
      const uint32_t a = m.corner(f, k), b = m.corner(f, (k + 1) % 3);
      EXPECT_EQ(t.edge(m, id).v0, std::min(a, b));
      EXPECT_EQ(t.edge(m, id).v1, std::max(a, b));
      EXPECT_EQ(t.reversed(m, f, k), a > b);
    }
}

TEST(EdgeTable, EdgesAreTheUniqueSortedFaceEdgesEachWithItsSmallestFace) {
  const TriangleMesh m = fin_mesh();
  const EdgeTable t = build_edge_table(m);
  EXPECT_EQ(t.num_degenerate, 2u);
  expect_matches_brute_force(m, t);
}

TEST(EdgeTable, ShuffledFacesWithDegenerateOnesThroughout) {
  // The table is built in place from a permutation of the face edges: faces
  // in no particular order, with degenerate ones among them, exercise its
  // cycles.
  TriangleMesh m = fin_mesh();
  const size_t nf = m.num_faces();
  std::vector<uint32_t> order(nf);
  std::iota(order.begin(), order.end(), 0u);
  for (size_t i = nf - 1; i > 0; --i) std::swap(order[i], order[(i * 7919 + 13) % (i + 1)]);
  std::vector<uint32_t> tris;
  for (size_t i = 0; i < nf; ++i) {
    for (int k = 0; k < 3; ++k) tris.push_back(m.corner(order[i], k));
    const uint32_t v = m.corner(order[i], 0);
    if (i % 17 == 5) tris.insert(tris.end(), {v, v, m.corner(order[i], 1)});  // repeated corner
  }
  m.triangles = tris;
  const EdgeTable t = build_edge_table(m);
  EXPECT_EQ(t.num_degenerate, 2u + (nf + 11) / 17);
  expect_matches_brute_force(m, t);
}

TEST(EdgeTable, WithoutFaceEdgesInAnyBlockSizeTheEdgesAreTheSameAndLookedUp) {
  TriangleMesh m = fin_mesh();
  m.triangles.insert(m.triangles.end(), {m.corner(3, 0), m.corner(3, 0), m.corner(3, 1)});  // degenerate, last
  const EdgeTable full = build_edge_table(m);
  // Block sizes from one entry (a block per vertex) to the whole mesh.
  for (size_t block : {size_t{1}, size_t{5}, size_t{64}, size_t{1} << 20}) {
    EdgeTableOptions options;
    options.face_edges = false;
    options.block_entries = block;
    const EdgeTable t = build_edge_table(m, options);
    EXPECT_EQ(t.edge_corner, full.edge_corner) << "block " << block;
    EXPECT_EQ(t.first_edge, full.first_edge) << "block " << block;
    EXPECT_EQ(t.vertex_face, full.vertex_face);
    EXPECT_EQ(t.num_degenerate, 3u);
    expect_matches_brute_force(m, t, options);
    EdgeTable reindexed = t;
    reindexed.first_edge.clear();
    reindexed.index_by_vertex(m);
    EXPECT_EQ(reindexed.first_edge, t.first_edge);
  }
  // Vertices with no edge between them, and a vertex with none at all.
  m.positions.insert(m.positions.end(), {5.0, 5.0, 5.0});
  const EdgeTable t = build_edge_table(m);
  const uint32_t lone = static_cast<uint32_t>(m.num_vertices() - 1);
  EXPECT_EQ(t.find_edge(m, 0, lone), kNoFace);
  EXPECT_EQ(t.first_edge[lone], t.first_edge[lone + 1]);
  const Edge e0 = t.edge(m, 0);
  uint32_t far = 0;
  while (far == e0.v0 || t.find_edge(m, e0.v0, far) != kNoFace) ++far;
  const auto expected = brute_force(m, t);
  EXPECT_EQ(expected.count({std::min(e0.v0, far), std::max(e0.v0, far)}), 0u);
}

TEST(EdgeTable, EdgeFacesOfSomeEdgesAreAllTheirFacesInOrder) {
  const TriangleMesh m = fin_mesh();
  const EdgeTable t = build_edge_table(m);
  const auto expected = brute_force(m, t);
  std::vector<std::vector<uint32_t>> by_id;
  for (const auto& [key, faces] : expected) by_id.push_back(faces);

  std::vector<uint32_t> all(t.num_edges());
  std::iota(all.begin(), all.end(), 0u);
  const EdgeFaces every = edge_faces(t, all);
  ASSERT_EQ(every.offsets.size(), all.size() + 1);
  size_t fin = 0;
  for (size_t e = 0; e < all.size(); ++e) {
    std::vector<uint32_t> got(every.faces.begin() + every.offsets[e],
                              every.faces.begin() + every.offsets[e + 1]);
    EXPECT_EQ(got, by_id[e]) << "edge " << e;
    fin += every.count(e) == 3;
  }
  EXPECT_EQ(fin, 1u);  // the fin's edge has three faces

  const std::vector<uint32_t> some = {1, 7, static_cast<uint32_t>(all.size() - 1)};
  const EdgeFaces part = edge_faces(t, some);
  for (size_t i = 0; i < some.size(); ++i) {
    std::vector<uint32_t> got(part.faces.begin() + part.offsets[i],
                              part.faces.begin() + part.offsets[i + 1]);
    EXPECT_EQ(got, by_id[some[i]]) << "edge " << some[i];
  }
  EXPECT_TRUE(edge_faces(t, {}).faces.empty());

  // Over some faces only: the faces of those edges among them.
  std::vector<uint32_t> subset_faces, subset_edges;
  for (uint32_t f = 0; f < m.num_faces(); f += 3) {
    if (t.degenerate[f]) continue;
    subset_faces.push_back(f);
    for (int k = 0; k < 3; ++k) subset_edges.push_back(t.face_edges[3 * f + k]);
  }
  const EdgeFaces sub = edge_faces(subset_edges, subset_faces, some);
  for (size_t i = 0; i < some.size(); ++i) {
    std::vector<uint32_t> want;
    for (uint32_t f : by_id[some[i]])
      if (f % 3 == 0) want.push_back(f);
    std::vector<uint32_t> got(sub.faces.begin() + sub.offsets[i], sub.faces.begin() + sub.offsets[i + 1]);
    EXPECT_EQ(got, want) << "edge " << some[i];
  }
}

}  // namespace
}  // namespace isoslice
