// Token -> record index for one table, for trainval-scale tables (2.6 M sample_data): open
// addressing over 8-byte slots (a 32-bit hash tag and the record's index), at most half full,
// built on several threads. The tokens themselves stay in the table, so the index costs a
// quarter of the memory of a hash map that copies them, and fresh memory is what loading
// trainval spends most of its time on.
//
//   TokenIndex index;
//   BEVEL_RETURN_IF_ERROR(index.Build(path, records, /*threads=*/2));
//   int32_t i = index.Find(records, token);  // kNone when absent
#ifndef BEVEL_DATASETS_NUSCENES_TOKEN_INDEX_H_
#define BEVEL_DATASETS_NUSCENES_TOKEN_INDEX_H_

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "base/parallel.h"
#include "datasets/nuscenes/token.h"

namespace bevel::nuscenes {

class TokenIndex {
 public:
  static constexpr int32_t kAbsent = -1;

  // Indexes records[i].token for every i. A token that repeats fails with the first repeat in
  // file order, naming `path`, both records and the token. Any index held before is replaced.
  template <typename Record>
  absl::Status Build(const std::string& path, const std::vector<Record>& records, int threads);

  // The index of the record whose token is `token`, or kAbsent. `records` must be the table the
  // index was built from. Safe to call from many threads.
  template <typename Record>
  int32_t Find(const std::vector<Record>& records, const Token& token) const {
    return Probe(token, [&](int32_t i) { return records[i].token == token; });
  }

  size_t size() const { return size_; }

  // For batched lookups that overlap their cache misses: PrefetchSlot(token) first, later
  // Candidate(token), the record the first slot with the token's tag points to (kAbsent if
  // none), whose memory the caller may prefetch before calling Find.
  void PrefetchSlot(const Token& token) const {
    if (mask_ != 0) __builtin_prefetch(&slots_[Hash(token) & mask_]);
  }
  int32_t Candidate(const Token& token) const {
    return Probe(token, [](int32_t) { return true; });
  }

 private:
  // The first record in the token's probe sequence with its tag for which match(i) holds.
  template <typename Match>
  int32_t Probe(const Token& token, Match match) const {
    if (mask_ == 0) return kAbsent;
    const uint64_t h = Hash(token);
    const uint32_t tag = static_cast<uint32_t>(h >> 32);
    for (uint64_t pos = h & mask_;; pos = (pos + 1) & mask_) {
      const uint64_t slot = slots_[pos].load(std::memory_order_relaxed);
      if (slot == 0) return kAbsent;
      const int32_t i = static_cast<int32_t>(static_cast<uint32_t>(slot) - 1);
      if (static_cast<uint32_t>(slot >> 32) == tag && match(i)) return i;
    }
  }
  static uint64_t Hash(const Token& token) {
    uint64_t x = token.hi() * 0x9E3779B97F4A7C15ULL ^ token.lo();
    x ^= x >> 31;
    x *= 0xD6E8FEB86659FD93ULL;
    x ^= x >> 32;
    return x;
  }
  // Allocates an empty table for n tokens, zeroed on `threads` threads.
  void Reset(size_t n, int threads);
  // Inserts records [begin, end) concurrently with other callers. Returns false, and stops,
  // at a token already present.
  template <typename Record>
  bool InsertRange(const std::vector<Record>& records, size_t begin, size_t end);

  std::unique_ptr<std::atomic<uint64_t>[]> slots_;
  uint64_t mask_ = 0;
  size_t size_ = 0;
};

template <typename Record>
bool TokenIndex::InsertRange(const std::vector<Record>& records, size_t begin, size_t end) {
  constexpr size_t kAhead = 16;  // slots are random: fetch the one 16 records on early
  for (size_t i = begin; i < end; ++i) {
    if (i + kAhead < end) __builtin_prefetch(&slots_[Hash(records[i + kAhead].token) & mask_]);
    const Token& token = records[i].token;
    const uint64_t h = Hash(token);
    const uint64_t mine = (h >> 32 << 32) | (static_cast<uint64_t>(i) + 1);
    for (uint64_t pos = h & mask_;; pos = (pos + 1) & mask_) {
      uint64_t slot = slots_[pos].load(std::memory_order_relaxed);
      if (slot == 0 && slots_[pos].compare_exchange_strong(slot, mine, std::memory_order_relaxed)) {
        break;
      }
      // Occupied, perhaps just now by another thread: `slot` holds what is there.
      const size_t j = static_cast<uint32_t>(slot) - 1;
      if ((slot >> 32) == (h >> 32) && records[j].token == token) return false;
    }
  }
  return true;
}

template <typename Record>
absl::Status TokenIndex::Build(const std::string& path, const std::vector<Record>& records,
                               int threads) {
  const size_t n = records.size();
  if (n >= (size_t{1} << 31) - 1) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", n, " records, too many to index"));
  }
  threads = static_cast<int>(std::max<size_t>(1, std::min<size_t>(threads, n / 65536 + 1)));
  Reset(n, threads);
  std::vector<char> ok(threads, 1);
  ParallelFor(threads, threads, [&](size_t t) {
    ok[t] = InsertRange(records, n * t / threads, n * (t + 1) / threads);
  });
  if (std::find(ok.begin(), ok.end(), 0) == ok.end()) return absl::OkStatus();
  // A repeat: insert again in file order on one thread, so that the error names the first
  // repeat and the record it repeats, as a sequential reader would.
  Reset(n, 1);
  for (size_t i = 0; i < n; ++i) {
    if (!InsertRange(records, i, i + 1)) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": record ", i, " (token ", records[i].token.ToString(),
                       "): field 'token' repeats record ", Find(records, records[i].token)));
    }
  }
  return absl::InternalError(absl::StrCat(path, ": token index: a repeat went away"));
}

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_TOKEN_INDEX_H_
