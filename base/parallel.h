// ParallelFor(n, threads, fn): fn(i) for i in [0, n) on `threads` threads (the caller's
// included), items handed out one at a time so uneven items balance. fn must be thread-safe;
// results written by index are independent of the thread count.
//
// OrderedParallelMap<T>: items 0..n-1 produced on worker threads, at most `depth` ahead of the
// consumer, and handed out in order (a pipeline whose output does not depend on the thread
// count):
//   OrderedParallelMap<Batch> batches(n, threads, /*depth=*/4,
//                                     [&](size_t i, int worker) { return MakeBatch(i, worker); });
//   for (size_t i = 0; i < n; ++i) Use(batches.Next());
#ifndef BEVEL_BASE_PARALLEL_H_
#define BEVEL_BASE_PARALLEL_H_

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <functional>
#include <map>
#include <mutex>
#include <thread>
#include <utility>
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

template <typename T>
class OrderedParallelMap {
 public:
  using Produce = std::function<T(size_t index, int worker)>;

  // threads 0: Next() produces each item on the caller's thread (worker 0).
  OrderedParallelMap(size_t n, int threads, size_t depth, Produce produce)
      : n_(n), depth_(std::max<size_t>(1, depth)), produce_(std::move(produce)) {
    const int workers = std::min<int>(std::max(0, threads), static_cast<int>(n));
    for (int t = 0; t < workers; ++t) workers_.emplace_back([this, t] { Work(t); });
  }
  OrderedParallelMap(const OrderedParallelMap&) = delete;
  OrderedParallelMap& operator=(const OrderedParallelMap&) = delete;

  // Stops the workers once their current items are done; items not taken are dropped.
  ~OrderedParallelMap() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    cv_.notify_all();
    for (std::thread& t : workers_) t.join();
  }

  // The next item in index order (call at most n times).
  T Next() {
    const size_t i = consumed_;
    if (workers_.empty()) {
      ++consumed_;
      return produce_(i, 0);
    }
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait(lock, [&] { return ready_.count(i) > 0; });
    T out = std::move(ready_.at(i));
    ready_.erase(i);
    ++consumed_;
    cv_.notify_all();
    return out;
  }

 private:
  void Work(int worker) {
    while (true) {
      size_t i;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [&] { return stop_ || (next_ < n_ && next_ < consumed_ + depth_); });
        if (stop_) return;
        i = next_++;
      }
      T item = produce_(i, worker);
      {
        std::lock_guard<std::mutex> lock(mutex_);
        ready_.emplace(i, std::move(item));
      }
      cv_.notify_all();
    }
  }

  const size_t n_, depth_;
  Produce produce_;
  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::map<size_t, T> ready_;
  size_t next_ = 0, consumed_ = 0;
  bool stop_ = false;
};

inline int HardwareThreads() { return std::max(1u, std::thread::hardware_concurrency()); }

}  // namespace bevel

#endif  // BEVEL_BASE_PARALLEL_H_
