// Unsigned distance to a point cloud with a CGAL k-d tree; .xyz and PLY readers.
#include "core/fields/point_cloud_distance.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>

#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

#include "core/errors.h"
#include "core/mesh.h"
#include "core/mesh_io.h"

namespace isoslice {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using CgalPoint = Kernel::Point_3;
using SearchTraits = CGAL::Search_traits_3<Kernel>;
using Search = CGAL::Orthogonal_k_neighbor_search<SearchTraits>;
using KdTree = Search::Tree;
using Splitter = Search::Splitter;

std::string coords(Vec3 p) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "(%.17g, %.17g, %.17g)", p.x, p.y, p.z);
  return buf;
}

std::string lower_ext(std::string_view format) {
  std::string ext(format);
  if (!ext.empty() && ext[0] == '.') ext.erase(0, 1);
  for (char& ch : ext) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return ext;
}

std::string extension_of(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  const size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  return lower_ext(std::string_view(path).substr(dot + 1));
}

bool is_blank(char ch) { return ch == ' ' || ch == '\t' || ch == '\r' || ch == ','; }

/// Parses a double at [p, end), accepting from_chars' syntax plus a leading '+'.
bool parse_number(const char*& p, const char* end, double& out) {
  if (p < end && *p == '+') ++p;
  auto [ptr, ec] = std::from_chars(p, end, out);
  if (ec == std::errc::result_out_of_range) {
    // Overflow or underflow: let strtod decide (inf or a denormal/0).
    std::string tok(p, ptr);
    out = std::strtod(tok.c_str(), nullptr);
  } else if (ec != std::errc()) {
    return false;
  }
  if (ptr < end && !is_blank(*ptr) && *ptr != '#') return false;  // "1.5abc"
  p = ptr;
  return true;
}

std::vector<Vec3> parse_xyz(std::string_view data, const std::string& name) {
  std::vector<Vec3> pts;
  size_t line = 0;
  size_t pos = 0;
  while (pos < data.size()) {
    ++line;
    size_t eol = data.find('\n', pos);
    if (eol == std::string_view::npos) eol = data.size();
    const char* p = data.data() + pos;
    const char* end = data.data() + eol;
    pos = eol + 1;
    if (const void* hash = std::memchr(p, '#', static_cast<size_t>(end - p)))
      end = static_cast<const char*>(hash);
    while (p < end && is_blank(*p)) ++p;
    if (p == end || (end - p >= 2 && p[0] == '/' && p[1] == '/')) continue;
    double v[3];
    for (int k = 0; k < 3; ++k) {
      while (p < end && is_blank(*p)) ++p;
      if (p == end || !parse_number(p, end, v[k])) {
        std::string_view text(data.data() + (p - data.data()),
                              std::min<size_t>(static_cast<size_t>(end - p), 24));
        throw InvalidInput(name + ":" + std::to_string(line) + ": expected x y z, " +
                           (p == end ? std::string("found only ") + std::to_string(k) + " number" +
                                           (k == 1 ? "" : "s")
                                     : "found '" + std::string(text) + "'"));
      }
    }
    const Vec3 q{v[0], v[1], v[2]};
    if (!is_finite(q))
      throw InvalidInput(name + ": point " + std::to_string(pts.size()) + " (line " +
                         std::to_string(line) + ") has a non-finite coordinate " + coords(q));
    pts.push_back(q);
  }
  return pts;
}

std::string read_file(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) throw IoError("cannot open " + path + ": " + std::strerror(errno));
  struct stat st;
  if (::fstat(fileno(f), &st) == 0 && S_ISDIR(st.st_mode)) {
    std::fclose(f);
    throw IoError("cannot read " + path + ": " + std::strerror(EISDIR));
  }
  std::string data;
  char chunk[1 << 16];
  for (;;) {
    const size_t got = std::fread(chunk, 1, sizeof chunk, f);
    data.append(chunk, got);
    if (got < sizeof chunk) break;
  }
  const bool bad = std::ferror(f) != 0;
  const int err = errno;
  std::fclose(f);
  if (bad) throw IoError("cannot read " + path + ": " + std::strerror(err));
  return data;
}

}  // namespace

std::vector<Vec3> parse_point_cloud(std::string_view data, std::string_view format,
                                    const std::string& name) {
  const std::string ext = lower_ext(format);
  std::vector<Vec3> pts;
  if (ext == "xyz") {
    pts = parse_xyz(data, name);
  } else if (ext == "ply" || ext == "obj" || ext == "off") {
    // The mesh readers accept vertex-only files and reject non-finite
    // coordinates naming the vertex ("vertex 12 has a non-finite coordinate").
    TriangleMesh mesh = parse_mesh(data, ext, name);
    pts.reserve(mesh.num_vertices());
    for (size_t v = 0; v < mesh.num_vertices(); ++v) pts.push_back(mesh.vertex(v));
  } else {
    throw InvalidInput(name + ": unsupported point cloud format '" + std::string(format) +
                       "' (supported: .xyz, .ply, .obj, .off)");
  }
  if (pts.empty()) throw InvalidInput(name + ": the point cloud has no points");
  return pts;
}

std::vector<Vec3> read_point_cloud(const std::string& path) {
  const std::string ext = extension_of(path);
  if (ext != "xyz" && ext != "ply" && ext != "obj" && ext != "off")
    throw InvalidInput(path + ": unsupported point cloud file extension" +
                       (ext.empty() ? std::string() : " '." + ext + "'") +
                       " (supported: .xyz, .ply, .obj, .off)");
  return parse_point_cloud(read_file(path), ext, path);
}

struct PointCloudDistanceField::Impl {
  PointCloudDistanceOptions opts;
  std::vector<CgalPoint> points;
  KdTree tree;
  explicit Impl(const PointCloudDistanceOptions& o) : opts(o), tree(Splitter(o.bucket_size)) {}

  /// Nearest point, or nullptr if p is not finite.
  bool nearest(Vec3 p, Vec3& q) const {
    if (!is_finite(p)) return false;
    Search search(tree, CgalPoint(p.x, p.y, p.z), 1);
    const CgalPoint c = search.begin()->first;  // copy: the iterator is a temporary
    q = {c.x(), c.y(), c.z()};
    return true;
  }
};

PointCloudDistanceField::PointCloudDistanceField(std::vector<Vec3> points,
                                                 PointCloudDistanceOptions opts) {
  const std::string name = opts.name.empty() ? std::string("point cloud") : opts.name;
  if (opts.bucket_size < 1)
    throw InvalidInput(name + ": bucket_size must be >= 1 (got " + std::to_string(opts.bucket_size) + ")");
  if (points.empty()) throw InvalidInput(name + ": the point cloud has no points");
  for (size_t i = 0; i < points.size(); ++i)
    if (!is_finite(points[i]))
      throw InvalidInput(name + ": point " + std::to_string(i) + " has a non-finite coordinate " +
                         coords(points[i]));
    else if (std::max({std::abs(points[i].x), std::abs(points[i].y), std::abs(points[i].z)}) >
             kMaxGeometricCoordinate)
      throw InvalidInput(name + ": point " + std::to_string(i) + " has a coordinate beyond +-1e30 " +
                         coords(points[i]) + " (the k-d tree's distances would overflow)");
  impl_ = std::make_unique<Impl>(opts);
  impl_->points.reserve(points.size());
  for (Vec3 p : points) impl_->points.emplace_back(p.x, p.y, p.z);
  impl_->tree.insert(impl_->points.begin(), impl_->points.end());
  // Build now: the const searches must never trigger the lazy build.
  impl_->tree.build();
}

PointCloudDistanceField::~PointCloudDistanceField() = default;
PointCloudDistanceField::PointCloudDistanceField(PointCloudDistanceField&&) noexcept = default;
PointCloudDistanceField& PointCloudDistanceField::operator=(PointCloudDistanceField&&) noexcept = default;

void PointCloudDistanceField::evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                                       std::span<double> values, std::span<Vec3> gradients) const {
  if (values.size() != points.size() || gradients.size() != points.size() ||
      (!faces.empty() && faces.size() != points.size()))
    throw InvalidInput("point cloud distance field: span sizes disagree (" +
                       std::to_string(points.size()) + " points, " + std::to_string(faces.size()) +
                       " faces, " + std::to_string(values.size()) + " values, " +
                       std::to_string(gradients.size()) + " gradients)");
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (size_t i = 0; i < points.size(); ++i) {
    Vec3 q;
    if (!impl_->nearest(points[i], q)) {
      values[i] = nan;
      gradients[i] = {nan, nan, nan};
      continue;
    }
    const Vec3 diff = points[i] - q;
    const double d = norm(diff);
    values[i] = d;
    gradients[i] = d > 0 ? (1 / d) * diff : Vec3{};
  }
}

std::optional<Interval> PointCloudDistanceField::range(const Box3& box) const {
  const Vec3 c = 0.5 * (box.lo + box.hi);
  const double r = 0.5 * norm(box.hi - box.lo);
  Vec3 q;
  if (!std::isfinite(r) || !impl_->nearest(c, q)) return std::nullopt;
  const double v = norm(c - q);
  const double slack = 1e-12 * (v + r) + std::numeric_limits<double>::denorm_min();
  return Interval{std::max(0.0, v - r - slack), v + r + slack};
}

std::string PointCloudDistanceField::description() const {
  return "distance to point cloud " + (impl_->opts.name.empty() ? std::string("(unnamed)") : impl_->opts.name) +
         " (" + std::to_string(impl_->points.size()) + " points)";
}

Vec3 PointCloudDistanceField::nearest(Vec3 p) const {
  Vec3 q;
  if (!impl_->nearest(p, q)) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    return {nan, nan, nan};
  }
  return q;
}

size_t PointCloudDistanceField::num_points() const { return impl_->points.size(); }

std::unique_ptr<PointCloudDistanceField> load_point_cloud_distance_field(
    const std::string& path, PointCloudDistanceOptions opts) {
  if (opts.name.empty()) opts.name = path;
  return std::make_unique<PointCloudDistanceField>(read_point_cloud(path), std::move(opts));
}

}  // namespace isoslice
