// Step 4 of the extraction: curve points move onto f = c along the
// tangential gradient, staying in their face (Eq. 6), and the whole-piece
// passes that keep each piece a simple polyline inside its face.
#include "core/isolines/stages.h"

#include <cmath>
#include <functional>
#include <vector>

namespace isoslice::isolines_detail {

namespace {

// Closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision
// Detection, 5.1.5), used to keep refined points inside their face.
Vec3 closest_point_on_triangle(Vec3 p, Vec3 a, Vec3 b, Vec3 c) {
  Vec3 ab = b - a, ac = c - a, ap = p - a;
  double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return a;
  Vec3 bp = p - b;
  double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return b;
  double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + (d1 / (d1 - d3)) * ab;
  Vec3 cp = p - c;
  double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return c;
  double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + (d2 / (d2 - d6)) * ac;
  double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  double denom = 1.0 / (va + vb + vc);
  return a + (vb * denom) * ab + (vc * denom) * ac;
}

}  // namespace

size_t refine_points(Extraction& ex, std::vector<RefinePoint>& pts, double c) {
  const size_t n = pts.size();
  if (n == 0) return 0;
  const double tol = ex.opts.refine_tolerance;
  // Newton converges quadratically, so aiming 1000x below the tolerance
  // costs about one more step and leaves vertices far inside it.
  const double target = 1e-3 * tol;
  std::vector<Vec3> pos(n);
  std::vector<uint32_t> faces(n);
  std::vector<double> s(n), step(n, 1.0);
  std::vector<Vec3> g(n);
  for (size_t i = 0; i < n; ++i) {
    pos[i] = pts[i].p;
    faces[i] = pts[i].face;
  }
  // The per-point work runs in the evaluation's parallel tasks, batch by
  // batch (the batches of Extraction::evaluate).
  ParallelOptions par = ex.par;
  par.grain = kPointChunk;
  auto for_batches = [&](size_t count, const std::function<void(size_t, size_t)>& body) {
    parallel_for(
        count,
        [&](size_t b, size_t e) {
          for (; b < e; b += kEvalBatch) body(b, std::min(e, b + kEvalBatch));
        },
        par);
    ex.evaluations += count;
  };
  auto evaluate_in = [&](size_t b, size_t e, std::span<const Vec3> at, std::span<const uint32_t> in,
                         std::span<double> vals, std::span<Vec3> grads) {
    ex.field.evaluate(at.subspan(b, e - b), in.subspan(b, e - b), vals.subspan(b, e - b),
                      grads.subspan(b, e - b));
  };
  // Unit normal of each point's face, once rather than every iteration.
  std::vector<Vec3> normal(n);
  for_batches(n, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      const uint32_t f = faces[i];
      Vec3 a = ex.mesh.vertex(ex.mesh.corner(f, 0)), bb = ex.mesh.vertex(ex.mesh.corner(f, 1)),
           cc = ex.mesh.vertex(ex.mesh.corner(f, 2));
      Vec3 nrm = cross(bb - a, cc - a);
      normal[i] = (1.0 / norm(nrm)) * nrm;
    }
    evaluate_in(b, e, pos, faces, s, g);
    for (size_t i = b; i < e; ++i) s[i] -= c;
  });
  // Every point takes at least one Newton step: it is cheap, and a point
  // that starts just inside the tolerance ends far below it.
  std::vector<uint32_t> active;
  for (size_t i = 0; i < n; ++i)
    if (s[i] != 0) active.push_back(static_cast<uint32_t>(i));
  std::vector<Vec3> apos;
  std::vector<uint32_t> aface;
  std::vector<double> aval;
  std::vector<Vec3> agrad;
  std::vector<uint8_t> again;
  for (int it = 0; it < 4 * ex.opts.max_refine_iterations && !active.empty(); ++it) {
    const size_t na = active.size();
    apos.resize(na), aface.resize(na), aval.resize(na), agrad.resize(na), again.resize(na);
    for_batches(na, [&](size_t b, size_t e) {
      for (size_t k = b; k < e; ++k) {
        uint32_t i = active[k];
        const uint32_t f = faces[i];
        Vec3 a = ex.mesh.vertex(ex.mesh.corner(f, 0)), bb = ex.mesh.vertex(ex.mesh.corner(f, 1)),
             cc = ex.mesh.vertex(ex.mesh.corner(f, 2));
        const Vec3 nrm = normal[i];
        Vec3 t = g[i] - dot(g[i], nrm) * nrm;
        double t2 = norm2(t);
        Vec3 q = pos[i];
        if (t2 > 0 && std::isfinite(t2)) q = pos[i] - (step[i] * s[i] / t2) * t;
        apos[k] = closest_point_on_triangle(q, a, bb, cc);
        aface[k] = f;
      }
      evaluate_in(b, e, apos, aface, aval, agrad);
      for (size_t k = b; k < e; ++k) {
        uint32_t i = active[k];
        double sv = aval[k] - c;
        if (std::isfinite(sv) && (std::abs(sv) < std::abs(s[i]) || sv == 0)) {
          pos[i] = apos[k];
          s[i] = sv;
          g[i] = agrad[k];
          step[i] = 1.0;
          // Near a vanishing gradient a tiny |f - c| can still be far from the
          // curve, so the first-order distance must be small too.
          double gn = norm(g[i]);
          bool far = gn > 0 && std::abs(sv) > ex.distance_target * gn;
          again[k] = std::abs(sv) > target || far;
        } else {
          step[i] *= 0.5;
          again[k] = step[i] > 1e-8;
        }
      }
    });
    size_t kept = 0;
    for (size_t k = 0; k < na; ++k)
      if (again[k]) active[kept++] = active[k];
    active.resize(kept);
  }
  size_t missed = 0;
  for (size_t i = 0; i < n; ++i) {
    pts[i].p = pos[i];
    if (!(std::abs(s[i]) <= tol)) ++missed;
  }
  return missed;
}

std::vector<Vec3> piece_points(const CurvePiece& p, const std::vector<Crossing>& crossings) {
  std::vector<Vec3> pts;
  pts.reserve(p.interior.size() + 2);
  if (p.begin != kNone) pts.push_back(crossings[p.begin].position);
  pts.insert(pts.end(), p.interior.begin(), p.interior.end());
  if (p.end != kNone) pts.push_back(crossings[p.end].position);
  return pts;
}

void clean_piece(const TriangleMesh& mesh, const std::vector<Crossing>& crossings,
                 CurvePiece& p) {
  const FaceFrame fr = face_frame(mesh, p.face);
  const Vec2 t0 = fr.to2d(fr.corners[0]), t1 = fr.to2d(fr.corners[1]), t2 = fr.to2d(fr.corners[2]);
  const double h = std::max({norm(t1 - t0), norm(t2 - t1), norm(t0 - t2)});
  const double min_gap = 1e-6 * h;
  std::vector<Vec3>& pts = p.interior;  // filtered in place
  size_t kept = 0;
  bool has_prev = p.begin != kNone;
  Vec3 prev = has_prev ? crossings[p.begin].position : Vec3{};
  for (size_t i = 0; i < pts.size(); ++i) {
    const Vec3 q = pts[i];
    if (!inside_triangle_2d(fr.to2d(q), t0, t1, t2, 1e-9)) continue;
    if (has_prev && norm(q - prev) <= min_gap) continue;
    pts[kept++] = q;
    prev = q;
    has_prev = true;
  }
  if (p.end != kNone)
    while (kept > 0 && norm(pts[kept - 1] - crossings[p.end].position) <= min_gap) --kept;
  pts.resize(kept);
}

void remove_fold_backs(const std::vector<Crossing>& crossings, CurvePiece& p) {
  const bool open = p.begin != kNone;
  std::vector<Vec3>& pts = p.interior;  // filtered in place: the write index trails i
  for (bool changed = true; changed && pts.size() >= 1;) {
    changed = false;
    size_t kept = 0;
    const size_t n = pts.size();
    for (size_t i = 0; i < n; ++i) {
      const bool first = kept == 0, last = i + 1 == n;
      const Vec3 q = pts[i];
      if ((first || last) && !open) {  // a closed loop keeps its ends
        pts[kept++] = q;
        continue;
      }
      const Vec3 before = first ? crossings[p.begin].position : pts[kept - 1];
      const Vec3 after = last ? crossings[p.end].position : pts[i + 1];
      if (dot(q - before, after - q) < 0) {
        changed = true;
        continue;
      }
      pts[kept++] = q;
    }
    pts.resize(kept);
  }
}

size_t refine_pieces(Extraction& ex, std::vector<CurvePiece>& pieces,
                     const std::vector<Crossing>& crossings, double c) {
  std::vector<RefinePoint> pts;
  for (const CurvePiece& p : pieces)
    if (p.face != kNone)
      for (Vec3 q : p.interior) pts.push_back({q, p.face});
  size_t missed = refine_points(ex, pts, c);
  size_t k = 0;
  for (CurvePiece& p : pieces)
    if (p.face != kNone)
      for (Vec3& q : p.interior) q = pts[k++].p;
  for (CurvePiece& p : pieces)
    if (p.face != kNone) {
      clean_piece(ex.mesh, crossings, p);
      remove_fold_backs(crossings, p);
    }
  return missed;
}

}  // namespace isoslice::isolines_detail
