// The piecewise-linear baseline's part of the extraction (--method plm): f
// at the interior grid nodes of every face, and each face's marching-
// triangles chains mapped onto the canonical crossings.
#include "core/isolines/stages.h"

#include <algorithm>
#include <vector>

#include "core/plm.h"

namespace isoslice::isolines_detail {

std::vector<double> sample_plm_interior(Extraction& ex, size_t per_face) {
  const TriangleMesh& mesh = ex.mesh;
  const IsolineOptions& opts = ex.opts;
  const size_t plm_per_face = per_face;
  std::vector<double> plm_interior;
  std::vector<Vec3> pts(mesh.num_faces() * plm_per_face);
  std::vector<uint32_t> faces(pts.size());
  parallel_for(
      mesh.num_faces(),
      [&](size_t b, size_t e) {
        std::vector<Vec3> nodes;
        for (size_t f = b; f < e; ++f) {
          Vec3 corners[3];
          for (int i = 0; i < 3; ++i) corners[i] = mesh.vertex(mesh.corner(f, i));
          plm_interior_nodes(opts.plm_subdivisions, corners, nodes);
          std::copy(nodes.begin(), nodes.end(), pts.begin() + f * plm_per_face);
          std::fill_n(faces.begin() + f * plm_per_face, plm_per_face, static_cast<uint32_t>(f));
        }
      },
      ex.par);
  plm_interior.resize(pts.size());
  std::vector<Vec3> grads(pts.size());
  ex.evaluate(pts, faces, plm_interior, grads);
  return plm_interior;
}

void plm_face(const Extraction& ex, const IsoCrossings& cr, size_t f, double c, uint32_t iso,
              std::span<const double> interior_values, FaceWork& w, FaceResult& out) {
  build_boundary(ex, cr, f, c, w);
  out.pieces.clear();
  // Every boundary sample at c: no gap to map a chain's ends to (power_face
  // makes no piece there either).
  if (w.site_item.empty()) return;
  const int k = ex.opts.plm_subdivisions;
  std::vector<double> boundary;
  std::vector<uint32_t> node_gap;
  boundary.reserve(3 * k);
  for (uint32_t i = 0; i < w.items.size(); ++i) {
    if (w.items[i].sample == kNone) continue;
    boundary.push_back(ex.value(w.items[i].sample) - c);
    node_gap.push_back(w.item_gap[i]);
  }
  std::vector<double> interior(interior_values.begin(), interior_values.end());
  for (double& v : interior) v -= c;
  Vec3 corners[3];
  for (int i = 0; i < 3; ++i) corners[i] = ex.mesh.vertex(ex.mesh.corner(f, i));
  std::vector<PlmChain> chains =
      plm_face_chains(k, boundary, interior, corners, ex.opts.zero_tolerance);
  bool ok = true;
  std::vector<uint8_t> used(w.events.size(), 0);
  for (const PlmChain& ch : chains) {
    CurvePiece p;
    p.face = static_cast<uint32_t>(f);
    p.iso = iso;
    p.interior = ch.interior;
    if (!ch.closed) {
      int eb = w.gap_event[node_gap[ch.entry]], ee = w.gap_event[node_gap[ch.exit]];
      if (eb < 0 || ee < 0 || used[eb] || used[ee] || !w.events[eb].start || w.events[ee].start) {
        ok = false;
        break;
      }
      used[eb] = used[ee] = 1;
      p.begin = w.events[eb].crossing;
      p.end = w.events[ee].crossing;
    } else if (p.interior.size() < 3) {
      continue;
    } else {
      ++out.interior_loops;
    }
    out.pieces.push_back(std::move(p));
  }
  for (uint8_t u : used) ok = ok && u;
  if (!ok) {
    out.pieces.clear();
    std::vector<std::pair<int, int>> pairs;
    pair_adjacent(w, pairs);
    for (auto [s, e] : pairs) {
      CurvePiece p;
      p.face = static_cast<uint32_t>(f);
      p.iso = iso;
      p.begin = w.events[s].crossing;
      p.end = w.events[e].crossing;
      out.pieces.push_back(std::move(p));
    }
  }
}

}  // namespace isoslice::isolines_detail
