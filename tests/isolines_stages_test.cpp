// Known answers of the extraction's stages one at a time, through the private
// stage header (core/isolines/stages.h); tests/isolines_test.cpp checks the
// whole pipeline.
#include "core/isolines/stages.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/fields/builtins.h"
#include "core/shapes.h"

namespace isoslice::isolines_detail {
namespace {

// An extraction set up as extract_isolines sets it up, up to its samples
// (step 1). The mesh, field and options must outlive it.
struct Sampled {
  IsolineStats st;
  Extraction ex;
  FaceSamples fs;
  Sampled(const TriangleMesh& mesh, const Field& field, const std::vector<double>& isovalues,
          const IsolineOptions& opts)
      : ex(mesh, field, opts) {
    set_up_extraction(ex, st);
    build_topology(ex, st);
    fs = take_samples(ex, isovalues, st);
  }
};

// The triangle (0,0,0), (1,0,0), (0,1,0), counter-clockwise from +z.
TriangleMesh unit_triangle() {
  TriangleMesh m;
  m.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  m.triangles = {0, 1, 2};
  return m;
}

uint32_t vertex_at(const TriangleMesh& mesh, Vec3 p) {
  for (uint32_t v = 0; v < mesh.num_vertices(); ++v)
    if (norm(mesh.vertex(v) - p) < 1e-12) return v;
  ADD_FAILURE() << "no vertex at (" << p.x << ", " << p.y << ", " << p.z << ")";
  return kNone;
}

bool has_crossing_at(const IsoCrossings& cr, Vec3 p, double tol) {
  for (const Crossing& x : cr.crossings)
    if (norm(x.position - p) <= tol) return true;
  return false;
}

TEST(IsolineStages, HermiteTurningPointOfAParabolaIsItsApex) {
  // f(u) = u (1 - u): f(0) = f(1) = 0, f'(0) = 1, f'(1) = -1; the cubic
  // interpolant is the parabola itself, with its apex at u = 1/2, f = 1/4.
  double value = 0;
  EXPECT_DOUBLE_EQ(hermite_turning_point(0, 0, 1, -1, value), 0.5);
  EXPECT_DOUBLE_EQ(value, 0.25);
}

TEST(IsolineStages, VertexExactlyAtTheIsovalueIsOneCrossingSharedByItsFaces) {
  // f = x - 0.3 y on [-1,1]^2 in 2x2 cells, whose diagonals run along
  // y = x: the line f = 0 passes through the centre vertex and no other,
  // along no edge, and leaves the square through the top and bottom edges.
  const TriangleMesh grid = make_grid(-1, -1, 1, 1, 2, 2);
  const auto field = make_expression_field("x - 0.3*y");
  const IsolineOptions opts;
  Sampled s(grid, *field, {0.0}, opts);
  const IsoCrossings cr = find_crossings(s.ex, 0.0);

  const uint32_t centre = vertex_at(grid, {0, 0, 0});
  ASSERT_EQ(cr.vertices_at_c, std::vector<uint32_t>{centre});
  ASSERT_EQ(cr.crossings.size(), 3u);
  EXPECT_EQ(cr.vertex_crossing(centre), 0u);
  EXPECT_EQ(cr.crossings[0].edge, kNone);
  EXPECT_EQ(cr.crossings[0].vertex, centre);
  EXPECT_EQ(cr.crossings[0].position, grid.vertex(centre));
  // Every other crossing is on an edge away from the centre (a sample at c
  // is no sign change), on the line: f is linear along the edge.
  for (size_t i = 1; i < cr.crossings.size(); ++i) {
    const Crossing& x = cr.crossings[i];
    ASSERT_NE(x.edge, kNone);
    const Edge e = s.ex.edge(x.edge);
    EXPECT_NE(e.v0, centre);
    EXPECT_NE(e.v1, centre);
    EXPECT_NEAR(x.position.x - 0.3 * x.position.y, 0, 1e-12);
    EXPECT_GT(x.t, 0);
    EXPECT_LT(x.t, 1);
  }
  EXPECT_TRUE(has_crossing_at(cr, {0.3, 1, 0}, 1e-12));
  EXPECT_TRUE(has_crossing_at(cr, {-0.3, -1, 0}, 1e-12));

  // Every face around the centre sees it as that one crossing; the curve
  // enters one face there and leaves the other.
  FaceWork w;
  int faces_around = 0, starts = 0, ends = 0;
  for (size_t f = 0; f < grid.num_faces(); ++f) {
    build_boundary(s.ex, cr, f, 0.0, w);
    for (const BoundaryItem& it : w.items)
      if (it.sample == centre) {
        ++faces_around;
        EXPECT_EQ(it.sign, 0);
        EXPECT_EQ(it.crossing, 0u);
      }
    for (const Event& e : w.events)
      if (e.crossing == 0) (e.start ? starts : ends) += 1;
  }
  EXPECT_EQ(faces_around, 6);
  EXPECT_EQ(starts, 1);
  EXPECT_EQ(ends, 1);
}

TEST(IsolineStages, SiteRadiiOfAUnitLinearFieldAreTheDistancesToTheLine) {
  // f = x, |grad f| = 1: Eq. 4 gives every site its distance |x - c| to the
  // line x = c, which the nearest site across it cannot undercut.
  const TriangleMesh tri = unit_triangle();
  const auto field = make_expression_field("x");
  const IsolineOptions opts;
  const double c = 0.3;
  Sampled s(tri, *field, {c}, opts);
  const IsoCrossings cr = find_crossings(s.ex, c);
  FaceWork w;
  build_boundary(s.ex, cr, 0, c, w);
  const FaceFrame fr = face_frame(tri, 0);
  std::vector<Vec2> pos2;
  for (uint32_t item : w.site_item) pos2.push_back(fr.to2d(w.items[item].pos));
  std::vector<double> radius;
  site_radii(s.ex, fr, w, c, pos2, radius);
  ASSERT_EQ(radius.size(), w.site_item.size());
  ASSERT_GT(radius.size(), 20u);  // 3 corners and 10 samples on each edge
  for (size_t i = 0; i < radius.size(); ++i)
    EXPECT_NEAR(radius[i], std::abs(w.items[w.site_item[i]].pos.x - c), 1e-12) << "site " << i;
}

TEST(IsolineStages, PowerFaceOfALinearFieldIsTheSegmentBetweenItsTwoCrossings) {
  // f = x, c = 0.3 in the unit triangle: the isoline is the segment from
  // (0.3, 0.7) on the hypotenuse to (0.3, 0) on the bottom edge, in that
  // direction (f > c on its left seen from +z).
  const TriangleMesh tri = unit_triangle();
  const auto field = make_expression_field("x");
  const IsolineOptions opts;
  const double c = 0.3;
  Sampled s(tri, *field, {c}, opts);
  const IsoCrossings cr = find_crossings(s.ex, c);
  ASSERT_EQ(cr.crossings.size(), 2u);
  EXPECT_TRUE(cr.vertices_at_c.empty());

  FaceWork w;
  FaceResult out;
  power_face(s.ex, cr, 0, c, 0, {}, w, out);
  ASSERT_EQ(out.pieces.size(), 1u);
  CurvePiece& p = out.pieces[0];
  EXPECT_EQ(p.face, 0u);
  ASSERT_NE(p.begin, kNone);
  ASSERT_NE(p.end, kNone);
  const Vec3 top{0.3, 0.7, 0}, bottom{0.3, 0, 0};
  EXPECT_LT(norm(cr.crossings[p.begin].position - top), 1e-12);
  EXPECT_LT(norm(cr.crossings[p.end].position - bottom), 1e-12);
  // Every site's circle touches the line here (Eq. 4, |grad f| = 1), and
  // the diagram's chain lies on it before any refinement: only the 1e-9
  // bulge that keeps the boundary sites convex moves its vertices off it.
  ASSERT_FALSE(p.interior.empty());
  double last_y = top.y;
  for (Vec3 q : p.interior) {
    EXPECT_NEAR(q.x, c, 1e-8);
    EXPECT_LT(q.y, last_y);
    last_y = q.y;
  }
  EXPECT_GT(last_y, bottom.y);

  // Refinement (Eq. 6) puts them exactly on it: one Newton step is exact.
  std::vector<CurvePiece> pieces{p};
  EXPECT_EQ(refine_pieces(s.ex, pieces, cr.crossings, c), 0u);
  ASSERT_FALSE(pieces[0].interior.empty());
  last_y = top.y;
  for (Vec3 q : pieces[0].interior) {
    EXPECT_NEAR(q.x, c, 1e-12);
    EXPECT_EQ(q.z, 0);
    EXPECT_LT(q.y, last_y);
    last_y = q.y;
  }
  EXPECT_GT(last_y, bottom.y);
}

TEST(IsolineStages, TangentsThroughTwoPointsMeetAtTheirIntersection) {
  // The lines x + y = 0.2 (through (0, 0.2), normal (1, 1)) and
  // x - y = 0.2 (through (0, -0.2), normal (1, -1)) meet at (0.2, 0).
  Vec2 x{};
  ASSERT_TRUE(tangent_intersection({0, 0.2}, {1, 1}, {0, -0.2}, {1, -1}, x));
  EXPECT_NEAR(x.x, 0.2, 1e-15);
  EXPECT_NEAR(x.y, 0, 1e-15);
  // Parallel tangents do not meet.
  EXPECT_FALSE(tangent_intersection({0, 0.2}, {1, 1}, {0, -0.2}, {2, 2}, x));
}

TEST(IsolineStages, CornerIsPlacedWhereItsTwoBranchesMeet) {
  // f = max(x + y, x - y) = x + |y|: f = 0.2 is two lines meeting at a right
  // angle at (0.2, 0). From one point on each branch, Eq. 7 finds the corner.
  TriangleMesh tri;
  tri.positions = {-1, -1, 0, 1, -1, 0, 0, 1.5, 0};
  tri.triangles = {0, 1, 2};
  const auto field = make_expression_field("max(x + y, x - y)");
  const IsolineOptions opts;
  const double c = 0.2;
  Sampled s(tri, *field, {c}, opts);
  const double cos_limit = std::cos(opts.corner_angle_degrees * M_PI / 180.0);
  const CornerPlacement cp = place_corner(s.ex, 0, c, {0, 0.2, 0}, {0, -0.2, 0}, cos_limit);
  ASSERT_TRUE(cp.found);
  EXPECT_TRUE(cp.singular);  // a right angle is sharper than 35 degrees
  // The branches are straight, so their tangents meet at the corner at once.
  EXPECT_NEAR(cp.corner.x, 0.2, 1e-12);
  EXPECT_NEAR(cp.corner.y, 0, 1e-12);
  EXPECT_EQ(cp.corner.z, 0);
  // The branch points that led there stay on their own branch.
  EXPECT_FALSE(cp.branch_a.empty());
  EXPECT_FALSE(cp.branch_b.empty());
  for (Vec3 q : cp.branch_a) {
    EXPECT_NEAR(q.x + q.y, c, 1e-9);
    EXPECT_GT(q.y, 0);
  }
  for (Vec3 q : cp.branch_b) {
    EXPECT_NEAR(q.x - q.y, c, 1e-9);
    EXPECT_LT(q.y, 0);
  }
}

TEST(IsolineStages, EdgesAtTheIsovalueBecomePiecesAlongThem) {
  // f = x at c = 0 on [-1,1]^2 in 2x2 cells: the two edges on x = 0 are at
  // c between f < 0 and f > 0. Each becomes a piece along it, running down
  // (-y) so that f > c is on its left seen from +z.
  const TriangleMesh grid = make_grid(-1, -1, 1, 1, 2, 2);
  const auto field = make_expression_field("x");
  const IsolineOptions opts;
  Sampled s(grid, *field, {0.0}, opts);
  const IsoCrossings cr = find_crossings(s.ex, 0.0);
  ASSERT_EQ(cr.vertices_at_c.size(), 3u);
  std::vector<CurvePiece> pieces;
  zero_edge_pieces(s.ex, cr, 0.0, 0, pieces);
  ASSERT_EQ(pieces.size(), 2u);
  std::vector<std::pair<Vec3, Vec3>> runs;
  for (const CurvePiece& p : pieces) {
    EXPECT_EQ(p.face, kNone);
    EXPECT_TRUE(p.interior.empty());
    const Edge e = s.ex.edge(p.edge);
    const Vec3 from = cr.crossings[p.begin].position, to = cr.crossings[p.end].position;
    EXPECT_EQ(from.x, 0);
    EXPECT_EQ(to.x, 0);
    EXPECT_EQ(from.y - to.y, 1);  // one cell down
    // The piece runs along its own edge.
    EXPECT_TRUE((cr.crossings[p.begin].vertex == e.v0 && cr.crossings[p.end].vertex == e.v1) ||
                (cr.crossings[p.begin].vertex == e.v1 && cr.crossings[p.end].vertex == e.v0));
    runs.emplace_back(from, to);
  }
  EXPECT_NE(runs[0].first.y, runs[1].first.y);
}

}  // namespace
}  // namespace isoslice::isolines_detail
