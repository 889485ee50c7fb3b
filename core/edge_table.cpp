#include "core/edge_table.h"

#include <algorithm>

namespace isoslice {

namespace {

bool is_degenerate(const TriangleMesh& mesh, size_t f) {
  uint32_t a = mesh.corner(f, 0), b = mesh.corner(f, 1), c = mesh.corner(f, 2);
  if (a == b || b == c || c == a) return true;
  Vec3 p0 = mesh.vertex(a), p1 = mesh.vertex(b), p2 = mesh.vertex(c);
  double longest = std::max({norm2(p1 - p0), norm2(p2 - p1), norm2(p0 - p2)});
  // Relative test: area^2 against the longest edge^4, so scale does not matter.
  double area2 = norm2(cross(p1 - p0, p2 - p0));
  return !(area2 > 1e-28 * longest * longest);
}

}  // namespace

EdgeTable build_edge_table(const TriangleMesh& mesh) {
  EdgeTable t;
  const size_t nf = mesh.num_faces(), nv = mesh.num_vertices();
  t.degenerate.assign(nf, 0);
  t.face_edges.assign(3 * nf, kNoFace);
  t.vertex_face.assign(nv, kNoFace);

  // Bucket every face edge by its smaller vertex (CSR), then sort and dedupe
  // each bucket by its larger vertex.
  std::vector<uint32_t> bucket_start(nv + 1, 0);
  for (size_t f = 0; f < nf; ++f) {
    if (is_degenerate(mesh, f)) {
      t.degenerate[f] = 1;
      ++t.num_degenerate;
      continue;
    }
    for (int k = 0; k < 3; ++k) {
      uint32_t a = mesh.corner(f, k), b = mesh.corner(f, (k + 1) % 3);
      ++bucket_start[std::min(a, b) + 1];
      if (t.vertex_face[a] == kNoFace) t.vertex_face[a] = static_cast<uint32_t>(f);
    }
  }
  for (size_t v = 0; v < nv; ++v) bucket_start[v + 1] += bucket_start[v];
  // Entries: (other vertex, face * 3 + k).
  std::vector<std::pair<uint32_t, uint32_t>> entries(bucket_start[nv]);
  std::vector<uint32_t> fill(bucket_start.begin(), bucket_start.end() - 1);
  for (size_t f = 0; f < nf; ++f) {
    if (t.degenerate[f]) continue;
    for (int k = 0; k < 3; ++k) {
      uint32_t a = mesh.corner(f, k), b = mesh.corner(f, (k + 1) % 3);
      entries[fill[std::min(a, b)]++] = {std::max(a, b), static_cast<uint32_t>(3 * f + k)};
    }
  }
  // Sort every bucket and count the unique edges first, so the edge list is
  // allocated once at its size (growth by doubling would hold up to twice it).
  size_t unique = 0;
  for (size_t v = 0; v < nv; ++v) {
    auto begin = entries.begin() + bucket_start[v], end = entries.begin() + bucket_start[v + 1];
    std::sort(begin, end);
    for (auto it = begin; it != end; ++it) unique += it == begin || it->first != (it - 1)->first;
  }
  t.edges.reserve(unique);
  for (size_t v = 0; v < nv; ++v) {
    auto begin = entries.begin() + bucket_start[v], end = entries.begin() + bucket_start[v + 1];
    for (auto it = begin; it != end; ++it) {
      if (it == begin || it->first != (it - 1)->first) {
        t.edges.push_back({static_cast<uint32_t>(v), it->first});
      }
      t.face_edges[it->second] = static_cast<uint32_t>(t.edges.size() - 1);
    }
  }
  // The buckets are done with: free them before the next large arrays.
  std::vector<std::pair<uint32_t, uint32_t>>().swap(entries);
  std::vector<uint32_t>().swap(bucket_start);
  std::vector<uint32_t>().swap(fill);
  // Faces per edge (CSR), in increasing face order.
  const size_t ne = t.edges.size();
  t.edge_face_offsets.assign(ne + 1, 0);
  for (uint32_t e : t.face_edges)
    if (e != kNoFace) ++t.edge_face_offsets[e + 1];
  for (size_t e = 0; e < ne; ++e) t.edge_face_offsets[e + 1] += t.edge_face_offsets[e];
  t.edge_faces.resize(t.edge_face_offsets[ne]);
  std::vector<uint32_t> pos(t.edge_face_offsets.begin(), t.edge_face_offsets.end() - 1);
  for (size_t i = 0; i < t.face_edges.size(); ++i) {
    uint32_t e = t.face_edges[i];
    if (e != kNoFace) t.edge_faces[pos[e]++] = static_cast<uint32_t>(i / 3);
  }
  return t;
}

}  // namespace isoslice
