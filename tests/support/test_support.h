// Helpers shared by the GoogleTest files (library isoslice_test_support).
#pragma once

#include <cstddef>
#include <cstdint>
#include <random>
#include <span>
#include <vector>

#include "core/field.h"
#include "core/mesh.h"
#include "core/vec.h"

namespace isoslice::test {

/// n points uniform in `box`, from Engine seeded with `seed` (each coordinate
/// drawn in x, y, z order, as std::uniform_real_distribution over the box's
/// side would give it).
template <class Engine = std::mt19937>
std::vector<Vec3> random_points(Box3 box, size_t n, uint64_t seed) {
  Engine rng(static_cast<typename Engine::result_type>(seed));
  std::uniform_real_distribution<double> ux(box.lo.x, box.hi.x), uy(box.lo.y, box.hi.y),
      uz(box.lo.z, box.hi.z);
  std::vector<Vec3> pts(n);
  for (Vec3& p : pts) {
    // Three statements: the order of the draws is fixed.
    p.x = ux(rng);
    p.y = uy(rng);
    p.z = uz(rng);
  }
  return pts;
}

/// The cube [-half, half]^3.
inline Box3 cube(double half) { return {{-half, -half, -half}, {half, half, half}}; }

/// Evaluates `field` at `points` (with `faces` as context, or none) on one
/// thread, then on `threads` threads at once, each over all the points, and
/// expects every value and gradient to be bit-identical to the first run.
void expect_concurrent_evaluation_identical(const Field& field, std::span<const Vec3> points,
                                            std::span<const uint32_t> faces = {}, int threads = 4);

}  // namespace isoslice::test
