#include "perception/bev/bev_cache.h"

#include <cmath>
#include <cstring>

#include "base/fnv.h"
#include "base/status_matchers.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::bev {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

BevImage Image() {
  BevConfig config;
  config.set_extent_m(8);
  config.set_cell_size_m(1);
  EXPECT_OK(ResolveBevConfig(&config));
  BevRasterizer rasterizer(config);
  const float points[] = {0.5f,  0.5f, 0.1f,  10.0f, 0.6f, 0.4f,  1.3f, 200.0f,
                          -3.5f, 2.5f, -0.7f, 55.0f, 3.9f, -3.9f, 2.9f, 1.0f};
  BevImage image;
  rasterizer.Rasterize(points, 4, 4, &image);
  return image;
}

TEST(BevCacheTest, RoundTripIsExactUpToHalfPrecision) {
  const BevImage image = Image();
  const std::string bytes = EncodeSparseHalf(image);
  // 3 occupied cells: header, 3 indices, 3 x 22 halves.
  EXPECT_EQ(bytes.size(), 32u + 3 * 4 + 3 * 22 * 2);
  BevImage decoded;
  ASSERT_OK(DecodeSparseHalf(bytes, "mem", &decoded));
  ASSERT_EQ(decoded.data.size(), image.data.size());
  EXPECT_EQ(decoded.channels, image.channels);
  for (size_t i = 0; i < image.data.size(); ++i) {
    if (image.data[i] == 0) {
      EXPECT_EQ(decoded.data[i], 0.0f) << i;  // empty stays exactly empty
    } else {
      EXPECT_NEAR(decoded.data[i], image.data[i], std::abs(image.data[i]) * 1.0 / 2048) << i;
    }
  }
}

// The in-place rounding is the file round trip bit for bit, on a raster and on the values where
// the two could part: -0 in an empty and in an occupied cell, a value that underflows to a
// half's zero in an occupied cell, one beyond half's range (saturated), and one halfway between
// halves.
TEST(BevCacheTest, InPlaceRoundTripIsTheFileRoundTripBitForBit) {
  BevImage image = Image();
  const size_t plane = image.plane();
  image.data[0 * plane + 1] = -0.0f;               // cell 1: empty but for a negative zero
  image.data[0 * plane + 2] = -0.0f;               // cell 2: occupied, with a negative zero beside
  image.data[1 * plane + 2] = 1e-9f;               // ... a value below a half's smallest subnormal
  image.data[2 * plane + 2] = 1e6f;                // ... one above a half's largest finite value
  image.data[3 * plane + 2] = 1.0f + 1.0f / 2048;  // ... and a tie between two halves
  BevImage decoded;
  ASSERT_OK(DecodeSparseHalf(EncodeSparseHalf(image), "mem", &decoded));
  BevImage in_place = image;
  RoundTripSparseHalf(&in_place);
  ASSERT_EQ(in_place.data.size(), decoded.data.size());
  EXPECT_EQ(
      std::memcmp(in_place.data.data(), decoded.data.data(), decoded.data.size() * sizeof(float)),
      0);
  EXPECT_FALSE(std::signbit(in_place.data[0 * plane + 1]));  // the empty cell's -0 became +0
  EXPECT_TRUE(std::signbit(in_place.data[0 * plane + 2]));   // an occupied cell keeps its sign
  EXPECT_EQ(in_place.data[1 * plane + 2], 0.0f);
  EXPECT_EQ(in_place.data[2 * plane + 2], 65504.0f);  // saturated: a cache holds no infinity
  EXPECT_EQ(in_place.data[3 * plane + 2], 1.0f);      // ties go to even
}

// The checksum as an independent computation: FNV-1a of the file but its bytes [24, 32).
void Resign(std::string* bytes) {
  Fnv1a64 h;
  h.Mix(bytes->data(), 24);
  h.Mix(bytes->data() + 32, bytes->size() - 32);
  const uint64_t checksum = h.value();
  std::memcpy(&(*bytes)[24], &checksum, sizeof(checksum));
}

TEST(BevCacheTest, CorruptFilesAreErrorsNamingTheFile) {
  BevImage out;
  EXPECT_THAT(DecodeSparseHalf("nope", "a.bevc", &out),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("a.bevc")));
  const std::string good = EncodeSparseHalf(Image());
  ASSERT_OK(DecodeSparseHalf(good, "good.bevc", &out));
  EXPECT_THAT(DecodeSparseHalf(good.substr(0, good.size() - 1), "b.bevc", &out),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("does not match its header")));
  // Every single flipped bit past the header's sizes is caught by the checksum.
  for (size_t i = 24; i < good.size(); ++i) {
    for (int bit = 0; bit < 8; ++bit) {
      std::string bytes = good;
      bytes[i] = static_cast<char>(bytes[i] ^ (1 << bit));
      ASSERT_THAT(DecodeSparseHalf(bytes, "flip.bevc", &out),
                  StatusIs(absl::StatusCode::kDataLoss, HasSubstr("flip.bevc: BEV cache checksum")))
          << i << " " << bit;
    }
  }
  // With the checksum made valid again, what it guarded is still checked.
  std::string bytes = good;
  bytes[32] = '\xff';  // first cell index far outside the grid
  bytes[33] = '\xff';
  Resign(&bytes);
  EXPECT_THAT(DecodeSparseHalf(bytes, "c.bevc", &out),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("outside the grid")));
  bytes = good;
  const size_t second_value = 32 + 3 * 4 + 2;  // record 0, channel 1
  bytes[second_value] = '\x00';
  bytes[second_value + 1] = '\x7e';  // a half NaN
  Resign(&bytes);
  EXPECT_THAT(
      DecodeSparseHalf(bytes, "d.bevc", &out),
      StatusIs(absl::StatusCode::kDataLoss, HasSubstr("d.bevc: channel 1 of record 0 (cell")));
  // A version-1 file (no checksum) is refused by its version, never read as version 2.
  bytes = good;
  bytes[4] = 1;
  EXPECT_THAT(DecodeSparseHalf(bytes, "e.bevc", &out),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("BEV cache version 1")));
}

}  // namespace
}  // namespace bevel::bev
