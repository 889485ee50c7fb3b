// Sharded extraction: shards over a partition of the faces merge into
// exactly (bit for bit) the unsharded result.
#include "core/shards.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "core/errors.h"
#include "core/fields/builtins.h"
#include "core/fields/vertex_values.h"
#include "core/isolines.h"
#include "core/mesh.h"
#include "core/shapes.h"

namespace isoslice {
namespace {

bool same(const Vec3& a, const Vec3& b) { return a.x == b.x && a.y == b.y && a.z == b.z; }

void expect_identical(const IsolineResult& a, const IsolineResult& b, const std::string& what) {
  ASSERT_EQ(a.polylines.size(), b.polylines.size()) << what;
  for (size_t i = 0; i < a.polylines.size(); ++i) {
    const Polyline &p = a.polylines[i], &q = b.polylines[i];
    ASSERT_EQ(p.iso, q.iso) << what << " polyline " << i;
    ASSERT_EQ(p.closed, q.closed) << what << " polyline " << i;
    ASSERT_EQ(p.faces, q.faces) << what << " polyline " << i;
    ASSERT_EQ(p.points.size(), q.points.size()) << what << " polyline " << i;
    for (size_t j = 0; j < p.points.size(); ++j)
      ASSERT_TRUE(same(p.points[j], q.points[j])) << what << " polyline " << i << " point " << j;
  }
  ASSERT_EQ(a.pieces.size(), b.pieces.size()) << what;
  for (size_t i = 0; i < a.pieces.size(); ++i) {
    EXPECT_EQ(a.pieces[i].face, b.pieces[i].face) << what << " piece " << i;
    EXPECT_EQ(a.pieces[i].iso, b.pieces[i].iso) << what << " piece " << i;
  }
  EXPECT_EQ(a.stats.crossed_faces, b.stats.crossed_faces) << what;
  EXPECT_EQ(a.stats.points, b.stats.points) << what;
}

void check_shards(const TriangleMesh& mesh, const Field& field, std::vector<double> isovalues,
                  IsolineOptions opts, const std::string& what) {
  const IsolineResult whole = extract_isolines(mesh, field, isovalues, opts);
  ASSERT_GT(whole.polylines.size(), 0u) << what;
  for (size_t n : {2, 3, 7}) {
    std::vector<IsolineResult> parts;
    for (auto [b, e] : shard_face_ranges(mesh.num_faces(), n)) {
      IsolineOptions o = opts;
      o.face_begin = b;
      o.face_end = e;
      parts.push_back(extract_isolines(mesh, field, isovalues, o));
      EXPECT_LT(parts.back().stats.crossed_faces, whole.stats.crossed_faces + 1);
    }
    expect_identical(merge_isoline_shards(std::move(parts)), whole,
                     what + " in " + std::to_string(n) + " shards");
  }
}

TEST(Shards, FaceRangesPartitionTheFaces) {
  auto r = shard_face_ranges(10, 3);
  ASSERT_EQ(r.size(), 3u);
  EXPECT_EQ(r[0].first, 0u);
  EXPECT_EQ(r[2].second, 10u);
  for (size_t k = 1; k < r.size(); ++k) EXPECT_EQ(r[k].first, r[k - 1].second);
  EXPECT_EQ(shard_face_ranges(2, 5).size(), 2u);
  EXPECT_EQ(shard_face_ranges(0, 3).size(), 1u);
}

TEST(Shards, TorusWithSeveralIsovaluesMergesExactly) {
  TriangleMesh mesh = make_torus(0.7, 0.25, 48, 24);
  auto field = make_expression_field("torus");
  check_shards(mesh, *field, {2, 3, 4}, {}, "torus");
}

TEST(Shards, CurvedFieldOnSphereMergesExactly) {
  TriangleMesh mesh = make_icosphere(4);
  auto field = make_expression_field("x^3 - 2*y*z + 0.3*sin(5*x)");
  check_shards(mesh, *field, {-0.2, 0.0, 0.35}, {}, "sphere");
}

TEST(Shards, VerticesAndEdgesAtTheIsovalueMergeExactly) {
  // f = x on a grid: c = 0 runs through vertices and along edges x = 0.
  TriangleMesh mesh = make_grid(-1, -1, 1, 1, 16, 16);
  auto field = make_expression_field("x");
  check_shards(mesh, *field, {0.0, 0.3}, {}, "grid");
}

TEST(Shards, PlmAndToleranceModeMergeExactly) {
  TriangleMesh mesh = make_icosphere(3);
  auto field = make_expression_field("bean");
  IsolineOptions plm;
  plm.method = IsolineMethod::plm;
  plm.plm_subdivisions = 4;
  check_shards(mesh, *field, {0.5}, plm, "plm");
  IsolineOptions tol;
  tol.tolerance = 1e-4;
  check_shards(mesh, *field, {0.5}, tol, "tolerance");
}

TEST(Shards, VertexValuesFieldMergesExactly) {
  TriangleMesh mesh = make_icosphere(3);
  std::vector<double> values(mesh.num_vertices());
  for (size_t v = 0; v < values.size(); ++v) values[v] = mesh.vertex(v).x * mesh.vertex(v).y + mesh.vertex(v).z;
  VertexValuesField field(mesh, values);
  check_shards(mesh, field, {0.1, 0.6}, {}, "vertex values");
}

TEST(Shards, DisagreeingShardsAreRejected) {
  TriangleMesh mesh = make_icosphere(2);
  auto field = make_expression_field("x");
  std::vector<IsolineResult> parts;
  parts.push_back(extract_isolines(mesh, *field, std::vector<double>{0.1}));
  parts.push_back(extract_isolines(mesh, *field, std::vector<double>{0.2}));
  EXPECT_THROW(merge_isoline_shards(std::move(parts)), InvalidInput);
  EXPECT_THROW(merge_isoline_shards({}), InvalidInput);
  IsolineOptions bad;
  bad.face_begin = 5;
  bad.face_end = 2;
  EXPECT_THROW(extract_isolines(mesh, *field, std::vector<double>{0.1}, bad), InvalidInput);
}

}  // namespace
}  // namespace isoslice
