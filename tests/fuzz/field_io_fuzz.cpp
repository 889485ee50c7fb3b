// libFuzzer target for the readers of field data files:
//  - vertex values (core/fields/vertex_values.h parse_vertex_values),
//  - geodesic sources (core/fields/geodesic.h parse_geodesic_sources), then
//    the exact geodesic field on an octahedron from them,
//  - point clouds (core/fields/point_cloud_distance.h parse_point_cloud,
//    .xyz, .ply, .obj, .off), then the distance field,
//  - grids (core/fields/grid.h read_grid: the isoslice .grid header and NRRD
//    .nrrd/.nhdr with attached or detached raw data), then the grid field.
// Input: byte 0 picks the reader (low 3 bits, modulo 6) and its variant
// (high bits); the rest is the file. For a grid, two bytes give the length
// of the header file, which is written to the scratch directory, and the
// bytes after it become the data file "d.raw" next to it (the header names
// it or attaches its own data).
// Malformed input must be rejected with InvalidInput (IoError too for a
// grid: a data file it names that does not exist); any other exception, a
// crash or a sanitizer report is a finding. What parses must satisfy:
// vertex values: exactly `expected` finite values; geodesic: distance 0 at
// a source vertex, finite and >= 0 everywhere on the (connected) mesh;
// point cloud: finite points, and the field equals the brute-force nearest
// distance; grid: valid (validate_grid), and range() of the grid box
// contains every value found in it.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "core/errors.h"
#include "core/fields/geodesic.h"
#include "core/fields/grid.h"
#include "core/fields/point_cloud_distance.h"
#include "core/fields/vertex_values.h"
#include "core/mesh.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

using isoslice::Box3;
using isoslice::InvalidInput;
using isoslice::Vec3;
using isoslice::fuzz::fail;

constexpr const char* kTarget = "field_io_fuzz";

void vertex_values(uint8_t variant, isoslice::fuzz::Bytes& in) {
  const size_t expected = in.u8();
  std::vector<double> values;
  try {
    values = isoslice::parse_vertex_values(in.rest(), expected, "fuzz.txt");
  } catch (const InvalidInput&) {
    return;
  }
  (void)variant;
  if (values.size() != expected) fail(kTarget, "vertex values: %zu values for %zu expected", values.size(), expected);
  for (double v : values)
    if (!std::isfinite(v)) fail(kTarget, "vertex values: a non-finite value was accepted");
}

// A closed, consistently oriented octahedron: every vertex reaches every other.
isoslice::TriangleMesh octahedron() {
  isoslice::TriangleMesh m;
  m.positions = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
  m.triangles = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  return m;
}

void geodesic_sources(uint8_t variant, isoslice::fuzz::Bytes& in) {
  std::vector<isoslice::GeodesicSource> sources;
  try {
    sources = isoslice::parse_geodesic_sources(in.rest());
  } catch (const InvalidInput&) {
    return;
  }
  if (sources.empty()) fail(kTarget, "geodesic sources: an empty list was accepted");
  if (sources.size() > 64) return;  // the field's cost grows with the sources
  static const isoslice::TriangleMesh mesh = octahedron();
  isoslice::GeodesicOptions opts;
  if (variant & 1) opts.method = isoslice::GeodesicOptions::Method::heat;
  std::unique_ptr<isoslice::GeodesicDistanceField> field;
  try {
    field = std::make_unique<isoslice::GeodesicDistanceField>(mesh, sources, opts);
  } catch (const InvalidInput&) {
    return;  // ids out of range, bad barycentric coordinates, ...
  }
  const std::vector<double>& d = field->vertex_distances();
  if (d.size() != mesh.num_vertices()) fail(kTarget, "geodesic: %zu vertex distances", d.size());
  for (double v : d)
    if (!std::isfinite(v) || v < 0) fail(kTarget, "geodesic: vertex distance %g on a connected mesh", v);
  for (const isoslice::GeodesicSource& s : sources)
    if (s.kind == isoslice::GeodesicSource::Kind::vertex && d[s.vertex] != 0)
      fail(kTarget, "geodesic: source vertex %u has distance %g", s.vertex, d[s.vertex]);
}

void point_cloud(uint8_t variant, isoslice::fuzz::Bytes& in) {
  static const char* const kFormats[] = {"xyz", "ply", "obj", "off"};
  const char* format = kFormats[variant % 4];
  std::vector<Vec3> points;
  try {
    points = isoslice::parse_point_cloud(in.rest(), format, std::string("fuzz.") + format);
  } catch (const InvalidInput&) {
    return;
  }
  if (points.empty()) fail(kTarget, "point cloud: no points accepted");
  for (const Vec3& p : points)
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      fail(kTarget, "point cloud: a non-finite point was accepted");
  std::unique_ptr<isoslice::PointCloudDistanceField> made;
  try {
    made = std::make_unique<isoslice::PointCloudDistanceField>(points);
  } catch (const InvalidInput&) {
    return;  // a coordinate beyond +-1e30, which the reader accepts but the field refuses
  }
  const isoslice::PointCloudDistanceField& field = *made;
  const Vec3 queries[] = {{0, 0, 0}, {1, 2, 3}, {-0.5, 0.25, 7}, points[0], points[points.size() / 2]};
  std::vector<Vec3> q(std::begin(queries), std::end(queries));
  std::vector<double> values(q.size());
  std::vector<Vec3> grads(q.size());
  field.evaluate(q, {}, values, grads);
  for (size_t i = 0; i < q.size(); ++i) {
    double best = INFINITY;
    for (const Vec3& p : points) best = std::min(best, norm(q[i] - p));
    // The tree and the brute force compute the same distance to the same
    // (or an equidistant) point: equal up to rounding.
    if (!(std::abs(values[i] - best) <= 1e-12 * std::max(1.0, best)))
      fail(kTarget, "point cloud: distance %.17g, brute force %.17g", values[i], best);
  }
}

void grid(uint8_t kind, uint8_t variant, isoslice::fuzz::Bytes& in) {
  static const char* const kExt[] = {"grid", "nrrd", "nhdr"};
  const size_t header_len = in.u16();
  const std::string_view header = in.take(header_len);
  // The header names its data file: keep it inside the scratch directory.
  if (header.find('/') != std::string_view::npos) return;
  const std::string path = isoslice::fuzz::write_scratch(std::string("g.") + kExt[kind], header);
  isoslice::fuzz::write_scratch("d.raw", in.rest());
  isoslice::Grid3 g;
  try {
    g = isoslice::read_grid(path);
  } catch (const InvalidInput&) {
    return;
  } catch (const isoslice::IoError&) {
    return;  // a data file that is not there, a directory, ...
  }
  try {
    isoslice::validate_grid(g);
  } catch (const InvalidInput& e) {
    fail(kTarget, "read_grid returned an invalid grid: %s", e.what());
  }
  isoslice::GridOptions opts;
  if (variant & 1) opts.interpolation = isoslice::GridOptions::Interpolation::trilinear;
  if (variant & 2) opts.outside = isoslice::GridOptions::Outside::nan;
  const Box3 box = g.box();
  isoslice::GridField field(std::move(g), opts);
  const std::optional<isoslice::Interval> r = field.range(box);
  std::vector<Vec3> pts;
  for (int i = 0; i < 64; ++i) {
    const double t[3] = {(i % 4) / 3.0, (i / 4 % 4) / 3.0, (i / 16) / 3.0};
    pts.push_back({box.lo.x + t[0] * (box.hi.x - box.lo.x), box.lo.y + t[1] * (box.hi.y - box.lo.y),
                   box.lo.z + t[2] * (box.hi.z - box.lo.z)});
  }
  std::vector<double> values(pts.size());
  std::vector<Vec3> grads(pts.size());
  field.evaluate(pts, {}, values, grads);
  for (size_t i = 0; i < pts.size(); ++i) {
    if (!std::isfinite(values[i])) continue;
    if (!r) fail(kTarget, "grid: no range over the grid box, but value %g in it", values[i]);
    if (!r->contains(values[i]))
      fail(kTarget, "grid: range [%.17g, %.17g] of the grid box misses value %.17g at point %zu", r->lo,
           r->hi, values[i], i);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  isoslice::fuzz::Bytes in(data, size);
  const uint8_t selector = in.u8();
  const uint8_t variant = selector >> 3;
  switch ((selector & 7) % 6) {
    case 0: vertex_values(variant, in); break;
    case 1: geodesic_sources(variant, in); break;
    case 2: point_cloud(variant, in); break;
    default: grid(static_cast<uint8_t>((selector & 7) % 6 - 3), variant, in); break;
  }
  return 0;
}
