#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <cstring>
#include <thread>

namespace isoslice::test {

void expect_concurrent_evaluation_identical(const Field& field, std::span<const Vec3> points,
                                            std::span<const uint32_t> faces, int threads) {
  const size_t n = points.size();
  std::vector<double> values(n);
  std::vector<Vec3> gradients(n);
  field.evaluate(points, faces, values, gradients);
  std::vector<std::vector<double>> v(threads, std::vector<double>(n));
  std::vector<std::vector<Vec3>> g(threads, std::vector<Vec3>(n));
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back([&, t] { field.evaluate(points, faces, v[t], g[t]); });
  for (std::thread& t : pool) t.join();
  for (int t = 0; t < threads; ++t) {
    EXPECT_EQ(std::memcmp(v[t].data(), values.data(), n * sizeof(double)), 0) << "values of thread " << t;
    EXPECT_EQ(std::memcmp(g[t].data(), gradients.data(), n * sizeof(Vec3)), 0) << "gradients of thread " << t;
  }
}

}  // namespace isoslice::test
