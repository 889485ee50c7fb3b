// The piecewise-linear baseline: exact on linear fields, converging with K,
// and consistent with the power method's topology.
#include <gtest/gtest.h>

#include <cmath>

#include "core/fields/builtins.h"
#include "core/fields/expression.h"
#include "core/isolines.h"
#include "core/plm.h"
#include "core/shapes.h"

namespace isoslice {
namespace {

IsolineResult plm(const TriangleMesh& mesh, const std::string& expr, double c, int k) {
  IsolineOptions opts;
  opts.method = IsolineMethod::plm;
  opts.plm_subdivisions = k;
  auto f = make_expression_field(expr);
  return extract_isolines(mesh, *f, std::vector<double>{c}, opts);
}

TEST(Plm, LinearFieldIsContouredExactly) {
  TriangleMesh grid = make_grid(-1, -1, 1, 1, 9, 9);
  IsolineResult r = plm(grid, "0.3*x + 0.7*y", 0.1, 1);
  ASSERT_EQ(r.polylines.size(), 1u);
  EXPECT_LT(r.stats.e_max, 1e-14);
}

TEST(Plm, ErrorShrinksWithSubdivision) {
  TriangleMesh sphere = make_icosphere(2);
  double prev = INFINITY;
  for (int k : {1, 2, 4, 8}) {
    IsolineResult r = plm(sphere, "bean", 0.5, k);
    ASSERT_FALSE(r.polylines.empty());
    EXPECT_LT(r.stats.e_max, prev) << "K=" << k;
    prev = r.stats.e_max;
    for (const auto& pl : r.polylines) EXPECT_TRUE(pl.closed);
  }
}

TEST(Plm, SameComponentsAsPowerMethod) {
  TriangleMesh torus = make_torus(1.0, 0.4, 48, 24);
  auto f = make_expression_field("x");
  IsolineResult power = extract_isolines(torus, *f, std::vector<double>{0.2});
  IsolineResult lin = plm(torus, "x", 0.2, 3);
  EXPECT_EQ(power.polylines.size(), lin.polylines.size());
}

TEST(Plm, InteriorGridNodesAreStrictlyInside) {
  Vec3 corners[3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  std::vector<Vec3> nodes;
  plm_interior_nodes(5, corners, nodes);
  EXPECT_EQ(nodes.size(), plm_interior_node_count(5));
  for (Vec3 p : nodes) {
    EXPECT_GT(p.x, 0);
    EXPECT_GT(p.y, 0);
    EXPECT_LT(p.x + p.y, 1);
  }
}

TEST(Plm, InteriorLoopInsideOneFaceIsFoundWithSubdivision) {
  // A small circle entirely inside one big triangle: invisible at K = 1,
  // found as a closed loop on the K = 16 grid.
  TriangleMesh tri;
  tri.positions = {-1, -1, 0, 2, -1, 0, -1, 2, 0};
  tri.triangles = {0, 1, 2};
  EXPECT_TRUE(plm(tri, "x^2 + y^2", 0.04, 1).polylines.empty());
  IsolineResult r = plm(tri, "x^2 + y^2", 0.04, 16);
  ASSERT_EQ(r.polylines.size(), 1u);
  EXPECT_TRUE(r.polylines[0].closed);
}

}  // namespace
}  // namespace isoslice
