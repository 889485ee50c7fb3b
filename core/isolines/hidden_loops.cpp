// The search for loops of the isoline inside faces whose boundary samples
// all have one sign (see core/isolines.h): the field's interval bound rules
// out parts of the face, and the centroids of the others are sampled.
#include "core/isolines/stages.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <vector>

namespace isoslice::isolines_detail {

constexpr size_t kProbeGroup = 4;  // faces per group bound of the loop search

void search_hidden_loop(const Extraction& ex, uint32_t f, double c, int boundary_sign, Vec3 a,
                        Vec3 b, Vec3 d, int depth, double parent_width,
                        std::vector<HiddenSite>& found, bool& undecided) {
  if (found.size() >= 8 || undecided) return;
  Box3 box{{std::min({a.x, b.x, d.x}), std::min({a.y, b.y, d.y}), std::min({a.z, b.z, d.z})},
           {std::max({a.x, b.x, d.x}), std::max({a.y, b.y, d.y}), std::max({a.z, b.z, d.z})}};
  std::optional<Interval> range = ex.field.range(box);
  if (range && !(std::isfinite(range->lo) && std::isfinite(range->hi))) range.reset();
  if (!range) return;  // no bound: nothing to search with (see the header)
  if (!range->contains(c)) return;
  Vec3 centroid = (1.0 / 3.0) * (a + b + d);
  double v;
  Vec3 g;
  ex.field.evaluate(std::span<const Vec3>(&centroid, 1), std::span<const uint32_t>(&f, 1),
                    std::span<double>(&v, 1), std::span<Vec3>(&g, 1));
  const int sg = sign_of(v - c, ex.opts.zero_tolerance);
  if (sg != 0 && sg != boundary_sign && std::isfinite(v)) {
    found.push_back({centroid, v - c, g});
    return;
  }
  // A bound that does not tighten on a part half the size cannot decide.
  const double width = range->hi - range->lo;
  if (depth == 0 || width > 0.75 * parent_width) {
    undecided = true;
    return;
  }
  Vec3 ab = 0.5 * (a + b), bd = 0.5 * (b + d), da = 0.5 * (d + a);
  search_hidden_loop(ex, f, c, boundary_sign, a, ab, da, depth - 1, width, found, undecided);
  search_hidden_loop(ex, f, c, boundary_sign, ab, b, bd, depth - 1, width, found, undecided);
  search_hidden_loop(ex, f, c, boundary_sign, da, bd, d, depth - 1, width, found, undecided);
  search_hidden_loop(ex, f, c, boundary_sign, ab, bd, da, depth - 1, width, found, undecided);
}

HiddenLoops search_hidden_loops(const Extraction& ex, std::span<const uint32_t> probe, double c) {
  const TriangleMesh& mesh = ex.mesh;
  const IsolineOptions& opts = ex.opts;
  const double ztol = opts.zero_tolerance;
  HiddenLoops out;
  std::vector<std::vector<HiddenSite>>& probe_sites = out.sites;
  std::vector<uint8_t>& probe_unresolved = out.unresolved;
  probe_sites.resize(probe.size());
  probe_unresolved.assign(probe.size(), 0);
  parallel_for(
      probe.size(),
      [&](size_t b, size_t e) {
        // Consecutive probes are mostly neighbours: one bound over the box
        // of a few of them rules them all out at once when it excludes c
        // (it encloses f over each face's box as well, so nothing it rules
        // out could hold a loop); otherwise each face is searched.
        auto group_excludes_c = [&](size_t gb, size_t ge) {
          Box3 box{{INFINITY, INFINITY, INFINITY}, {-INFINITY, -INFINITY, -INFINITY}};
          for (size_t i = gb; i < ge; ++i)
            for (int k = 0; k < 3; ++k) {
              const Vec3 p = mesh.vertex(mesh.corner(probe[i], k));
              box.lo = {std::min(box.lo.x, p.x), std::min(box.lo.y, p.y), std::min(box.lo.z, p.z)};
              box.hi = {std::max(box.hi.x, p.x), std::max(box.hi.y, p.y), std::max(box.hi.z, p.z)};
            }
          std::optional<Interval> r = ex.field.range(box);
          return r && std::isfinite(r->lo) && std::isfinite(r->hi) && !r->contains(c);
        };
        for (size_t i = b; i < e; ++i) {
          if ((i - b) % kProbeGroup == 0) {
            const size_t ge = std::min(e, i + kProbeGroup);
            if (ge - i > 1 && group_excludes_c(i, ge)) {
              i = ge - 1;
              continue;
            }
          }
          const uint32_t f = probe[i];
          Vec3 corner[3];
          for (int k = 0; k < 3; ++k) corner[k] = mesh.vertex(mesh.corner(f, k));
          int boundary_sign = 0;
          for (int k = 0; k < 3 && boundary_sign == 0; ++k)
            boundary_sign = sign_of(ex.value(mesh.corner(f, k)) - c, ztol);
          if (boundary_sign == 0) continue;
          bool undecided = false;
          search_hidden_loop(ex, f, c, boundary_sign, corner[0], corner[1], corner[2],
                             opts.hidden_search_depth, INFINITY, probe_sites[i], undecided);
          probe_unresolved[i] = undecided && probe_sites[i].empty();
        }
      },
      ParallelOptions{opts.pool, opts.threads, 16, opts.cancel});
  return out;
}

}  // namespace isoslice::isolines_detail
