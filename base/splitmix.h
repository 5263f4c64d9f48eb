// SplitMix64's finalizer: a fast, well-mixed, platform-independent map of a 64-bit value, for
// seeds and streams that must be the same with every compiler and standard library.
#ifndef BEVEL_BASE_SPLITMIX_H_
#define BEVEL_BASE_SPLITMIX_H_

#include <cstdint>

namespace bevel {

inline uint64_t SplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

}  // namespace bevel

#endif  // BEVEL_BASE_SPLITMIX_H_
