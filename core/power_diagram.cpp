#include "core/power_diagram.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Regular_triangulation_2.h>
#include <CGAL/Regular_triangulation_vertex_base_2.h>
#include <CGAL/Regular_triangulation_face_base_2.h>
#include <CGAL/Triangulation_data_structure_2.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>

#include <algorithm>
#include <cmath>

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
using Fb = CGAL::Triangulation_face_base_with_info_2<uint8_t, Kernel, Fb0>;  // visited flag
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Rt = CGAL::Regular_triangulation_2<Traits, Tds>;
using Face_handle = Rt::Face_handle;

}  // namespace

PowerChains power_bisector_chains(std::span<const PowerSite> sites,
                                  const PowerChainOptions& opts) {
  PowerChains out;
  Rt rt;
  // Boundary sites come in ccw order around a convex polygon. Three spread
  // along it go first; then each next site lies just outside the hull, by the
  // one inserted before it, which is the hint: every location is a step or
  // two, and the range insert's spatial sort is not needed. Interior sites
  // (given last) follow. The regular triangulation does not depend on the
  // order (up to ties between co-circular sites).
  uint32_t lead = 0;  // leading boundary sites (power_face lists them first, in ccw order)
  while (lead < sites.size() && sites[lead].boundary_index != PowerSite::kInteriorSite) ++lead;
  const bool interior = lead < sites.size();
  Face_handle hint;
  auto insert = [&](uint32_t i) {
    const PowerSite& st = sites[i];
    Rt::Vertex_handle v =
        rt.insert(Rt::Weighted_point(Rt::Bare_point(st.position.x, st.position.y), st.weight), hint);
    if (v != Rt::Vertex_handle()) {
      v->info() = i;
      hint = v->face();
    }
  };
  uint32_t next = 0;
  if (lead >= 6) {
    const uint32_t a = lead / 3, b = 2 * lead / 3;
    insert(0), insert(a), insert(b);
    for (uint32_t i = 1; i < lead; ++i)
      if (i != a && i != b) insert(i);
    next = lead;
  }
  for (uint32_t i = next; i < sites.size(); ++i) insert(i);
  out.hidden_sites = rt.number_of_hidden_vertices();
  if (rt.dimension() < 2) return out;

  auto sign_of = [&](Rt::Vertex_handle v) -> int {
    return rt.is_infinite(v) ? 0 : sites[v->info()].sign;
  };
  for (auto f = rt.all_faces_begin(); f != rt.all_faces_end(); ++f) f->info() = 0;

  // The edge through which a walk leaves face f: the +/- edge whose cw vertex
  // is positive, so that positive sites stay on the left of the walk.
  auto exit_edge = [&](Face_handle f) -> int {
    for (int i = 0; i < 3; ++i) {
      if (sign_of(f->vertex(Rt::cw(i))) > 0 && sign_of(f->vertex(Rt::ccw(i))) < 0) return i;
    }
    return -1;
  };
  auto center = [&](Face_handle f) {
    Rt::Bare_point c = rt.weighted_circumcenter(f);
    return Vec2{c.x(), c.y()};
  };
  // Hull edge of infinite face f, as boundary indices in ccw order of the hull.
  auto hull_pair = [&](Face_handle f, uint32_t& first, uint32_t& second) {
    int j = f->index(rt.infinite_vertex());
    first = sites[f->vertex(Rt::cw(j))->info()].boundary_index;
    second = sites[f->vertex(Rt::ccw(j))->info()].boundary_index;
  };

  if (opts.same_sign_chords) {
    for (auto eit = rt.finite_edges_begin(); eit != rt.finite_edges_end(); ++eit) {
      Face_handle f = eit->first;
      int i = eit->second;
      if (rt.is_infinite(f) || rt.is_infinite(f->neighbor(i))) continue;  // hull edge
      auto u = f->vertex(Rt::cw(i)), v = f->vertex(Rt::ccw(i));
      if (sign_of(u) == sign_of(v))
        out.same_sign_chords.emplace_back(std::min(u->info(), v->info()), std::max(u->info(), v->info()));
    }
    // The edge iterator reports an edge from whichever of its two faces has
    // the lower address, so its order and direction depend on the heap: sort,
    // so that the chords (and what is sampled along them) do not.
    std::sort(out.same_sign_chords.begin(), out.same_sign_chords.end());
  }

  const size_t max_steps = 4 * rt.number_of_faces() + 8;
  // Every infinite face is a hull edge; open chains start at those going
  // from + to -.
  out.hull_edges.reserve(rt.number_of_vertices());
  for (auto fit = rt.all_faces_begin(); fit != rt.all_faces_end(); ++fit) {
    Face_handle f = fit;
    if (!rt.is_infinite(f)) continue;
    uint32_t a, b;
    hull_pair(f, a, b);
    out.hull_edges.emplace_back(a, b);
    int j = f->index(rt.infinite_vertex());
    if (!(sign_of(f->vertex(Rt::cw(j))) > 0 && sign_of(f->vertex(Rt::ccw(j))) < 0)) continue;
    PowerChain chain;
    chain.entry_first = a, chain.entry_second = b;
    Face_handle cur = f->neighbor(j);
    size_t steps = 0;
    while (!rt.is_infinite(cur)) {
      if (cur->info() || ++steps > max_steps) return out;  // inconsistent walk
      cur->info() = 1;
      chain.points.push_back(center(cur));
      int e = exit_edge(cur);
      if (e < 0) return out;
      cur = cur->neighbor(e);
    }
    hull_pair(cur, chain.exit_first, chain.exit_second);
    out.chains.push_back(std::move(chain));
  }
  // With every site on the hull the finite faces form a tree (no vertex is
  // enclosed), so there is no closed chain to look for.
  if (!interior) {
    out.ok = true;
    return out;
  }
  // Whatever mixed finite face is left lies on a closed chain.
  for (auto fit = rt.finite_faces_begin(); fit != rt.finite_faces_end(); ++fit) {
    Face_handle f = fit;
    if (f->info() || exit_edge(f) < 0) continue;
    PowerChain chain;
    chain.closed = true;
    Face_handle cur = f;
    size_t steps = 0;
    do {
      if (rt.is_infinite(cur) || cur->info() || ++steps > max_steps) return out;
      cur->info() = 1;
      chain.points.push_back(center(cur));
      int e = exit_edge(cur);
      if (e < 0) return out;
      cur = cur->neighbor(e);
    } while (cur != f);
    out.chains.push_back(std::move(chain));
  }
  out.ok = true;
  return out;
}

}  // namespace isoslice
