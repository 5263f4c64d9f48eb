#include "base/parallel.h"

#include <atomic>
#include <chrono>
#include <string>
#include <thread>

#include "gtest/gtest.h"

namespace bevel {
namespace {

TEST(ParallelForTest, EveryIndexOnce) {
  std::vector<std::atomic<int>> hits(1000);
  ParallelFor(hits.size(), 3, [&](size_t i) { ++hits[i]; });
  for (const auto& h : hits) EXPECT_EQ(h.load(), 1);
}

TEST(OrderedParallelMapTest, InOrderWhateverTheThreadsAndTheirSpeed) {
  for (int threads : {0, 1, 2, 4}) {
    // Later items finish first: the map must still hand them out in index order.
    OrderedParallelMap<std::string> map(20, threads, 3, [](size_t i, int) {
      std::this_thread::sleep_for(std::chrono::microseconds(200 * (20 - i) % 1700));
      return std::to_string(i * i);
    });
    for (size_t i = 0; i < 20; ++i) EXPECT_EQ(map.Next(), std::to_string(i * i)) << threads;
  }
}

TEST(OrderedParallelMapTest, NeverMoreThanDepthAhead) {
  std::atomic<size_t> produced{0};
  OrderedParallelMap<int> map(100, 4, 5, [&](size_t i, int) {
    ++produced;
    return static_cast<int>(i);
  });
  for (size_t i = 0; i < 10; ++i) {
    EXPECT_EQ(map.Next(), static_cast<int>(i));
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    // Items consumed plus the depth, and at most one item per worker in flight beyond that.
    EXPECT_LE(produced.load(), i + 1 + 5);
  }
}

TEST(OrderedParallelMapTest, WorkersGetTheirOwnIndex) {
  std::vector<std::atomic<int>> by_worker(3);
  {
    OrderedParallelMap<int> map(60, 3, 6, [&](size_t, int worker) {
      ++by_worker[worker];
      return worker;
    });
    for (int i = 0; i < 60; ++i) {
      const int w = map.Next();
      EXPECT_GE(w, 0);
      EXPECT_LT(w, 3);
    }
  }
  EXPECT_EQ(by_worker[0] + by_worker[1] + by_worker[2], 60);
}

TEST(OrderedParallelMapTest, DestroyedEarlyStopsTheWorkers) {
  std::atomic<int> produced{0};
  {
    OrderedParallelMap<int> map(1000, 2, 4, [&](size_t i, int) {
      ++produced;
      return static_cast<int>(i);
    });
    EXPECT_EQ(map.Next(), 0);
  }
  EXPECT_LT(produced.load(), 10);
}

}  // namespace
}  // namespace bevel
