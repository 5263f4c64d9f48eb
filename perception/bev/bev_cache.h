// A compact on-disk form of a BEV image, for deciding (and, at the paper's grid on large
// splits, doing) keyframe caching: the occupied cells' indices (uint32) and their channels in
// half precision. Every channel of an empty cell is 0 (SPEC.md section 4), so nothing is lost
// but float32 -> float16 rounding (relative 2^-11); a value beyond half's range saturates at
// +-65504, so a cache never holds a non-finite value.
//
// Layout, little-endian: "BEVC", uint32 version (2), channels, rows, cols, occupied count,
// uint64 FNV-1a of every other byte of the file, then the cell indices, then occupied x channels
// float16 values. The checksum is checked before anything else is read (issue 29: a flipped
// byte must be a DataLoss, not a NaN in the normalization). Version 1 had no checksum.
#ifndef BEVEL_PERCEPTION_BEV_BEV_CACHE_H_
#define BEVEL_PERCEPTION_BEV_BEV_CACHE_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::bev {

// The format's version; part of the cache's file names, so a build never reads another
// version's files.
inline constexpr uint32_t kSparseHalfVersion = 2;

// A cell is occupied when any channel is non-zero.
std::string EncodeSparseHalf(const BevImage& image);
// Errors (DataLoss) name `source` (a file name) and what is wrong: a checksum that does not match,
// a header that does not match the size, a cell outside the grid, a non-finite value.
absl::Status DecodeSparseHalf(const std::string& bytes, const std::string& source, BevImage* out);
// What DecodeSparseHalf(EncodeSparseHalf(*image)) gives, in place and without the bytes: the
// values of an occupied cell rounded to half precision, every channel of an empty cell +0. For
// callers that need a cached BEV's rounding on a BEV they built (the online refiner).
void RoundTripSparseHalf(BevImage* image);

}  // namespace bevel::bev

#endif  // BEVEL_PERCEPTION_BEV_BEV_CACHE_H_
