// Step 3 of the extraction, in one face: its boundary (corners, Steiner
// samples and crossings, ccw), the sites' weights from the first-order
// distance to the isoline (Eq. 4), and the chains of the sites' power
// diagram between positive and negative sites, mapped onto the crossings.
#include "core/isolines/stages.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace isoslice::isolines_detail {

void build_boundary(const Extraction& ex, const IsoCrossings& cr, size_t f, double c,
                    FaceWork& w) {
  const double ztol = ex.opts.zero_tolerance;
  w.items.clear();
  for (int k = 0; k < 3; ++k) {
    uint32_t v = ex.mesh.corner(f, k);
    BoundaryItem corner;
    corner.pos = ex.mesh.vertex(v);
    corner.sample = v;
    corner.sign = sign_of(ex.value(v) - c, ztol);
    if (corner.sign == 0) corner.crossing = cr.vertex_crossing(v);
    w.items.push_back(corner);
    uint32_t e = ex.face_edge(f, k);
    bool rev = ex.et.reversed(ex.mesh, f, k);
    const std::pair<uint32_t, uint32_t> crossed = cr.edge_crossings(e);
    const uint32_t c0 = crossed.first, c1 = crossed.second;
    const Extraction::EdgeSamples es = ex.samples(e);
    const int n = es.count;
    // Merge samples and crossings by parameter along the face's direction.
    int j = 0;
    uint32_t ci = 0, nc = c1 - c0;
    auto sample_at = [&](int jj) { return rev ? n - 1 - jj : jj; };
    auto crossing_at = [&](uint32_t k2) { return cr.edge_crossing_ids[rev ? c1 - 1 - k2 : c0 + k2]; };
    auto face_t = [&](double t) { return rev ? 1.0 - t : t; };
    while (j < n || ci < nc) {
      bool take_sample;
      if (j >= n) take_sample = false;
      else if (ci >= nc) take_sample = true;
      else {
        // Compared in the edge's own parameter, ties mirrored when the face
        // runs against the edge: both faces of an edge see its samples and
        // crossings in one order (1 - t would round two close ones together).
        const double ts = es.param(sample_at(j)), tc = cr.crossings[crossing_at(ci)].t;
        take_sample = rev ? ts > tc : ts <= tc;
      }
      BoundaryItem it;
      if (take_sample) {
        int jj = sample_at(j++);
        it.side = k;
        it.t = face_t(es.param(jj));
        it.sample = es.id(jj);
        it.pos = ex.edge_point(e, es.param(jj));
        it.sign = sign_of(ex.value(it.sample) - c, ztol);
      } else {
        it.crossing = crossing_at(ci++);
        it.pos = cr.crossings[it.crossing].position;
      }
      w.items.push_back(it);
    }
  }
  // Sites and gaps.
  w.site_item.clear();
  for (uint32_t i = 0; i < w.items.size(); ++i) {
    BoundaryItem& it = w.items[i];
    if (it.sample != kNone && it.sign != 0) {
      it.site = static_cast<uint32_t>(w.site_item.size());
      w.site_item.push_back(i);
    }
  }
  const uint32_t m = static_cast<uint32_t>(w.site_item.size());
  w.events.clear();
  w.gap_event.clear();
  w.item_gap.clear();
  // Every boundary sample within zero_tolerance of c (or none at all): no
  // gap between sites to hold a crossing, so no event and no item gaps (the
  // callers check site_item). Gaps are site indices, and m - 1 would wrap to
  // kNone below.
  if (m == 0) return;
  w.item_gap.assign(w.items.size(), 0);
  uint32_t gap = m - 1;
  for (uint32_t i = 0; i < w.items.size(); ++i) {
    if (w.items[i].site != kNone) gap = w.items[i].site;
    w.item_gap[i] = gap;
  }
  // One event per gap whose sites differ in sign.
  w.gap_event.assign(m, -1);
  std::vector<uint32_t>& candidate = w.candidate;
  candidate.assign(m, kNone);
  for (uint32_t i = 0; i < w.items.size(); ++i) {
    const BoundaryItem& it = w.items[i];
    if (it.crossing == kNone) continue;
    uint32_t g = w.item_gap[i];
    bool edge_crossing = it.sample == kNone;
    if (candidate[g] == kNone || (edge_crossing && w.items[candidate[g]].sample != kNone))
      candidate[g] = i;
  }
  for (uint32_t g = 0; g < m; ++g) {
    int a = w.items[w.site_item[g]].sign, b = w.items[w.site_item[(g + 1) % m]].sign;
    if (a == b || candidate[g] == kNone) continue;
    w.gap_event[g] = static_cast<int32_t>(w.events.size());
    w.events.push_back({w.items[candidate[g]].crossing, a > 0, g});
  }
}

void pair_adjacent(const FaceWork& w, std::vector<std::pair<int, int>>& pairs) {
  const size_t n = w.events.size();
  for (size_t i = 0; i < n; ++i) {
    if (!w.events[i].start) continue;
    size_t j = (i + 1) % n;
    if (!w.events[j].start) pairs.emplace_back(static_cast<int>(i), static_cast<int>(j));
  }
}

void site_radii(const Extraction& ex, const FaceFrame& fr, FaceWork& w, double c,
                std::span<const Vec2> pos2, std::vector<double>& radius) {
  const size_t m = w.site_item.size();
  // The sites of each sign as flat arrays, in site order, so that the
  // nearest-opposite search below is a tight loop over the other sign only.
  auto& side = w.sign_sites;  // [0]: positive, [1]: negative
  for (auto& sd : side) sd.x.clear(), sd.y.clear(), sd.s.clear();
  for (size_t i = 0; i < m; ++i) {
    const BoundaryItem& it = w.items[w.site_item[i]];
    auto& sd = side[it.sign > 0 ? 0 : 1];
    sd.x.push_back(pos2[i].x), sd.y.push_back(pos2[i].y);
    sd.s.push_back(std::abs(ex.value(it.sample) - c));
  }
  radius.resize(m);
  // The tangential gradient norms first, in a loop of their own: the
  // gradients are spread over three edges' samples, and their cache misses
  // then overlap instead of waiting behind the search below.
  std::vector<double>& gt = w.site_gt;
  gt.resize(m);
  for (size_t i = 0; i < m; ++i)
    gt[i] = norm(fr.tangential(ex.grad(w.items[w.site_item[i]].sample)));
  std::vector<double>& dd = w.site_dd;
  dd.resize(std::max(side[0].x.size(), side[1].x.size()));
  size_t next[2] = {0, 0};
  for (size_t i = 0; i < m; ++i) {
    const BoundaryItem& it = w.items[w.site_item[i]];
    const int own = it.sign > 0 ? 0 : 1;
    const double s = side[own].s[next[own]++];
    const auto& opp = side[1 - own];
    // The isoline separates opposite-sign sites, so the nearest one bounds the
    // distance from above (the first of equally near ones, as in site order).
    // Two passes: a branch-free minimum, then its first index.
    const size_t no = opp.x.size();
    double d_opp = INFINITY, s_opp = 0;
    const double x = pos2[i].x, y = pos2[i].y;
    for (size_t j = 0; j < no; ++j) {
      const double dx = opp.x[j] - x, dy = opp.y[j] - y;
      dd[j] = dx * dx + dy * dy;
      d_opp = std::min(d_opp, dd[j]);
    }
    for (size_t j = 0; j < no; ++j)
      if (dd[j] == d_opp) {
        s_opp = opp.s[j];
        break;
      }
    d_opp = std::sqrt(d_opp);
    double r = s / gt[i];
    if (!std::isfinite(r) || !(gt[i] > 0)) {
      // Vanishing gradient: secant estimate toward the nearest opposite site.
      r = std::isfinite(d_opp) ? d_opp * s / (s + s_opp) : 0;
    }
    radius[i] = std::min(r, d_opp);
  }
}

void power_face(const Extraction& ex, const IsoCrossings& cr, size_t f, double c, uint32_t iso,
                std::span<const HiddenSite> hidden, FaceWork& w, FaceResult& out) {
  build_boundary(ex, cr, f, c, w);
  out.pieces.clear();
  out.triangulation_seconds = 0;
  if (w.events.empty() && hidden.empty()) return;
  const FaceFrame fr = face_frame(ex.mesh, f);
  const uint32_t m = static_cast<uint32_t>(w.site_item.size());
  std::vector<Vec2>& pos2 = w.pos2;
  pos2.resize(m);
  // Steiner samples are bulged outward by a negligible parabola so that all
  // boundary sites are strictly convex: with exact predicates, rounding would
  // otherwise put some just inside the hull and break the hull-gap mapping.
  const Vec2 c2[3] = {fr.to2d(fr.corners[0]), fr.to2d(fr.corners[1]), fr.to2d(fr.corners[2])};
  for (uint32_t i = 0; i < m; ++i) {
    const BoundaryItem& it = w.items[w.site_item[i]];
    pos2[i] = fr.to2d(it.pos);
    if (it.side >= 0) {
      Vec2 d = c2[(it.side + 1) % 3] - c2[it.side];
      Vec2 outward{d.y, -d.x};  // the triangle is ccw, so the right side is outside
      pos2[i] = pos2[i] + (1e-9 * it.t * (1 - it.t)) * outward;
    }
  }
  std::vector<double>& radius = w.radius;
  site_radii(ex, fr, w, c, pos2, radius);
  std::vector<PowerSite>& sites = w.sites;
  sites.resize(m);
  for (uint32_t i = 0; i < m; ++i)
    sites[i] = {pos2[i], radius[i] * radius[i], static_cast<int8_t>(w.items[w.site_item[i]].sign), i};
  // A hidden loop gets a grid of interior samples around it as well, so that
  // its diagram chain runs close to the loop rather than out at the corners.
  std::vector<HiddenSite> around;
  if (!hidden.empty()) {
    constexpr int kGrid = 12;
    std::vector<Vec3> pts;
    for (int i = 1; i < kGrid; ++i)
      for (int j = 1; i + j < kGrid; ++j)
        pts.push_back(fr.corners[0] + (double(i) / kGrid) * (fr.corners[1] - fr.corners[0]) +
                      (double(j) / kGrid) * (fr.corners[2] - fr.corners[0]));
    std::vector<double> vals(pts.size());
    std::vector<Vec3> grads(pts.size());
    std::vector<uint32_t> faces(pts.size(), static_cast<uint32_t>(f));
    ex.field.evaluate(pts, faces, vals, grads);
    for (size_t q = 0; q < pts.size(); ++q)
      if (std::isfinite(vals[q]) && sign_of(vals[q] - c, ex.opts.zero_tolerance) != 0)
        around.push_back({pts[q], vals[q] - c, grads[q]});
    around.insert(around.end(), hidden.begin(), hidden.end());
  }
  // An interior site at p with f - c = s: its weight is the estimated
  // squared distance to the isoline, capped by the nearest opposite site.
  auto interior_site = [&](Vec3 p, double s, Vec3 gradient) {
    PowerSite site;
    site.position = fr.to2d(p);
    site.sign = static_cast<int8_t>(s > 0 ? 1 : -1);
    double d_opp = INFINITY;
    for (const PowerSite& o : sites)
      if (o.sign != site.sign) d_opp = std::min(d_opp, norm(o.position - site.position));
    double r = std::abs(s) / norm(fr.tangential(gradient));
    if (!std::isfinite(r)) r = 0.5 * d_opp;
    site.weight = std::pow(std::min(r, d_opp), 2);
    return site;
  };
  for (const HiddenSite& h : around) sites.push_back(interior_site(h.position, h.s, h.gradient));
  // With several pieces in one face the pairing of crossings can be
  // ambiguous (two branches close together, as near a cusp), and a hidden
  // site loses the sign it carries. There, the weights are shrunk toward a
  // plain Voronoi diagram until no site is hidden, and the diagram's claim
  // that same-sign regions connect along its chords is tested by sampling f;
  // every contradicting sample becomes an interior site.
  const bool ambiguous = w.events.size() >= 4;
  // With one piece the pairing is fixed, and every other boundary site away
  // from the crossings only adds diagram vertices that thinning would drop:
  // leave those out (the two sites around each crossing always stay, so
  // every crossing keeps a hull edge of its own).
  const bool stride = w.events.size() == 2 && hidden.empty() && ex.opts.site_stride > 1;
  std::vector<uint8_t> keep;
  if (stride) {
    keep.assign(sites.size(), 1);
    for (uint32_t i = 0; i < m; ++i) keep[i] = i % ex.opts.site_stride == 0;
    for (const Event& e : w.events) keep[e.gap] = keep[(e.gap + 1) % m] = 1;
  }
  double weight_scale = 1.0;
  // Only the chord test of ambiguous faces reads the same-sign chords.
  PowerChainOptions pco;
  pco.same_sign_chords = ambiguous;
  PowerChains& pc = w.chains;
  std::vector<PowerSite>& scaled = w.scaled;
  auto diagram = [&](std::span<const PowerSite> of) {
    power_bisector_chains(of, pco, w.power, pc);
    out.triangulation_seconds += pc.triangulation_seconds;
  };
  auto build = [&]() {
    if (!stride && weight_scale == 1.0) {
      diagram(sites);  // the common case: no copy
    } else {
      scaled.clear();
      for (size_t i = 0; i < sites.size(); ++i)
        if (i >= keep.size() || keep[i]) scaled.push_back(sites[i]);
      for (PowerSite& st : scaled) st.weight *= weight_scale;
      diagram(scaled);
    }
    while (ambiguous && (pc.hidden_sites > 0 || !pc.ok) && weight_scale > 0) {
      weight_scale = weight_scale > 0.01 ? weight_scale * 0.25 : 0.0;
      scaled = sites;
      for (PowerSite& st : scaled) st.weight *= weight_scale;
      diagram(scaled);
    }
  };
  // A region of one sign can join two boundary intervals through a channel
  // thinner than the sample spacing (a cusp tip crossing a face): its
  // samples then sit in separate power cells and the diagram pairs the
  // crossings the other way. For every two intervals of one sign, f is
  // sampled on the segment between their deepest sites; if it keeps that
  // sign all along, the probes become interior sites, which join the cells.
  if (ambiguous && w.events.size() <= 8) {
    const size_t ne = w.events.size();
    std::vector<uint32_t> deepest(ne);  // per interval after event k
    for (size_t k = 0; k < ne; ++k) {
      const uint32_t first = (w.events[k].gap + 1) % m, last = w.events[(k + 1) % ne].gap;
      uint32_t best = first;
      for (uint32_t i = first;; i = (i + 1) % m) {
        if (sites[i].weight > sites[best].weight) best = i;
        if (i == last) break;
      }
      deepest[k] = best;
    }
    constexpr int kPerSegment = 15;
    std::vector<Vec3> probe;
    std::vector<std::pair<uint32_t, uint32_t>> segment_of;
    for (size_t a = 0; a < ne; ++a)
      for (size_t b = a + 2; b < ne; b += 2) {  // intervals alternate in sign
        segment_of.push_back({deepest[a], deepest[b]});
        const Vec2 pa = sites[deepest[a]].position, pb = sites[deepest[b]].position;
        for (int q = 1; q <= kPerSegment; ++q)
          probe.push_back(fr.to3d(pa + (double(q) / (kPerSegment + 1)) * (pb - pa)));
      }
    if (!probe.empty()) {
      std::vector<double> pv(probe.size());
      std::vector<Vec3> pg(probe.size());
      std::vector<uint32_t> pf(probe.size(), static_cast<uint32_t>(f));
      ex.field.evaluate(probe, pf, pv, pg);
      for (size_t k = 0; k < segment_of.size(); ++k) {
        const int sg = sites[segment_of[k].first].sign;
        bool joined = true;
        for (int q = 0; q < kPerSegment && joined; ++q) {
          const double sv = pv[k * kPerSegment + q] - c;
          joined = std::isfinite(sv) && sign_of(sv, ex.opts.zero_tolerance) == sg;
        }
        if (!joined) continue;
        for (int q = 0; q < kPerSegment; ++q) {
          const size_t i = k * kPerSegment + q;
          sites.push_back(interior_site(probe[i], pv[i] - c, pg[i]));
        }
      }
    }
  }
  build();
  if (ambiguous) {
    for (int round = 0; round < 4 && pc.ok; ++round) {
      std::vector<Vec3> probe;
      std::vector<int8_t> probe_sign;
      constexpr int kPerChord = 15;
      for (auto [a, b] : pc.same_sign_chords) {
        for (int q = 1; q <= kPerChord; ++q) {
          double t = double(q) / (kPerChord + 1);
          probe.push_back(fr.to3d(sites[a].position + t * (sites[b].position - sites[a].position)));
          probe_sign.push_back(sites[a].sign);
        }
      }
      if (probe.empty()) break;
      std::vector<double> pv(probe.size());
      std::vector<Vec3> pg(probe.size());
      std::vector<uint32_t> pf(probe.size(), static_cast<uint32_t>(f));
      ex.field.evaluate(probe, pf, pv, pg);
      bool added = false;
      for (size_t q = 0; q < probe.size(); ++q) {
        double sv = pv[q] - c;
        int sg = sign_of(sv, ex.opts.zero_tolerance);
        if (sg == 0 || sg == probe_sign[q] || !std::isfinite(sv)) continue;
        sites.push_back(interior_site(probe[q], sv, pg[q]));
        added = true;
        q = (q / kPerChord + 1) * kPerChord - 1;  // one contradiction per chord
      }
      if (!added) break;
      build();
    }
  }

  auto piece_between = [&](int s_ev, int e_ev) {
    CurvePiece p;
    p.face = static_cast<uint32_t>(f);
    p.iso = iso;
    p.begin = w.events[s_ev].crossing;
    p.end = w.events[e_ev].crossing;
    return p;
  };
  const Vec2 t0 = fr.to2d(fr.corners[0]), t1 = fr.to2d(fr.corners[1]), t2 = fr.to2d(fr.corners[2]);
  // Power vertices crowd near the boundary sites; points closer together
  // than a fraction of the face add refinement work but no accuracy, so they
  // are thinned (the tolerance mode adds points where the curve needs them).
  const double min_spacing = ex.opts.min_point_spacing *
                             std::max({norm(t1 - t0), norm(t2 - t1), norm(t0 - t2)});
  auto add_interior = [&](CurvePiece& p, std::span<const Vec2> pts) {
    bool have_last = false;
    Vec2 last{};
    if (p.begin != kNone) {
      last = fr.to2d(cr.crossings[p.begin].position);
      have_last = true;
    }
    p.interior.reserve(pts.size());
    for (Vec2 q : pts) {
      if (!inside_triangle_2d(q, t0, t1, t2, 1e-9)) continue;
      if (have_last && norm(q - last) < min_spacing) continue;
      p.interior.push_back(fr.to3d(q));
      last = q;
      have_last = true;
    }
    if (p.end != kNone && !p.interior.empty() &&
        norm(fr.to2d(p.interior.back()) - fr.to2d(cr.crossings[p.end].position)) < min_spacing)
      p.interior.pop_back();
  };

  bool ok = pc.ok;
  if (ok) {
    // Map every hull edge to the events in its span of gaps.
    std::vector<int>& chain_of_entry = w.chain_of_entry;
    std::vector<int>& chain_of_exit = w.chain_of_exit;
    chain_of_entry.assign(m, -1), chain_of_exit.assign(m, -1);
    for (size_t k = 0; k < pc.chains.size(); ++k) {
      const PowerChain& ch = pc.chains[k];
      if (ch.closed) continue;
      // Interior sites can reach the diagram's hull when few boundary sites
      // do: such a chain has no boundary gap to map to.
      if (ch.entry_first >= m || ch.exit_first >= m) {
        ok = false;
        break;
      }
      chain_of_entry[ch.entry_first] = static_cast<int>(k);
      chain_of_exit[ch.exit_first] = static_cast<int>(k);
    }
    std::vector<int>& chain_begin = w.chain_begin;
    std::vector<int>& chain_end = w.chain_end;
    chain_begin.assign(pc.chains.size(), -1), chain_end.assign(pc.chains.size(), -1);
    std::vector<std::pair<int, int>>& pairs = w.pairs;
    pairs.clear();
    size_t covered = 0, used = 0;
    for (auto [a, b] : pc.hull_edges) {
      if (!ok || a >= m || b >= m) { ok = false; break; }
      std::vector<int>& evs = w.hull_events;
      evs.clear();
      for (uint32_t g = a; g != b; g = (g + 1) % m) {
        ++covered;
        if (w.gap_event[g] >= 0) evs.push_back(w.gap_event[g]);
        if (covered > m) break;
      }
      size_t first = 0;
      if (chain_of_entry[a] >= 0 && sites[a].sign > 0 && sites[b].sign < 0) {
        if (evs.empty() || !w.events[evs[0]].start) { ok = false; break; }
        chain_begin[chain_of_entry[a]] = evs[0];
        first = 1;
      } else if (chain_of_exit[a] >= 0 && sites[a].sign < 0 && sites[b].sign > 0) {
        if (evs.empty() || w.events[evs[0]].start) { ok = false; break; }
        chain_end[chain_of_exit[a]] = evs[0];
        first = 1;
      }
      if ((evs.size() - first) % 2 != 0) { ok = false; break; }
      for (size_t i = first; i + 1 < evs.size(); i += 2) {
        int e0 = evs[i], e1 = evs[i + 1];
        if (w.events[e0].start == w.events[e1].start) { ok = false; break; }
        if (w.events[e0].start) pairs.emplace_back(e0, e1);
        else pairs.emplace_back(e1, e0);
      }
      used += evs.size();
    }
    if (ok && (covered != m || used != w.events.size())) ok = false;
    for (size_t k = 0; ok && k < pc.chains.size(); ++k)
      if (!pc.chains[k].closed && (chain_begin[k] < 0 || chain_end[k] < 0)) ok = false;
    if (ok) {
      for (size_t k = 0; k < pc.chains.size(); ++k) {
        const PowerChain& ch = pc.chains[k];
        if (ch.closed) {
          CurvePiece p;
          p.face = static_cast<uint32_t>(f);
          p.iso = iso;
          add_interior(p, pc.chain_points(ch));
          if (p.interior.size() >= 3) {
            out.pieces.push_back(std::move(p));
            ++out.interior_loops;
          }
          continue;
        }
        CurvePiece p = piece_between(chain_begin[k], chain_end[k]);
        add_interior(p, pc.chain_points(ch));
        out.pieces.push_back(std::move(p));
      }
      for (auto [s, e] : pairs) out.pieces.push_back(piece_between(s, e));
    }
  }
  if (!ok) {
    out.pieces.clear();
    std::vector<std::pair<int, int>> pairs;
    pair_adjacent(w, pairs);
    for (auto [s, e] : pairs) out.pieces.push_back(piece_between(s, e));
  }
  // A piece with no interior point gets its midpoint, which refinement moves
  // onto the curve.
  for (CurvePiece& p : out.pieces) {
    if (!p.interior.empty() || p.begin == kNone) continue;
    Vec3 mid = 0.5 * (cr.crossings[p.begin].position + cr.crossings[p.end].position);
    p.interior.push_back(mid);
  }
}

}  // namespace isoslice::isolines_detail
