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
  // Entries are face edges, 3 * face + k; the larger vertex is read back
  // from the mesh when needed, which halves the buckets. bucket_start[v]
  // serves as bucket v's fill cursor and is shifted back afterwards.
  std::vector<uint32_t> entries(bucket_start[nv]);
  for (size_t f = 0; f < nf; ++f) {
    if (t.degenerate[f]) continue;
    for (int k = 0; k < 3; ++k) {
      uint32_t a = mesh.corner(f, k), b = mesh.corner(f, (k + 1) % 3);
      entries[bucket_start[std::min(a, b)]++] = static_cast<uint32_t>(3 * f + k);
    }
  }
  for (size_t v = nv; v > 0; --v) bucket_start[v] = bucket_start[v - 1];
  bucket_start[0] = 0;
  auto other = [&](uint32_t h) {
    const size_t f = h / 3;
    const int k = static_cast<int>(h % 3);
    return std::max(mesh.corner(f, k), mesh.corner(f, (k + 1) % 3));
  };
  // Sort every bucket by (larger vertex, face edge) and count the unique
  // edges first, so the edge list is allocated once at its size (growth by
  // doubling would hold up to twice it).
  size_t unique = 0;
  std::vector<uint64_t> keys;
  for (size_t v = 0; v < nv; ++v) {
    const uint32_t begin = bucket_start[v], end = bucket_start[v + 1];
    keys.clear();
    for (uint32_t i = begin; i < end; ++i)
      keys.push_back(uint64_t{other(entries[i])} << 32 | entries[i]);
    std::sort(keys.begin(), keys.end());
    for (size_t i = 0; i < keys.size(); ++i) {
      entries[begin + i] = static_cast<uint32_t>(keys[i]);
      unique += i == 0 || (keys[i] >> 32) != (keys[i - 1] >> 32);
    }
  }
  t.edges.reserve(unique);
  t.edge_face.reserve(unique);
  t.face_edges.assign(3 * nf, kNoFace);
  for (size_t v = 0; v < nv; ++v) {
    uint32_t last = kNoFace;
    for (uint32_t i = bucket_start[v]; i < bucket_start[v + 1]; ++i) {
      const uint32_t h = entries[i], w = other(h);
      if (i == bucket_start[v] || w != last) {
        // The bucket's first entry of an edge has its smallest face.
        t.edges.push_back({static_cast<uint32_t>(v), w});
        t.edge_face.push_back(h / 3);
        last = w;
      }
      t.face_edges[h] = static_cast<uint32_t>(t.edges.size() - 1);
    }
  }
  return t;
}

EdgeFaces edge_faces(const EdgeTable& table, std::span<const uint32_t> edges) {
  EdgeFaces out;
  out.offsets.assign(edges.size() + 1, 0);
  if (edges.empty()) return out;
  // A byte per edge rules most face edges out before the binary search.
  std::vector<uint8_t> wanted(table.edges.size(), 0);
  for (uint32_t e : edges) wanted[e] = 1;
  auto slot = [&](uint32_t e) {
    return static_cast<size_t>(std::lower_bound(edges.begin(), edges.end(), e) - edges.begin());
  };
  const std::vector<uint32_t>& fe = table.face_edges;
  for (uint32_t e : fe)
    if (e != kNoFace && wanted[e]) ++out.offsets[slot(e) + 1];
  for (size_t i = 0; i < edges.size(); ++i) out.offsets[i + 1] += out.offsets[i];
  out.faces.resize(out.offsets.back());
  std::vector<uint32_t> pos(out.offsets.begin(), out.offsets.end() - 1);
  for (size_t i = 0; i < fe.size(); ++i)
    if (fe[i] != kNoFace && wanted[fe[i]]) out.faces[pos[slot(fe[i])]++] = static_cast<uint32_t>(i / 3);
  return out;
}

}  // namespace isoslice
