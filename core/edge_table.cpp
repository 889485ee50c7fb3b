#include "core/edge_table.h"

#include <algorithm>
#include <string>

#include "core/bits.h"
#include "core/errors.h"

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

EdgeTable build_edge_table(const TriangleMesh& mesh, const EdgeTableOptions& options) {
  EdgeTable t;
  const size_t nf = mesh.num_faces(), nv = mesh.num_vertices();
  if (nf > (size_t{kNoFace} - 1) / 3)
    throw InvalidInput("mesh: " + std::to_string(nf) + " faces; at most " +
                       std::to_string((size_t{kNoFace} - 1) / 3) + " are supported");
  const size_t n3 = 3 * nf;
  t.degenerate.assign(nf, false);
  t.vertex_face.assign(nv, kNoFace);

  // Bucket every face edge by its smaller vertex (CSR), then sort and dedupe
  // each bucket by its larger vertex. Degenerate faces' edges go in a last
  // bucket of their own, so the buckets hold every face edge exactly once.
  std::vector<uint32_t> bucket_start(nv + 2, 0);
  for (size_t f = 0; f < nf; ++f) {
    if (is_degenerate(mesh, f)) {
      t.degenerate[f] = true;
      ++t.num_degenerate;
      bucket_start[nv + 1] += 3;
      continue;
    }
    for (int k = 0; k < 3; ++k) {
      uint32_t a = mesh.corner(f, k), b = mesh.corner(f, (k + 1) % 3);
      ++bucket_start[std::min(a, b) + 1];
      if (t.vertex_face[a] == kNoFace) t.vertex_face[a] = static_cast<uint32_t>(f);
    }
  }
  for (size_t v = 0; v <= nv; ++v) bucket_start[v + 1] += bucket_start[v];
  auto other = [&](uint32_t h) {
    const size_t f = h / 3;
    const int k = static_cast<int>(h % 3);
    return std::max(mesh.corner(f, k), mesh.corner(f, (k + 1) % 3));
  };
  // Face edges are sorted one block of buckets [v_begin, v_end) at a time
  // (one block, the whole mesh, when face_edges is kept): entries holds the
  // block's face edges, 3 * face + k, bucket by bucket; the larger vertex is
  // read back from the mesh. Each bucket is sorted by (larger vertex, face
  // edge), so the first entry of a run of equal larger vertices starts an
  // edge and holds its smallest face. starts marks those, over all entries.
  const size_t block_entries = options.face_edges ? n3 : std::max<size_t>(options.block_entries, 1);
  const size_t first_degenerate = bucket_start[nv];
  RankedBits starts;
  starts.assign(n3);
  std::vector<uint32_t> entries, cursor;
  std::vector<uint64_t> keys;
  // Sorts buckets [v_begin, v_end) into entries; returns their edge count
  // and, if `collect`, appends their edges to edge_corner.
  auto sort_block = [&](size_t v_begin, size_t v_end, bool collect) {
    const size_t base = bucket_start[v_begin];
    entries.resize(bucket_start[v_end] - base);
    cursor.assign(bucket_start.begin() + v_begin, bucket_start.begin() + v_end);
    for (size_t f = 0; f < nf; ++f)
      for (int k = 0; k < 3; ++k) {
        const uint32_t a = mesh.corner(f, k), b = mesh.corner(f, (k + 1) % 3);
        const size_t bucket = t.degenerate[f] ? nv : std::min(a, b);
        if (bucket >= v_begin && bucket < v_end)
          entries[cursor[bucket - v_begin]++ - base] = static_cast<uint32_t>(3 * f + k);
      }
    size_t edges = 0;
    for (size_t v = v_begin; v < std::min(v_end, nv); ++v) {
      const uint32_t begin = bucket_start[v], end = bucket_start[v + 1];
      keys.clear();
      for (uint32_t i = begin; i < end; ++i)
        keys.push_back(uint64_t{other(entries[i - base])} << 32 | entries[i - base]);
      std::sort(keys.begin(), keys.end());
      for (size_t i = 0; i < keys.size(); ++i) {
        entries[begin + i - base] = static_cast<uint32_t>(keys[i]);
        if (i == 0 || (keys[i] >> 32) != (keys[i - 1] >> 32)) {
          starts.set(begin + i);
          ++edges;
          if (collect) t.edge_corner.push_back(static_cast<uint32_t>(keys[i]));
        }
      }
    }
    return edges;
  };
  // The blocks: buckets while they fit (at least one each). With face_edges
  // one block holds every bucket, the degenerate one too, so that entries
  // ends up a permutation of all face edges.
  std::vector<size_t> block_start{0};
  if (options.face_edges) {
    block_start.push_back(nv + 1);
  } else {
    for (size_t v = 0; v < nv;) {
      size_t end = v + 1;
      while (end < nv && bucket_start[end + 1] - bucket_start[v] <= block_entries) ++end;
      block_start.push_back(v = end);
    }
  }
  const size_t num_blocks = block_start.size() - 1;
  if (num_blocks == 1) {
    // Count while sorting, then collect from the sorted entries.
    const size_t edges = sort_block(block_start[0], block_start[1], false);
    t.edge_corner.reserve(edges);
    for (size_t i = starts.next(0); i < first_degenerate; i = starts.next(i + 1)) t.edge_corner.push_back(entries[i]);
  } else {
    // Two sweeps, one to count and one to collect, so that edge_corner is
    // allocated once at its size.
    size_t edges = 0;
    for (size_t b = 0; b < num_blocks; ++b) edges += sort_block(block_start[b], block_start[b + 1], false);
    t.edge_corner.reserve(edges);
    for (size_t b = 0; b < num_blocks; ++b) sort_block(block_start[b], block_start[b + 1], true);
  }
  std::vector<uint32_t>().swap(cursor);
  starts.count();
  // The edges of bucket v start at the rank of its first entry.
  for (size_t v = 0; v <= nv; ++v) bucket_start[v] = starts.rank(bucket_start[v]);
  bucket_start.pop_back();
  t.first_edge = std::move(bucket_start);
  if (!options.face_edges) return t;
  // Edge id of entry i: the starts at or before it, less one.
  auto edge_of_entry = [&](size_t i) -> uint32_t {
    return i < first_degenerate ? starts.rank(i + 1) - 1 : kNoFace;
  };
  // entries is a permutation of the face edges: turn it in place into
  // face_edges (face edge -> edge id) by following its cycles, instead of
  // holding a second array of 3 F ids.
  RankedBits done;
  done.assign(n3);
  for (size_t i = 0; i < n3; ++i) {
    if (done.test(i)) continue;
    done.set(i);
    uint32_t id = edge_of_entry(i), h = entries[i];
    while (h != i) {  // id belongs at face edge h; entry h moves on
      const uint32_t next_h = entries[h], next_id = edge_of_entry(h);
      done.set(h);
      entries[h] = id;
      id = next_id, h = next_h;
    }
    entries[i] = id;
  }
  t.face_edges = std::move(entries);
  return t;
}

void EdgeTable::index_by_vertex(const TriangleMesh& mesh) {
  const size_t nv = mesh.num_vertices();
  first_edge.assign(nv + 1, 0);
  for (size_t e = 0; e < num_edges(); ++e) ++first_edge[edge(mesh, e).v0 + 1];
  for (size_t v = 0; v < nv; ++v) first_edge[v + 1] += first_edge[v];
}

std::vector<Edge> EdgeTable::edge_list(const TriangleMesh& mesh) const {
  std::vector<Edge> out(num_edges());
  for (size_t e = 0; e < out.size(); ++e) out[e] = edge(mesh, e);
  return out;
}

EdgeFaces edge_faces(std::span<const uint32_t> face_edges, std::span<const uint32_t> face_ids,
                     std::span<const uint32_t> edges) {
  EdgeFaces out;
  out.offsets.assign(edges.size() + 1, 0);
  if (edges.empty()) return out;
  // A byte per edge rules most face edges out before the binary search.
  std::vector<uint8_t> wanted(size_t{edges.back()} + 1, 0);
  for (uint32_t e : edges) wanted[e] = 1;
  auto is_wanted = [&](uint32_t e) { return e < wanted.size() && wanted[e]; };
  auto slot = [&](uint32_t e) {
    return static_cast<size_t>(std::lower_bound(edges.begin(), edges.end(), e) - edges.begin());
  };
  for (uint32_t e : face_edges)
    if (is_wanted(e)) ++out.offsets[slot(e) + 1];
  for (size_t i = 0; i < edges.size(); ++i) out.offsets[i + 1] += out.offsets[i];
  out.faces.resize(out.offsets.back());
  std::vector<uint32_t> pos(out.offsets.begin(), out.offsets.end() - 1);
  for (size_t i = 0; i < face_edges.size(); ++i)
    if (is_wanted(face_edges[i]))
      out.faces[pos[slot(face_edges[i])]++] =
          face_ids.empty() ? static_cast<uint32_t>(i / 3) : face_ids[i / 3];
  return out;
}

EdgeFaces edge_faces(const EdgeTable& table, std::span<const uint32_t> edges) {
  return edge_faces(table.face_edges, {}, edges);
}

}  // namespace isoslice
