#include "core/power_diagram.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Regular_triangulation_2.h>
#include <CGAL/Regular_triangulation_vertex_base_2.h>
#include <CGAL/Regular_triangulation_face_base_2.h>
#include <CGAL/Triangulation_data_structure_2.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <optional>
#include <tuple>

namespace isoslice {

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;

// Epick with a semi-static filter in front of its power test, the predicate
// the triangulation calls most. Epick has no static filter for it, so every
// call would otherwise pay for interval arithmetic (rounding-mode switches).
// The determinant is evaluated in doubles and trusted when it exceeds a
// forward error bound; otherwise Epick's filtered exact predicate decides,
// so the result is exactly Epick's.
struct Traits : Kernel {
  using Weighted_point = Kernel::Weighted_point_2;
  struct Power_side_of_oriented_power_circle_2 : Kernel::Power_side_of_oriented_power_circle_2 {
    using Base = Kernel::Power_side_of_oriented_power_circle_2;
    using Base::operator();
    CGAL::Oriented_side operator()(const Weighted_point& p, const Weighted_point& q,
                                   const Weighted_point& r, const Weighted_point& t) const {
      // Epick's formula (power_side_of_oriented_power_circleC2): the sign of
      // the 3x3 determinant with t translated to the origin.
      const double tx = t.x(), ty = t.y(), tw = t.weight();
      const double ax = p.x() - tx, ay = p.y() - ty, az = ax * ax + ay * ay - p.weight() + tw;
      const double bx = q.x() - tx, by = q.y() - ty, bz = bx * bx + by * by - q.weight() + tw;
      const double cx = r.x() - tx, cy = r.y() - ty, cz = cx * cx + cy * cy - r.weight() + tw;
      const double m01 = ax * by - bx * ay, m02 = ax * cy - cx * ay, m12 = bx * cy - cx * by;
      const double det = m01 * cz - m02 * bz + m12 * az;
      // The rounding error is below 14u (u = 2^-53) times the permanent with
      // the third column replaced by the magnitudes it is summed from; 32u
      // leaves room for the rounding of the bound itself. Near underflow or
      // overflow the bound does not hold: defer.
      const double awt = std::abs(tw);
      const double az_m = ax * ax + ay * ay + std::abs(p.weight()) + awt;
      const double bz_m = bx * bx + by * by + std::abs(q.weight()) + awt;
      const double cz_m = cx * cx + cy * cy + std::abs(r.weight()) + awt;
      const double perm = (std::abs(ax * by) + std::abs(bx * ay)) * cz_m +
                          (std::abs(ax * cy) + std::abs(cx * ay)) * bz_m +
                          (std::abs(bx * cy) + std::abs(cx * by)) * az_m;
      if (perm > 1e-250 && perm < 1e250) {
        const double bound = 32 * 0x1p-53 * perm;
        if (det > bound) return CGAL::ON_POSITIVE_SIDE;
        if (det < -bound) return CGAL::ON_NEGATIVE_SIDE;
      }
      return Base::operator()(p, q, r, t);
    }
  };
  Power_side_of_oriented_power_circle_2 power_side_of_oriented_power_circle_2_object() const {
    return {};
  }
};

using Vb0 = CGAL::Regular_triangulation_vertex_base_2<Kernel>;
using Vb = CGAL::Triangulation_vertex_base_with_info_2<uint32_t, Kernel, Vb0>;  // site index
using Fb0 = CGAL::Regular_triangulation_face_base_2<Kernel>;
using Fb = CGAL::Triangulation_face_base_with_info_2<uint32_t, Kernel, Fb0>;  // flat face index
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Rt = CGAL::Regular_triangulation_2<Traits, Tds>;
using Face_handle = Rt::Face_handle;

constexpr uint32_t kNoNeighbor = 0xffffffffu;
int ccw(int i) { return i == 2 ? 0 : i + 1; }
int cw(int i) { return i == 0 ? 2 : i - 1; }

// The finite faces of a 2D triangulation as flat arrays: face k has the
// sites vertex[3k..3k+2] in ccw order and neighbor[3k+i] across the edge
// opposite vertex i (kNoNeighbor on the hull), as in CGAL's convention.
struct FlatTriangulation {
  std::vector<uint32_t> vertex, neighbor;
  size_t size() const { return vertex.size() / 3; }
};

struct HullEdge {
  uint32_t first, second, face;  // boundary indices in ccw order; the face inside
  int edge;                      // the face's index of the edge
};

}  // namespace

struct PowerWorkspace::Scratch {
  std::vector<Rt::Weighted_point> wp;
  FlatTriangulation tri;
  std::vector<HullEdge> hull, hull_found;       // walk_chains
  std::vector<uint32_t> hull_at;                // walk_chains
  std::vector<uint8_t> visited;                 // walk_chains
  std::vector<uint32_t> loop_faces;             // walk_chains
  // Insertion order of the boundary sites (site, an inserted neighbour or
  // kNoNeighbor), for the boundary size it was made for.
  std::vector<std::pair<uint32_t, uint32_t>> order;
  uint32_t order_size = 0;
  std::vector<Rt::Vertex_handle> handle;  // per site, once inserted
};

PowerWorkspace::PowerWorkspace() : scratch_(std::make_unique<Scratch>()) {}
PowerWorkspace::~PowerWorkspace() = default;

namespace {

// Boundary sites 0..n-1 in convex position: three spread along the boundary
// first, then, level by level, the middle site of every gap between two
// inserted neighbours, with the neighbour before it (its face is the
// location hint). Each site then lies just outside the hull edge of its two
// neighbours and few flips follow. In boundary order each insertion flipped
// a fan of faces back to the far side: 25% slower in CGAL.
void boundary_insertion_order(uint32_t n, std::vector<std::pair<uint32_t, uint32_t>>& order) {
  order.clear();
  const uint32_t a = n / 3, b = 2 * n / 3;
  order.push_back({0, kNoNeighbor});
  order.push_back({a, kNoNeighbor});
  order.push_back({b, kNoNeighbor});
  // Gaps as [lo, hi) of unrolled indices (hi may reach n, site 0 again).
  std::vector<std::pair<uint32_t, uint32_t>> gaps{{0, a}, {a, b}, {b, n}};
  for (size_t g = 0; g < gaps.size(); ++g) {  // FIFO: level by level
    const auto [lo, hi] = gaps[g];
    if (hi - lo < 2) continue;
    const uint32_t mid = lo + (hi - lo) / 2;
    order.push_back({mid, lo});
    gaps.push_back({lo, mid});
    gaps.push_back({mid, hi});
  }
}

// Copies the finite faces of rt, in its iteration order.
void flatten(Rt& rt, FlatTriangulation& tri) {
  tri.vertex.clear(), tri.neighbor.clear();
  uint32_t n = 0;
  for (auto f = rt.finite_faces_begin(); f != rt.finite_faces_end(); ++f) {
    f->info() = n++;
    for (int i = 0; i < 3; ++i) tri.vertex.push_back(f->vertex(i)->info());
  }
  for (auto f = rt.finite_faces_begin(); f != rt.finite_faces_end(); ++f)
    for (int i = 0; i < 3; ++i) {
      Face_handle g = f->neighbor(i);
      tri.neighbor.push_back(rt.is_infinite(g) ? kNoNeighbor : g->info());
    }
}

// The positive/negative chains of a triangulation of the sites, its hull
// edges and (if asked) its same-sign chords. `interior`: some site may lie
// inside the hull; without one the faces form a tree and no chain closes.
void walk_chains(std::span<const PowerSite> sites, PowerWorkspace::Scratch& ws, bool interior,
                 const PowerChainOptions& opts, PowerChains& out) {
  const std::span<const Rt::Weighted_point> wp = ws.wp;
  const FlatTriangulation& tri = ws.tri;
  const size_t nf = tri.size();
  auto sign_at = [&](uint32_t f, int i) { return sites[tri.vertex[3 * f + i]].sign; };
  // The edge through which a walk leaves face f: the +/- edge whose cw vertex
  // is positive, so that positive sites stay on the left of the walk.
  auto exit_edge = [&](uint32_t f) -> int {
    for (int i = 0; i < 3; ++i)
      if (sign_at(f, cw(i)) > 0 && sign_at(f, ccw(i)) < 0) return i;
    return -1;
  };
  // Rounding depends on the order of the corners: start at the lowest site,
  // so that the center does not depend on how the face was built.
  auto center = [&](uint32_t f) {
    const uint32_t* v = &tri.vertex[3 * f];
    const int r = v[0] < v[1] ? (v[0] < v[2] ? 0 : 2) : (v[1] < v[2] ? 1 : 2);
    Rt::Bare_point c = Traits().construct_weighted_circumcenter_2_object()(
        wp[v[r]], wp[v[ccw(r)]], wp[v[cw(r)]]);
    return Vec2{c.x(), c.y()};
  };
  // Hull edge (f, i) as boundary indices in ccw order of the hull.
  auto hull_pair = [&](uint32_t f, int i) {
    return std::pair{sites[tri.vertex[3 * f + ccw(i)]].boundary_index,
                     sites[tri.vertex[3 * f + cw(i)]].boundary_index};
  };

  if (opts.same_sign_chords) {
    for (uint32_t f = 0; f < nf; ++f)
      for (int i = 0; i < 3; ++i) {
        const uint32_t g = tri.neighbor[3 * f + i];
        if (g == kNoNeighbor || g < f) continue;  // hull edge, or seen from g
        const uint32_t u = tri.vertex[3 * f + cw(i)], v = tri.vertex[3 * f + ccw(i)];
        if (sites[u].sign == sites[v].sign) out.same_sign_chords.emplace_back(std::min(u, v), std::max(u, v));
      }
    std::sort(out.same_sign_chords.begin(), out.same_sign_chords.end());
  }

  // Hull edges in ccw order from boundary index 0; open chains start at
  // those going from + to -, in that order. A hull vertex starts one hull
  // edge, so placing the edges at their first boundary index sorts them. An
  // interior site on the hull (boundary sites hidden) has none: its edges go
  // last, and the caller does not use such a diagram.
  std::vector<HullEdge>& found = ws.hull_found;
  found.clear();
  for (uint32_t f = 0; f < nf; ++f)
    for (int i = 0; i < 3; ++i)
      if (tri.neighbor[3 * f + i] == kNoNeighbor) {
        auto [a, b] = hull_pair(f, i);
        found.push_back({a, b, f, i});
      }
  std::vector<uint32_t>& at = ws.hull_at;
  at.assign(sites.size(), kNoNeighbor);
  for (uint32_t k = 0; k < found.size(); ++k)
    if (found[k].first < at.size()) at[found[k].first] = k;
  std::vector<HullEdge>& hull = ws.hull;
  hull.clear();
  for (uint32_t k : at)
    if (k != kNoNeighbor) hull.push_back(found[k]);
  for (const HullEdge& h : found)
    if (h.first >= at.size()) hull.push_back(h);
  out.hull_edges.reserve(hull.size());
  for (const HullEdge& h : hull) out.hull_edges.emplace_back(h.first, h.second);

  std::vector<uint8_t>& visited = ws.visited;
  visited.assign(nf, 0);
  const size_t max_steps = 4 * nf + 8;
  for (const HullEdge& h : hull) {
    if (!(sign_at(h.face, ccw(h.edge)) > 0 && sign_at(h.face, cw(h.edge)) < 0)) continue;
    PowerChain chain;
    chain.entry_first = h.first, chain.entry_second = h.second;
    chain.point_begin = static_cast<uint32_t>(out.points.size());
    uint32_t cur = h.face;
    size_t steps = 0;
    for (;;) {
      if (visited[cur] || ++steps > max_steps) return;  // inconsistent walk: not ok
      visited[cur] = 1;
      out.points.push_back(center(cur));
      const int e = exit_edge(cur);
      if (e < 0) return;
      const uint32_t next = tri.neighbor[3 * cur + e];
      if (next == kNoNeighbor) {
        std::tie(chain.exit_first, chain.exit_second) = hull_pair(cur, e);
        break;
      }
      cur = next;
    }
    chain.point_end = static_cast<uint32_t>(out.points.size());
    out.chains.push_back(chain);
  }
  // Whatever mixed face is left lies on a closed chain. CGAL numbers faces
  // by its insertion history, so each loop starts at the face with the
  // smallest sites, and the loops go in that order: the result depends on
  // the triangulation alone.
  auto face_key = [&](uint32_t f) {
    std::array<uint32_t, 3> k{tri.vertex[3 * f], tri.vertex[3 * f + 1], tri.vertex[3 * f + 2]};
    std::sort(k.begin(), k.end());
    return k;
  };
  std::vector<std::pair<std::array<uint32_t, 3>, size_t>> loops;  // start key, chain index
  std::vector<uint32_t>& loop_faces = ws.loop_faces;
  for (uint32_t f = 0; interior && f < nf; ++f) {
    if (visited[f] || exit_edge(f) < 0) continue;
    loop_faces.clear();
    uint32_t cur = f;
    size_t steps = 0;
    do {
      if (cur == kNoNeighbor || visited[cur] || ++steps > max_steps) return;
      visited[cur] = 1;
      loop_faces.push_back(cur);
      const int e = exit_edge(cur);
      if (e < 0) return;
      cur = tri.neighbor[3 * cur + e];
    } while (cur != f);
    std::rotate(loop_faces.begin(),
                std::min_element(loop_faces.begin(), loop_faces.end(),
                                 [&](uint32_t a, uint32_t b) { return face_key(a) < face_key(b); }),
                loop_faces.end());
    PowerChain chain;
    chain.closed = true;
    chain.point_begin = static_cast<uint32_t>(out.points.size());
    for (uint32_t g : loop_faces) out.points.push_back(center(g));
    chain.point_end = static_cast<uint32_t>(out.points.size());
    loops.push_back({face_key(loop_faces.front()), out.chains.size()});
    out.chains.push_back(chain);
  }
  if (loops.size() > 1) {
    const size_t first_loop = loops.front().second;
    std::sort(loops.begin(), loops.end());
    std::vector<PowerChain> sorted;
    for (const auto& [key, k] : loops) sorted.push_back(out.chains[k]);
    std::copy(sorted.begin(), sorted.end(), out.chains.begin() + first_loop);
  }
  out.ok = true;
}

}  // namespace

void power_bisector_chains(std::span<const PowerSite> sites, const PowerChainOptions& opts,
                           PowerWorkspace& workspace, PowerChains& out) {
  out.ok = false;
  out.chains.clear(), out.points.clear(), out.hull_edges.clear(), out.same_sign_chords.clear();
  out.hidden_sites = 0;
  out.triangulation_seconds = 0;
  PowerWorkspace::Scratch& ws = *workspace.scratch_;
  std::vector<Rt::Weighted_point>& wp = ws.wp;
  wp.clear();
  for (const PowerSite& st : sites)
    wp.emplace_back(Rt::Bare_point(st.position.x, st.position.y), st.weight);
  uint32_t lead = 0;  // leading boundary sites (power_face lists them first, in ccw order)
  while (lead < sites.size() && sites[lead].boundary_index != PowerSite::kInteriorSite) ++lead;
  const bool interior = lead < sites.size();
  const auto t_start = std::chrono::steady_clock::now();
  // The triangulation is released (and timed) before the walk.
  std::optional<Rt> rt_storage(std::in_place);
  Rt& rt = *rt_storage;
  // Boundary sites come in ccw order around a convex polygon; they go in by
  // boundary_insertion_order, each located from a neighbour's face, so the
  // range insert's spatial sort is not needed. Interior sites (given last)
  // follow. The regular triangulation does not depend on the order (CGAL
  // breaks ties between co-circular sites by symbolic perturbation), and the
  // walk reads it in an order of its own (walk_chains).
  Face_handle hint;
  auto insert = [&](uint32_t i) {
    Rt::Vertex_handle v = rt.insert(wp[i], hint);
    if (v != Rt::Vertex_handle()) {
      v->info() = i;
      hint = v->face();
    }
    return v;
  };
  uint32_t next = 0;
  if (lead >= 6) {
    if (ws.order_size != lead) boundary_insertion_order(lead, ws.order), ws.order_size = lead;
    ws.handle.assign(lead, Rt::Vertex_handle());
    for (const auto& [i, neighbour] : ws.order) {
      // From the neighbour's face (a hidden neighbour's is the face hiding it).
      if (neighbour != kNoNeighbor && ws.handle[neighbour] != Rt::Vertex_handle())
        hint = ws.handle[neighbour]->face();
      ws.handle[i] = insert(i);
    }
    next = lead;
  }
  for (uint32_t i = next; i < sites.size(); ++i) insert(i);
  out.hidden_sites = rt.number_of_hidden_vertices();
  const bool planar = rt.dimension() == 2;
  const auto t_built = std::chrono::steady_clock::now();
  if (planar) flatten(rt, ws.tri);  // ours, not timed as CGAL's
  const auto t_flat = std::chrono::steady_clock::now();
  rt_storage.reset();
  const auto t_end = std::chrono::steady_clock::now();
  out.triangulation_seconds = std::chrono::duration<double>((t_built - t_start) + (t_end - t_flat)).count();
  if (!planar) return;
  walk_chains(sites, ws, interior, opts, out);
}

}  // namespace isoslice
