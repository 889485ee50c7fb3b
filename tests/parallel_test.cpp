// parallel_for: every index exactly once, exceptions and cancellation.
#include "core/parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <numeric>
#include <stdexcept>

#include "core/errors.h"

namespace isoslice {
namespace {

TEST(Parallel, EveryIndexIsVisitedExactlyOnce) {
  ThreadPool pool(3);
  for (size_t n : {0u, 1u, 7u, 1000u, 100003u}) {
    std::vector<std::atomic<int>> hits(n);
    parallel_for(
        n, [&](size_t b, size_t e) { for (size_t i = b; i < e; ++i) hits[i]++; },
        ParallelOptions{&pool, 0, 64, nullptr});
    for (size_t i = 0; i < n; ++i) ASSERT_EQ(hits[i].load(), 1) << "n=" << n << " i=" << i;
  }
}

TEST(Parallel, ChunkedSumsAreIdenticalForAnyThreadCount) {
  ThreadPool pool(4);
  const size_t n = 1 << 16, grain = 1000;
  std::vector<double> data(n);
  for (size_t i = 0; i < n; ++i) data[i] = 1.0 / (1.0 + i);
  auto chunk_sums = [&](unsigned threads) {
    std::vector<double> sums((n + grain - 1) / grain, 0.0);
    parallel_for(
        n,
        [&](size_t b, size_t e) {
          double s = 0;
          for (size_t i = b; i < e; ++i) s += data[i];
          sums[b / grain] = s;
        },
        ParallelOptions{&pool, threads, grain, nullptr});
    return std::accumulate(sums.begin(), sums.end(), 0.0);
  };
  const double one = chunk_sums(1);
  for (unsigned t : {2u, 3u, 5u}) EXPECT_EQ(one, chunk_sums(t));
}

TEST(Parallel, FirstExceptionIsRethrownToTheCaller) {
  ThreadPool pool(2);
  EXPECT_THROW(parallel_for(
                   1000,
                   [](size_t b, size_t) {
                     if (b == 500) throw InvalidInput("chunk 500");
                   },
                   ParallelOptions{&pool, 0, 10, nullptr}),
               InvalidInput);
  // The pool still works afterwards.
  std::atomic<size_t> count{0};
  parallel_for(100, [&](size_t b, size_t e) { count += e - b; }, ParallelOptions{&pool, 0, 10, nullptr});
  EXPECT_EQ(count.load(), 100u);
}

TEST(Parallel, CancelFlagSkipsRemainingChunks) {
  ThreadPool pool(2);
  std::atomic<bool> cancel{false};
  std::atomic<size_t> done{0};
  EXPECT_THROW(parallel_for(
                   100000,
                   [&](size_t b, size_t e) {
                     done += e - b;
                     cancel = true;
                   },
                   ParallelOptions{&pool, 0, 100, &cancel}),
               Cancelled);
  EXPECT_LT(done.load(), 100000u);
}

TEST(Parallel, ConcurrentCallersShareOnePool) {
  ThreadPool pool(2);
  std::atomic<size_t> total{0};
  std::thread other([&] {
    parallel_for(50000, [&](size_t b, size_t e) { total += e - b; }, ParallelOptions{&pool, 0, 100, nullptr});
  });
  parallel_for(50000, [&](size_t b, size_t e) { total += e - b; }, ParallelOptions{&pool, 0, 100, nullptr});
  other.join();
  EXPECT_EQ(total.load(), 100000u);
  EXPECT_EQ(pool.busy(), 0u);
}

}  // namespace
}  // namespace isoslice
