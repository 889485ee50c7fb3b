// Stage 1 of the cut (core/cut/context.h): the distinct isovalues, a vertex
// id for every crossing, and the pieces of each face.
#include <cmath>
#include <string>

#include "core/cut/context.h"
#include "core/errors.h"

namespace isoslice::cut_detail {

CutContext prepare_cut(const TriangleMesh& mesh, const IsolineResult& isolines, const CutOptions& opts) {
  CutContext cx(mesh, isolines, opts);
  const size_t nv = cx.nv = mesh.num_vertices();
  const size_t nf = cx.nf = mesh.num_faces();

  // Distinct sorted isovalues; canonical iso index per rank (first occurrence).
  std::vector<double>& sorted = cx.sorted;
  sorted = isolines.isovalues;
  for (double c : sorted)
    if (!std::isfinite(c)) throw InvalidInput("cut_mesh: non-finite isovalue");
  std::sort(sorted.begin(), sorted.end());
  sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
  std::vector<int>& iso_rank = cx.iso_rank;
  iso_rank.assign(isolines.isovalues.size(), -1);
  {
    std::vector<char> taken(sorted.size(), 0);
    for (size_t i = 0; i < isolines.isovalues.size(); ++i) {
      size_t r = std::lower_bound(sorted.begin(), sorted.end(), isolines.isovalues[i]) - sorted.begin();
      if (!taken[r]) {
        taken[r] = 1;
        iso_rank[i] = int(r);
      }
    }
  }
  auto crossing_rank = [&](uint32_t c) {
    uint32_t iso = c < isolines.crossing_iso.size() ? isolines.crossing_iso[c] : 0;
    return iso < iso_rank.size() ? iso_rank[iso] : -1;
  };

  // One output vertex per edge crossing, after the input vertices.
  std::vector<Vec3>& extra_pos = cx.extra_pos;
  std::vector<Recipe>& extra_recipe = cx.extra_recipe;
  std::vector<uint32_t>& crossing_gid = cx.crossing_gid;
  crossing_gid.assign(isolines.crossings.size(), kNoFace);
  auto& edge_crossings = cx.edge_crossings;
  // Vertices of edges with crossings: faces without one skip the lookups.
  std::vector<uint8_t>& near_crossing = cx.near_crossing;
  near_crossing.assign(nv, 0);
  for (size_t i = 0; i < isolines.crossings.size(); ++i) {
    const Crossing& c = isolines.crossings[i];
    if (crossing_rank(uint32_t(i)) < 0) continue;
    if (c.edge == kNoFace) {
      if (c.vertex >= nv) throw InvalidInput("cut_mesh: crossing " + std::to_string(i) +
                                             " refers to vertex " + std::to_string(c.vertex));
      crossing_gid[i] = c.vertex;
      continue;
    }
    if (c.edge >= isolines.edges.size())
      throw InvalidInput("cut_mesh: crossing " + std::to_string(i) + " refers to edge " +
                         std::to_string(c.edge) + " of " + std::to_string(isolines.edges.size()));
    const Edge& e = isolines.edges[c.edge];
    if (e.v0 >= nv || e.v1 >= nv) throw InvalidInput("cut_mesh: isolines do not fit the mesh");
    crossing_gid[i] = uint32_t(nv + extra_pos.size());
    extra_pos.push_back(c.position);
    Recipe r;
    r.v = {e.v0, e.v1, kNoFace};
    r.w = {1 - c.t, c.t, 0};
    extra_recipe.push_back(r);
    edge_crossings[edge_key(e.v0, e.v1)].push_back(uint32_t(i));
    near_crossing[e.v0] = near_crossing[e.v1] = 1;
  }

  // Pieces per face (CSR).
  std::vector<uint32_t>& piece_offsets = cx.piece_offsets;
  std::vector<uint32_t>& face_pieces = cx.face_pieces;
  piece_offsets.assign(nf + 1, 0);
  for (const CurvePiece& p : isolines.pieces)
    if (p.face < nf && p.iso < iso_rank.size() && iso_rank[p.iso] >= 0) ++piece_offsets[p.face + 1];
  for (size_t f = 0; f < nf; ++f) piece_offsets[f + 1] += piece_offsets[f];
  face_pieces.resize(piece_offsets[nf]);
  {
    std::vector<uint32_t> fill(piece_offsets.begin(), piece_offsets.end() - 1);
    for (size_t i = 0; i < isolines.pieces.size(); ++i) {
      const CurvePiece& p = isolines.pieces[i];
      if (p.face < nf && p.iso < iso_rank.size() && iso_rank[p.iso] >= 0)
        face_pieces[fill[p.face]++] = uint32_t(i);
    }
  }

  cx.base_ng = uint32_t(nv + extra_pos.size());
  return cx;
}

}  // namespace isoslice::cut_detail
