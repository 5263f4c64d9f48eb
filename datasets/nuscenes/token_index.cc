#include "datasets/nuscenes/token_index.h"

#include <thread>

namespace bevel::nuscenes {

void TokenIndex::RunThreads(int threads, const std::function<void(int)>& fn) {
  std::vector<std::thread> workers;
  for (int t = 1; t < threads; ++t) workers.emplace_back(fn, t);
  fn(0);
  for (std::thread& w : workers) w.join();
}

void TokenIndex::Reset(size_t n, int threads) {
  size_t capacity = 16;
  while (capacity < 2 * n) capacity *= 2;
  // Uninitialized, then zeroed in blocks by every thread: first touch is the expensive part.
  slots_.reset(new std::atomic<uint64_t>[capacity]);
  RunThreads(threads, [&](int t) {
    for (size_t i = capacity * t / threads; i < capacity * (t + 1) / threads; ++i) {
      slots_[i].store(0, std::memory_order_relaxed);
    }
  });
  mask_ = capacity - 1;
  size_ = n;
}

}  // namespace bevel::nuscenes
