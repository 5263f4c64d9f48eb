#include "datasets/nuscenes/token_index.h"

namespace bevel::nuscenes {

void TokenIndex::Reset(size_t n, int threads) {
  size_t capacity = 16;
  while (capacity < 2 * n) capacity *= 2;
  // Uninitialized, then zeroed in blocks by every thread: first touch is the expensive part.
  slots_.reset(new std::atomic<uint64_t>[capacity]);
  ParallelFor(threads, threads, [&](size_t t) {
    for (size_t i = capacity * t / threads; i < capacity * (t + 1) / threads; ++i) {
      slots_[i].store(0, std::memory_order_relaxed);
    }
  });
  mask_ = capacity - 1;
  size_ = n;
}

}  // namespace bevel::nuscenes
