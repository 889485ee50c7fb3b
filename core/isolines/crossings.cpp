// Step 2 of the extraction: the canonical crossings of one isovalue, one per
// vertex at c and one per sign change between consecutive samples along an
// edge, computed once from the edge and shared by index by all its faces.
#include "core/isolines/stages.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

namespace isoslice::isolines_detail {

namespace {

struct Bracket {
  uint32_t edge;
  double ta, tb, sa, sb;  // sa, sb of opposite signs
};

}  // namespace

IsoCrossings find_crossings(Extraction& ex, double c) {
  IsoCrossings out;
  const double ztol = ex.opts.zero_tolerance;
  const size_t ne = ex.num_edges;

  for (size_t v = 0; v < ex.nv; ++v) {
    if (!ex.vertex_used(v)) continue;
    // A vertex at c is a corner of faces with an active edge: kept.
    if (ex.value_kept.size() && !ex.value_kept.test(v)) continue;
    double s = ex.value(v) - c;
    if (std::isfinite(s) && sign_of(s, ztol) == 0) {
      out.vertices_at_c.push_back(static_cast<uint32_t>(v));
      Crossing cr;
      cr.position = ex.mesh.vertex(v);
      cr.edge = kNone;
      cr.vertex = static_cast<uint32_t>(v);
      out.crossings.push_back(cr);
    }
  }
  // Brackets between consecutive nonzero samples of opposite sign, listed
  // per chunk of edges and joined in edge order.
  constexpr size_t kEdgeChunk = 4096;
  std::vector<std::vector<Bracket>> chunk_brackets((ne + kEdgeChunk - 1) / kEdgeChunk);
  parallel_for(
      ne,
      [&](size_t b, size_t end) {
        std::vector<Bracket>& out_b = chunk_brackets[b / kEdgeChunk];
        for (size_t e = b; e < end; ++e) {
          if (ex.edge_nan(static_cast<uint32_t>(e)) || !ex.edge_ok(e)) continue;
          // An inactive edge has no isovalue in its range, so no sign change
          // (vertices at c are crossings of their own, above).
          if (!ex.active_edges.test(e)) continue;
          const Edge ed = ex.edge(e);
          double last_t = 0, last_s = 0;
          int last_sign = 0;
          auto visit = [&](double t, double s) {
            int sg = sign_of(s, ztol);
            if (sg == 0) return;
            if (last_sign != 0 && sg != last_sign) {
              out_b.push_back({static_cast<uint32_t>(e), last_t, t, last_s, s});
            }
            last_t = t, last_s = s, last_sign = sg;
          };
          visit(0.0, ex.value(ed.v0) - c);
          const uint32_t edge = static_cast<uint32_t>(e);
          const Extraction::EdgeSamples es = ex.samples(edge);
          for (int j = 0; j < es.count; ++j) visit(es.param(j), ex.value(es.id(j)) - c);
          visit(1.0, ex.value(ed.v1) - c);
        }
      },
      ParallelOptions{ex.par.pool, ex.par.max_threads, kEdgeChunk, ex.par.cancel});
  std::vector<Bracket> brackets;
  for (const std::vector<Bracket>& cb : chunk_brackets) brackets.insert(brackets.end(), cb.begin(), cb.end());

  const size_t nb = brackets.size();
  std::vector<double> t(nb);
  for (size_t i = 0; i < nb; ++i) {
    const Bracket& b = brackets[i];
    t[i] = b.ta + (b.tb - b.ta) * (b.sa / (b.sa - b.sb));  // regula falsi start
  }
  if (ex.opts.method == IsolineMethod::power && nb > 0) {
    // Safeguarded Newton along the edge, all brackets in one batch per step.
    const double root_tol = std::max(ztol, 1e-3 * ex.opts.refine_tolerance);
    std::vector<uint32_t> active(nb);
    std::iota(active.begin(), active.end(), 0u);
    std::vector<Vec3> pts;
    std::vector<uint32_t> faces;
    std::vector<double> vals;
    std::vector<Vec3> grads;
    std::vector<double> best_s(nb, INFINITY), best_t(t);
    for (int it = 0; it < 60 && !active.empty(); ++it) {
      pts.resize(active.size());
      faces.resize(active.size());
      for (size_t k = 0; k < active.size(); ++k) {
        const Bracket& b = brackets[active[k]];
        pts[k] = ex.edge_point(b.edge, t[active[k]]);
        faces[k] = ex.edge_face(b.edge);
      }
      vals.resize(active.size());
      grads.resize(active.size());
      ex.evaluate(pts, faces, vals, grads, kPointChunk);
      std::vector<uint32_t> next;
      for (size_t k = 0; k < active.size(); ++k) {
        uint32_t i = active[k];
        Bracket& b = brackets[i];
        double s = vals[k] - c;
        if (!std::isfinite(s)) {
          best_t[i] = 0.5 * (b.ta + b.tb);
          continue;
        }
        if (std::abs(s) < best_s[i]) best_s[i] = std::abs(s), best_t[i] = t[i];
        if (std::abs(s) <= root_tol) continue;
        if ((s > 0) == (b.sa > 0)) b.ta = t[i], b.sa = s;
        else b.tb = t[i], b.sb = s;
        if (b.tb - b.ta <= 1e-15) continue;
        const Edge ed = ex.edge(b.edge);
        double d = dot(grads[k], ex.mesh.vertex(ed.v1) - ex.mesh.vertex(ed.v0));
        double tn = t[i] - s / d;
        double lo = std::min(b.ta, b.tb), hi = std::max(b.ta, b.tb);
        if (!(tn > lo && tn < hi)) tn = 0.5 * (lo + hi);
        t[i] = tn;
        next.push_back(i);
      }
      active.swap(next);
    }
    t = best_t;
  }
  out.edge_crossing_ids.resize(nb);
  out.edge_crossing_edge.resize(nb);
  for (size_t i = 0; i < nb; ++i) {
    Crossing cr;
    cr.edge = brackets[i].edge;
    cr.t = t[i];
    cr.position = ex.edge_point(cr.edge, cr.t);
    out.edge_crossing_ids[i] = static_cast<uint32_t>(out.crossings.size());
    out.edge_crossing_edge[i] = cr.edge;
    out.crossings.push_back(cr);
  }
  return out;
}

}  // namespace isoslice::isolines_detail
