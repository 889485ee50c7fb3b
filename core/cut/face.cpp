// Stage 2 of the cut (core/cut/context.h): one crossed face, in its own 2D
// frame, triangulated along its boundary crossings and curve pieces with
// CGAL's constrained Delaunay triangulation, into regions.
#include <CGAL/Constrained_Delaunay_triangulation_2.h>
#include <CGAL/Constrained_triangulation_face_base_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Spatial_sort_traits_adapter_2.h>
#include <CGAL/property_map.h>
#include <CGAL/spatial_sort.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <string>
#include <unordered_map>
#include <utility>

#include "core/cut/context.h"
#include "core/errors.h"

namespace isoslice::cut_detail {
namespace {

using K = CGAL::Epick;
struct VertexInfo {
  uint32_t id = kNoFace;  // global output vertex id
};
struct FaceInfo {
  int region = -1;  // -2 outside, >= 0 region index within the face
};
using Vb = CGAL::Triangulation_vertex_base_with_info_2<VertexInfo, K>;
using Fbi = CGAL::Triangulation_face_base_with_info_2<FaceInfo, K>;
using Fb = CGAL::Constrained_triangulation_face_base_2<K, Fbi>;
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Cdt = CGAL::Constrained_Delaunay_triangulation_2<K, Tds, CGAL::Exact_predicates_tag>;
using Point2 = K::Point_2;
using VertexHandle = Cdt::Vertex_handle;
using FaceHandle = Cdt::Face_handle;

// Curve points in one face above which they are inserted in spatial order
// and the face gets no quality points.
constexpr size_t kSortedInsertionPoints = 64;
// Meetings of curve pieces allowed in such a face: this many, plus one per
// kCurvePointsPerMeeting curve points (pieces that are right meet only at
// saddles, a few times; each meeting of folded pieces costs exact arithmetic).
constexpr size_t kMaxMeetingsBase = 64;
constexpr size_t kCurvePointsPerMeeting = 8;

}  // namespace

void cut_face(const CutContext& cx, size_t f, FaceBlock& blk) {
  const TriangleMesh& mesh = cx.mesh;
  const IsolineResult& isolines = cx.isolines;
  const CutOptions& opts = cx.opts;
  const auto& near_crossing = cx.near_crossing;
  const auto& edge_crossings = cx.edge_crossings;
  const auto& crossing_gid = cx.crossing_gid;
  const auto& piece_offsets = cx.piece_offsets;
  const auto& face_pieces = cx.face_pieces;
  const auto& iso_rank = cx.iso_rank;
  const uint32_t base_ng = cx.base_ng;
  auto output_position = [&](uint32_t g) { return cx.output_position(g); };
  auto position_of = [&](uint32_t g) { return g < base_ng ? output_position(g) : blk.new_pos[g - base_ng]; };
  const uint32_t cv[3] = {mesh.corner(f, 0), mesh.corner(f, 1), mesh.corner(f, 2)};
  const Vec3 p[3] = {mesh.vertex(cv[0]), mesh.vertex(cv[1]), mesh.vertex(cv[2])};
  // Crossings on each local edge k (corner k -> k+1), sorted along it.
  std::array<std::vector<std::pair<double, uint32_t>>, 3> on_edge;
  bool any_crossing = false;
  for (int k = 0; k < 3; ++k) {
    uint32_t a = cv[k], b = cv[(k + 1) % 3];
    if (a == b || !near_crossing[a] || !near_crossing[b]) continue;
    auto it = edge_crossings.find(edge_key(a, b));
    if (it == edge_crossings.end()) continue;
    for (uint32_t c : it->second) {
      double t = isolines.crossings[c].t;
      on_edge[k].push_back({a < b ? t : 1 - t, c});
    }
    std::sort(on_edge[k].begin(), on_edge[k].end());
    any_crossing = any_crossing || !on_edge[k].empty();
  }
  const uint32_t pb = piece_offsets[f], pe = piece_offsets[f + 1];
  const Vec3 centroid = (1.0 / 3) * (p[0] + p[1] + p[2]);
  if (!any_crossing && pb == pe) {  // copied unchanged
    blk.regions.push_back({uint32_t(f), centroid, -1, false});
    blk.tris.push_back({{cv[0], cv[1], cv[2]}, uint32_t(blk.regions.size() - 1)});
    return;
  }
  const Vec3 n3 = cross(p[1] - p[0], p[2] - p[0]);
  const double longest = std::max({norm(p[1] - p[0]), norm(p[2] - p[1]), norm(p[0] - p[2])});
  if (!(norm(n3) > 1e-14 * longest * longest) || cv[0] == cv[1] || cv[1] == cv[2] || cv[0] == cv[2]) {
    ++blk.stats.skipped_faces;
    return;
  }
  ++blk.stats.cut_faces;
  const size_t tris_before = blk.tris.size(), regions_before = blk.regions.size();
  const size_t new_before = blk.new_pos.size();
  // Local frame: e1 along edge 0, e2 in plane, corners counter-clockwise.
  const Vec3 e1 = (1 / norm(p[1] - p[0])) * (p[1] - p[0]);
  const Vec3 nn = (1 / norm(n3)) * n3;
  const Vec3 e2 = cross(nn, e1);
  auto to2 = [&](Vec3 q) { return Vec2{dot(q - p[0], e1), dot(q - p[0], e2)}; };
  const Vec2 q_metric[3] = {to2(p[0]), to2(p[1]), to2(p[2])};
  const double area2_metric = cross(q_metric[1] - q_metric[0], q_metric[2] - q_metric[0]);
  // Barycentric weights of a point in 2D frame q of doubled area area2
  // (corner weights 0, 1, 2).
  auto bary_in = [](const Vec2* q, double area2, Vec2 x) {
    double l1 = cross(x - q[0], q[2] - q[0]) / area2;
    double l2 = cross(q[1] - q[0], x - q[0]) / area2;
    return std::array<double, 3>{1 - l1 - l2, l1, l2};
  };

  // The face is triangulated in its metric frame (so that Delaunay and the
  // quality points see its true shape), or, if rounding broke the face's
  // boundary there, in the reference triangle (0,0), (1,0), (0,1), where
  // every crossing lies exactly on its edge. The break: a crossing within
  // rounding of a sharp corner lands beyond the corner's other edge, the two
  // boundary constraints intersect, and CGAL reroutes them, so the outside
  // leaks into the face (or two crossings round to one point). Returns false
  // if the metric frame broke (everything it added to blk undone).
  auto triangulate = [&](bool reference_frame) -> bool {
    static constexpr Vec2 kReference[3] = {{0, 0}, {1, 0}, {0, 1}};
    const Vec2* q = reference_frame ? kReference : q_metric;
    const double area2 = reference_frame ? 1.0 : area2_metric;
    auto bary = [&](Vec2 x) { return bary_in(q, area2, x); };
    // A crossing at s along edge k, exactly on the edge in the reference frame.
    auto edge_point = [&](int k, double s) {
      if (!reference_frame) return q[k] + s * (q[(k + 1) % 3] - q[k]);
      if (k == 0) return Vec2{s, 0};
      if (k == 2) return Vec2{0, 1 - s};
      // On x + y = 1: the coordinate at least 1/2 is rounded, the other is
      // its exact complement (Sterbenz).
      if (s >= 0.5) return Vec2{1 - s, s};
      const double x = 1 - s;
      return Vec2{x, 1 - x};
    };
    // A new output vertex inside this face, at weights l of its corners.
    auto add_face_vertex = [&](const std::array<double, 3>& l, Vec3 pos) {
      const uint32_t id = base_ng + uint32_t(blk.new_pos.size());
      blk.new_pos.push_back(pos);
      Recipe r;
      r.v = {cv[0], cv[1], cv[2]};
      r.w = l;
      blk.new_recipe.push_back(r);
      return id;
    };

    Cdt cdt;
    VertexHandle corner_h[3];
    for (int k = 0; k < 3; ++k) {
      corner_h[k] = cdt.insert(Point2(q[k].x, q[k].y));
      corner_h[k]->info().id = cv[k];
    }
    std::unordered_map<uint32_t, VertexHandle> crossing_h;  // crossing id -> handle
    // The boundary's constraints: the metric frame checks that each is
    // still one constrained edge once the curves are in too. (Curves may
    // meet each other, at a saddle: CGAL splits them there, which is fine.)
    std::vector<std::pair<VertexHandle, VertexHandle>> boundary;
    bool merged = false;  // a crossing fell on another vertex
    for (int k = 0; k < 3; ++k) {
      VertexHandle prev = corner_h[k];
      for (auto [s, c] : on_edge[k]) {
        const Vec2 x = edge_point(k, s);
        VertexHandle h = cdt.insert(Point2(x.x, x.y), prev->face());
        if (h->info().id == kNoFace) h->info().id = crossing_gid[c];
        else merged = true;
        crossing_h[c] = h;
        if (h != prev) {
          cdt.insert_constraint(prev, h);
          boundary.emplace_back(prev, h);
        }
        prev = h;
      }
      if (prev != corner_h[(k + 1) % 3]) {
        cdt.insert_constraint(prev, corner_h[(k + 1) % 3]);
        boundary.emplace_back(prev, corner_h[(k + 1) % 3]);
      }
    }
    auto crossing_handle = [&](uint32_t c) -> VertexHandle {
      if (c >= isolines.crossings.size())
        throw InvalidInput("cut_mesh: piece refers to crossing " + std::to_string(c));
      const Crossing& x = isolines.crossings[c];
      if (x.edge == kNoFace) {
        for (int k = 0; k < 3; ++k)
          if (cv[k] == x.vertex) return corner_h[k];
        throw InvalidInput("cut_mesh: vertex crossing " + std::to_string(c) + " not on face " +
                           std::to_string(f));
      }
      auto it = crossing_h.find(c);
      if (it == crossing_h.end())
        throw InvalidInput("cut_mesh: crossing " + std::to_string(c) + " not on face " +
                           std::to_string(f));
      return it->second;
    };
    // A face may hold thousands of curve points (a fine tolerance): check
    // the cancel flag every so many CGAL operations, not only per block.
    size_t operations = 0;
    auto count_operation = [&] {
      if ((++operations & 255) == 0 && opts.cancel && opts.cancel->load(std::memory_order_relaxed))
        throw Cancelled();
    };
    // Piece segments: key (lower handle, higher handle) -> (from handle, rank).
    std::map<std::pair<const void*, const void*>, std::pair<const void*, int>> segments;
    std::vector<VertexHandle> chain;
    // An interior curve point, kept interior_margin inside the face: its
    // weights, 3D position and 2D point.
    struct InteriorPoint {
      std::array<double, 3> l;
      Vec3 pos;
      Vec2 x;
    };
    auto interior_point = [&](Vec3 x3) {
      InteriorPoint ip{bary_in(q_metric, area2_metric, to2(x3)), x3, {}};
      auto& l = ip.l;
      const double m = opts.interior_margin;
      if (l[0] < m || l[1] < m || l[2] < m) {
        for (double& w : l) w = std::max(w, m);
        double s = l[0] + l[1] + l[2];
        for (double& w : l) w /= s;
        ip.pos = l[0] * p[0] + l[1] * p[1] + l[2] * p[2];
      }
      ip.x = l[0] * q[0] + l[1] * q[1] + l[2] * q[2];
      return ip;
    };
    // Points along a smooth curve, inserted in curve order, are the worst
    // case of incremental Delaunay insertion (each can flip edges back to
    // the start: quadratic, seconds for thousands of points in one face).
    // Many points go in first in spatial-sort order (expected n log n); the
    // loop below then finds them as existing vertices and numbers them in
    // curve order as before. Few points keep the plain order, whose
    // triangulation the outputs were checked against.
    size_t face_curve_points = 0;
    for (uint32_t i = pb; i < pe; ++i) face_curve_points += isolines.pieces[face_pieces[i]].interior.size();
    // The handle of each pre-inserted curve point, in curve order: locating
    // them again could start the walk at a face corner, across the fan.
    std::vector<VertexHandle> presorted;
    if (face_curve_points > kSortedInsertionPoints) {
      std::vector<std::pair<Point2, uint32_t>> pts;  // point, index in curve order
      pts.reserve(face_curve_points);
      for (uint32_t i = pb; i < pe; ++i)
        for (Vec3 x3 : isolines.pieces[face_pieces[i]].interior) {
          const Vec2 x = interior_point(x3).x;
          pts.emplace_back(Point2(x.x, x.y), uint32_t(pts.size()));
        }
      CGAL::spatial_sort(pts.begin(), pts.end(),
                         CGAL::Spatial_sort_traits_adapter_2<K, CGAL::First_of_pair_property_map<std::pair<Point2, uint32_t>>>());
      presorted.resize(pts.size());
      FaceHandle hint;
      for (const auto& [pt2, index] : pts) {
        count_operation();
        presorted[index] = cdt.insert(pt2, hint);
        hint = presorted[index]->face();
      }
    }
    // Every vertex the constraints add from here on is a point where two
    // pieces meet. Correct pieces meet only at saddles, a few times; pieces
    // that fold back over each other (a field that varies faster than the
    // samples resolve) can meet quadratically often, each meeting a CGAL
    // vertex: minutes and gigabytes for one face. Such a face stops the cut.
    const size_t vertices_before_constraints = cdt.number_of_vertices();
    const size_t max_meetings = kMaxMeetingsBase + face_curve_points / kCurvePointsPerMeeting;
    size_t curve_point = 0;
    for (uint32_t i = pb; i < pe; ++i) {
      const CurvePiece& piece = isolines.pieces[face_pieces[i]];
      const int rank = iso_rank[piece.iso];
      chain.clear();
      const bool closed = piece.begin == kNoFace;
      if (!closed) chain.push_back(crossing_handle(piece.begin));
      for (Vec3 x3 : piece.interior) {
        const InteriorPoint ip = interior_point(x3);
        const auto& l = ip.l;
        const Vec3 pos = ip.pos;
        const Vec2 x = ip.x;
        count_operation();
        VertexHandle h = presorted.empty() ? cdt.insert(Point2(x.x, x.y)) : presorted[curve_point++];
        if (h->info().id == kNoFace) h->info().id = add_face_vertex(l, pos);
        if (chain.empty() || chain.back() != h) chain.push_back(h);
      }
      if (!closed) {
        VertexHandle h = crossing_handle(piece.end);
        if (chain.back() != h) chain.push_back(h);
      } else if (chain.size() > 2) {
        chain.push_back(chain.front());
      }
      for (size_t j = 0; j + 1 < chain.size(); ++j) {
        VertexHandle a = chain[j], b = chain[j + 1];
        if (a == b) continue;
        count_operation();
        cdt.insert_constraint(a, b);
        if (!presorted.empty() && cdt.number_of_vertices() - vertices_before_constraints > max_meetings)
          throw LimitExceeded("cut_mesh: the isoline pieces in face " + std::to_string(f) +
                                  " meet each other more than " + std::to_string(max_meetings) +
                                  " times: they fold over each other where the field varies faster "
                                  "than its samples resolve (more samples per edge would resolve it)",
                              "");
        const void* pa = &*a;
        const void* pbh = &*b;
        segments[{std::min(pa, pbh), std::max(pa, pbh)}] = {pa, rank};
      }
    }

    if (!reference_frame) {
      bool intact = !merged;
      for (size_t j = 0; intact && j < boundary.size(); ++j) {
        FaceHandle fh;
        int i;
        intact = cdt.is_edge(boundary[j].first, boundary[j].second, fh, i) && fh->is_constrained(i);
      }
      if (!intact) {
        blk.new_pos.resize(new_before);
        blk.new_recipe.resize(new_before);
        return false;
      }
    }

    // New vertices where constraints met.
    for (auto v = cdt.finite_vertices_begin(); v != cdt.finite_vertices_end(); ++v) {
      if (v->info().id != kNoFace) continue;
      ++blk.stats.constraint_vertices;
      Vec2 x{v->point().x(), v->point().y()};
      auto l = bary(x);
      v->info().id = add_face_vertex(l, l[0] * p[0] + l[1] * p[1] + l[2] * p[2]);
    }

    // Quality: Steiner points at circumcentres of thin triangles, strictly
    // inside the face and encroaching no constrained segment, so the face
    // boundary (shared with the neighbours) and the curves stay as they are.
    // Not for a face with many curve points: they fan slivers out to the
    // face's corners, whose circumcircles span the face, so each candidate
    // would cost time in proportion to the whole triangulation.
    if (opts.min_angle_degrees > 0 && face_curve_points <= kSortedInsertionPoints && !reference_frame) {
      const double target = opts.min_angle_degrees;
      const size_t budget = size_t(opts.steiner_budget * double(cdt.number_of_vertices()));
      auto pt = [](VertexHandle v) { return Vec2{v->point().x(), v->point().y()}; };
      auto encroaches = [&](FaceHandle fh, Vec2 x) {
        for (int i = 0; i < 3; ++i) {
          if (!fh->is_constrained(i)) continue;
          Vec2 a = pt(fh->vertex(Cdt::ccw(i))), b = pt(fh->vertex(Cdt::cw(i)));
          if (dot(a - x, b - x) <= 0) return true;
        }
        return false;
      };
      size_t inserted = 0;
      std::vector<std::pair<Point2, double>> candidates;  // circumcentre, angle sine to beat
      // Sine of the smallest angle (at most 60 degrees, so sines order the
      // angles): |cross| over the product of the two longer sides.
      const double target_sine = std::sin(std::min(target, 60.0) * M_PI / 180);
      auto min_angle_sine_2d = [&](FaceHandle fh) {
        Vec2 x[3] = {pt(fh->vertex(0)), pt(fh->vertex(1)), pt(fh->vertex(2))};
        const double l0 = dot(x[1] - x[0], x[1] - x[0]), l1 = dot(x[2] - x[1], x[2] - x[1]),
                     l2 = dot(x[0] - x[2], x[0] - x[2]);
        const double shortest = std::min({l0, l1, l2});
        if (!(shortest > 0)) return 0.0;
        const double longer = std::sqrt(l0 * l1 * l2 / shortest);
        if (!(longer > 0)) return 0.0;
        return std::min(1.0, std::abs(cross(x[1] - x[0], x[2] - x[0])) / longer);
      };
      for (int pass = 0; pass < opts.refine_passes && inserted < budget; ++pass) {
        candidates.clear();
        for (auto fit = cdt.finite_faces_begin(); fit != cdt.finite_faces_end(); ++fit) {
          count_operation();
          Vec2 x[3] = {pt(fit->vertex(0)), pt(fit->vertex(1)), pt(fit->vertex(2))};
          auto lc = bary((1.0 / 3) * (x[0] + x[1] + x[2]));
          if (lc[0] <= 0 || lc[1] <= 0 || lc[2] <= 0) continue;  // outside sliver
          const double a = min_angle_sine_2d(fit);
          if (a >= target_sine) continue;
          // Circumcentre (CGAL's asserts on a flat triangle; skip those).
          const Vec2 ab = x[1] - x[0], ac = x[2] - x[0];
          const double den = 2 * cross(ab, ac);
          if (!(std::abs(den) > 0)) continue;
          const double ab2 = dot(ab, ab), ac2 = dot(ac, ac);
          const Vec2 c{x[0].x + (ac.y * ab2 - ab.y * ac2) / den, x[0].y + (ab.x * ac2 - ac.x * ab2) / den};
          if (!std::isfinite(c.x) || !std::isfinite(c.y)) continue;
          if (!encroaches(fit, c)) candidates.push_back({Point2(c.x, c.y), a});
        }
        if (candidates.empty()) break;
        FaceHandle hint;
        for (const auto& [cc, beat] : candidates) {
          if (inserted >= budget) break;
          const Vec2 x{cc.x(), cc.y()};
          auto l = bary(x);
          const double m = 1e-6;
          if (!(std::isfinite(x.x) && std::isfinite(x.y) && l[0] > m && l[1] > m && l[2] > m)) continue;
          // Many points: start the walk next to the candidate, not at the
          // last insertion, which may lie across the face.
          FaceHandle loc = cdt.locate(cc, hint);
          if (loc == FaceHandle() || cdt.is_infinite(loc) || encroaches(loc, x)) continue;
          bool ok = true;
          for (int i = 0; ok && i < 3; ++i)
            if (!cdt.is_infinite(loc->neighbor(i)) && encroaches(loc->neighbor(i), x)) ok = false;
          if (!ok) continue;
          count_operation();
          VertexHandle h = cdt.insert(cc, loc);
          hint = h->face();
          if (h->info().id != kNoFace) continue;  // an existing vertex
          // Keep the point only if every triangle around it beats the one it fixes.
          bool better = true;
          auto fc = cdt.incident_faces(h), done = fc;
          do {
            if (cdt.is_infinite(fc) || min_angle_sine_2d(fc) < beat) better = false;
          } while (better && ++fc != done);
          if (!better) {
            cdt.remove(h);
            hint = FaceHandle();  // the hint may be gone
            continue;
          }
          hint = h->face();
          h->info().id = add_face_vertex(l, l[0] * p[0] + l[1] * p[1] + l[2] * p[2]);
          ++blk.stats.steiner_points;
          ++inserted;
        }
      }
    }

    // Outside: reachable from the infinite face without crossing a constraint.
    std::vector<FaceHandle> stack;
    auto flood = [&](FaceHandle start, int label) {
      start->info().region = label;
      stack.assign(1, start);
      while (!stack.empty()) {
        FaceHandle fh = stack.back();
        stack.pop_back();
        for (int i = 0; i < 3; ++i) {
          if (fh->is_constrained(i)) continue;
          FaceHandle nb = fh->neighbor(i);
          if (nb->info().region != -1) continue;
          nb->info().region = label;
          stack.push_back(nb);
        }
      }
    };
    flood(cdt.infinite_face(), -2);
    for (auto fit = cdt.all_faces_begin(); fit != cdt.all_faces_end(); ++fit)
      if (cdt.is_infinite(fit) && fit->info().region == -1) flood(fit, -2);
    const uint32_t region_base = uint32_t(blk.regions.size());
    int num_local = 0;
    for (auto fit = cdt.finite_faces_begin(); fit != cdt.finite_faces_end(); ++fit)
      if (fit->info().region == -1) flood(fit, num_local++);
    std::vector<double> best_area(num_local, -1);
    for (int r = 0; r < num_local; ++r) blk.regions.push_back({uint32_t(f), centroid, -1, false});
    blk.stats.regions += size_t(num_local);
    for (auto fit = cdt.finite_faces_begin(); fit != cdt.finite_faces_end(); ++fit) {
      const int r = fit->info().region;
      if (r < 0) continue;
      Region& reg = blk.regions[region_base + r];
      uint32_t g[3];
      Vec2 x[3];
      for (int k = 0; k < 3; ++k) {
        g[k] = fit->vertex(k)->info().id;
        x[k] = {fit->vertex(k)->point().x(), fit->vertex(k)->point().y()};
      }
      blk.tris.push_back({{g[0], g[1], g[2]}, region_base + r});
      double a = cross(x[1] - x[0], x[2] - x[0]);
      if (a > best_area[r]) {
        best_area[r] = a;
        reg.probe = (1.0 / 3) * (position_of(g[0]) + position_of(g[1]) + position_of(g[2]));
      }
      for (int i = 0; i < 3; ++i) {
        if (!fit->is_constrained(i)) continue;
        const void* u = &*fit->vertex(Cdt::ccw(i));
        const void* w = &*fit->vertex(Cdt::cw(i));
        auto it = segments.find({std::min(u, w), std::max(u, w)});
        if (it == segments.end()) continue;
        // This triangle lies left of u -> w.
        const int rank = it->second.second;
        const int band = it->second.first == u ? rank + 1 : rank;
        if (reg.orient_band < 0) reg.orient_band = band;
        else if (reg.orient_band != band) reg.conflict = true;
      }
    }
    return true;
  };

  try {
    if (!triangulate(false)) {
      ++blk.stats.reference_frame_faces;
      triangulate(true);
    }
  } catch (const CGAL::Failure_exception&) {
    // A CGAL precondition failed on this face's constraints (should not
    // happen): drop the face rather than the whole cut, and count it.
    blk.tris.resize(tris_before);
    blk.regions.resize(regions_before);
    blk.new_pos.resize(new_before);
    blk.new_recipe.resize(new_before);
    ++blk.stats.failed_faces;
    ++blk.stats.skipped_faces;
  }
}

}  // namespace isoslice::cut_detail
