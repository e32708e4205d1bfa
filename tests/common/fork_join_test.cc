// ForkJoinPool (core/common/fork_join.h): every task runs exactly once and Run returns
// only after all of them, whether the pool has workers or not, and when many callers
// share one pool at once (a daemon's gRPC threads), none of them waits for ever.
#include "core/common/fork_join.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

namespace natmo {
namespace {

void ExpectEachTaskOnce(ForkJoinPool* pool, int n) {
  std::vector<std::atomic<int>> runs(static_cast<size_t>(n));
  for (auto& r : runs) r = 0;
  pool->Run(n, [&](int k) { runs[static_cast<size_t>(k)].fetch_add(1); });
  for (int k = 0; k < n; ++k) EXPECT_EQ(runs[static_cast<size_t>(k)].load(), 1) << "task " << k << " of " << n;
}

TEST(ForkJoinPoolTest, EveryTaskRunsOnceWithAndWithoutWorkers) {
  for (int workers : {0, 1, 3}) {
    ForkJoinPool pool(workers);
    EXPECT_EQ(pool.workers(), workers);
    for (int n : {0, 1, 2, 7, 26, 100}) ExpectEachTaskOnce(&pool, n);
  }
  ForkJoinPool negative(-2);  // a nonsense count means no workers, not a crash
  EXPECT_EQ(negative.workers(), 0);
  ExpectEachTaskOnce(&negative, 5);
}

TEST(ForkJoinPoolTest, WorkersReallyTakeTasks) {
  ForkJoinPool pool(1);
  const auto caller = std::this_thread::get_id();
  std::atomic<bool> elsewhere{false};
  // The caller's first task waits until another thread has run one: with no worker
  // taking part, this would never finish (the test's timeout would say so).
  std::atomic<int> others{0};
  pool.Run(2, [&](int k) {
    if (std::this_thread::get_id() != caller) {
      elsewhere = true;
      ++others;
      return;
    }
    if (k == 0)
      while (others.load() == 0) std::this_thread::yield();
  });
  EXPECT_TRUE(elsewhere.load());
}

TEST(ForkJoinPoolTest, ManyCallersShareOnePool) {
  ForkJoinPool pool(1);
  std::atomic<long long> sum{0};
  std::vector<std::thread> callers;
  for (int c = 0; c < 4; ++c)
    callers.emplace_back([&] {
      for (int round = 0; round < 500; ++round) pool.Run(10, [&](int k) { sum.fetch_add(k + 1); });
    });
  for (auto& t : callers) t.join();
  EXPECT_EQ(sum.load(), 4LL * 500 * 55);
}

}  // namespace
}  // namespace natmo
