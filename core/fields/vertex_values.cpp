// Per-vertex samples: linear and cubic Bézier interpolation, least-squares
// vertex gradients, and the value-per-line reader.
#include "core/fields/vertex_values.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <fstream>
#include <iterator>
#include <mutex>
#include <sstream>

#include "core/errors.h"

namespace isoslice {

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Triangle3 = Kernel::Triangle_3;
using TriangleIterator = std::vector<Triangle3>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<Kernel, TriangleIterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------
// Small dense least squares: symmetric eigen decomposition (cyclic Jacobi)
// for the pseudo-inverse of a k x k normal matrix, k <= 6.

constexpr int kMaxUnknowns = 9;
using Mat = std::array<std::array<double, kMaxUnknowns>, kMaxUnknowns>;

// Eigen decomposition of the symmetric k x k matrix a (destroyed): eigenvalues
// in lambda, eigenvectors in the columns of v.
void jacobi_eigen(Mat& a, int k, std::array<double, kMaxUnknowns>& lambda, Mat& v) {
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j) v[i][j] = i == j ? 1.0 : 0.0;
  for (int sweep = 0; sweep < 60; ++sweep) {
    double off = 0, diag = 0;
    for (int i = 0; i < k; ++i) {
      diag += a[i][i] * a[i][i];
      for (int j = i + 1; j < k; ++j) off += a[i][j] * a[i][j];
    }
    if (off <= 1e-30 * diag || off == 0) break;
    for (int p = 0; p < k; ++p)
      for (int q = p + 1; q < k; ++q) {
        if (a[p][q] == 0) continue;
        const double theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1));
        const double c = 1 / std::sqrt(t * t + 1), s = t * c;
        for (int r = 0; r < k; ++r) {  // columns p, q
          const double arp = a[r][p], arq = a[r][q];
          a[r][p] = c * arp - s * arq;
          a[r][q] = s * arp + c * arq;
        }
        for (int r = 0; r < k; ++r) {  // rows p, q
          const double apr = a[p][r], aqr = a[q][r];
          a[p][r] = c * apr - s * aqr;
          a[q][r] = s * apr + c * aqr;
        }
        for (int r = 0; r < k; ++r) {
          const double vrp = v[r][p], vrq = v[r][q];
          v[r][p] = c * vrp - s * vrq;
          v[r][q] = s * vrp + c * vrq;
        }
      }
  }
  for (int i = 0; i < k; ++i) lambda[i] = a[i][i];
}

// Accumulates weighted normal equations A^T W A x = A^T W b.
struct LeastSquares {
  int k = 0;
  Mat ata{};
  std::array<double, kMaxUnknowns> atb{};
  explicit LeastSquares(int unknowns) : k(unknowns) {}
  void add(const double* row, double rhs, double w) {
    for (int i = 0; i < k; ++i) {
      atb[i] += w * row[i] * rhs;
      for (int j = 0; j < k; ++j) ata[i][j] += w * row[i] * row[j];
    }
  }
  // Cholesky solve; false (x untouched) if a pivot falls below rel_tol times
  // the largest diagonal entry, i.e. the system is (nearly) singular.
  bool solve_full_rank(double rel_tol, std::array<double, kMaxUnknowns>& x) const {
    Mat l{};
    double dmax = 0;
    for (int i = 0; i < k; ++i) dmax = std::max(dmax, ata[i][i]);
    if (!(dmax > 0)) return false;
    for (int j = 0; j < k; ++j) {
      double d = ata[j][j];
      for (int m = 0; m < j; ++m) d -= l[j][m] * l[j][m];
      if (!(d > rel_tol * dmax)) return false;
      l[j][j] = std::sqrt(d);
      for (int i = j + 1; i < k; ++i) {
        double s = ata[i][j];
        for (int m = 0; m < j; ++m) s -= l[i][m] * l[j][m];
        l[i][j] = s / l[j][j];
      }
    }
    std::array<double, kMaxUnknowns> y{};
    for (int i = 0; i < k; ++i) {
      double s = atb[i];
      for (int m = 0; m < i; ++m) s -= l[i][m] * y[m];
      y[i] = s / l[i][i];
    }
    x.fill(0);
    for (int i = k - 1; i >= 0; --i) {
      double s = y[i];
      for (int m = i + 1; m < k; ++m) s -= l[m][i] * x[m];
      x[i] = s / l[i][i];
    }
    return true;
  }
  // Minimum-norm solution, eigenvalues below rel_tol * max dropped. Returns
  // the number of eigenvalues kept (the rank).
  int solve(double rel_tol, std::array<double, kMaxUnknowns>& x) const {
    Mat a = ata, v;
    std::array<double, kMaxUnknowns> lambda{};
    jacobi_eigen(a, k, lambda, v);
    double lmax = 0;
    for (int i = 0; i < k; ++i) lmax = std::max(lmax, lambda[i]);
    x.fill(0);
    int rank = 0;
    if (!(lmax > 0)) return 0;
    for (int e = 0; e < k; ++e) {
      if (!(lambda[e] > rel_tol * lmax)) continue;
      ++rank;
      double c = 0;
      for (int i = 0; i < k; ++i) c += v[i][e] * atb[i];
      c /= lambda[e];
      for (int i = 0; i < k; ++i) x[i] += c * v[i][e];
    }
    return rank;
  }
};

// Neighbour lists (CSR) of the edge graph: vertices sharing an edge of a face
// whose corners are distinct.
struct Neighbours {
  std::vector<uint32_t> offsets, ids;
  std::span<const uint32_t> of(size_t v) const {
    return {ids.data() + offsets[v], ids.data() + offsets[v + 1]};
  }
};

Neighbours build_neighbours(const TriangleMesh& mesh) {
  const size_t nv = mesh.num_vertices();
  std::vector<std::pair<uint32_t, uint32_t>> pairs;
  pairs.reserve(6 * mesh.num_faces());
  for (size_t f = 0; f < mesh.num_faces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = mesh.corner(f, k), b = mesh.corner(f, (k + 1) % 3);
      if (a == b) continue;
      pairs.emplace_back(a, b);
      pairs.emplace_back(b, a);
    }
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  Neighbours n;
  n.offsets.assign(nv + 1, 0);
  for (auto& p : pairs) ++n.offsets[p.first + 1];
  for (size_t v = 0; v < nv; ++v) n.offsets[v + 1] += n.offsets[v];
  n.ids.reserve(pairs.size());
  for (auto& p : pairs) n.ids.push_back(p.second);
  return n;
}

// Area-weighted vertex normals, each face's normal flipped to agree with the
// running sum so that inconsistent orientation does not cancel.
std::vector<Vec3> vertex_normals(const TriangleMesh& mesh) {
  std::vector<Vec3> normals(mesh.num_vertices());
  for (size_t f = 0; f < mesh.num_faces(); ++f) {
    const Vec3 n = face_area_vector(mesh, f);
    for (int k = 0; k < 3; ++k) {
      Vec3& acc = normals[mesh.corner(f, k)];
      acc += dot(acc, n) < 0 ? -n : n;
    }
  }
  return normals;
}

Vec3 ambient_linear_fit(const TriangleMesh& mesh, std::span<const double> values, size_t v,
                        std::span<const uint32_t> ring, double h) {
  const Vec3 p = mesh.vertex(v);
  LeastSquares ls(3);
  for (uint32_t j : ring) {
    const Vec3 d = (1 / h) * (mesh.vertex(j) - p);
    const double r2 = norm2(d);
    if (!(r2 > 0)) continue;
    const double row[3] = {d.x, d.y, d.z};
    ls.add(row, values[j] - values[v], 1 / r2);
  }
  std::array<double, kMaxUnknowns> x;
  ls.solve(1e-12, x);
  return (1 / h) * Vec3{x[0], x[1], x[2]};
}

// Polynomial fit in the tangent plane: cubic if the neighbourhood supports
// it, else quadratic, else linear (minimum norm).
Vec3 surface_polynomial_fit(const TriangleMesh& mesh, std::span<const double> values, size_t v,
                            std::span<const uint32_t> points, double h, Vec3 normal) {
  const Vec3 n = (1 / norm(normal)) * normal;
  // Tangent frame: t1 along the axis least aligned with n.
  Vec3 axis = std::abs(n.x) <= std::abs(n.y) && std::abs(n.x) <= std::abs(n.z) ? Vec3{1, 0, 0}
              : std::abs(n.y) <= std::abs(n.z)                               ? Vec3{0, 1, 0}
                                                                               : Vec3{0, 0, 1};
  Vec3 t1 = cross(n, axis);
  t1 = (1 / norm(t1)) * t1;
  const Vec3 t2 = cross(n, t1);
  const Vec3 p = mesh.vertex(v);
  LeastSquares cubic(9), quad(5), lin(2);
  size_t used = 0;
  for (uint32_t j : points) {
    const Vec3 d = (1 / h) * (mesh.vertex(j) - p);
    const double u = dot(d, t1), w = dot(d, t2), r2 = u * u + w * w;
    if (!(r2 > 1e-24)) continue;
    // The fit treats f as a height function over the tangent plane: a point
    // more than twice as far off the plane as along it (a fold, a crease,
    // the far side of a thin part) is not on that graph.
    const double off = dot(d, n);
    if (off * off > 4 * r2) continue;
    ++used;
    // Weights by 3D distance: a point that projects close to v but lies far
    // from it must not dominate.
    const double d2 = norm2(d);
    const double df = values[j] - values[v], weight = 1 / (d2 * d2);
    const double row[9] = {u,         w,         0.5 * u * u,   u * w,         0.5 * w * w,
                           u * u * u, u * u * w, u * w * w,     w * w * w};
    cubic.add(row, df, weight);
    quad.add(row, df, weight);
    lin.add(row, df, weight);
  }
  std::array<double, kMaxUnknowns> x;
  if (used < 12 || !cubic.solve_full_rank(1e-10, x))
    if (!quad.solve_full_rank(1e-9, x)) lin.solve(1e-12, x);
  return (1 / h) * (x[0] * t1 + x[1] * t2);
}

// Appends the neighbours of the vertices in points[from..] not yet present.
void grow_ring(const Neighbours& nb, size_t v, std::vector<uint32_t>& points) {
  const size_t n = points.size();
  for (size_t a = 0; a < n; ++a)
    for (uint32_t k : nb.of(points[a]))
      if (k != v) points.push_back(k);
  std::sort(points.begin(), points.end());
  points.erase(std::unique(points.begin(), points.end()), points.end());
}

}  // namespace

std::vector<Vec3> estimate_vertex_gradients(const TriangleMesh& mesh,
                                            std::span<const double> values,
                                            VertexValuesOptions::GradientFit fit) {
  validate_mesh(mesh);
  const size_t nv = mesh.num_vertices();
  if (values.size() != nv)
    throw InvalidInput("vertex values: " + std::to_string(values.size()) + " values for " +
                       std::to_string(nv) + " vertices");
  const Neighbours nb = build_neighbours(mesh);
  const std::vector<Vec3> normals = vertex_normals(mesh);
  std::vector<Vec3> grads(nv);
  std::vector<uint32_t> points;
  for (size_t v = 0; v < nv; ++v) {
    const auto ring = nb.of(v);
    if (ring.empty()) continue;  // isolated: zero gradient
    const Vec3 p = mesh.vertex(v);
    double h2 = 0;
    for (uint32_t j : ring) h2 += norm2(mesh.vertex(j) - p);
    const double h = std::sqrt(h2 / ring.size());
    if (!(h > 0)) continue;  // all neighbours coincide with v
    const double nn = norm(normals[v]);
    if (fit == VertexValuesOptions::GradientFit::ambient_linear || !(nn > 1e-12 * h * h)) {
      grads[v] = ambient_linear_fit(mesh, values, v, ring, h);
      continue;
    }
    points.assign(ring.begin(), ring.end());
    grow_ring(nb, v, points);                       // two-ring
    if (points.size() < 18) grow_ring(nb, v, points);  // boundary: three-ring
    grads[v] = surface_polynomial_fit(mesh, values, v, points, h, normals[v]);
  }
  return grads;
}

// ---------------------------------------------------------------------------

struct VertexValuesField::Impl {
  TriangleMesh mesh;  // positions and triangles only
  std::vector<double> values;
  std::vector<Vec3> gradients;  // cubic only
  VertexValuesOptions opts;
  bool estimated = false;

  mutable std::once_flag tree_once;
  mutable std::vector<Triangle3> tree_triangles;
  mutable std::vector<uint32_t> tree_faces;  // face id of each tree triangle
  mutable std::unique_ptr<Tree> tree;

  Vec3 p(uint32_t v) const { return mesh.vertex(v); }

  const Tree& get_tree() const {
    std::call_once(tree_once, [this] {
      for (size_t f = 0; f < mesh.num_faces(); ++f) {
        const Vec3 a = p(mesh.corner(f, 0)), b = p(mesh.corner(f, 1)), c = p(mesh.corner(f, 2));
        if (degenerate(a, b, c)) continue;
        tree_triangles.emplace_back(Kernel::Point_3(a.x, a.y, a.z), Kernel::Point_3(b.x, b.y, b.z),
                                    Kernel::Point_3(c.x, c.y, c.z));
        tree_faces.push_back(static_cast<uint32_t>(f));
      }
      tree = std::make_unique<Tree>(tree_triangles.cbegin(), tree_triangles.cend());
      if (!tree_triangles.empty()) {  // build now: later const queries run concurrently
        tree->build();
        tree->accelerate_distance_queries();
      }
    });
    return *tree;
  }

  static bool degenerate(Vec3 a, Vec3 b, Vec3 c) {
    const double l2 = std::max({norm2(b - a), norm2(c - b), norm2(a - c)});
    const double nn = norm2(cross(b - a, c - a));
    return !(nn > 1e-28 * l2 * l2);
  }

  // Bézier control points of the edge from vertex a to vertex b: the one
  // next to a (cubic only).
  double edge_cp(uint32_t a, uint32_t b) const {
    return values[a] + dot(gradients[a], p(b) - p(a)) / 3;
  }

  // The ten control points c300 c030 c003 c210 c201 c120 c021 c102 c012 c111.
  std::array<double, 10> control_points(uint32_t i0, uint32_t i1, uint32_t i2) const {
    std::array<double, 10> c;
    c[0] = values[i0];
    c[1] = values[i1];
    c[2] = values[i2];
    c[3] = edge_cp(i0, i1);
    c[4] = edge_cp(i0, i2);
    c[5] = edge_cp(i1, i0);
    c[6] = edge_cp(i1, i2);
    c[7] = edge_cp(i2, i0);
    c[8] = edge_cp(i2, i1);
    const double e = (c[3] + c[4] + c[5] + c[6] + c[7] + c[8]) / 6;
    const double v = (c[0] + c[1] + c[2]) / 3;
    c[9] = e + (e - v) / 2;
    return c;
  }

  bool cubic() const { return opts.interpolation == VertexValuesOptions::Interpolation::cubic; }

  // Along the longest edge of a zero-area face.
  void eval_degenerate(size_t f, Vec3 q, double& value, Vec3& grad) const {
    uint32_t ia = mesh.corner(f, 0), ib = mesh.corner(f, 1);
    double best = -1;
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = mesh.corner(f, k), b = mesh.corner(f, (k + 1) % 3);
      const double l2 = norm2(p(b) - p(a));
      if (l2 > best) best = l2, ia = a, ib = b;
    }
    const Vec3 e = p(ib) - p(ia);
    const double l2 = norm2(e);
    if (!(l2 > 0)) {
      value = values[ia];
      grad = {};
      return;
    }
    const double t = dot(q - p(ia), e) / l2;
    if (!cubic()) {
      value = values[ia] + t * (values[ib] - values[ia]);
      grad = ((values[ib] - values[ia]) / l2) * e;
      return;
    }
    const double c0 = values[ia], c1 = edge_cp(ia, ib), c2 = edge_cp(ib, ia), c3 = values[ib];
    const double s = 1 - t;
    value = c0 * s * s * s + 3 * c1 * s * s * t + 3 * c2 * s * t * t + c3 * t * t * t;
    const double dt = 3 * ((c1 - c0) * s * s + 2 * (c2 - c1) * s * t + (c3 - c2) * t * t);
    grad = (dt / l2) * e;
  }

  void eval_in_face(size_t f, Vec3 q, double& value, Vec3& grad) const {
    const uint32_t i0 = mesh.corner(f, 0), i1 = mesh.corner(f, 1), i2 = mesh.corner(f, 2);
    const Vec3 p0 = p(i0), p1 = p(i1), p2 = p(i2);
    const Vec3 n = cross(p1 - p0, p2 - p0);
    const double nn = norm2(n);
    const double l2 = std::max({norm2(p1 - p0), norm2(p2 - p1), norm2(p0 - p2)});
    if (!(nn > 1e-28 * l2 * l2)) return eval_degenerate(f, q, value, grad);
    const Vec3 gb1 = (1 / nn) * cross(n, p0 - p2), gb2 = (1 / nn) * cross(n, p1 - p0);
    const Vec3 d = q - p0;
    const double b1 = dot(gb1, d), b2 = dot(gb2, d), b0 = 1 - b1 - b2;
    if (!cubic()) {
      const double f0 = values[i0], f1 = values[i1], f2 = values[i2];
      value = f0 * b0 + f1 * b1 + f2 * b2;
      grad = (f1 - f0) * gb1 + (f2 - f0) * gb2;
      return;
    }
    const auto c = control_points(i0, i1, i2);
    value = c[0] * b0 * b0 * b0 + c[1] * b1 * b1 * b1 + c[2] * b2 * b2 * b2 +
            3 * (c[3] * b0 * b0 * b1 + c[4] * b0 * b0 * b2 + c[5] * b0 * b1 * b1 +
                 c[6] * b1 * b1 * b2 + c[7] * b0 * b2 * b2 + c[8] * b1 * b2 * b2) +
            6 * c[9] * b0 * b1 * b2;
    const double d0 = 3 * (c[0] * b0 * b0 + c[5] * b1 * b1 + c[7] * b2 * b2) +
                      6 * (c[3] * b0 * b1 + c[4] * b0 * b2 + c[9] * b1 * b2);
    const double d1 = 3 * (c[1] * b1 * b1 + c[3] * b0 * b0 + c[8] * b2 * b2) +
                      6 * (c[5] * b0 * b1 + c[6] * b1 * b2 + c[9] * b0 * b2);
    const double d2 = 3 * (c[2] * b2 * b2 + c[4] * b0 * b0 + c[6] * b1 * b1) +
                      6 * (c[7] * b0 * b2 + c[8] * b1 * b2 + c[9] * b0 * b1);
    grad = (d1 - d0) * gb1 + (d2 - d0) * gb2;
  }
};

VertexValuesField::VertexValuesField(const TriangleMesh& mesh, std::vector<double> values,
                                     std::vector<Vec3> gradients, const VertexValuesOptions& opts)
    : impl_(std::make_unique<Impl>()) {
  validate_mesh(mesh);
  const size_t nv = mesh.num_vertices();
  if (values.size() != nv)
    throw InvalidInput("vertex values: " + std::to_string(values.size()) + " values for " +
                       std::to_string(nv) + " vertices");
  for (size_t i = 0; i < nv; ++i)
    if (!std::isfinite(values[i]))
      throw InvalidInput("vertex values: value " + std::to_string(i) + " is " +
                         (std::isnan(values[i]) ? "NaN" : "infinite"));
  if (!gradients.empty()) {
    if (gradients.size() != nv)
      throw InvalidInput("vertex gradients: " + std::to_string(gradients.size()) +
                         " gradients for " + std::to_string(nv) + " vertices");
    for (size_t i = 0; i < nv; ++i)
      if (!is_finite(gradients[i]))
        throw InvalidInput("vertex gradients: gradient " + std::to_string(i) + " is not finite");
  }
  Impl& m = *impl_;
  m.mesh.positions = mesh.positions;
  m.mesh.triangles = mesh.triangles;
  m.opts = opts;
  if (m.cubic()) {
    if (gradients.empty()) {
      gradients = estimate_vertex_gradients(mesh, values, opts.gradient_fit);
      m.estimated = true;
    }
    m.gradients = std::move(gradients);
  }
  m.values = std::move(values);
}

VertexValuesField::~VertexValuesField() = default;
VertexValuesField::VertexValuesField(VertexValuesField&&) noexcept = default;
VertexValuesField& VertexValuesField::operator=(VertexValuesField&&) noexcept = default;

void VertexValuesField::evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                                 std::span<double> values, std::span<Vec3> gradients) const {
  if (values.size() != points.size() || gradients.size() != points.size() ||
      (!faces.empty() && faces.size() != points.size()))
    throw InvalidInput("vertex values: evaluate with " + std::to_string(points.size()) +
                       " points, " + std::to_string(faces.size()) + " faces, " +
                       std::to_string(values.size()) + " values, " +
                       std::to_string(gradients.size()) + " gradients");
  const Impl& m = *impl_;
  const size_t nf = m.mesh.num_faces();
  for (size_t i = 0; i < points.size(); ++i) {
    const Vec3 q = points[i];
    const uint32_t f = faces.empty() ? kNoFace : faces[i];
    if (f != kNoFace && f >= nf)
      throw InvalidInput("vertex values: face " + std::to_string(f) + " of " +
                         std::to_string(nf));
    if (!is_finite(q)) {
      values[i] = kNaN;
      gradients[i] = {kNaN, kNaN, kNaN};
      continue;
    }
    if (f != kNoFace) {
      m.eval_in_face(f, q, values[i], gradients[i]);
      continue;
    }
    const Tree& tree = m.get_tree();
    if (m.tree_triangles.empty()) {
      values[i] = kNaN;
      gradients[i] = {kNaN, kNaN, kNaN};
      continue;
    }
    const auto hit = tree.closest_point_and_primitive(Kernel::Point_3(q.x, q.y, q.z));
    const size_t face = m.tree_faces[static_cast<size_t>(hit.second - m.tree_triangles.cbegin())];
    m.eval_in_face(face, {hit.first.x(), hit.first.y(), hit.first.z()}, values[i], gradients[i]);
  }
}

std::optional<Interval> VertexValuesField::range(const Box3& box) const {
  const Impl& m = *impl_;
  if (!is_finite(box.lo) || !is_finite(box.hi) || box.lo.x > box.hi.x || box.lo.y > box.hi.y ||
      box.lo.z > box.hi.z)
    return std::nullopt;
  const Tree& tree = m.get_tree();
  if (m.tree_triangles.empty()) return std::nullopt;
  std::vector<TriangleIterator> hits;
  tree.all_intersected_primitives(
      CGAL::Bbox_3(box.lo.x, box.lo.y, box.lo.z, box.hi.x, box.hi.y, box.hi.z),
      std::back_inserter(hits));
  if (hits.empty()) return std::nullopt;
  Interval r{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  for (TriangleIterator it : hits) {
    const size_t f = m.tree_faces[static_cast<size_t>(it - m.tree_triangles.cbegin())];
    const uint32_t i0 = m.mesh.corner(f, 0), i1 = m.mesh.corner(f, 1), i2 = m.mesh.corner(f, 2);
    if (m.cubic()) {
      for (double c : m.control_points(i0, i1, i2)) r.lo = std::min(r.lo, c), r.hi = std::max(r.hi, c);
    } else {
      for (uint32_t v : {i0, i1, i2})
        r.lo = std::min(r.lo, m.values[v]), r.hi = std::max(r.hi, m.values[v]);
    }
  }
  // Widen by a few ulps for the rounding of the evaluation.
  const double pad = 1e-14 * std::max(std::abs(r.lo), std::abs(r.hi));
  r.lo -= pad;
  r.hi += pad;
  return r;
}

std::string VertexValuesField::description() const {
  const Impl& m = *impl_;
  std::string s = m.opts.name.empty() ? "vertex values" : m.opts.name;
  s += m.cubic() ? (m.estimated ? " (cubic, estimated gradients, " : " (cubic, given gradients, ")
                 : " (linear, ";
  s += std::to_string(m.values.size()) + " vertices)";
  return s;
}

const std::vector<Vec3>& VertexValuesField::vertex_gradients() const { return impl_->gradients; }
const std::vector<double>& VertexValuesField::vertex_values() const { return impl_->values; }

// ---------------------------------------------------------------------------

std::vector<double> parse_vertex_values(std::string_view data, size_t expected,
                                        const std::string& name) {
  std::vector<double> values;
  size_t line_no = 0;
  while (!data.empty()) {
    ++line_no;
    const size_t nl = data.find('\n');
    std::string_view line = data.substr(0, nl);
    data.remove_prefix(nl == std::string_view::npos ? data.size() : nl + 1);
    if (const size_t hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
    const auto is_space = [](char ch) {
      return ch == ' ' || ch == '\t' || ch == '\r' || ch == '\v' || ch == '\f';
    };
    size_t b = 0, e = line.size();
    while (b < e && is_space(line[b])) ++b;
    while (e > b && is_space(line[e - 1])) --e;
    if (b == e) continue;
    const char* first = line.data() + b;
    const char* last = line.data() + e;
    if (*first == '+') ++first;  // from_chars does not take a leading '+'
    double v = 0;
    const auto res = std::from_chars(first, last, v);
    const std::string token(line.substr(b, e - b));
    if (res.ec == std::errc::result_out_of_range)
      throw InvalidInput(name + ":" + std::to_string(line_no) + ": number out of range '" +
                         token + "'");
    if (res.ec != std::errc() || res.ptr != last)
      throw InvalidInput(name + ":" + std::to_string(line_no) + ": expected one number, got '" +
                         (token.size() > 60 ? token.substr(0, 60) + "..." : token) + "'");
    if (!std::isfinite(v))
      throw InvalidInput(name + ":" + std::to_string(line_no) + ": value is not finite ('" +
                         token + "')");
    values.push_back(v);
  }
  if (values.size() != expected)
    throw InvalidInput(name + ": " + std::to_string(values.size()) + " values for " +
                       std::to_string(expected) + " vertices");
  return values;
}

std::vector<double> read_vertex_values(const std::string& path, size_t expected) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open vertex values file '" + path + "'");
  const std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw IoError("error reading vertex values file '" + path + "'");
  return parse_vertex_values(data, expected, path);
}

}  // namespace isoslice
