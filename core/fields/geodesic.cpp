// Geodesic distance field: CGAL's exact shortest paths (Xin-Wang) or the
// heat method. All CGAL types stay in this file.
#include "core/fields/geodesic.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Heat_method_3/Surface_mesh_geodesic_distances_3.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_shortest_path.h>
#include <CGAL/version.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <numeric>
#include <sstream>
#include <unordered_map>

#include "core/errors.h"
#include "core/fields/vertex_values.h"

namespace isoslice {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point3 = Kernel::Point_3;
using SMesh = CGAL::Surface_mesh<Point3>;
using VD = SMesh::Vertex_index;
using FD = SMesh::Face_index;
using HD = SMesh::Halfedge_index;
// CGAL 5.5's path visitor (visit_shortest_path) intersects a cone's entry
// line with the line to the query point and dereferences the result
// unchecked: empty, and undefined behaviour, when the two are parallel (a
// path along a mesh edge, as on a flat grid). Reporting that case as the
// line itself takes CGAL's own branch for an intersection that is not a
// point (the cone's source image stands in), which the kernel-level
// functors, the only other users, already handle.
struct SPTraits : CGAL::Surface_mesh_shortest_path_traits<Kernel, SMesh> {
  struct Intersect_2 : Kernel::Intersect_2 {
    using Kernel::Intersect_2::operator();
    auto operator()(const Kernel::Line_2& a, const Kernel::Line_2& b) const {
      auto hit = Kernel::Intersect_2::operator()(a, b);
      if (!hit) hit = a;
      return hit;
    }
  };
  Intersect_2 intersect_2_object() const { return {}; }
};
using ShortestPath = CGAL::Surface_mesh_shortest_path<SPTraits>;
using Bary = SPTraits::Barycentric_coordinates;

// Surface_mesh_shortest_path queries only read the sequence tree once it is
// built in CGAL 5.5 (checked in its source: no mutable members, no statics,
// build_sequence_tree() is a no-op when nothing changed). Other versions are
// serialized until someone checks them.
constexpr bool kAuditedCgal = CGAL_VERSION_NR >= 1050500000 && CGAL_VERSION_NR < 1050600000;

constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kSnap = 1e-13;

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

Vec3 to_vec(const Point3& p) { return {p.x(), p.y(), p.z()}; }

Vec3 normalized(Vec3 v) {
  const double n = norm(v);
  return n > 0 ? (1.0 / n) * v : Vec3{};
}

// Barycentric coordinates of p projected onto the plane of triangle (a, b,
// c), unclamped.
Vec3 raw_barycentric(Vec3 p, Vec3 a, Vec3 b, Vec3 c) {
  const Vec3 e0 = b - a, e1 = c - a, v = p - a;
  const double d00 = dot(e0, e0), d01 = dot(e0, e1), d11 = dot(e1, e1);
  const double d20 = dot(v, e0), d21 = dot(v, e1);
  const double denom = d00 * d11 - d01 * d01;
  if (!(denom > 0)) return {1.0 / 3, 1.0 / 3, 1.0 / 3};
  const double b1 = (d11 * d20 - d01 * d21) / denom;
  const double b2 = (d00 * d21 - d01 * d20) / denom;
  return {1 - b1 - b2, b1, b2};
}

// Clamped into the triangle, tiny coordinates snapped to 0, summing to 1.
Vec3 clamp_barycentric(Vec3 b) {
  double c[3] = {b.x, b.y, b.z};
  for (double& x : c)
    if (!(x > kSnap)) x = 0;  // also NaN -> 0
  double s = c[0] + c[1] + c[2];
  if (!(s > 0)) return {1.0 / 3, 1.0 / 3, 1.0 / 3};
  for (double& x : c) x /= s;
  return {c[0], c[1], c[2]};
}

double component(Vec3 v, int k) { return k == 0 ? v.x : (k == 1 ? v.y : v.z); }

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

// A triangle laid out in the 2D frame of the query's face.
struct Layout {
  uint32_t face = kNone;
  uint32_t vid[3] = {kNone, kNone, kNone};  // Surface_mesh vertex ids
  Vec2 pos[3];
  int index_of(uint32_t v) const {
    for (int k = 0; k < 3; ++k)
      if (vid[k] == v) return k;
    return -1;
  }
};

// One event of a shortest-path visit, in CGAL's order (query first).
struct PathEvent {
  enum class Type { edge, vertex, location } type;
  HD h;
  VD v;
  FD f;
  Bary b;
  double t = 0;
};

struct EventCollector {
  std::vector<PathEvent>* events;
  bool done = false;
  void operator()(HD h, double t) {
    if (!done) events->push_back({PathEvent::Type::edge, h, VD(), FD(), Bary{}, t});
  }
  void operator()(VD v) {
    if (!done) events->push_back({PathEvent::Type::vertex, HD(), v, FD(), Bary{}, 0});
    // The first vertex after the query is the path's last bend: stop there.
    if (events->size() > 1) done = true;
  }
  void operator()(FD f, const Bary& b) {
    if (!done) events->push_back({PathEvent::Type::location, HD(), VD(), f, b, 0});
    if (events->size() > 1) done = true;  // the first call is the query itself
  }
};

}  // namespace

struct GeodesicDistanceField::Impl {
  TriangleMesh mesh;                  // positions and triangles (attributes dropped)
  GeodesicOptions opts;
  std::vector<GeodesicSource> sources;
  GeodesicBuildInfo info;
  SMesh sm;
  std::vector<uint32_t> to_sm;        // mesh vertex -> Surface_mesh vertex (kNone if unused)
  std::vector<uint32_t> from_sm;      // Surface_mesh vertex -> mesh vertex
  std::vector<uint8_t> shift;         // CGAL corner j of face f = mesh corner (j + shift[f]) % 3
  std::unique_ptr<ShortestPath> sp;   // exact method
  std::unique_ptr<VertexValuesField> heat_cubic;  // heat method, cubic interpolation
  std::vector<double> vdist;          // per mesh vertex
  double max_edge = 0;
  mutable std::mutex query_mutex;     // only with an unaudited CGAL
  mutable std::atomic<size_t> fallbacks{0};

  void check_and_build_mesh(const TriangleMesh& in);
  void check_sources();
  void build_exact();
  void build_heat();
  void evaluate_exact(std::span<const Vec3> points, std::span<const uint32_t> faces,
                      std::span<double> values, std::span<Vec3> gradients) const;
  void evaluate_heat(std::span<const Vec3> points, std::span<const uint32_t> faces,
                     std::span<double> values, std::span<Vec3> gradients) const;
  Vec3 corner_point(uint32_t f, int k) const { return mesh.vertex(mesh.corner(f, k)); }
  Vec3 locate(uint32_t f, Vec3 p) const {
    return clamp_barycentric(raw_barycentric(p, corner_point(f, 0), corner_point(f, 1),
                                             corner_point(f, 2)));
  }
  Bary to_cgal(uint32_t f, Vec3 b) const {
    Bary r;
    for (int j = 0; j < 3; ++j) r[j] = component(b, (j + shift[f]) % 3);
    return r;
  }
  bool unfold_across(Layout& lay, uint32_t u, uint32_t w) const;
  Vec3 exact_gradient(uint32_t f, Vec3 bary, const std::vector<PathEvent>& ev) const;
  Vec3 fallback_gradient(Vec3 p, const std::vector<PathEvent>& ev) const;
  Vec3 sm_point(uint32_t v) const { return to_vec(sm.point(VD(v))); }
};

void GeodesicDistanceField::Impl::check_and_build_mesh(const TriangleMesh& in) {
  validate_mesh(in);
  if (in.num_faces() == 0) throw InvalidInput("geodesic: the mesh has no faces");
  mesh.positions = in.positions;
  mesh.triangles = in.triangles;
  const size_t F = mesh.num_faces(), V = mesh.num_vertices();

  // Faces: distinct corners, non-zero area.
  for (size_t f = 0; f < F; ++f) {
    const uint32_t a = mesh.corner(f, 0), b = mesh.corner(f, 1), c = mesh.corner(f, 2);
    if (a == b || b == c || a == c)
      throw InvalidInput("geodesic: face " + std::to_string(f) + " repeats a vertex (" +
                         std::to_string(a) + ", " + std::to_string(b) + ", " +
                         std::to_string(c) + "); the shortest-path methods need proper triangles");
    const Vec3 pa = mesh.vertex(a), pb = mesh.vertex(b), pc = mesh.vertex(c);
    const double l2 = std::max({norm2(pb - pa), norm2(pc - pb), norm2(pa - pc)});
    max_edge = std::max(max_edge, std::sqrt(l2));
    if (!(norm(cross(pb - pa, pc - pa)) > 1e-14 * l2))
      throw InvalidInput("geodesic: face " + std::to_string(f) +
                         " has zero area (collinear corners); remove degenerate faces first");
  }

  // Edges: each directed edge once (manifold edges, consistent orientation).
  std::unordered_map<uint64_t, uint32_t> directed;
  directed.reserve(3 * F);
  auto key = [](uint32_t a, uint32_t b) { return (uint64_t(a) << 32) | b; };
  for (size_t f = 0; f < F; ++f)
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = mesh.corner(f, k), b = mesh.corner(f, (k + 1) % 3);
      auto [it, fresh] = directed.emplace(key(a, b), uint32_t(f));
      if (fresh) continue;
      const std::string edge = "(" + std::to_string(a) + ", " + std::to_string(b) + ")";
      if (directed.count(key(b, a)))
        throw InvalidInput("geodesic: edge " + edge +
                           " is shared by more than two faces (non-manifold); faces " +
                           std::to_string(it->second) + " and " + std::to_string(f) +
                           " among them");
      throw InvalidInput("geodesic: faces " + std::to_string(it->second) + " and " +
                         std::to_string(f) + " have opposite orientations across edge " + edge +
                         " (or it is a non-manifold edge); orient the mesh consistently");
    }

  // Half-edge mesh over the used vertices only.
  to_sm.assign(V, kNone);
  std::vector<uint32_t> face_count(V, 0);
  for (uint32_t v : mesh.triangles) ++face_count[v];
  sm.reserve(V, 3 * F / 2 + 3, F);
  for (size_t v = 0; v < V; ++v)
    if (face_count[v]) {
      to_sm[v] = uint32_t(from_sm.size());
      from_sm.push_back(uint32_t(v));
      const Vec3 p = mesh.vertex(v);
      sm.add_vertex(Point3(p.x, p.y, p.z));
    }
  shift.resize(F);
  for (size_t f = 0; f < F; ++f) {
    const VD a(to_sm[mesh.corner(f, 0)]), b(to_sm[mesh.corner(f, 1)]), c(to_sm[mesh.corner(f, 2)]);
    const FD fd = sm.add_face(a, b, c);
    if (fd == SMesh::null_face() || size_t(fd) != f)
      throw InvalidInput("geodesic: face " + std::to_string(f) +
                         " makes the mesh non-manifold (it joins two surface sheets at a "
                         "vertex); split non-manifold vertices first");
    const uint32_t first = uint32_t(sm.source(sm.halfedge(fd)));
    shift[f] = first == uint32_t(a) ? 0 : (first == uint32_t(b) ? 1 : 2);
  }
  // Non-manifold vertices: the faces around each vertex must form one fan.
  for (uint32_t s = 0; s < from_sm.size(); ++s) {
    // Surface_mesh links the fans of a pinched vertex into one cycle through
    // border gaps: a manifold vertex has at most one gap.
    uint32_t around = 0, gaps = 0;
    for (FD fd : CGAL::faces_around_target(sm.halfedge(VD(s)), sm))
      (fd != SMesh::null_face() ? around : gaps) += 1;
    if (around != face_count[from_sm[s]] || gaps > 1)
      throw InvalidInput("geodesic: vertex " + std::to_string(from_sm[s]) +
                         " is non-manifold (its " + std::to_string(face_count[from_sm[s]]) +
                         " faces form more than one fan); split non-manifold vertices first");
  }
}

void GeodesicDistanceField::Impl::check_sources() {
  if (sources.empty()) throw InvalidInput("geodesic: no sources given");
  const size_t V = mesh.num_vertices(), F = mesh.num_faces();
  for (size_t i = 0; i < sources.size(); ++i) {
    const GeodesicSource& s = sources[i];
    const std::string where = "geodesic source " + std::to_string(i) + ": ";
    if (s.kind == GeodesicSource::Kind::vertex) {
      if (s.vertex >= V)
        throw InvalidInput(where + "vertex " + std::to_string(s.vertex) + " of " +
                           std::to_string(V));
      if (to_sm[s.vertex] == kNone)
        throw InvalidInput(where + "vertex " + std::to_string(s.vertex) + " lies on no face");
    } else {
      if (s.face >= F)
        throw InvalidInput(where + "face " + std::to_string(s.face) + " of " + std::to_string(F));
      const Vec3 b = s.barycentric;
      if (!is_finite(b) || b.x < 0 || b.y < 0 || b.z < 0 ||
          std::abs(b.x + b.y + b.z - 1) > 1e-9)
        throw InvalidInput(where + "barycentric coordinates (" + fmt(b.x) + ", " + fmt(b.y) +
                           ", " + fmt(b.z) + ") must be >= 0 and sum to 1");
      if (opts.method == GeodesicOptions::Method::heat)
        throw InvalidInput(where + "the heat method takes vertex sources only; use a vertex "
                           "or the exact method for a point on face " +
                           std::to_string(s.face));
    }
  }
}

void GeodesicDistanceField::Impl::build_exact() {
  sp = std::make_unique<ShortestPath>(sm);
  for (const GeodesicSource& s : sources) {
    if (s.kind == GeodesicSource::Kind::vertex) {
      sp->add_source_point(VD(to_sm[s.vertex]));
    } else {
      const Vec3 b = s.barycentric * (1.0 / (s.barycentric.x + s.barycentric.y + s.barycentric.z));
      sp->add_source_point(FD(s.face), to_cgal(s.face, b));
    }
  }
  sp->build_sequence_tree();
  vdist.assign(mesh.num_vertices(), kInf);
  for (uint32_t s = 0; s < from_sm.size(); ++s) {
    const double d = sp->shortest_distance_to_source_points(VD(s)).first;
    vdist[from_sm[s]] = d >= 0 ? d : kInf;
  }
}

void GeodesicDistanceField::Impl::build_heat() {
  // The heat method's Poisson solve needs one connected component.
  std::vector<uint32_t> parent(from_sm.size());
  std::iota(parent.begin(), parent.end(), 0u);
  auto find = [&](uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  size_t components = from_sm.size();
  for (size_t f = 0; f < mesh.num_faces(); ++f)
    for (int k = 0; k < 2; ++k) {
      const uint32_t a = find(to_sm[mesh.corner(f, k)]), b = find(to_sm[mesh.corner(f, k + 1)]);
      if (a != b) parent[a] = b, --components;
    }
  if (components != 1)
    throw InvalidInput("geodesic: the heat method needs a connected mesh, this one has " +
                       std::to_string(components) + " components; use the exact method");

  // Not a structured binding: clang before 16 cannot capture one in the lambda.
  auto dmap = sm.add_property_map<VD, double>("v:isoslice_geodesic", 0.0).first;
  auto run = [&](auto& solver) {
    for (const GeodesicSource& s : sources) solver.add_source(VD(to_sm[s.vertex]));
    solver.estimate_geodesic_distances(dmap);
  };
  if (opts.heat_intrinsic_delaunay) {
    CGAL::Heat_method_3::Surface_mesh_geodesic_distances_3<SMesh, CGAL::Heat_method_3::Intrinsic_Delaunay>
        solver(sm);
    run(solver);
  } else {
    CGAL::Heat_method_3::Surface_mesh_geodesic_distances_3<SMesh, CGAL::Heat_method_3::Direct>
        solver(sm);
    run(solver);
  }
  // A geodesic distance is at most the length of a path along edges. CGAL's
  // solve can break that (on an octahedron with sources at one face's three
  // corners every distance comes back as DBL_MAX); the exact vertex
  // distances replace such a solve.
  double edge_path_bound = 0;
  for (size_t f = 0; f < mesh.num_faces(); ++f)
    for (int k = 0; k < 3; ++k) edge_path_bound += norm(corner_point(f, (k + 1) % 3) - corner_point(f, k));
  bool solved = true;
  for (uint32_t s = 0; s < from_sm.size() && solved; ++s) solved = dmap[VD(s)] <= edge_path_bound;
  if (!solved) {
    sm.remove_property_map(dmap);
    build_exact();
    sp.reset();
    ++info.heat_exact_fallbacks;
  } else {
    vdist.assign(mesh.num_vertices(), kInf);
    for (uint32_t s = 0; s < from_sm.size(); ++s) vdist[from_sm[s]] = std::max(0.0, double(dmap[VD(s)]));
    sm.remove_property_map(dmap);
  }
  if (opts.heat_interpolation == GeodesicOptions::Interpolation::cubic) {
    VertexValuesOptions vo;
    vo.interpolation = VertexValuesOptions::Interpolation::cubic;  // default gradient fit
    vo.name = "heat geodesic distance";
    heat_cubic = std::make_unique<VertexValuesField>(mesh, vdist, std::vector<Vec3>{}, vo);
  }
}

// Lays out the face across edge (u, w) of lay, replacing lay. False if there
// is no face there (border) or the edge is not in lay.
bool GeodesicDistanceField::Impl::unfold_across(Layout& lay, uint32_t u, uint32_t w) const {
  const int iu = lay.index_of(u), iw = lay.index_of(w);
  if (iu < 0 || iw < 0 || iu == iw) return false;
  const HD h = sm.halfedge(VD(u), VD(w));
  if (h == SMesh::null_halfedge()) return false;
  FD next = sm.face(h);
  if (next == SMesh::null_face() || uint32_t(next) == lay.face) next = sm.face(sm.opposite(h));
  if (next == SMesh::null_face() || uint32_t(next) == lay.face) return false;
  const int io = 3 - iu - iw;
  uint32_t x = kNone;
  for (VD v : CGAL::vertices_around_face(sm.halfedge(next), sm))
    if (uint32_t(v) != u && uint32_t(v) != w) x = uint32_t(v);
  if (x == kNone) return false;
  // x in the new face's own frame along edge u -> w: exact lengths.
  const Vec3 pu = sm_point(u), pw = sm_point(w), px = sm_point(x);
  const Vec3 ew = normalized(pw - pu);
  const double along = dot(px - pu, ew);
  const double off = norm(px - pu - along * ew);
  const Vec2 U = lay.pos[iu], W = lay.pos[iw], O = lay.pos[io];
  const Vec2 d = W - U;
  const double len = norm(d);
  if (!(len > 0)) return false;
  const Vec2 t = (1.0 / len) * d;
  Vec2 n{-t.y, t.x};
  if (cross(d, O - U) > 0) n = (-1.0) * n;  // the new vertex goes to the other side
  const Vec2 X = U + along * t + off * n;
  Layout out;
  out.face = uint32_t(next);
  out.vid[0] = u, out.vid[1] = w, out.vid[2] = x;
  out.pos[0] = U, out.pos[1] = W, out.pos[2] = X;
  lay = out;
  return true;
}

Vec3 GeodesicDistanceField::Impl::fallback_gradient(Vec3 p, const std::vector<PathEvent>& ev) const {
  fallbacks.fetch_add(1, std::memory_order_relaxed);
  for (size_t i = 1; i < ev.size(); ++i) {
    Vec3 q;
    switch (ev[i].type) {
      case PathEvent::Type::edge:
        q = to_vec(sp->point(ev[i].h, ev[i].t));
        break;
      case PathEvent::Type::vertex:
        q = sm_point(uint32_t(ev[i].v));
        break;
      case PathEvent::Type::location:
        q = to_vec(sp->point(ev[i].f, ev[i].b));
        break;
    }
    if (norm(p - q) > 1e-9 * max_edge) return normalized(p - q);
  }
  return {};
}

Vec3 GeodesicDistanceField::Impl::exact_gradient(uint32_t f, Vec3 bary,
                                                 const std::vector<PathEvent>& ev) const {
  // Frame of face f: origin corner 0, e1 along edge 0 -> 1, e2 in plane.
  const Vec3 a = corner_point(f, 0), b = corner_point(f, 1), c = corner_point(f, 2);
  const Vec3 e1 = normalized(b - a);
  const Vec3 e2 = normalized(cross(normalized(cross(b - a, c - a)), e1));
  auto project = [&](Vec3 q) { return Vec2{dot(q - a, e1), dot(q - a, e2)}; };
  Layout lay;
  lay.face = f;
  for (int k = 0; k < 3; ++k) {
    lay.vid[k] = to_sm[mesh.corner(f, k)];
    lay.pos[k] = project(corner_point(f, k));
  }
  const Vec3 on_face = bary.x * a + bary.y * b + bary.z * c;
  const Vec2 P0 = project(on_face);
  int zeros = 0, zero_corner = -1;
  for (int k = 0; k < 3; ++k)
    if (component(bary, k) == 0) ++zeros, zero_corner = k;
  // A query on an edge of f may have its path leave through the other face
  // of that edge: allowed once, before any other crossing.
  bool may_switch = zeros == 1;
  auto switch_face = [&]() {
    if (!may_switch) return false;
    may_switch = false;
    return unfold_across(lay, lay.vid[(zero_corner + 1) % 3], lay.vid[(zero_corner + 2) % 3]);
  };
  if (zeros >= 2) return fallback_gradient(on_face, ev);  // at a vertex: not differentiable

  std::optional<Vec2> S;
  for (size_t i = 1; i < ev.size() && !S; ++i) {
    const PathEvent& e = ev[i];
    if (e.type == PathEvent::Type::edge) {
      const uint32_t u = uint32_t(sm.source(e.h)), w = uint32_t(sm.target(e.h));
      // The query's own edge: the path crosses it at the query point itself,
      // and both faces of the edge are already valid layouts.
      if (may_switch && lay.face == f) {
        const uint32_t qa = lay.vid[(zero_corner + 1) % 3], qb = lay.vid[(zero_corner + 2) % 3];
        if ((u == qa && w == qb) || (u == qb && w == qa)) continue;
      }
      if (lay.index_of(u) < 0 || lay.index_of(w) < 0) {
        if (!switch_face() || lay.index_of(u) < 0 || lay.index_of(w) < 0)
          return fallback_gradient(on_face, ev);
      }
      may_switch = false;
      if (!unfold_across(lay, u, w)) return fallback_gradient(on_face, ev);
    } else if (e.type == PathEvent::Type::vertex) {
      int k = lay.index_of(uint32_t(e.v));
      if (k < 0 && switch_face()) k = lay.index_of(uint32_t(e.v));
      if (k < 0) return fallback_gradient(on_face, ev);
      S = lay.pos[k];
    } else {
      const Vec3 q = to_vec(sp->point(e.f, e.b));
      for (int attempt = 0; attempt < 2 && !S; ++attempt) {
        const Vec3 qb = raw_barycentric(q, sm_point(lay.vid[0]), sm_point(lay.vid[1]),
                                        sm_point(lay.vid[2]));
        if (qb.x >= -1e-9 && qb.y >= -1e-9 && qb.z >= -1e-9)
          S = qb.x * lay.pos[0] + qb.y * lay.pos[1] + qb.z * lay.pos[2];
        else if (!switch_face())
          break;
      }
      if (!S) return fallback_gradient(on_face, ev);
    }
  }
  if (!S) return fallback_gradient(on_face, ev);
  const Vec2 g = P0 - *S;
  const double len = norm(g);
  if (!(len > 1e-14 * max_edge)) return {};  // at the source
  return (g.x / len) * e1 + (g.y / len) * e2;
}

void GeodesicDistanceField::Impl::evaluate_exact(std::span<const Vec3> points,
                                                 std::span<const uint32_t> faces,
                                                 std::span<double> values,
                                                 std::span<Vec3> gradients) const {
  std::vector<PathEvent> events;
  events.reserve(64);
  std::unique_lock<std::mutex> lock(query_mutex, std::defer_lock);
  if (!kAuditedCgal) lock.lock();
  // The queries below are read-only on *sp once the tree is built (see
  // kAuditedCgal); CGAL only offers them as non-const members.
  ShortestPath& path = *sp;
  for (size_t i = 0; i < points.size(); ++i) {
    const uint32_t f = faces.empty() ? kNoFace : faces[i];
    if (f >= mesh.num_faces()) {
      values[i] = std::numeric_limits<double>::quiet_NaN();
      gradients[i] = {};
      continue;
    }
    const Vec3 bary = locate(f, points[i]);
    events.clear();
    EventCollector visitor{&events};
    const double d =
        path.shortest_path_sequence_to_source_points(FD(f), to_cgal(f, bary), visitor).first;
    if (d < 0) {
      values[i] = kInf;
      gradients[i] = {};
      continue;
    }
    values[i] = d;
    gradients[i] = exact_gradient(f, bary, events);
  }
}

void GeodesicDistanceField::Impl::evaluate_heat(std::span<const Vec3> points,
                                                std::span<const uint32_t> faces,
                                                std::span<double> values,
                                                std::span<Vec3> gradients) const {
  if (heat_cubic) {
    // Out-of-range face ids give NaN, as with the other methods.
    bool bad = false;
    for (uint32_t f : faces) bad |= f != kNoFace && f >= mesh.num_faces();
    if (!bad) return heat_cubic->evaluate(points, faces, values, gradients);
    std::vector<uint32_t> ok(faces.begin(), faces.end());
    for (uint32_t& f : ok)
      if (f >= mesh.num_faces()) f = kNoFace;
    heat_cubic->evaluate(points, ok, values, gradients);
    for (size_t i = 0; i < faces.size(); ++i)
      if (faces[i] != kNoFace && faces[i] >= mesh.num_faces()) {
        values[i] = std::numeric_limits<double>::quiet_NaN();
        gradients[i] = {};
      }
    return;
  }
  for (size_t i = 0; i < points.size(); ++i) {
    const uint32_t f = faces.empty() ? kNoFace : faces[i];
    if (f >= mesh.num_faces()) {
      values[i] = std::numeric_limits<double>::quiet_NaN();
      gradients[i] = {};
      continue;
    }
    const Vec3 b = locate(f, points[i]);
    const Vec3 x0 = corner_point(f, 0), x1 = corner_point(f, 1), x2 = corner_point(f, 2);
    const double d0 = vdist[mesh.corner(f, 0)], d1 = vdist[mesh.corner(f, 1)],
                 d2 = vdist[mesh.corner(f, 2)];
    values[i] = b.x * d0 + b.y * d1 + b.z * d2;
    const Vec3 N = cross(x1 - x0, x2 - x0);
    gradients[i] = (1.0 / norm2(N)) *
                   (d0 * cross(N, x2 - x1) + d1 * cross(N, x0 - x2) + d2 * cross(N, x1 - x0));
  }
}

GeodesicDistanceField::GeodesicDistanceField(const TriangleMesh& mesh,
                                             std::vector<GeodesicSource> sources,
                                             const GeodesicOptions& opts)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.opts = opts;
  m.sources = std::move(sources);
  auto t0 = std::chrono::steady_clock::now();
  m.check_and_build_mesh(mesh);
  m.check_sources();
  m.info.mesh_seconds = seconds_since(t0);
  m.info.sources = m.sources.size();
  t0 = std::chrono::steady_clock::now();
  if (opts.method == GeodesicOptions::Method::exact)
    m.build_exact();
  else
    m.build_heat();
  m.info.solve_seconds = seconds_since(t0);
}

GeodesicDistanceField::~GeodesicDistanceField() = default;
GeodesicDistanceField::GeodesicDistanceField(GeodesicDistanceField&&) noexcept = default;
GeodesicDistanceField& GeodesicDistanceField::operator=(GeodesicDistanceField&&) noexcept = default;

void GeodesicDistanceField::evaluate(std::span<const Vec3> points,
                                     std::span<const uint32_t> faces, std::span<double> values,
                                     std::span<Vec3> gradients) const {
  if (values.size() != points.size() || gradients.size() != points.size() ||
      (!faces.empty() && faces.size() != points.size()))
    throw InvalidInput("geodesic: evaluate() spans of different sizes (" +
                       std::to_string(points.size()) + " points, " +
                       std::to_string(faces.size()) + " faces, " +
                       std::to_string(values.size()) + " values, " +
                       std::to_string(gradients.size()) + " gradients)");
  if (impl_->opts.method == GeodesicOptions::Method::exact)
    impl_->evaluate_exact(points, faces, values, gradients);
  else
    impl_->evaluate_heat(points, faces, values, gradients);
}

std::optional<Interval> GeodesicDistanceField::range(const Box3& box) const {
  // The exact distance has no cheap bound tight enough to help: a box does
  // not say which faces it meets, and the global one ([straight-line distance
  // to the box, max vertex distance + longest edge]) never tightens, so it
  // only made the core's hidden-loop search sample in vain (elephant, 10
  // isovalues: 3.0 s instead of 0.5 s, same output).
  if (impl_->heat_cubic) return impl_->heat_cubic->range(box);
  return std::nullopt;
}

std::string GeodesicDistanceField::description() const {
  const Impl& m = *impl_;
  return std::string("geodesic distance (") +
         (m.opts.method == GeodesicOptions::Method::exact
              ? "exact"
              : (m.heat_cubic ? "heat, cubic" : "heat, linear")) +
         ") from " +
         std::to_string(m.sources.size()) + (m.sources.size() == 1 ? " source" : " sources");
}

const std::vector<double>& GeodesicDistanceField::vertex_distances() const { return impl_->vdist; }
const std::vector<GeodesicSource>& GeodesicDistanceField::sources() const { return impl_->sources; }
const GeodesicOptions& GeodesicDistanceField::options() const { return impl_->opts; }
const GeodesicBuildInfo& GeodesicDistanceField::build_info() const { return impl_->info; }
size_t GeodesicDistanceField::gradient_fallbacks() const {
  return impl_->fallbacks.load(std::memory_order_relaxed);
}

// ---------------------------------------------------------------- parsing

namespace {

std::string_view trim(std::string_view s) {
  const char* ws = " \t\r\f\v";
  const size_t b = s.find_first_not_of(ws);
  if (b == std::string_view::npos) return {};
  return s.substr(b, s.find_last_not_of(ws) - b + 1);
}

std::vector<std::string_view> split_tokens(std::string_view s, bool commas) {
  std::vector<std::string_view> out;
  size_t i = 0;
  auto sep = [&](char c) { return c == ' ' || c == '\t' || c == '\r' || (commas && c == ','); };
  while (i < s.size()) {
    while (i < s.size() && sep(s[i])) ++i;
    size_t j = i;
    while (j < s.size() && !sep(s[j])) ++j;
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

bool parse_id(std::string_view tok, uint32_t& out) {
  if (tok.empty() || tok.size() > 10) return false;
  uint64_t v = 0;
  auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v);
  if (ec != std::errc() || p != tok.data() + tok.size() || v >= kNone) return false;
  out = uint32_t(v);
  return true;
}

bool parse_number(std::string_view tok, double& out) {
  if (tok.empty()) return false;
  auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), out);
  return ec == std::errc() && p == tok.data() + tok.size() && std::isfinite(out);
}

}  // namespace

std::vector<GeodesicSource> parse_geodesic_sources(std::string_view text) {
  std::vector<GeodesicSource> out;
  size_t line_no = 0;
  while (!text.empty()) {
    const size_t nl = text.find('\n');
    std::string_view line = text.substr(0, nl);
    text = nl == std::string_view::npos ? std::string_view{} : text.substr(nl + 1);
    ++line_no;
    if (const size_t hash = line.find('#'); hash != std::string_view::npos)
      line = line.substr(0, hash);
    line = trim(line);
    if (line.empty()) continue;
    const std::string where = "geodesic sources line " + std::to_string(line_no) + ": ";
    const std::string shown(line.substr(0, 80));
    if (line[0] >= '0' && line[0] <= '9') {
      for (std::string_view tok : split_tokens(line, true)) {
        uint32_t v;
        if (!parse_id(tok, v))
          throw InvalidInput(where + "'" + std::string(tok.substr(0, 40)) +
                             "' is not a vertex id (a non-negative integer below 4294967295)");
        out.push_back(GeodesicSource::at_vertex(v));
      }
      continue;
    }
    const auto toks = split_tokens(line, false);
    if (toks[0] == "v" && toks.size() == 2) {
      uint32_t v;
      if (!parse_id(toks[1], v))
        throw InvalidInput(where + "'" + std::string(toks[1].substr(0, 40)) +
                           "' is not a vertex id (a non-negative integer below 4294967295)");
      out.push_back(GeodesicSource::at_vertex(v));
    } else if (toks[0] == "f" && toks.size() == 5) {
      uint32_t f;
      double b[3];
      if (!parse_id(toks[1], f))
        throw InvalidInput(where + "'" + std::string(toks[1].substr(0, 40)) +
                           "' is not a face id (a non-negative integer below 4294967295)");
      for (int k = 0; k < 3; ++k)
        if (!parse_number(toks[2 + k], b[k]))
          throw InvalidInput(where + "'" + std::string(toks[2 + k].substr(0, 40)) +
                             "' is not a finite number");
      out.push_back(GeodesicSource::on_face(f, {b[0], b[1], b[2]}));
    } else {
      throw InvalidInput(where + "expected 'v ID', 'f FACE b0 b1 b2' or a list of vertex ids, got '" +
                         shown + "'");
    }
  }
  if (out.empty()) throw InvalidInput("geodesic sources: no source given");
  return out;
}

}  // namespace isoslice
