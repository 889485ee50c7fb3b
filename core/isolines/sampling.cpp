// Step 1 of the extraction: f at every vertex and at per_edge Steiner points
// on every active edge, once for all isovalues, then the samples the
// hidden-crossing search adds where f dips across an isovalue between two.
// Afterwards the arrays are compacted to what the later stages read again.
#include "core/isolines/stages.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <iterator>
#include <numeric>
#include <vector>

namespace isoslice::isolines_detail {

namespace {

// The ends of the edges for which `marked` holds.
template <class Marked>
RankedBits ends_of_marked_edges(const Extraction& ex, Marked marked) {
  RankedBits ends;
  ends.assign(ex.nv);
  for (size_t e = 0; e < ex.num_edges; ++e)
    if (marked(e)) {
      const Edge edg = ex.edge(e);
      ends.set(edg.v0), ends.set(edg.v1);
    }
  return ends;
}

// How many of face f's corners are in `bits`.
int corners_in(const RankedBits& bits, const TriangleMesh& mesh, size_t f) {
  return bits.test(mesh.corner(f, 0)) + bits.test(mesh.corner(f, 1)) + bits.test(mesh.corner(f, 2));
}

// The faces in [begin, end) with an edge for which `marked` holds, with
// their edge ids (3 a face) when the table keeps none. Such a face has two
// corners on that edge (`ends`, from ends_of_marked_edges), so only faces
// with two corners there are looked up.
template <class Marked>
void faces_with_marked_edge(const Extraction& ex, size_t begin, size_t end, Marked marked, const RankedBits& ends,
                            std::vector<uint32_t>& faces, std::vector<uint32_t>* face_edges) {
  for (size_t f = begin; f < end; ++f) {
    if (ex.et.degenerate[f] || corners_in(ends, ex.mesh, f) < 2) continue;
    uint32_t ids[3];
    bool any = false;
    for (int k = 0; k < 3; ++k) any |= marked(ids[k] = ex.et.face_edge(ex.mesh, f, k));
    if (!any) continue;
    faces.push_back(static_cast<uint32_t>(f));
    if (face_edges) face_edges->insert(face_edges->end(), ids, ids + 3);
  }
}

// Once the active edges are known: the edges of faces with an active edge
// (the table keeps none for power). PLM samples every edge, so it keeps
// the whole table.
void keep_active_face_edges(Extraction& ex) {
  const size_t nf = ex.mesh.num_faces();
  if (ex.opts.method == IsolineMethod::plm) return;
  auto active = [&](uint32_t e) { return ex.active_edges.test(e); };
  faces_with_marked_edge(ex, 0, nf, active, ends_of_marked_edges(ex, active), ex.active_faces,
                         &ex.active_face_edges);
  ex.face_has_active_edge.assign(nf);
  for (uint32_t f : ex.active_faces) ex.face_has_active_edge.set(f);
  ex.face_has_active_edge.count();
}

// Marks face f's corners.
void set_corners(RankedBits& bits, const TriangleMesh& mesh, size_t f) {
  for (int k = 0; k < 3; ++k) bits.set(mesh.corner(f, k));
}

// Keeps the entries of a per-vertex array for the members only, in order;
// `kept` becomes the (counted) set, so that rank() finds them.
template <class T>
void keep_members(std::vector<T>& per_vertex, RankedBits& members, RankedBits& kept) {
  members.count();
  std::vector<T> out;
  out.reserve(members.members());
  for (size_t v = members.next(0); v < per_vertex.size(); v = members.next(v + 1)) out.push_back(per_vertex[v]);
  per_vertex = std::move(out);
  kept = std::move(members);
}

// Power, right after pass 1: vertex gradients are read again only at the
// corners of faces with an edge whose range holds an isovalue (`hit`; the
// crossed faces, and the ends of every edge that gets samples, are among
// them) and of faces the hidden-loop search may probe, those the prefilter
// keeps for some isovalue. Only those keep theirs, before pass 2 adds its
// samples. A face with a hit edge has two corners on it (`hit_ends`), so
// the faces with two corners there are kept: a superset, found without edge
// ids. With the search over every face (reach 0), or over every edge (no
// samples: add_hidden_crossing_samples), all are kept.
void compact_vertex_gradients(Extraction& ex, std::span<const double> isovalues, const RankedBits& hit_ends) {
  const bool search_loops = ex.opts.find_hidden_components;
  if (search_loops && (!(ex.opts.hidden_search_reach > 0) || ex.per_edge == 0)) return;
  const size_t nf = ex.mesh.num_faces();
  RankedBits keep;
  keep.assign(ex.nv);
  if (search_loops) ex.probe_candidate.assign(nf);
  for (size_t f = ex.face_begin; f < ex.face_end; ++f) {
    if (ex.et.degenerate[f]) continue;
    if (corners_in(hit_ends, ex.mesh, f) >= 2) set_corners(keep, ex.mesh, f);
    if (!search_loops) continue;
    bool candidate = false;
    for (double c : isovalues) candidate |= !prefilter_rules_out(ex, f, c);
    if (!candidate) continue;
    ex.probe_candidate.set(f);
    set_corners(keep, ex.mesh, f);
  }
  keep_members(ex.vertex_grad, keep, ex.grad_kept);
}

// Power, before the isovalues, once the vertex gradients are compacted:
// vertex values are read again only at the corners of faces with an active
// edge (every face that can be crossed, lie at an isovalue, or hold a vertex
// at one) and of the faces the hidden-loop search may probe. Every other
// face has all its samples on one side of every isovalue, and the face

}  // namespace

void sample_field(Extraction& ex, std::span<const double> isovalues, size_t& nan_points) {
  const size_t ne = ex.num_edges;
  const int n = ex.per_edge;
  const double ztol = ex.opts.zero_tolerance;
  const bool look_for_dips = ex.opts.method == IsolineMethod::power && ex.opts.find_hidden_components;
  std::vector<double> sorted(isovalues.begin(), isovalues.end());
  std::sort(sorted.begin(), sorted.end());
  auto contains_isovalue = [&](double lo, double hi) {
    auto it = std::lower_bound(sorted.begin(), sorted.end(), lo - ztol);
    return it != sorted.end() && *it <= hi + ztol;
  };

  // No edge lookups until the active faces are found: the vertex index of
  // the edge table goes for the sampling's peak, and is rebuilt after it.
  std::vector<uint32_t>().swap(ex.et.first_edge);
  ex.vertex_value.resize(ex.nv);
  ex.vertex_grad.resize(ex.nv);
  std::atomic<size_t> nan_count{0};
  ParallelOptions p = ex.par;
  p.grain = kEvalBatch;
  parallel_for(
      ex.nv,
      [&](size_t b, size_t e) {
        std::vector<Vec3> pts(e - b), grads(e - b);
        std::vector<uint32_t> faces(e - b);
        for (size_t v = b; v < e; ++v) {
          pts[v - b] = ex.mesh.vertex(v);
          faces[v - b] = ex.et.vertex_face[v];
        }
        std::span<double> vals = std::span<double>(ex.vertex_value).subspan(b, e - b);
        ex.field.evaluate(pts, faces, vals, grads);
        size_t bad = 0;
        for (size_t v = b; v < e; ++v) {
          ex.vertex_grad[v] = to_vec3f(grads[v - b]);
          bad += ex.et.vertex_face[v] != kNone && !std::isfinite(ex.vertex_value[v]);
        }
        nan_count += bad;
      },
      p);
  // vertex_face was the vertices' evaluation context: a bit per vertex in
  // use is all that is read from here on.
  ex.used_vertices.assign(ex.nv);
  for (size_t v = 0; v < ex.nv; ++v)
    if (ex.et.vertex_face[v] != kNone) ex.used_vertices.set(v);
  std::vector<uint32_t>().swap(ex.et.vertex_face);

  // Pass 1.
  // The range of f along edge e holds an isovalue (edge_hit), or e has a
  // NaN sample or vertex (edge_has_nan). A face's edges share corners, so
  // their ranges overlap and the face's range holds an isovalue exactly
  // when one of its edges' does: a bit per edge suffices.
  // Bits, set without atomics: chunks of whole 64-edge words each.
  RankedBits edge_hit, edge_has_nan;
  edge_hit.assign(ne);
  edge_has_nan.assign(ne);
  const size_t edges_per_chunk = (std::max<size_t>(1, kEvalBatch / std::max(1, n)) + 63) / 64 * 64;
  std::vector<double> uniform(n);
  for (int j = 0; j < n; ++j) uniform[j] = uniform_t(j, n);
  p.grain = edges_per_chunk;
  if (n > 0) {
    parallel_for(
        ne,
        [&](size_t b, size_t e) {
          // Per-thread buffers, reused across chunks and calls: allocating and
          // zeroing them for every 1K points cost a quarter of the evaluation.
          struct Buffers {
            std::vector<Vec3> pts, grads;
            std::vector<uint32_t> faces;
            std::vector<double> vals;
            std::vector<Edge> edges;  // the chunk's, read from the mesh once
          };
          thread_local Buffers buf;
          const size_t m = (e - b) * n;
          if (buf.pts.size() < m) {
            buf.pts.resize(m), buf.grads.resize(m), buf.faces.resize(m), buf.vals.resize(m);
          }
          if (buf.edges.size() < e - b) buf.edges.resize(e - b);
          std::span<Vec3> pts(buf.pts.data(), m), grads(buf.grads.data(), m);
          std::span<uint32_t> faces(buf.faces.data(), m);
          std::span<double> vals(buf.vals.data(), m);
          size_t used = 0;
          for (size_t ed = b; ed < e; ++ed) {
            const Edge edg = buf.edges[ed - b] = ex.edge(ed);
            const Vec3 a = ex.mesh.vertex(edg.v0), c1 = ex.mesh.vertex(edg.v1);
            const uint32_t face = ex.edge_face(ed);
            for (int j = 0; j < n; ++j) {
              size_t id = (ed - b) * n + j;
              pts[id] = lerp(a, c1, uniform[j]);  // as edge_point
              faces[id] = face;
            }
            used += ex.edge_ok(ed);
          }
          if (used == e - b) {
            ex.field.evaluate(pts, faces, vals, grads);
          } else if (used > 0) {
            // A shard: evaluate only its edges' samples.
            std::vector<Vec3> sp, sg;
            std::vector<uint32_t> sf;
            std::vector<double> sv;
            for (size_t ed = b; ed < e; ++ed)
              if (ex.edge_ok(ed))
                for (int j = 0; j < n; ++j) {
                  sp.push_back(pts[(ed - b) * n + j]);
                  sf.push_back(faces[(ed - b) * n + j]);
                }
            sv.resize(sp.size());
            sg.resize(sp.size());
            ex.field.evaluate(sp, sf, sv, sg);
            size_t k = 0;
            for (size_t ed = b; ed < e; ++ed)
              if (ex.edge_ok(ed))
                for (int j = 0; j < n; ++j, ++k) {
                  vals[(ed - b) * n + j] = sv[k];
                  grads[(ed - b) * n + j] = sg[k];
                }
          }
          size_t bad = 0;
          for (size_t ed = b; ed < e; ++ed) {
            if (!ex.edge_ok(ed)) {  // outside the shard: never active
              continue;
            }
            const Edge edg = buf.edges[ed - b];
            const Vec3 dir = ex.mesh.vertex(edg.v1) - ex.mesh.vertex(edg.v0);
            const double h = 1.0 / (n + 1);
            const double f0 = ex.vertex_value[edg.v0], f1 = ex.vertex_value[edg.v1];
            double l = std::min(f0, f1), u = std::max(f0, f1);
            // Both ends explicitly: min and max pass a NaN second argument over.
            bool nan_edge = !std::isfinite(f0) || !std::isfinite(f1);
            double fa = f0, da = dot(to_vec3(ex.vertex_grad[edg.v0]), dir) * h;
            const double d1 = dot(to_vec3(ex.vertex_grad[edg.v1]), dir) * h;
            for (int j = 0; j <= n; ++j) {
              const size_t id = (ed - b) * n + j;
              double fb = j < n ? vals[id] : f1;
              double db = j < n ? dot(grads[id], dir) * h : d1;
              if (j < n && !std::isfinite(fb)) {
                ++bad;
                nan_edge = true;
              }
              l = std::min(l, fb), u = std::max(u, fb);
              if (look_for_dips && da * db < 0 && std::isfinite(da + db)) {
                // f turns between the samples: widen the range by the
                // estimated turning value, twice over, so a dip that
                // reaches an isovalue keeps its faces active.
                double turn;
                hermite_turning_point(fa, fb, da, db, turn);
                double near = da < 0 ? std::min(fa, fb) : std::max(fa, fb);
                double reach = turn + (turn - near);
                if (std::isfinite(reach)) l = std::min(l, reach), u = std::max(u, reach);
              }
              fa = fb, da = db;
            }
            if (contains_isovalue(l, u)) edge_hit.set(ed);
            if (nan_edge) edge_has_nan.set(ed);
          }
          nan_count += bad;
        },
        p);
  } else {
    for (size_t ed = 0; ed < ne; ++ed) {
      const Edge edg = ex.edge(ed);
      if (!ex.edge_ok(ed)) continue;
      const double l = std::min(ex.value(edg.v0), ex.value(edg.v1));
      const double u = std::max(ex.value(edg.v0), ex.value(edg.v1));
      const bool nan_edge = !std::isfinite(ex.value(edg.v0)) || !std::isfinite(ex.value(edg.v1));
      if (contains_isovalue(l, u)) edge_hit.set(ed);
      if (nan_edge) edge_has_nan.set(ed);
    }
  }
  nan_points = nan_count.load();
  // A shard samples only its own edges.
  size_t sampled_edges = ne;
  if (!ex.edge_in_range.empty())
    sampled_edges = static_cast<size_t>(std::count(ex.edge_in_range.begin(), ex.edge_in_range.end(), 1));
  ex.evaluations += ex.nv + sampled_edges * n;

  // Active edges: those of faces whose range holds an isovalue. PLM keeps
  // every edge, since its interior grid can hold loops the edges miss.
  ex.active_edges.assign(ne);
  auto activate = [&](size_t e) { ex.active_edges.set(e); };
  if (ex.opts.method == IsolineMethod::plm) {
    for (size_t e = 0; e < ne; ++e)
      if (ex.edge_ok(e)) activate(e);
  } else {
    auto marked = [&](size_t e) { return edge_hit.test(e) || edge_has_nan.test(e); };
    const RankedBits hit_ends = ends_of_marked_edges(ex, marked);
    // A large mesh without the edge list (the cut's) keeps only the
    // gradients read again (IsolineOptions::compact_from_faces).
    if (ex.compact) compact_vertex_gradients(ex, isovalues, hit_ends);
    ex.et.index_by_vertex(ex.mesh);  // power keeps no face edges
    std::vector<uint32_t> hit_faces, hit_face_edges;
    faces_with_marked_edge(ex, ex.face_begin, ex.face_end, marked, hit_ends, hit_faces, &hit_face_edges);
    for (uint32_t e : hit_face_edges) activate(e);
  }
  for (size_t e = edge_has_nan.next(0); e < ne; e = edge_has_nan.next(e + 1))
    ex.nan_edges.push_back(static_cast<uint32_t>(e));
  edge_hit.release();
  edge_has_nan.release();
  ex.active_edges.count();

  keep_active_face_edges(ex);  // before the samples are kept: that is the phase's peak

  // Pass 2: the active edges' samples again, kept.
  const size_t kept = size_t{ex.active_edges.members()} * n;
  // Room for the hidden-crossing samples, so that adding them rarely moves
  // the arrays.
  ex.steiner_value.reserve(kept + kept / 256 + 64);
  ex.steiner_grad.reserve(kept + kept / 256 + 64);
  ex.steiner_value.resize(kept);
  ex.steiner_grad.resize(kept);
  parallel_for(
      ne,
      [&](size_t b, size_t e) {
        const size_t first = size_t{ex.active_edges.rank(b)} * n, last = size_t{ex.active_edges.rank(e)} * n;
        if (first == last) return;
        std::vector<Vec3> pts(last - first), grads(last - first);
        std::vector<uint32_t> faces(last - first);
        size_t id = 0;
        for (size_t ed = b; ed < e; ++ed) {
          if (!ex.active_edges.test(ed)) continue;
          const uint32_t edge = static_cast<uint32_t>(ed), face = ex.edge_face(edge);
          for (int j = 0; j < n; ++j, ++id) {
            pts[id] = ex.edge_point(edge, uniform_t(j, n));
            faces[id] = face;
          }
        }
        ex.field.evaluate(pts, faces, std::span<double>(ex.steiner_value).subspan(first, last - first),
                          grads);
        for (size_t i = 0; i < grads.size(); ++i) ex.steiner_grad[first + i] = to_vec3f(grads[i]);
      },
      p);
  if (ex.opts.method != IsolineMethod::plm) ex.evaluations += kept;
}

size_t add_hidden_crossing_samples(Extraction& ex, std::span<const double> isovalues) {
  const size_t ne = ex.num_edges;
  size_t added_total = 0;
  for (int round = 0; round < 2; ++round) {
    struct Candidate {
      uint32_t edge;
      int after;  // insert after interior index `after` (-1: after v0)
      double t;
      // Bracket of the turning point: parameters, values and slopes (per unit t).
      double ta, tb, fa, fb, da, db;
      bool done = false;
    };
    std::vector<Candidate> cands;
    // Inactive edges have no isovalue in their range (without samples every
    // edge is looked at).
    auto next_edge = [&](size_t e) { return ex.per_edge > 0 ? ex.active_edges.next(e) : e; };
    for (uint32_t e = static_cast<uint32_t>(next_edge(0)); e < ne; e = static_cast<uint32_t>(next_edge(e + 1))) {
      const int n = ex.edge_sample_count(e);
      if (!ex.edge_ok(e)) continue;
      const Edge ed = ex.edge(e);
      const Vec3 dir = ex.mesh.vertex(ed.v1) - ex.mesh.vertex(ed.v0);
      auto id_at = [&](int k) { return k == 0 ? ed.v0 : (k == n + 1 ? ed.v1 : ex.edge_sample(e, k - 1)); };
      auto t_at = [&](int k) { return k == 0 ? 0.0 : (k == n + 1 ? 1.0 : ex.sample_t(e, k - 1)); };
      for (int k = 0; k <= n; ++k) {
        uint32_t ia = id_at(k), ib = id_at(k + 1);
        double fa = ex.value(ia), fb = ex.value(ib);
        double da = dot(ex.grad(ia), dir), db = dot(ex.grad(ib), dir);
        if (!(std::isfinite(fa) && std::isfinite(fb) && std::isfinite(da) && std::isfinite(db)))
          continue;
        if (!(da * db < 0)) continue;
        // Some isovalue between the endpoints' side and the turning side?
        bool relevant = false;
        for (double c : isovalues) {
          int sa = sign_of(fa - c, 0), sb = sign_of(fb - c, 0);
          if (sa == sb && sa != 0 && ((sa > 0) == (da < 0))) relevant = true;
        }
        if (!relevant) continue;
        cands.push_back({e, k - 1, 0.0, t_at(k), t_at(k + 1), fa, fb, da, db});
      }
    }
    if (cands.empty()) break;
    // Zoom in on each turning point: the Hermite estimate of the bracket,
    // safeguarded by bisection, narrowed by the sign of the slope there,
    // until a sample lies across an isovalue or the bracket closes. A thin
    // dip (the tip of a cusp grazing an edge) needs several steps.
    std::vector<double> vals(cands.size());
    std::vector<Vec3> grads(cands.size());
    std::vector<uint32_t> active(cands.size());
    std::iota(active.begin(), active.end(), 0u);
    std::vector<Vec3> pts;
    std::vector<uint32_t> faces;
    std::vector<double> v1;
    std::vector<Vec3> g1;
    for (int it = 0; it < 40 && !active.empty(); ++it) {
      pts.resize(active.size());
      faces.resize(active.size());
      for (size_t q = 0; q < active.size(); ++q) {
        Candidate& cd = cands[active[q]];
        const double h = cd.tb - cd.ta;
        double turn;
        double u = hermite_turning_point(cd.fa, cd.fb, cd.da * h, cd.db * h, turn);
        if (it % 3 == 2 || !(u > 0.02 && u < 0.98)) u = 0.5;  // guarantee progress
        cd.t = cd.ta + u * h;
        pts[q] = ex.edge_point(cd.edge, cd.t);
        faces[q] = ex.edge_face(cd.edge);
      }
      v1.resize(active.size());
      g1.resize(active.size());
      ex.evaluate(pts, faces, v1, g1);
      std::vector<uint32_t> next;
      for (size_t q = 0; q < active.size(); ++q) {
        const uint32_t i = active[q];
        Candidate& cd = cands[i];
        vals[i] = v1[q];
        grads[i] = g1[q];
        if (!std::isfinite(v1[q])) continue;
        bool crossed = false;
        for (double c : isovalues)
          if (sign_of(cd.fa - c, 0) != 0 && sign_of(v1[q] - c, 0) != sign_of(cd.fa - c, 0) &&
              sign_of(cd.fb - c, 0) == sign_of(cd.fa - c, 0))
            crossed = true;
        if (crossed) {
          cd.done = true;
          continue;
        }
        const Edge ed = ex.edge(cd.edge);
        double d = dot(g1[q], ex.mesh.vertex(ed.v1) - ex.mesh.vertex(ed.v0));
        if (!std::isfinite(d)) continue;
        if ((d < 0) == (cd.da < 0)) cd.ta = cd.t, cd.fa = v1[q], cd.da = d;
        else cd.tb = cd.t, cd.fb = v1[q], cd.db = d;
        if (cd.tb - cd.ta > 1e-13) next.push_back(i);
      }
      active.swap(next);
    }
    // Keep the samples that lie across an isovalue. They are stored after
    // all others, and their edges get their sample lists in t order.
    std::vector<uint32_t> edges_with_added;
    for (const Candidate& cd : cands)
      if (cd.done && (edges_with_added.empty() || edges_with_added.back() != cd.edge))
        edges_with_added.push_back(cd.edge);
    if (edges_with_added.empty()) break;
    std::vector<uint32_t> new_edges;
    std::set_union(ex.extra_edges.begin(), ex.extra_edges.end(), edges_with_added.begin(),
                   edges_with_added.end(), std::back_inserter(new_edges));
    std::vector<uint32_t> new_offset{0}, new_ids;
    std::vector<double> new_t;
    size_t ci = 0;
    for (uint32_t e : new_edges) {
      while (ci < cands.size() && cands[ci].edge < e) ++ci;
      // Candidates are in (edge, after) order; merge them in.
      auto emit_candidates_after = [&](int after) {
        for (; ci < cands.size() && cands[ci].edge == e && cands[ci].after == after; ++ci) {
          if (!cands[ci].done) continue;
          new_ids.push_back(static_cast<uint32_t>(ex.nv + ex.steiner_value.size()));
          new_t.push_back(cands[ci].t);
          ex.steiner_value.push_back(vals[ci]);
          ex.steiner_grad.push_back(to_vec3f(grads[ci]));
          ++added_total;
        }
      };
      emit_candidates_after(-1);
      for (int j = 0; j < ex.edge_sample_count(e); ++j) {
        new_ids.push_back(ex.edge_sample(e, j));
        new_t.push_back(ex.sample_t(e, j));
        emit_candidates_after(j);
      }
      new_offset.push_back(static_cast<uint32_t>(new_ids.size()));
    }
    ex.extra_edges.swap(new_edges);
    ex.extra_offset.swap(new_offset);
    ex.extra_ids.swap(new_ids);
    ex.extra_t.swap(new_t);
  }
  return added_total;
}

std::vector<uint8_t> mark_nan_faces(const Extraction& ex, std::vector<uint32_t>& nan_faces) {
  std::vector<uint8_t> face_nan(ex.mesh.num_faces(), 0);
  for (size_t f = ex.face_begin; f < ex.face_end; ++f) {
    if (ex.et.degenerate[f]) continue;
    for (int k = 0; k < 3; ++k)
      if (const uint32_t e = ex.face_edge(f, k); e != kNone && ex.edge_nan(e)) face_nan[f] = 1;
    if (face_nan[f]) nan_faces.push_back(static_cast<uint32_t>(f));
  }
  return face_nan;
}

void compact_edges(Extraction& ex) {
  ex.active_edge_ends.reserve(ex.active_edges.members());
  ex.active_edge_face.reserve(ex.active_edges.members());
  for (size_t e = ex.active_edges.next(0); e < ex.num_edges; e = ex.active_edges.next(e + 1)) {
    ex.active_edge_ends.push_back(ex.edge(e));
    ex.active_edge_face.push_back(ex.edge_face(static_cast<uint32_t>(e)));
  }
  ex.edges_compact = true;
  std::vector<uint32_t>().swap(ex.et.edge_corner);
  std::vector<uint32_t>().swap(ex.et.first_edge);
}

void compact_vertex_values(Extraction& ex) {
  const size_t nf = ex.mesh.num_faces();
  if (!ex.grad_kept.size() || ex.face_begin > 0 || ex.face_end < nf) return;
  RankedBits keep;
  keep.assign(ex.nv);
  for (uint32_t f : ex.active_faces) set_corners(keep, ex.mesh, f);
  if (ex.probe_candidate.size())
    for (size_t f = ex.probe_candidate.next(0); f < nf; f = ex.probe_candidate.next(f + 1))
      set_corners(keep, ex.mesh, f);
  keep_members(ex.vertex_value, keep, ex.value_kept);
}

}  // namespace isoslice::isolines_detail
