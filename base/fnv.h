// 64-bit FNV-1a: a fast, stable hash of bytes, for what must not change from run to run or
// machine to machine (an instance split, a checkpoint's content checksum). Not for security.
#ifndef BEVEL_BASE_FNV_H_
#define BEVEL_BASE_FNV_H_

#include <cstddef>
#include <cstdint>

namespace bevel {

class Fnv1a64 {
 public:
  // `seed` is XORed into the offset basis: another seed, another hash of the same bytes.
  explicit Fnv1a64(uint64_t seed = 0) : h_(kOffsetBasis ^ seed) {}
  void Mix(const void* data, size_t bytes) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < bytes; ++i) h_ = (h_ ^ p[i]) * kPrime;
  }
  uint64_t value() const { return h_; }

 private:
  static constexpr uint64_t kOffsetBasis = 1469598103934665603ull;
  static constexpr uint64_t kPrime = 1099511628211ull;
  uint64_t h_;
};

}  // namespace bevel

#endif  // BEVEL_BASE_FNV_H_
