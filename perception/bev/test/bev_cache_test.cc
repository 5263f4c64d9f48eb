#include "perception/bev/bev_cache.h"

#include <cmath>
#include <cstring>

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
  EXPECT_EQ(bytes.size(), 24u + 3 * 4 + 3 * 22 * 2);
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
// half's zero in an occupied cell, one that overflows to infinity, and one halfway between halves.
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
  EXPECT_TRUE(std::isinf(in_place.data[2 * plane + 2]));
  EXPECT_EQ(in_place.data[3 * plane + 2], 1.0f);  // ties go to even
}

TEST(BevCacheTest, CorruptFilesAreErrorsNamingTheFile) {
  BevImage out;
  EXPECT_THAT(DecodeSparseHalf("nope", "a.bevc", &out),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("a.bevc")));
  std::string bytes = EncodeSparseHalf(Image());
  EXPECT_THAT(DecodeSparseHalf(bytes.substr(0, bytes.size() - 1), "b.bevc", &out),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("does not match its header")));
  bytes[24] = '\xff';  // first cell index far outside the grid
  bytes[25] = '\xff';
  EXPECT_THAT(DecodeSparseHalf(bytes, "c.bevc", &out),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("outside the grid")));
}

}  // namespace
}  // namespace bevel::bev
