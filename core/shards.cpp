#include "core/shards.h"

#include <algorithm>
#include <string>
#include <tuple>
#include <utility>

#include "core/errors.h"

namespace isoslice {

// Joins pieces into polylines through their shared crossings (step 6).
void chain_pieces(const std::vector<CurvePiece>& pieces, size_t piece_begin, size_t piece_end,
                  const std::vector<Crossing>& crossings, uint32_t iso,
                  std::vector<Polyline>& out) {
  const size_t nc = crossings.size();
  std::vector<uint32_t> offset(nc + 1, 0);
  for (size_t i = piece_begin; i < piece_end; ++i) {
    const CurvePiece& p = pieces[i];
    if (p.begin == kNoFace) continue;
    ++offset[p.begin + 1];
    ++offset[p.end + 1];
  }
  for (size_t i = 0; i < nc; ++i) offset[i + 1] += offset[i];
  std::vector<uint32_t> incident(offset[nc]);
  std::vector<uint32_t> fill(offset.begin(), offset.end() - 1);
  for (size_t i = piece_begin; i < piece_end; ++i) {
    const CurvePiece& p = pieces[i];
    if (p.begin == kNoFace) continue;
    incident[fill[p.begin]++] = static_cast<uint32_t>(i);
    incident[fill[p.end]++] = static_cast<uint32_t>(i);
  }
  std::vector<uint8_t> used(pieces.size(), 0);
  auto degree = [&](uint32_t node) { return offset[node + 1] - offset[node]; };

  auto append_piece = [&](Polyline& pl, const CurvePiece& p, bool forward, bool first) {
    if (first) pl.points.push_back(crossings[forward ? p.begin : p.end].position);
    if (forward) {
      for (const Vec3& q : p.interior) pl.points.push_back(q), pl.faces.push_back(p.face);
    } else {
      for (auto it = p.interior.rbegin(); it != p.interior.rend(); ++it)
        pl.points.push_back(*it), pl.faces.push_back(p.face);
    }
    pl.faces.push_back(p.face);
    pl.points.push_back(crossings[forward ? p.end : p.begin].position);
  };
  // Walks from `node` along piece `first`, through degree-2 crossings.
  auto walk = [&](uint32_t node, uint32_t first) {
    Polyline pl;
    pl.iso = iso;
    uint32_t piece = first;
    bool is_first = true;
    for (;;) {
      const CurvePiece& p = pieces[piece];
      used[piece] = 1;
      bool forward = p.begin == node;
      append_piece(pl, p, forward, is_first);
      is_first = false;
      node = forward ? p.end : p.begin;
      if (degree(node) != 2) break;
      uint32_t next = kNoFace;
      for (uint32_t q = offset[node]; q < offset[node + 1]; ++q)
        if (!used[incident[q]]) next = incident[q];
      if (next == kNoFace) {
        // Back at the start: a loop. Drop the repeated first point.
        pl.closed = true;
        pl.points.pop_back();
        break;
      }
      piece = next;
    }
    out.push_back(std::move(pl));
  };
  // Open polylines from crossings that are not pass-through, preferring to
  // start where a piece begins so orientation follows the pieces.
  for (int pass = 0; pass < 2; ++pass)
    for (uint32_t node = 0; node < nc; ++node) {
      if (degree(node) == 2 || degree(node) == 0) continue;
      for (uint32_t q = offset[node]; q < offset[node + 1]; ++q) {
        uint32_t pi = incident[q];
        if (used[pi]) continue;
        if (pass == 0 && pieces[pi].begin != node) continue;
        walk(node, pi);
      }
    }
  // What is left is made of loops.
  for (size_t i = piece_begin; i < piece_end; ++i) {
    const CurvePiece& p = pieces[i];
    if (used[i]) continue;
    if (p.begin == kNoFace) {
      Polyline pl;
      pl.iso = iso;
      pl.closed = true;
      pl.points = p.interior;
      pl.faces.assign(p.interior.size(), p.face);
      out.push_back(std::move(pl));
      used[i] = 1;
      continue;
    }
    walk(p.begin, static_cast<uint32_t>(i));
  }
}

std::vector<std::pair<size_t, size_t>> shard_face_ranges(size_t num_faces, size_t shards) {
  shards = std::max<size_t>(1, std::min(shards, std::max<size_t>(num_faces, 1)));
  std::vector<std::pair<size_t, size_t>> out;
  for (size_t k = 0; k < shards; ++k)
    out.emplace_back(num_faces * k / shards, num_faces * (k + 1) / shards);
  return out;
}

namespace {

// Where a crossing sits in the unsharded numbering of its isovalue.
struct CrossingKey {
  uint32_t iso;
  int on_edge;    // 0: a vertex at c, 1: on an edge
  uint32_t id;    // vertex or edge id
  double t;
  auto tie() const { return std::tie(iso, on_edge, id, t); }
  bool operator<(const CrossingKey& o) const { return tie() < o.tie(); }
  bool operator==(const CrossingKey& o) const { return tie() == o.tie(); }
};

CrossingKey key_of(const IsolineResult& r, size_t i) {
  const Crossing& x = r.crossings[i];
  const uint32_t iso = r.crossing_iso[i];
  return x.edge == kNoFace ? CrossingKey{iso, 0, x.vertex, 0.0} : CrossingKey{iso, 1, x.edge, x.t};
}

bool same_point(const Vec3& a, const Vec3& b) { return a.x == b.x && a.y == b.y && a.z == b.z; }

}  // namespace

IsolineResult merge_isoline_shards(std::vector<IsolineResult> shards) {
  if (shards.empty()) throw InvalidInput("merge: no shards");
  if (shards.size() == 1) return std::move(shards[0]);
  const IsolineResult& first = shards[0];
  for (size_t k = 1; k < shards.size(); ++k) {
    if (shards[k].isovalues != first.isovalues)
      throw InvalidInput("merge: shard " + std::to_string(k) + " has other isovalues");
    if (shards[k].stats.faces != first.stats.faces)
      throw InvalidInput("merge: shard " + std::to_string(k) + " is of another mesh");
  }
  for (size_t k = 0; k < shards.size(); ++k)
    if (shards[k].crossing_iso.size() != shards[k].crossings.size())
      throw InvalidInput("merge: shard " + std::to_string(k) + " lacks crossing isovalues");

  // The union of the crossings, in unsharded order.
  std::vector<std::pair<CrossingKey, std::pair<size_t, size_t>>> all;  // key, (shard, index)
  for (size_t k = 0; k < shards.size(); ++k)
    for (size_t i = 0; i < shards[k].crossings.size(); ++i) all.push_back({key_of(shards[k], i), {k, i}});
  std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
    return a.first < b.first || (a.first == b.first && a.second < b.second);
  });
  IsolineResult out;
  out.isovalues = first.isovalues;
  out.edges = std::move(shards[0].edges);  // shards is ours: no copy
  std::vector<std::vector<uint32_t>> remap(shards.size());
  for (size_t k = 0; k < shards.size(); ++k) remap[k].assign(shards[k].crossings.size(), kNoFace);
  for (size_t a = 0; a < all.size(); ++a) {
    const auto [k, i] = all[a].second;
    const Crossing& x = shards[k].crossings[i];
    if (a == 0 || !(all[a].first == all[a - 1].first)) {
      out.crossings.push_back(x);
      out.crossing_iso.push_back(all[a].first.iso);
    } else if (!same_point(out.crossings.back().position, x.position)) {
      throw InvalidInput("merge: shards placed crossing on edge " + std::to_string(x.edge) +
                         " differently");
    }
    remap[k][i] = static_cast<uint32_t>(out.crossings.size() - 1);
  }

  for (uint32_t iso = 0; iso < out.isovalues.size(); ++iso) {
    const size_t first_piece = out.pieces.size();
    std::vector<std::pair<uint32_t, CurvePiece>> edge_pieces;
    for (size_t k = 0; k < shards.size(); ++k)
      for (CurvePiece& p : shards[k].pieces) {
        if (p.iso != iso) continue;
        if (p.begin != kNoFace) p.begin = remap[k][p.begin];
        if (p.end != kNoFace) p.end = remap[k][p.end];
        // Edge-at-c pieces follow the face pieces in edge order.
        if (p.face == kNoFace) edge_pieces.push_back({p.edge, std::move(p)});
        else out.pieces.push_back(std::move(p));
      }
    std::stable_sort(edge_pieces.begin(), edge_pieces.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
    for (auto& [e, p] : edge_pieces) out.pieces.push_back(std::move(p));
    chain_pieces(out.pieces, first_piece, out.pieces.size(), out.crossings, iso, out.polylines);
  }

  IsolineStats& st = out.stats;
  st = first.stats;
  st.nan_faces.clear();
  double weighted = 0;
  size_t weight = 0;
  for (size_t k = 0; k < shards.size(); ++k) {
    const IsolineStats& s = shards[k].stats;
    if (k > 0) {
      st.nan_points += s.nan_points;
      st.crossed_faces += s.crossed_faces;
      st.faces_at_isovalue += s.faces_at_isovalue;
      st.singular_points += s.singular_points;
      st.hidden_components += s.hidden_components;
      st.unresolved_regions += s.unresolved_regions;
      st.unconverged_points += s.unconverged_points;
      st.field_evaluations += s.field_evaluations;
      st.e_max = std::max(st.e_max, s.e_max);
      st.distance_bound = std::max(st.distance_bound, s.distance_bound);
      auto& a = st.seconds;
      const auto& b = s.seconds;
      a.topology = std::max(a.topology, b.topology);
      a.sampling = std::max(a.sampling, b.sampling);
      a.crossings = std::max(a.crossings, b.crossings);
      a.power_diagram = std::max(a.power_diagram, b.power_diagram);
      a.refinement = std::max(a.refinement, b.refinement);
      a.chaining = std::max(a.chaining, b.chaining);
      a.total = std::max(a.total, b.total);
      a.triangulation_cpu += b.triangulation_cpu;  // CPU time: the shards' add up
    }
    st.nan_faces.insert(st.nan_faces.end(), s.nan_faces.begin(), s.nan_faces.end());
    weighted += s.e_avg * static_cast<double>(s.points);
    weight += s.points;
  }
  std::sort(st.nan_faces.begin(), st.nan_faces.end());
  st.nan_faces.erase(std::unique(st.nan_faces.begin(), st.nan_faces.end()), st.nan_faces.end());
  st.e_avg = weight ? weighted / static_cast<double>(weight) : 0;
  st.crossings = out.crossings.size();
  st.polylines = out.polylines.size();
  st.closed_polylines = 0;
  st.points = 0;
  for (const Polyline& pl : out.polylines) {
    st.closed_polylines += pl.closed;
    st.points += pl.points.size();
  }
  return out;
}

}  // namespace isoslice
