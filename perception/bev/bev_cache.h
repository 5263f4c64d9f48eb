// A compact on-disk form of a BEV image, for deciding (and, at the paper's grid on large
// splits, doing) keyframe caching: the occupied cells' indices (uint32) and their channels in
// half precision. Every channel of an empty cell is 0 (SPEC.md section 4), so nothing is lost
// but float32 -> float16 rounding (relative 2^-11).
//
// Layout, little-endian: "BEVC", uint32 version (1), channels, rows, cols, occupied count,
// then the cell indices, then occupied x channels float16 values.
#ifndef BEVEL_PERCEPTION_BEV_BEV_CACHE_H_
#define BEVEL_PERCEPTION_BEV_BEV_CACHE_H_

#include <string>

#include "absl/status/statusor.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::bev {

// A cell is occupied when any channel is non-zero.
std::string EncodeSparseHalf(const BevImage& image);
// Errors name `source` (a file name) and what is wrong.
absl::Status DecodeSparseHalf(const std::string& bytes, const std::string& source, BevImage* out);
// What DecodeSparseHalf(EncodeSparseHalf(*image)) gives, in place and without the bytes: the
// values of an occupied cell rounded to half precision, every channel of an empty cell +0. For
// callers that need a cached BEV's rounding on a BEV they built (the online refiner).
void RoundTripSparseHalf(BevImage* image);

}  // namespace bevel::bev

#endif  // BEVEL_PERCEPTION_BEV_BEV_CACHE_H_
