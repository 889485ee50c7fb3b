// The end of each isovalue: edges lying at c become pieces of their own,
// and the pieces join across faces into polylines by crossing index.
#include "core/isolines/stages.h"

#include <vector>

#include "core/shards.h"

namespace isoslice::isolines_detail {

void zero_edge_pieces(const Extraction& ex, const IsoCrossings& cr, double c, uint32_t iso,
                      std::vector<CurvePiece>& out) {
  const double ztol = ex.opts.zero_tolerance;
  if (cr.vertices_at_c.size() < 2) return;  // an edge at c has both ends at c
  std::vector<uint32_t> at_c;
  // An edge at c has an isovalue in its range, so it is active.
  for (uint32_t e = static_cast<uint32_t>(ex.active_edges.next(0)); e < ex.num_edges;
       e = static_cast<uint32_t>(ex.active_edges.next(e + 1))) {
    const Edge ed = ex.edge(e);
    if (ex.edge_nan(e) || cr.vertex_crossing(ed.v0) == kNone || cr.vertex_crossing(ed.v1) == kNone)
      continue;
    if (!ex.face_in_range(ex.edge_face(e))) continue;  // another shard's edge
    bool all_zero = true;
    for (int j = 0; j < ex.edge_sample_count(e) && all_zero; ++j)
      all_zero = sign_of(ex.value(ex.edge_sample(e, j)) - c, ztol) == 0;
    if (all_zero) at_c.push_back(e);
  }
  // Only these edges need all their faces.
  const EdgeFaces faces_at_c = ex.et.face_edges.empty()
                                    ? edge_faces(ex.active_face_edges, ex.active_faces, at_c)
                                    : edge_faces(ex.et, at_c);
  for (size_t i = 0; i < at_c.size(); ++i) {
    const uint32_t e = at_c[i];
    int seen_pos = 0, seen_neg = 0;
    int first_side = 0;
    uint32_t from = 0, to = 0;
    const size_t nfaces = faces_at_c.count(i);
    for (uint32_t q = faces_at_c.offsets[i]; q < faces_at_c.offsets[i + 1]; ++q) {
      uint32_t f = faces_at_c.faces[q];
      int k = 0;
      while (ex.face_edge(f, k) != e) ++k;
      // Side sign: the opposite corner, else the samples of the next edges.
      uint32_t opp = ex.mesh.corner(f, (k + 2) % 3);
      int side = sign_of(ex.value(opp) - c, ztol);
      for (int kk = 1; kk <= 2 && side == 0; ++kk) {
        uint32_t e2 = ex.face_edge(f, (k + kk) % 3);
        for (int j = 0; j < ex.edge_sample_count(e2) && side == 0; ++j)
          side = sign_of(ex.value(ex.edge_sample(e2, j)) - c, ztol);
      }
      if (side > 0) ++seen_pos;
      if (side < 0) ++seen_neg;
      if (side != 0 && first_side == 0) {
        first_side = side;
        uint32_t a = ex.mesh.corner(f, k), b = ex.mesh.corner(f, (k + 1) % 3);
        from = side > 0 ? a : b;
        to = side > 0 ? b : a;
      }
    }
    bool boundary = nfaces == 1;
    if (first_side == 0 || !((seen_pos && seen_neg) || boundary)) continue;
    CurvePiece p;
    p.face = kNone;
    p.iso = iso;
    p.begin = cr.vertex_crossing(from);
    p.end = cr.vertex_crossing(to);
    p.edge = e;
    out.push_back(std::move(p));
  }
}

void chain_isovalue(const Extraction& ex, const IsoCrossings& cr, double c, uint32_t iso,
                    std::vector<CurvePiece>& pieces, IsolineResult& result) {
  const IsolineOptions& opts = ex.opts;
  zero_edge_pieces(ex, cr, c, iso, pieces);
  // Move to global crossing ids.
  const uint32_t base = static_cast<uint32_t>(result.crossings.size());
  for (CurvePiece& p : pieces) {
    if (p.begin != kNone) p.begin += base;
    if (p.end != kNone) p.end += base;
  }
  for (const Crossing& x : cr.crossings) {
    result.crossings.push_back(x);
    result.crossing_iso.push_back(iso);
  }
  const size_t first_piece = result.pieces.size();
  for (CurvePiece& p : pieces) result.pieces.push_back(std::move(p));
  chain_pieces(result.pieces, first_piece, result.pieces.size(), result.crossings, iso,
               result.polylines);
  if (!opts.keep_pieces) std::vector<CurvePiece>().swap(result.pieces);
}

}  // namespace isoslice::isolines_detail
