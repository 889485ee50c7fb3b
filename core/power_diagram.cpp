#include "core/power_diagram.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Regular_triangulation_2.h>
#include <CGAL/Regular_triangulation_vertex_base_2.h>
#include <CGAL/Regular_triangulation_face_base_2.h>
#include <CGAL/Triangulation_data_structure_2.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>

#include <algorithm>


namespace isoslice {

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Vb0 = CGAL::Regular_triangulation_vertex_base_2<Kernel>;
using Vb = CGAL::Triangulation_vertex_base_with_info_2<uint32_t, Kernel, Vb0>;  // site index
using Fb0 = CGAL::Regular_triangulation_face_base_2<Kernel>;
using Fb = CGAL::Triangulation_face_base_with_info_2<uint8_t, Kernel, Fb0>;  // visited flag
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Rt = CGAL::Regular_triangulation_2<Kernel, Tds>;
using Face_handle = Rt::Face_handle;

}  // namespace

PowerChains power_bisector_chains(std::span<const PowerSite> sites) {
  PowerChains out;
  std::vector<std::pair<Rt::Weighted_point, uint32_t>> input;
  input.reserve(sites.size());
  for (uint32_t i = 0; i < sites.size(); ++i) {
    const PowerSite& s = sites[i];
    input.emplace_back(Rt::Weighted_point(Rt::Bare_point(s.position.x, s.position.y), s.weight),
                       i);
  }
  Rt rt;
  rt.insert(input.begin(), input.end());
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

  for (auto fit = rt.all_faces_begin(); fit != rt.all_faces_end(); ++fit) {
    if (!rt.is_infinite(fit)) continue;
    uint32_t a, b;
    hull_pair(fit, a, b);
    out.hull_edges.emplace_back(a, b);
  }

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

  const size_t max_steps = 4 * rt.number_of_faces() + 8;
  // Open chains start at infinite faces whose hull edge goes from + to -.
  for (auto fit = rt.all_faces_begin(); fit != rt.all_faces_end(); ++fit) {
    Face_handle f = fit;
    if (!rt.is_infinite(f)) continue;
    int j = f->index(rt.infinite_vertex());
    if (!(sign_of(f->vertex(Rt::cw(j))) > 0 && sign_of(f->vertex(Rt::ccw(j))) < 0)) continue;
    PowerChain chain;
    hull_pair(f, chain.entry_first, chain.entry_second);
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
