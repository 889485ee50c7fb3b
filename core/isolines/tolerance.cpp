// The geometric tolerance mode (IsolineOptions::tolerance): segments are
// bisected, and their midpoints refined onto f = c, until every segment
// lies within the tolerance of the isoline by the first-order estimate.
#include "core/isolines/stages.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

namespace isoslice::isolines_detail {

void enforce_tolerance(Extraction& ex, std::vector<CurvePiece>& pieces,
                       const std::vector<Crossing>& crossings, double c, size_t points_before) {
  const double tol = ex.opts.tolerance;
  const int k = std::max(2, ex.opts.error_samples_per_segment);
  size_t points = points_before;
  for (const CurvePiece& p : pieces) points += p.interior.size();
  for (int round = 0; round < ex.opts.max_tolerance_rounds; ++round) {
    if (ex.par.cancel && ex.par.cancel->load()) throw Cancelled();
    SegmentSamples ss;
    std::vector<std::pair<uint32_t, uint32_t>> seg;  // (piece, segment index)
    std::vector<Vec3> seg_mid;
    for (uint32_t pi = 0; pi < pieces.size(); ++pi) {
      const CurvePiece& p = pieces[pi];
      if (p.face == kNone) continue;
      std::vector<Vec3> pts = piece_points(p, crossings);
      size_t nseg = p.begin == kNone ? pts.size() : pts.size() - 1;
      for (size_t j = 0; j < nseg; ++j) {
        Vec3 a = pts[j], b = pts[(j + 1) % pts.size()];
        seg_mid.push_back(0.5 * (a + b));
        const double len = norm(b - a);
        for (int i = 1; i < k; ++i) {
          ss.points.push_back(lerp(a, b, double(i) / k));
          ss.faces.push_back(p.face);
          ss.end_distance.push_back(len * std::min(i, k - i) / k);
        }
        seg.emplace_back(pi, static_cast<uint32_t>(j));
      }
    }
    ss.values.resize(ss.points.size());
    ss.grads.resize(ss.points.size());
    ex.evaluate(ss.points, ss.faces, ss.values, ss.grads);
    std::vector<uint8_t> split(seg.size(), 0);
    size_t nsplit = 0;
    for (size_t sgi = 0; sgi < seg.size(); ++sgi) {
      const CurvePiece& p = pieces[seg[sgi].first];
      FaceFrame fr = face_frame(ex.mesh, p.face);
      for (int i = 1; i < k; ++i) {
        size_t q = sgi * (k - 1) + (i - 1);
        double d = distance_bound_at(std::abs(ss.values[q] - c),
                                     norm(fr.tangential(ss.grads[q])), ss.end_distance[q]);
        if (!(d <= tol)) {
          split[sgi] = 1;
          ++nsplit;
          break;
        }
      }
    }
    if (nsplit == 0) return;
    // Refused before the points are made, not after.
    check_point_cap(ex.opts, points + nsplit, "the tolerance mode");
    points += nsplit;
    std::vector<RefinePoint> mids;
    std::vector<size_t> mid_seg;
    for (size_t sgi = 0; sgi < seg.size(); ++sgi) {
      if (!split[sgi]) continue;
      mids.push_back({seg_mid[sgi], pieces[seg[sgi].first].face});
      mid_seg.push_back(sgi);
    }
    refine_points(ex, mids, c);
    // Segment j of a piece sits between points j and j+1 of piece_points,
    // i.e. before interior index j (j + 1 for loops, which lack the begin
    // point). Each piece's interior is rebuilt once with its midpoints
    // merged in: inserting them one by one costs the square of its length.
    std::vector<Vec3> merged;
    for (size_t r = 0; r < mids.size();) {
      const uint32_t pi = seg[mid_seg[r]].first;
      CurvePiece& p = pieces[pi];
      merged.clear();
      merged.reserve(p.interior.size() + mids.size() - r);
      size_t next = 0;  // interior points copied so far
      for (; r < mids.size() && seg[mid_seg[r]].first == pi; ++r) {
        const size_t j = seg[mid_seg[r]].second;
        const size_t pos = std::min(p.begin == kNone ? j + 1 : j, p.interior.size());
        merged.insert(merged.end(), p.interior.begin() + next, p.interior.begin() + pos);
        next = pos;
        merged.push_back(mids[r].p);
      }
      merged.insert(merged.end(), p.interior.begin() + next, p.interior.end());
      p.interior.swap(merged);
    }
  }
}

}  // namespace isoslice::isolines_detail
