// What the extraction reports about its output: counts, and the error
// statistics of the paper's Section 4.1 (E_avg, E_max) with the distance
// bound, measured at points along every output segment.
#include "core/isolines/stages.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace isoslice::isolines_detail {

void count_output(IsolineResult& result) {
  IsolineStats& st = result.stats;
  st.crossings = result.crossings.size();
  st.polylines = result.polylines.size();
  for (const Polyline& pl : result.polylines) {
    st.closed_polylines += pl.closed;
    st.points += pl.points.size();
  }
}

void error_statistics(Extraction& ex, const IsolineResult& r, IsolineStats& st) {
  const int k = std::max(1, ex.opts.error_samples_per_segment);
  constexpr size_t kBatch = 64 * kEvalBatch;
  SegmentSamples ss;
  std::vector<uint32_t> iso_of;
  double sum = 0, emax = 0, dmax = 0;
  size_t counted = 0;
  uint32_t frame_face = kNone;  // consecutive samples share faces: reuse the frame
  FaceFrame frame{};
  auto flush = [&] {
    ss.values.resize(ss.points.size());
    ss.grads.resize(ss.points.size());
    ex.evaluate(ss.points, ss.faces, ss.values, ss.grads);
    for (size_t i = 0; i < ss.points.size(); ++i) {
      double e = std::abs(ss.values[i] - r.isovalues[iso_of[i]]);
      if (!std::isfinite(e)) continue;
      sum += e;
      emax = std::max(emax, e);
      ++counted;
      Vec3 g = ss.grads[i];
      if (ss.faces[i] != kNone) {
        if (ss.faces[i] != frame_face) frame = face_frame(ex.mesh, frame_face = ss.faces[i]);
        g = frame.tangential(g);
      }
      dmax = std::max(dmax, distance_bound_at(e, norm(g), ss.end_distance[i]));
    }
    ss.points.clear();
    ss.faces.clear();
    ss.end_distance.clear();
    iso_of.clear();
  };
  auto add = [&](Vec3 p, uint32_t face, double end_distance, uint32_t iso) {
    ss.points.push_back(p);
    ss.faces.push_back(face);
    ss.end_distance.push_back(end_distance);
    iso_of.push_back(iso);
    if (ss.points.size() == kBatch) flush();
  };
  for (const Polyline& pl : r.polylines) {
    const size_t n = pl.points.size();
    const size_t nseg = pl.closed ? n : (n == 0 ? 0 : n - 1);
    for (size_t j = 0; j < nseg; ++j) {
      Vec3 a = pl.points[j], b = pl.points[(j + 1) % n];
      const double len = norm(b - a);
      for (int i = 0; i < k; ++i)
        add(lerp(a, b, double(i) / k), pl.faces[j], len * std::min(i, k - i) / k, pl.iso);
    }
    if (!pl.closed && n > 0) add(pl.points.back(), pl.faces.empty() ? kNone : pl.faces.back(), 0, pl.iso);
  }
  if (!ss.points.empty()) flush();
  st.e_avg = counted ? sum / counted : 0;
  st.e_max = emax;
  st.distance_bound = dmax;
}

}  // namespace isoslice::isolines_detail
