// Signed distance to a reference mesh: CGAL AABB tree for closest points, a
// hierarchical (fast) generalized winding number for the sign.
#include "core/fields/mesh_distance.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <numbers>
#include <utility>
#include <vector>

#include "core/errors.h"
#include "core/mesh_io.h"

namespace isoslice {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using CgalPoint = Kernel::Point_3;
using CgalTriangle = Kernel::Triangle_3;
using TriangleIterator = std::vector<CgalTriangle>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<Kernel, TriangleIterator>;
using AabbTraits = CGAL::AABB_traits<Kernel, Primitive>;
using AabbTree = CGAL::AABB_tree<AabbTraits>;

constexpr double kInv4Pi = 0.25 / std::numbers::pi;

CgalPoint to_cgal(Vec3 p) { return {p.x, p.y, p.z}; }
Vec3 from_cgal(const CgalPoint& p) { return {p.x(), p.y(), p.z()}; }

/// One used reference triangle.
struct Tri {
  Vec3 a, b, c;
  Vec3 normal;      ///< Unit normal (counter-clockwise).
  Vec3 area_vec;    ///< Area times unit normal (half the cross product).
  Vec3 centroid;
  double area = 0;
  uint32_t face = 0;  ///< Original face id.
};

/// Solid angle of triangle (a, b, c) seen from q (van Oosterom & Strackee
/// 1983), positive when the triangle's normal points away from q.
double solid_angle(Vec3 a, Vec3 b, Vec3 c, Vec3 q) {
  a = a - q, b = b - q, c = c - q;
  double la = norm(a), lb = norm(b), lc = norm(c);
  double num = dot(a, cross(b, c));
  double den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
  return 2 * std::atan2(num, den);
}

using Mat3 = std::array<double, 9>;  // row-major [j][k]

/// A node of the winding-number BVH with its far-field moments around
/// `center` (y = x - center over the node's triangles, n the unit normal):
///   first[j]           = sum_t a_t n_j
///   second[j][k]       = sum_t n_j * int_t y_k dA
///   third[j][k][l]     = sum_t n_j * int_t y_k y_l dA   (symmetric in k, l)
struct Node {
  Vec3 center;
  double radius = 0;
  Vec3 first;
  Mat3 second{};
  std::array<double, 27> third{};
  uint32_t begin = 0, end = 0;  ///< Triangle range (in the BVH order).
  int32_t left = -1, right = -1;  ///< Children, -1 for a leaf.
};

}  // namespace

struct MeshDistanceField::Impl {
  MeshDistanceOptions opts;
  std::vector<Tri> tris;               ///< Used triangles, in BVH order.
  std::vector<CgalTriangle> cgal_tris; ///< Same order, for the AABB tree.
  AabbTree tree;
  std::vector<Node> nodes;             ///< nodes[0] is the root.
  size_t degenerate = 0;
  bool closed = false;

  int32_t build_node(uint32_t begin, uint32_t end, std::vector<uint32_t>& order,
                     const std::vector<Tri>& in);
  double winding(Vec3 q) const;
  double exact(Vec3 q) const;
  double far_field(const Node& n, Vec3 q) const;
};

int32_t MeshDistanceField::Impl::build_node(uint32_t begin, uint32_t end,
                                            std::vector<uint32_t>& order,
                                            const std::vector<Tri>& in) {
  const int32_t id = static_cast<int32_t>(nodes.size());
  nodes.emplace_back();
  Node n;
  n.begin = begin, n.end = end;
  // Area-weighted centre and the moments.
  double area = 0;
  Vec3 sum{};
  for (uint32_t i = begin; i < end; ++i) {
    const Tri& t = in[order[i]];
    area += t.area;
    sum += t.area * t.centroid;
  }
  if (area > 0) {
    n.center = (1 / area) * sum;
  } else {
    for (uint32_t i = begin; i < end; ++i) n.center += in[order[i]].centroid;
    n.center = (1.0 / (end - begin)) * n.center;
  }
  for (uint32_t i = begin; i < end; ++i) {
    const Tri& t = in[order[i]];
    const Vec3 y0 = t.a - n.center, y1 = t.b - n.center, y2 = t.c - n.center;
    n.radius = std::max({n.radius, norm(y0), norm(y1), norm(y2)});
    n.first += t.area_vec;
    const Vec3 yc = t.centroid - n.center;
    const double an[3] = {t.area_vec.x, t.area_vec.y, t.area_vec.z};
    const double c[3] = {yc.x, yc.y, yc.z};
    // int_t y y^T dA = a/12 (sum_i y_i y_i^T + s s^T), s = y0 + y1 + y2.
    const Vec3 s = y0 + y1 + y2;
    const double ys[4][3] = {{y0.x, y0.y, y0.z}, {y1.x, y1.y, y1.z}, {y2.x, y2.y, y2.z},
                             {s.x, s.y, s.z}};
    double m2[3][3];
    for (int k = 0; k < 3; ++k)
      for (int l = 0; l < 3; ++l) {
        double v = 0;
        for (int r = 0; r < 4; ++r) v += ys[r][k] * ys[r][l];
        m2[k][l] = v / 12;  // times the area, which is already in an[]
      }
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) {
        n.second[3 * j + k] += an[j] * c[k];
        for (int l = 0; l < 3; ++l) n.third[9 * j + 3 * k + l] += an[j] * m2[k][l];
      }
  }
  if (end - begin > static_cast<uint32_t>(opts.leaf_size)) {
    // Median split along the longest axis of the centroids' box.
    Vec3 lo = in[order[begin]].centroid, hi = lo;
    for (uint32_t i = begin; i < end; ++i) {
      const Vec3 c = in[order[i]].centroid;
      lo = {std::min(lo.x, c.x), std::min(lo.y, c.y), std::min(lo.z, c.z)};
      hi = {std::max(hi.x, c.x), std::max(hi.y, c.y), std::max(hi.z, c.z)};
    }
    const Vec3 ext = hi - lo;
    const int axis = ext.x >= ext.y && ext.x >= ext.z ? 0 : (ext.y >= ext.z ? 1 : 2);
    auto key = [&](uint32_t t) {
      const Vec3 c = in[t].centroid;
      return axis == 0 ? c.x : axis == 1 ? c.y : c.z;
    };
    const uint32_t mid = begin + (end - begin) / 2;
    std::nth_element(order.begin() + begin, order.begin() + mid, order.begin() + end,
                     [&](uint32_t a, uint32_t b) {
                       const double ka = key(a), kb = key(b);
                       return ka < kb || (ka == kb && a < b);
                     });
    n.left = build_node(begin, mid, order, in);
    n.right = build_node(mid, end, order, in);
  }
  nodes[id] = n;
  return id;
}

double MeshDistanceField::Impl::far_field(const Node& n, Vec3 q) const {
  // Solid angle of the node ~ int n . f(x) dA with f(x) = (x - q)/|x - q|^3,
  // expanded around the centre: r = centre - q.
  const Vec3 r = n.center - q;
  const double d2 = norm2(r), d = std::sqrt(d2);
  const double inv3 = 1 / (d2 * d), inv5 = inv3 / d2;
  double omega = dot(r, n.first) * inv3;
  if (opts.winding_order >= 1) {
    // J_jk = delta_jk / d^3 - 3 r_j r_k / d^5.
    const double rv[3] = {r.x, r.y, r.z};
    double tr = n.second[0] + n.second[4] + n.second[8];
    double rcr = 0;
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) rcr += rv[j] * n.second[3 * j + k] * rv[k];
    omega += tr * inv3 - 3 * rcr * inv5;
    if (opts.winding_order >= 2) {
      // H_jkl = -3 (delta_jk r_l + delta_jl r_k + delta_kl r_j) / d^5
      //         + 15 r_j r_k r_l / d^7;  term = 1/2 sum H_jkl D_jkl.
      const double inv7 = inv5 / d2;
      const auto& D = n.third;
      double s1 = 0, s3 = 0, s4 = 0;
      for (int j = 0; j < 3; ++j) {
        for (int l = 0; l < 3; ++l) s1 += rv[l] * D[9 * j + 3 * j + l];  // = s2 by symmetry
        for (int k = 0; k < 3; ++k) {
          s3 += rv[j] * D[9 * j + 3 * k + k];
          double t = 0;
          for (int l = 0; l < 3; ++l) t += D[9 * j + 3 * k + l] * rv[l];
          s4 += rv[j] * rv[k] * t;
        }
      }
      omega += 0.5 * (-3 * (2 * s1 + s3) * inv5 + 15 * s4 * inv7);
    }
  }
  return omega;
}

double MeshDistanceField::Impl::winding(Vec3 q) const {
  if (!std::isfinite(opts.winding_beta)) return exact(q);
  const double beta2 = opts.winding_beta * opts.winding_beta;
  double omega = 0;
  int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& n = nodes[stack[--top]];
    if (norm2(n.center - q) > beta2 * n.radius * n.radius) {
      omega += far_field(n, q);
    } else if (n.left < 0 || top + 2 > 128) {
      for (uint32_t i = n.begin; i < n.end; ++i) omega += solid_angle(tris[i].a, tris[i].b, tris[i].c, q);
    } else {
      stack[top++] = n.right;
      stack[top++] = n.left;
    }
  }
  return omega * kInv4Pi;
}

double MeshDistanceField::Impl::exact(Vec3 q) const {
  double omega = 0;
  for (const Tri& t : tris) omega += solid_angle(t.a, t.b, t.c, q);
  return omega * kInv4Pi;
}

MeshDistanceField::MeshDistanceField(const TriangleMesh& reference, MeshDistanceOptions opts)
    : impl_(std::make_unique<Impl>()) {
  const std::string name = opts.name.empty() ? std::string("reference mesh") : opts.name;
  if (!(opts.winding_beta > 1))
    throw InvalidInput(name + ": winding_beta must be > 1 (got " + std::to_string(opts.winding_beta) + ")");
  if (opts.winding_order < 0 || opts.winding_order > 2)
    throw InvalidInput(name + ": winding_order must be 0, 1 or 2 (got " +
                       std::to_string(opts.winding_order) + ")");
  if (opts.leaf_size < 1)
    throw InvalidInput(name + ": leaf_size must be >= 1 (got " + std::to_string(opts.leaf_size) + ")");
  try {
    validate_mesh(reference);
    check_coordinate_range(reference);  // the AABB tree's predicates would overflow
  } catch (const InvalidInput& e) {
    throw InvalidInput(name + ": " + e.what());
  }
  Impl& m = *impl_;
  m.opts = std::move(opts);

  std::vector<Tri> in;
  in.reserve(reference.num_faces());
  for (size_t f = 0; f < reference.num_faces(); ++f) {
    Tri t;
    t.a = reference.vertex(reference.corner(f, 0));
    t.b = reference.vertex(reference.corner(f, 1));
    t.c = reference.vertex(reference.corner(f, 2));
    const Vec3 cr = cross(t.b - t.a, t.c - t.a);
    const double longest2 = std::max({norm2(t.b - t.a), norm2(t.c - t.b), norm2(t.a - t.c)});
    const double twice_area = norm(cr);
    if (!(twice_area > 1e-14 * longest2)) {
      ++m.degenerate;
      continue;
    }
    t.normal = (1 / twice_area) * cr;
    t.area = 0.5 * twice_area;
    t.area_vec = 0.5 * cr;
    t.centroid = (1.0 / 3) * (t.a + t.b + t.c);
    t.face = static_cast<uint32_t>(f);
    in.push_back(t);
  }
  if (in.empty())
    throw InvalidInput(name + ": " +
                       (reference.num_faces() == 0
                            ? std::string("the reference mesh has no faces")
                            : "all " + std::to_string(reference.num_faces()) +
                                  " faces of the reference mesh are degenerate (zero area)"));

  // Closed and consistently oriented: every directed edge has an opposite.
  {
    std::map<std::pair<uint32_t, uint32_t>, int64_t> balance;
    for (const Tri& t : in) {
      const uint32_t v[3] = {reference.corner(t.face, 0), reference.corner(t.face, 1),
                             reference.corner(t.face, 2)};
      for (int k = 0; k < 3; ++k) {
        uint32_t a = v[k], b = v[(k + 1) % 3];
        if (a < b) ++balance[{a, b}];
        else --balance[{b, a}];
      }
    }
    m.closed = std::all_of(balance.begin(), balance.end(), [](const auto& e) { return e.second == 0; });
  }

  // Winding-number BVH; the used triangles are stored in its leaf order.
  std::vector<uint32_t> order(in.size());
  for (uint32_t i = 0; i < order.size(); ++i) order[i] = i;
  m.nodes.reserve(2 * in.size() / std::max(1, m.opts.leaf_size) + 2);
  m.build_node(0, static_cast<uint32_t>(in.size()), order, in);
  m.tris.reserve(in.size());
  for (uint32_t i : order) m.tris.push_back(in[i]);

  // AABB tree with its kd-tree for distance queries, built now so that the
  // const queries never build anything (thread safety).
  m.cgal_tris.reserve(m.tris.size());
  for (const Tri& t : m.tris) m.cgal_tris.emplace_back(to_cgal(t.a), to_cgal(t.b), to_cgal(t.c));
  m.tree.insert(m.cgal_tris.cbegin(), m.cgal_tris.cend());
  m.tree.build();
  m.tree.accelerate_distance_queries();
  (void)m.tree.closest_point(to_cgal(m.tris[0].a));
}

MeshDistanceField::~MeshDistanceField() = default;
MeshDistanceField::MeshDistanceField(MeshDistanceField&&) noexcept = default;
MeshDistanceField& MeshDistanceField::operator=(MeshDistanceField&&) noexcept = default;

MeshClosestPoint MeshDistanceField::closest_point(Vec3 p) const {
  MeshClosestPoint r;
  if (!is_finite(p)) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    r.point = {nan, nan, nan};
    r.distance = nan;
    return r;
  }
  const auto [q, it] = impl_->tree.closest_point_and_primitive(to_cgal(p));
  r.point = from_cgal(q);
  r.face = impl_->tris[static_cast<size_t>(it - impl_->cgal_tris.cbegin())].face;
  r.distance = norm(p - r.point);
  return r;
}

double MeshDistanceField::winding_number(Vec3 p) const { return impl_->winding(p); }
double MeshDistanceField::winding_number_exact(Vec3 p) const { return impl_->exact(p); }

void MeshDistanceField::evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                                 std::span<double> values, std::span<Vec3> gradients) const {
  if (values.size() != points.size() || gradients.size() != points.size() ||
      (!faces.empty() && faces.size() != points.size()))
    throw InvalidInput("mesh distance field: span sizes disagree (" + std::to_string(points.size()) +
                       " points, " + std::to_string(faces.size()) + " faces, " +
                       std::to_string(values.size()) + " values, " +
                       std::to_string(gradients.size()) + " gradients)");
  const Impl& m = *impl_;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (size_t i = 0; i < points.size(); ++i) {
    const Vec3 p = points[i];
    if (!is_finite(p)) {
      values[i] = nan;
      gradients[i] = {nan, nan, nan};
      continue;
    }
    const auto [cq, it] = m.tree.closest_point_and_primitive(to_cgal(p));
    const Vec3 q = from_cgal(cq);
    const Vec3 diff = p - q;
    const double dist = norm(diff);
    if (dist == 0) {
      values[i] = 0;
      gradients[i] = m.tris[static_cast<size_t>(it - m.cgal_tris.cbegin())].normal;
      continue;
    }
    const double sign = m.opts.signed_distance && m.winding(p) > 0.5 ? -1.0 : 1.0;
    values[i] = sign * dist;
    gradients[i] = (sign / dist) * diff;
  }
}

std::optional<Interval> MeshDistanceField::range(const Box3& box) const {
  const Vec3 c = 0.5 * (box.lo + box.hi);
  const double r = 0.5 * norm(box.hi - box.lo);
  if (!is_finite(c) || !std::isfinite(r)) return std::nullopt;
  double v;
  Vec3 g;
  evaluate({&c, 1}, {}, {&v, 1}, {&g, 1});
  // A few ulps of slack for the rounding of v and r.
  const double slack = 1e-12 * (std::abs(v) + r) + std::numeric_limits<double>::denorm_min();
  if (!impl_->opts.signed_distance) return Interval{std::max(0.0, v - r - slack), v + r + slack};
  if (impl_->closed) return Interval{v - r - slack, v + r + slack};
  const double a = std::abs(v) + r + slack;
  return Interval{-a, a};
}

std::string MeshDistanceField::description() const {
  const Impl& m = *impl_;
  return std::string(m.opts.signed_distance ? "signed" : "unsigned") + " distance to " +
         (m.opts.name.empty() ? std::string("reference mesh") : m.opts.name) + " (" +
         std::to_string(m.tris.size()) + " faces)";
}

size_t MeshDistanceField::num_faces() const { return impl_->tris.size(); }
size_t MeshDistanceField::degenerate_faces() const { return impl_->degenerate; }
bool MeshDistanceField::closed() const { return impl_->closed; }
const MeshDistanceOptions& MeshDistanceField::options() const { return impl_->opts; }

std::unique_ptr<MeshDistanceField> load_mesh_distance_field(const std::string& path,
                                                            MeshDistanceOptions opts) {
  if (opts.name.empty()) opts.name = path;
  TriangleMesh mesh;
  try {
    mesh = read_mesh(path);
  } catch (const IoError& e) {
    throw IoError(std::string("cannot load reference mesh: ") + e.what());
  } catch (const InvalidInput& e) {
    throw InvalidInput(std::string("cannot load reference mesh: ") + e.what());
  }
  return std::make_unique<MeshDistanceField>(mesh, std::move(opts));
}

}  // namespace isoslice
