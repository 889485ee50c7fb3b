// The per-triangle power diagram: chains between positive and negative
// sites, known answers and independence from the order the sites go in.
#include "core/power_diagram.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <vector>

namespace isoslice {
namespace {

struct Sample {
  double value;
  Vec2 gradient;
};
using Function = std::function<Sample(Vec2)>;

const Vec2 kCorner[3] = {{0, 0}, {1, 0}, {0, 1}};

// Sites of f on the boundary of the unit right triangle, `per_edge` a side
// (corner first), ccw, bulged outward as power_face does so that they are
// in strictly convex position; then interior sites on a grid, if asked.
// Radii as power_face sets them: |f| / |grad f|, at most the distance to the
// nearest site of the other sign.
std::vector<PowerSite> sites_of(const Function& f, int per_edge, int interior_grid = 0) {
  std::vector<PowerSite> sites;
  std::vector<double> radius;
  auto add = [&](Vec2 p, uint32_t index) {
    const Sample s = f(p);
    if (s.value == 0) return;
    radius.push_back(std::abs(s.value) / std::hypot(s.gradient.x, s.gradient.y));
    sites.push_back({p, 0, static_cast<int8_t>(s.value > 0 ? 1 : -1), index});
  };
  for (int k = 0; k < 3; ++k) {
    const Vec2 a = kCorner[k], b = kCorner[(k + 1) % 3];
    const Vec2 outward{b.y - a.y, a.x - b.x};
    for (int j = 0; j < per_edge; ++j) {
      const double t = double(j) / per_edge;
      add(a + t * (b - a) + (1e-9 * t * (1 - t)) * outward, static_cast<uint32_t>(sites.size()));
    }
  }
  for (int i = 1; i < interior_grid; ++i)
    for (int j = 1; i + j < interior_grid; ++j)
      add({double(i) / interior_grid, double(j) / interior_grid}, PowerSite::kInteriorSite);
  for (size_t i = 0; i < sites.size(); ++i) {
    double r = radius[i];
    for (const PowerSite& o : sites)
      if (o.sign != sites[i].sign) r = std::min(r, norm(o.position - sites[i].position));
    sites[i].weight = r * r;
  }
  return sites;
}

PowerChains chains_of(const std::vector<PowerSite>& sites) {
  PowerWorkspace ws;
  PowerChains out;
  power_bisector_chains(sites, {}, ws, out);
  return out;
}

// The same sites with the boundary starting `shift` sites later.
std::vector<PowerSite> rotated(const std::vector<PowerSite>& sites, uint32_t shift) {
  uint32_t lead = 0;
  while (lead < sites.size() && sites[lead].boundary_index != PowerSite::kInteriorSite) ++lead;
  std::vector<PowerSite> out;
  for (uint32_t i = 0; i < lead; ++i) {
    PowerSite s = sites[(i + shift) % lead];
    s.boundary_index = i;
    out.push_back(s);
  }
  out.insert(out.end(), sites.begin() + lead, sites.end());
  return out;
}

Sample line(Vec2 p) { return {p.x + 0.5 * p.y - 0.4, {1, 0.5}}; }
Sample small_circle(Vec2 p) {  // f > 0 outside a circle of radius 0.15 inside the triangle
  const double dx = p.x - 0.3, dy = p.y - 0.3;
  return {dx * dx + dy * dy - 0.0225, {2 * dx, 2 * dy}};
}

TEST(PowerDiagram, LineGivesOneOpenChainAlongIt) {
  const std::vector<PowerSite> sites = sites_of(line, 11);
  const PowerChains pc = chains_of(sites);
  ASSERT_TRUE(pc.ok);
  EXPECT_EQ(pc.hidden_sites, 0u);
  ASSERT_EQ(pc.chains.size(), 1u);
  const PowerChain& ch = pc.chains[0];
  EXPECT_FALSE(ch.closed);
  // It enters between a positive and a negative site and leaves the other way.
  EXPECT_GT(sites[ch.entry_first].sign, 0);
  EXPECT_LT(sites[ch.entry_second].sign, 0);
  EXPECT_LT(sites[ch.exit_first].sign, 0);
  EXPECT_GT(sites[ch.exit_second].sign, 0);
  // Weights are the exact squared distances to the line, so every circle
  // touches it, and the chain's points stay close to it.
  ASSERT_FALSE(pc.chain_points(ch).empty());
  for (Vec2 q : pc.chain_points(ch)) {
    if (q.x < 0 || q.y < 0 || q.x + q.y > 1) continue;  // outside: the caller clips
    EXPECT_LT(std::abs(line(q).value) / std::hypot(1, 0.5), 0.02) << q.x << " " << q.y;
  }
}

TEST(PowerDiagram, LoopAroundInteriorSitesIsOneClosedChain) {
  const std::vector<PowerSite> sites = sites_of(small_circle, 11, 12);
  const PowerChains pc = chains_of(sites);
  ASSERT_TRUE(pc.ok);
  ASSERT_EQ(pc.chains.size(), 1u);
  ASSERT_TRUE(pc.chains[0].closed);
  // The loop surrounds the circle's centre: its winding number there is one
  // (positive sites on its left: it runs clockwise around the negative disc).
  double winding = 0;
  const std::span<const Vec2> pts = pc.chain_points(pc.chains[0]);
  ASSERT_GE(pts.size(), 3u);
  for (size_t i = 0; i < pts.size(); ++i) {
    const Vec2 a = pts[i] - Vec2{0.3, 0.3}, b = pts[(i + 1) % pts.size()] - Vec2{0.3, 0.3};
    winding += std::atan2(a.x * b.y - a.y * b.x, a.x * b.x + a.y * b.y);
  }
  EXPECT_NEAR(std::abs(winding), 2 * M_PI, 1e-9);
  // Before refinement the loop is within a fraction of the grid spacing
  // (1/12) of the circle.
  std::vector<double> off;
  for (Vec2 q : pts) off.push_back(std::abs(std::hypot(q.x - 0.3, q.y - 0.3) - 0.15));
  std::sort(off.begin(), off.end());
  EXPECT_LT(off[off.size() / 2], 0.025);
  EXPECT_LT(off.back(), 0.05);
}

// The boundary's starting site changes the order the sites go into the
// triangulation, not the diagram: chains (mapped back to the same sites)
// and their points are the same.
TEST(PowerDiagram, ChainsDoNotDependOnWhereTheBoundaryStarts) {
  for (const Function& f : {Function(line), Function(small_circle)}) {
    const std::vector<PowerSite> sites = sites_of(f, 11, 12);
    const PowerChains base = chains_of(sites);
    ASSERT_TRUE(base.ok);
    uint32_t lead = 0;
    while (lead < sites.size() && sites[lead].boundary_index != PowerSite::kInteriorSite) ++lead;
    for (uint32_t shift : {1u, 5u, 13u, lead - 1}) {
      const PowerChains pc = chains_of(rotated(sites, shift));
      ASSERT_TRUE(pc.ok) << shift;
      ASSERT_EQ(pc.chains.size(), base.chains.size()) << shift;
      auto back = [&](uint32_t b) { return (b + shift) % lead; };
      for (size_t k = 0; k < pc.chains.size(); ++k) {
        const PowerChain &a = base.chains[k], &b = pc.chains[k];
        ASSERT_EQ(a.closed, b.closed);
        std::vector<Vec2> pa(base.chain_points(a).begin(), base.chain_points(a).end());
        std::vector<Vec2> pb(pc.chain_points(b).begin(), pc.chain_points(b).end());
        ASSERT_EQ(pa.size(), pb.size()) << shift;
        if (a.closed) {
          // A loop may start elsewhere (its start depends on site numbers).
          auto it = std::min_element(pb.begin(), pb.end(),
                                     [&](Vec2 p, Vec2 q) { return norm(p - pa[0]) < norm(q - pa[0]); });
          std::rotate(pb.begin(), it, pb.end());
        } else {
          EXPECT_EQ(back(b.entry_first), a.entry_first);
          EXPECT_EQ(back(b.exit_first), a.exit_first);
        }
        // The same power vertices (up to rounding: the sites' numbers, which
        // fix the order a vertex is computed in, have moved).
        for (size_t i = 0; i < pa.size(); ++i) EXPECT_LT(norm(pa[i] - pb[i]), 1e-12) << shift << " " << i;
      }
    }
  }
}

}  // namespace
}  // namespace isoslice
