// ParallelFor(n, threads, fn): fn(i) for i in [0, n) on `threads` threads (the caller's
// included), items handed out one at a time so uneven items balance. fn must be thread-safe;
// results written by index are independent of the thread count.
#ifndef BEVEL_TOOLS_BASE_PARALLEL_H_
#define BEVEL_TOOLS_BASE_PARALLEL_H_

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <thread>
#include <vector>

namespace bevel {

// fn(i, worker) with worker in [0, threads): for per-thread scratch.
template <typename Fn>
void ParallelForWorkers(size_t n, int threads, Fn&& fn) {
  std::atomic<size_t> next{0};
  auto worker = [&](int id) {
    for (size_t i = next++; i < n; i = next++) fn(i, id);
  };
  std::vector<std::thread> pool;
  const int extra = std::max(0, std::min<int>(threads, static_cast<int>(n)) - 1);
  for (int t = 0; t < extra; ++t) pool.emplace_back(worker, t + 1);
  worker(0);
  for (std::thread& t : pool) t.join();
}

template <typename Fn>
void ParallelFor(size_t n, int threads, Fn&& fn) {
  ParallelForWorkers(n, threads, [&](size_t i, int) { fn(i); });
}

inline int HardwareThreads() { return std::max(1u, std::thread::hardware_concurrency()); }

}  // namespace bevel

#endif  // BEVEL_TOOLS_BASE_PARALLEL_H_
