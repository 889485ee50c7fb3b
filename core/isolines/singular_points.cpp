// Step 5 of the extraction: where the curve turns sharply (corners, cusps)
// the point is placed at the intersection of its two branches' tangents
// (Eq. 7), or at the critical point of f where the gradient vanishes.
#include "core/isolines/stages.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace isoslice::isolines_detail {

bool tangent_intersection(Vec2 a, Vec2 na, Vec2 b, Vec2 nb, Vec2& x) {
  double det = na.x * nb.y - na.y * nb.x;
  double scale = norm(na) * norm(nb);
  if (!(std::abs(det) > 1e-14 * scale)) return false;
  double ra = dot(na, a), rb = dot(nb, b);
  x = {(ra * nb.y - rb * na.y) / det, (na.x * rb - nb.x * ra) / det};
  return true;
}

CornerPlacement place_corner(Extraction& ex, uint32_t f, double c, Vec3 a3, Vec3 b3,
                             double cos_limit) {
  CornerPlacement out;
  const FaceFrame fr = face_frame(ex.mesh, f);
  const Vec2 t0 = fr.to2d(fr.corners[0]), t1 = fr.to2d(fr.corners[1]), t2 = fr.to2d(fr.corners[2]);
  const double scale = std::max({norm(t1 - t0), norm(t2 - t1), norm(t0 - t2)});
  auto normal2 = [&](Vec3 p, double& s) {
    double v;
    Vec3 g;
    ex.field.evaluate(std::span<const Vec3>(&p, 1), std::span<const uint32_t>(&f, 1),
                      std::span<double>(&v, 1), std::span<Vec3>(&g, 1));
    ex.evaluations += 1;
    s = v - c;
    Vec3 t = fr.tangential(g);
    return Vec2{dot(t, fr.ex), dot(t, fr.ey)};
  };
  double sa, sb;
  Vec2 a = fr.to2d(a3), b = fr.to2d(b3);
  Vec2 na = normal2(a3, sa), nb = normal2(b3, sb);
  const Vec2 na0 = na, nb0 = nb;
  Vec2 x;
  if (!tangent_intersection(a, na, b, nb, x) || !inside_triangle_2d(x, t0, t1, t2, -1e-12))
    return out;
  const double lambda = 0.3;
  const double tol = ex.opts.refine_tolerance;
  bool converged = false;
  // Normals of the last branch points still clearly apart from the corner:
  // at the corner itself both branches may round onto one side.
  Vec2 na_far = na, nb_far = nb;
  for (int it = 0; it < 60; ++it) {
    std::vector<RefinePoint> pts = {{fr.to3d(x + lambda * (a - x)), f},
                                    {fr.to3d(x + lambda * (b - x)), f}};
    refine_points(ex, pts, c);
    Vec2 a_new = fr.to2d(pts[0].p), b_new = fr.to2d(pts[1].p);
    Vec2 na_new = normal2(pts[0].p, sa), nb_new = normal2(pts[1].p, sb);
    if (!(std::abs(sa) <= tol && std::abs(sb) <= tol)) break;
    Vec2 xn;
    if (!tangent_intersection(a_new, na_new, b_new, nb_new, xn) ||
        !inside_triangle_2d(xn, t0, t1, t2, -1e-12))
      break;
    a = a_new, b = b_new, na = na_new, nb = nb_new;
    if (out.branch_a.size() < 12) {
      out.branch_a.push_back(pts[0].p);
      out.branch_b.push_back(pts[1].p);
    }
    double moved = norm(xn - x);
    x = xn;
    if (norm(a - x) >= 1e-6 * scale && norm(b - x) >= 1e-6 * scale) na_far = na, nb_far = nb;
    if (moved <= 1e-14 * scale || norm(a - x) <= 1e-11 * scale) {
      converged = true;
      break;
    }
  }
  // Where the gradient vanishes at the corner (a singular point of f, as
  // at the heart's tips) the tangents converge slowly; the corner is then the
  // critical point of f near the estimate, found by Newton's method on the
  // tangential gradient with a Hessian from differences of exact gradients.
  const double g_branch = std::min(norm(na0), norm(nb0));
  bool critical = false;
  double s_dummy;
  Vec2 gx = normal2(fr.to3d(x), s_dummy);
  if (norm(gx) < 0.05 * g_branch) {
    Vec2 y = x;
    const double hstep = 1e-6 * scale;
    bool ok = false;
    // A degenerate critical point (the heart's lower tip, where f vanishes
    // to third order) makes Newton converge only linearly: allow for that.
    for (int it = 0; it < 80; ++it) {
      double s0;
      Vec2 g0 = normal2(fr.to3d(y), s0);
      Vec2 gxp = normal2(fr.to3d(y + Vec2{hstep, 0}), s0), gxm = normal2(fr.to3d(y - Vec2{hstep, 0}), s0);
      Vec2 gyp = normal2(fr.to3d(y + Vec2{0, hstep}), s0), gym = normal2(fr.to3d(y - Vec2{0, hstep}), s0);
      double hxx = (gxp.x - gxm.x) / (2 * hstep), hxy = (gyp.x - gym.x) / (2 * hstep);
      double hyx = (gxp.y - gxm.y) / (2 * hstep), hyy = (gyp.y - gym.y) / (2 * hstep);
      double det = hxx * hyy - hxy * hyx;
      if (!(std::abs(det) > 0) || !std::isfinite(det)) break;
      Vec2 d{-(hyy * g0.x - hxy * g0.y) / det, -(-hyx * g0.x + hxx * g0.y) / det};
      y = y + d;
      if (!inside_triangle_2d(y, t0, t1, t2, -1e-12) || norm(y - x) > 0.5 * scale) break;
      if (norm(d) <= 1e-10 * scale) {
        ok = true;
        break;
      }
    }
    double sy;
    normal2(fr.to3d(y), sy);
    if (ok && std::abs(sy) <= 100 * tol) {
      x = y;
      converged = true;
      critical = true;
    }
  }
  // An estimate whose branch points did not close in is not trusted: near a
  // vanishing gradient |f - c| is small far from the curve.
  converged = converged || std::max(norm(a - x), norm(b - x)) <= 1e-7 * scale;
  if (!converged) return out;
  double sx;
  normal2(fr.to3d(x), sx);
  if (!(std::abs(sx) <= 100 * tol)) return out;
  out.found = true;
  out.corner = fr.to3d(x);
  // Still a sharp angle between the branch tangents this close: a corner.
  // Tangents are the normals rotated by the same quarter turn, so the angle
  // between normals is the angle between tangents.
  double dn = dot(na_far, nb_far) / (norm(na_far) * norm(nb_far));
  out.singular = critical || dn < cos_limit;
  // Branch points are kept only where refinement pinned them down: near a
  // vanishing gradient a small |f - c| leaves them far from the curve.
  auto pinned = [&](std::vector<Vec3>& pts) {
    std::vector<Vec3> kept;
    for (Vec3 q : pts) {
      double sq;
      Vec2 gq = normal2(q, sq);
      if (std::abs(sq) <= 1e-9 * scale * norm(gq)) kept.push_back(q);
    }
    pts.swap(kept);
  };
  pinned(out.branch_a);
  pinned(out.branch_b);
  return out;
}

size_t place_singular_points(Extraction& ex, std::vector<CurvePiece>& pieces,
                             const std::vector<Crossing>& crossings, double c) {
  const double cos_limit = std::cos(ex.opts.corner_angle_degrees * M_PI / 180.0);
  // Gradients at every point of every face piece, in one batch.
  std::vector<Vec3> pts;
  std::vector<uint32_t> faces;
  std::vector<size_t> first(pieces.size() + 1, 0);
  for (size_t pi = 0; pi < pieces.size(); ++pi) {
    const CurvePiece& p = pieces[pi];
    if (p.face != kNone && p.begin != kNone) {
      pts.push_back(crossings[p.begin].position);
      pts.insert(pts.end(), p.interior.begin(), p.interior.end());
      pts.push_back(crossings[p.end].position);
      faces.resize(pts.size(), p.face);
    }
    first[pi + 1] = pts.size();
  }
  std::vector<double> vals(pts.size());
  std::vector<Vec3> grads(pts.size());
  ex.evaluate(pts, faces, vals, grads, kPointChunk);

  struct Candidate {
    uint32_t piece, segment;
  };
  std::vector<Candidate> cands;
  for (uint32_t pi = 0; pi < pieces.size(); ++pi) {
    if (first[pi + 1] == first[pi]) continue;
    const FaceFrame fr = face_frame(ex.mesh, pieces[pi].face);
    for (size_t j = first[pi]; j + 1 < first[pi + 1]; ++j) {
      Vec3 ga = fr.tangential(grads[j]), gb = fr.tangential(grads[j + 1]);
      double d = dot(ga, gb), n2 = norm(ga) * norm(gb);
      bool sharp = std::isfinite(d) && n2 > 0 && std::isfinite(n2) && d < cos_limit * n2;
      if (sharp) cands.push_back({pi, static_cast<uint32_t>(j - first[pi])});
    }
  }
  std::vector<CornerPlacement> placed(cands.size());
  ParallelOptions p = ex.par;
  p.grain = 1;
  parallel_for(
      cands.size(),
      [&](size_t b, size_t e) {
        for (size_t k = b; k < e; ++k) {
          const CurvePiece& pc = pieces[cands[k].piece];
          size_t j = first[cands[k].piece] + cands[k].segment;
          placed[k] = place_corner(ex, pc.face, c, pts[j], pts[j + 1], cos_limit);
        }
      },
      p);
  // Insert back to front so segment indices stay valid. Segment j runs from
  // piece point j to j+1, i.e. the insertion goes before interior index j.
  size_t singular = 0;
  for (size_t k = cands.size(); k-- > 0;) {
    const CornerPlacement& cp = placed[k];
    if (!cp.found) continue;
    CurvePiece& pc = pieces[cands[k].piece];
    // The branch points close in on the corner geometrically; those nearer
    // than 1% of the face to the corner or to each other add no accuracy
    // (each branch is smooth up to the corner) but crowd the polyline and
    // give a cut needle triangles, so only the spread-out ones stay.
    const FaceFrame fr = face_frame(ex.mesh, pc.face);
    const double min_separation =
        1e-2 * std::max({norm(fr.corners[1] - fr.corners[0]), norm(fr.corners[2] - fr.corners[1]),
                         norm(fr.corners[0] - fr.corners[2])});
    auto spread = [&](auto begin, auto end) {  // outermost first
      std::vector<Vec3> kept;
      for (auto it = begin; it != end; ++it)
        if (norm(*it - cp.corner) >= min_separation &&
            (kept.empty() || norm(*it - kept.back()) >= min_separation))
          kept.push_back(*it);
      return kept;
    };
    std::vector<Vec3> ins = spread(cp.branch_a.begin(), cp.branch_a.end());
    ins.push_back(cp.corner);
    const std::vector<Vec3> b_side = spread(cp.branch_b.begin(), cp.branch_b.end());
    ins.insert(ins.end(), b_side.rbegin(), b_side.rend());
    pc.interior.insert(pc.interior.begin() + cands[k].segment, ins.begin(), ins.end());
    singular += cp.singular;
  }
  for (CurvePiece& pc : pieces)
    if (pc.face != kNone) clean_piece(ex.mesh, crossings, pc);
  return singular;
}

}  // namespace isoslice::isolines_detail
