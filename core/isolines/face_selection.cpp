// The faces an isovalue's curve can pass through: those with both signs
// among their boundary samples, those entirely at c, and the one-sign faces
// the hidden-loop search probes (hidden_loops.cpp). Then the list of faces
// step 3 traces.
#include "core/isolines/stages.h"

#include <vector>

namespace isoslice::isolines_detail {

FaceKinds classify_faces(const Extraction& ex, double c, const FaceSamples& fs) {
  const TriangleMesh& mesh = ex.mesh;
  const IsolineOptions& opts = ex.opts;
  const std::vector<uint8_t>& face_nan = fs.nan;
  const std::vector<double>& plm_interior = fs.plm_interior;
  const size_t plm_per_face = fs.plm_per_face;
  // Each chunk lists its faces by kind, in order; the lists join in chunk order.
  constexpr size_t kKindChunk = 1024;
  std::vector<FaceKinds> kinds((mesh.num_faces() + kKindChunk - 1) / kKindChunk);
  const bool search_loops = opts.method == IsolineMethod::power && opts.find_hidden_components;
  const double ztol = opts.zero_tolerance;
  parallel_for(
      mesh.num_faces(),
      [&](size_t b, size_t e) {
        FaceKinds& kf = kinds[b / kKindChunk];
        for (size_t f = b; f < e; ++f) {
          if (ex.et.degenerate[f] || (!face_nan.empty() && face_nan[f]) || !ex.face_in_range(f))
            continue;
          bool pos = false, neg = false;
          if (ex.face_has_active_edge.size() && !ex.face_has_active_edge.test(f)) {
            // No edge's range holds an isovalue: the whole boundary has
            // its first corner's sign, which is not 0. Such a face can
            // only be a probe, and where there are probe candidates only
            // they keep their values (compact_vertex_values).
            if (!search_loops || (ex.probe_candidate.size() && !ex.probe_candidate.test(f))) continue;
            const int sg = sign_of(ex.value(mesh.corner(f, 0)) - c, ztol);
            pos = sg > 0, neg = sg < 0;
          } else {
            for (int k = 0; k < 3; ++k) {
              int sg = sign_of(ex.value(mesh.corner(f, k)) - c, ztol);
              pos |= sg > 0, neg |= sg < 0;
              const Extraction::EdgeSamples es = ex.samples(ex.face_edge(f, k));
              for (int j = 0; j < es.count; ++j) {
                sg = sign_of(ex.value(es.id(j)) - c, ztol);
                pos |= sg > 0, neg |= sg < 0;
              }
            }
          }
          // PLM sees the interior grid nodes too, so loops inside a face count.
          for (size_t q = 0; q < plm_per_face; ++q) {
            int sg = sign_of(plm_interior[f * plm_per_face + q] - c, ztol);
            pos |= sg > 0, neg |= sg < 0;
          }
          if (pos && neg) {
            kf.crossed.push_back(static_cast<uint32_t>(f));
            continue;
          }
          if (!pos && !neg) {
            ++kf.at_isovalue;
            continue;
          }
          if (!search_loops) continue;
          // Faces whose boundary has one sign but whose interval range
          // holds c may hide a loop: they are searched (probe) unless this
          // Lipschitz prefilter rules them out: f cannot reach c inside the
          // face if every corner is farther from c than
          // reach * edge * |grad f|.
          if (opts.hidden_search_reach > 0) {
            // Only candidates' corners may have kept their gradients.
            if (ex.probe_candidate.size() && !ex.probe_candidate.test(f)) continue;
            if (prefilter_rules_out(ex, f, c)) continue;
          }
          kf.probe.push_back(static_cast<uint32_t>(f));
        }
      },
      ParallelOptions{opts.pool, opts.threads, kKindChunk, opts.cancel});
  FaceKinds out;
  for (const FaceKinds& kf : kinds) {
    out.crossed.insert(out.crossed.end(), kf.crossed.begin(), kf.crossed.end());
    out.probe.insert(out.probe.end(), kf.probe.begin(), kf.probe.end());
    out.at_isovalue += kf.at_isovalue;
  }
  return out;
}

FacesToTrace faces_to_trace(const FaceKinds& kinds, const HiddenLoops& loops) {
  const std::vector<uint32_t>& crossed = kinds.crossed;
  const std::vector<uint32_t>& probe = kinds.probe;
  const std::vector<std::vector<HiddenSite>>& probe_sites = loops.sites;
  FacesToTrace out;
  std::vector<uint32_t>& cand = out.faces;
  std::vector<int32_t>& cand_probe = out.loop;  // index into probe_sites, or -1
  for (size_t ci = 0, pi = 0; ci < crossed.size() || pi < probe.size();) {
    if (pi < probe.size() && probe_sites[pi].empty()) {
      ++pi;
    } else if (pi == probe.size() || (ci < crossed.size() && crossed[ci] < probe[pi])) {
      cand.push_back(crossed[ci++]);
      cand_probe.push_back(-1);
    } else {
      cand.push_back(probe[pi]);
      cand_probe.push_back(static_cast<int32_t>(pi++));
    }
  }
  return out;
}

}  // namespace isoslice::isolines_detail
