#include "core/plm.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

namespace isoslice {

namespace {

// Grid node (a, b) of a K-subdivided triangle, numbered row by row.
struct Grid {
  int k;
  uint32_t id(int a, int b) const {
    // Rows b = 0..K have K+1-b nodes each.
    return static_cast<uint32_t>(b * (k + 1) - b * (b - 1) / 2 + a);
  }
};

}  // namespace

void plm_interior_nodes(int k, const Vec3 corners[3], std::vector<Vec3>& out) {
  out.clear();
  const Vec3 e1 = corners[1] - corners[0], e2 = corners[2] - corners[0];
  for (int b = 1; b <= k - 2; ++b)
    for (int a = 1; a + b <= k - 1; ++a)
      out.push_back(corners[0] + (double(a) / k) * e1 + (double(b) / k) * e2);
}

std::vector<PlmChain> plm_face_chains(int k, std::span<const double> boundary,
                                      std::span<const double> interior, const Vec3 corners[3],
                                      double zero_tolerance) {
  Grid grid{k};
  const size_t nodes = static_cast<size_t>(k + 1) * (k + 2) / 2;
  std::vector<double> val(nodes);
  std::vector<int32_t> boundary_pos(nodes, -1);
  // Boundary nodes in ccw order: edge 0 (a = i, b = 0), edge 1 (a = K-i,
  // b = i), edge 2 (a = 0, b = K-i).
  for (int i = 0; i < k; ++i) {
    uint32_t n0 = grid.id(i, 0), n1 = grid.id(k - i, i), n2 = grid.id(0, k - i);
    val[n0] = boundary[i];
    val[n1] = boundary[k + i];
    val[n2] = boundary[2 * k + i];
    boundary_pos[n0] = i;
    boundary_pos[n1] = k + i;
    boundary_pos[n2] = 2 * k + i;
  }
  size_t ii = 0;
  for (int b = 1; b <= k - 2; ++b)
    for (int a = 1; a + b <= k - 1; ++a) val[grid.id(a, b)] = interior[ii++];

  auto positive = [&](uint32_t n) { return val[n] > -zero_tolerance; };
  auto node_pos = [&](int a, int b) {
    return corners[0] + (double(a) / k) * (corners[1] - corners[0]) +
           (double(b) / k) * (corners[2] - corners[0]);
  };
  std::vector<Vec3> npos(nodes);
  for (int b = 0; b <= k; ++b)
    for (int a = 0; a + b <= k; ++a) npos[grid.id(a, b)] = node_pos(a, b);

  auto key = [](uint32_t u, uint32_t v) {
    return (static_cast<uint64_t>(std::min(u, v)) << 32) | std::max(u, v);
  };
  // Boundary sub-edge index of the sub-edge (u, v), or -1 if interior.
  const int nb = 3 * k;
  auto boundary_subedge = [&](uint32_t u, uint32_t v) -> int {
    int pu = boundary_pos[u], pv = boundary_pos[v];
    if (pu < 0 || pv < 0) return -1;
    if ((pu + 1) % nb == pv) return pu;
    if ((pv + 1) % nb == pu) return pv;
    return -1;
  };

  // Segments: from the crossing on the sub-triangle's +/- edge to the one on
  // its -/+ edge (ccw edge order), which keeps f > c on the left.
  struct Segment {
    uint32_t from_u, from_v, to_u, to_v;
  };
  std::vector<Segment> segs;
  auto add_triangle = [&](uint32_t p, uint32_t q, uint32_t r) {
    uint32_t tri[3] = {p, q, r};
    int in = -1, out = -1;
    for (int i = 0; i < 3; ++i) {
      bool a = positive(tri[i]), b = positive(tri[(i + 1) % 3]);
      if (a && !b) in = i;
      if (!a && b) out = i;
    }
    if (in < 0 || out < 0) return;
    segs.push_back({tri[in], tri[(in + 1) % 3], tri[out], tri[(out + 1) % 3]});
  };
  for (int b = 0; b < k; ++b)
    for (int a = 0; a + b < k; ++a) {
      add_triangle(grid.id(a, b), grid.id(a + 1, b), grid.id(a, b + 1));
      if (a + b + 1 < k) add_triangle(grid.id(a + 1, b), grid.id(a + 1, b + 1), grid.id(a, b + 1));
    }

  auto crossing_point = [&](uint32_t u, uint32_t v) {
    double su = val[u], sv = val[v];
    double t = su / (su - sv);
    // An infinite value at both ends (y/z near z = 0) gives inf/inf: the
    // point would be NaN. Opposite finite signs keep t in [0, 1] already.
    if (!std::isfinite(t)) t = 0.5;
    return lerp(npos[u], npos[v], std::clamp(t, 0.0, 1.0));
  };
  std::unordered_map<uint64_t, uint32_t> starting;  // sub-edge -> segment starting there
  starting.reserve(segs.size() * 2);
  for (uint32_t i = 0; i < segs.size(); ++i) starting[key(segs[i].from_u, segs[i].from_v)] = i;

  std::vector<uint8_t> used(segs.size(), 0);
  std::vector<PlmChain> chains;
  auto follow = [&](uint32_t first, PlmChain& chain) {
    uint32_t cur = first;
    for (;;) {
      used[cur] = 1;
      const Segment& s = segs[cur];
      int be = boundary_subedge(s.to_u, s.to_v);
      if (be >= 0) {
        chain.exit = static_cast<uint32_t>(be);
        return;
      }
      chain.interior.push_back(crossing_point(s.to_u, s.to_v));
      auto it = starting.find(key(s.to_u, s.to_v));
      if (it == starting.end() || used[it->second]) return;  // closed loop done
      cur = it->second;
    }
  };
  for (uint32_t i = 0; i < segs.size(); ++i) {
    int be = boundary_subedge(segs[i].from_u, segs[i].from_v);
    if (be < 0) continue;
    PlmChain chain;
    chain.entry = static_cast<uint32_t>(be);
    follow(i, chain);
    chains.push_back(std::move(chain));
  }
  for (uint32_t i = 0; i < segs.size(); ++i) {
    if (used[i]) continue;
    PlmChain chain;
    chain.closed = true;
    chain.interior.push_back(crossing_point(segs[i].from_u, segs[i].from_v));
    follow(i, chain);
    // The loop's last crossing is its first again.
    if (chain.interior.size() > 1) chain.interior.pop_back();
    chains.push_back(std::move(chain));
  }
  return chains;
}

}  // namespace isoslice
