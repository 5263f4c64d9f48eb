#include "datasets/nuscenes/point_cloud.h"

#include <cmath>
#include <cstdlib>
#include <limits>

#include "base/file.h"
#include "base/status_matchers.h"
#include "gtest/gtest.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr char kRealKeyframe[] =
    "external/shared/fixtures/nuscenes-real/"
    "n015-2018-07-24-11-22-45+0800__LIDAR_TOP__1532402927647951.pcd.bin";

std::string Temp(const std::string& name) {
  return std::string(std::getenv("TEST_TMPDIR")) + "/" + name;
}

TEST(PointCloudTest, RealKeyframeHas34688Points) {
  ASSERT_OK_AND_ASSIGN(PointCloud cloud, ReadPcdBin(kRealKeyframe));
  EXPECT_EQ(cloud.size(), 34688u);
  // Spot checks a perception engineer would make: intensities in 0..255, the sensor sees out to
  // tens of metres, and the first point equals the file's first 4 floats.
  ASSERT_OK_AND_ASSIGN(std::string bytes, ReadFileToString(kRealKeyframe));
  float first[5];
  std::memcpy(first, bytes.data(), sizeof(first));
  EXPECT_EQ(cloud.x(0), first[0]);
  EXPECT_EQ(cloud.y(0), first[1]);
  EXPECT_EQ(cloud.z(0), first[2]);
  EXPECT_EQ(cloud.intensity(0), first[3]);
  float max_range = 0, min_intensity = 1e9f, max_intensity = -1e9f;
  for (size_t i = 0; i < cloud.size(); ++i) {
    max_range = std::max(max_range, std::hypot(cloud.x(i), cloud.y(i)));
    min_intensity = std::min(min_intensity, cloud.intensity(i));
    max_intensity = std::max(max_intensity, cloud.intensity(i));
  }
  EXPECT_GT(max_range, 40.f);
  EXPECT_GE(min_intensity, 0.f);
  EXPECT_LE(max_intensity, 255.f);
  EXPECT_TRUE(cloud.time_lag_s.empty());
}

TEST(PointCloudTest, WriteReadRoundTripDropsRing) {
  const std::vector<float> points = {1.f, 2.f, 3.f, 4.f, 5.f, -1.5f, 0.25f, 9.f, 255.f, 31.f};
  ASSERT_OK(WritePcdBin(Temp("two.pcd.bin"), points));
  ASSERT_OK_AND_ASSIGN(PointCloud cloud, ReadPcdBin(Temp("two.pcd.bin")));
  ASSERT_EQ(cloud.size(), 2u);
  EXPECT_EQ(cloud.xyzi, (std::vector<float>{1.f, 2.f, 3.f, 4.f, -1.5f, 0.25f, 9.f, 255.f}));
}

TEST(PointCloudTest, TruncatedFileIsDataLossNamingTheFile) {
  const std::vector<float> points(10, 1.f);
  ASSERT_OK(WritePcdBin(Temp("full.pcd.bin"), points));
  ASSERT_OK_AND_ASSIGN(std::string bytes, ReadFileToString(Temp("full.pcd.bin")));
  ASSERT_OK(WriteFileAtomically(Temp("cut.pcd.bin"), bytes.substr(0, 33)));
  EXPECT_THAT(
      ReadPcdBin(Temp("cut.pcd.bin")),
      StatusIs(absl::StatusCode::kDataLoss, AllOf(HasSubstr("cut.pcd.bin"), HasSubstr("33 bytes"),
                                                  HasSubstr("1 points and 13 bytes"))));
}

TEST(PointCloudTest, SizeNotMultipleOf20IsAnError) {
  ASSERT_OK(WriteFileAtomically(Temp("odd.pcd.bin"), std::string(16, '\0')));
  EXPECT_THAT(ReadPcdBin(Temp("odd.pcd.bin")),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("20-byte")));
}

TEST(PointCloudTest, NonFiniteValueNamesPointAndColumn) {
  std::vector<float> points = {1.f, 2.f, 3.f, 4.f, 5.f, 1.f, 2.f, 3.f, 4.f, 5.f};
  points[7] = std::numeric_limits<float>::quiet_NaN();  // point 1, z
  ASSERT_OK(WritePcdBin(Temp("nan.pcd.bin"), points));
  EXPECT_THAT(ReadPcdBin(Temp("nan.pcd.bin")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("nan.pcd.bin"), HasSubstr("point 1 column z"))));
}

TEST(PointCloudTest, MissingFileIsNotFound) {
  EXPECT_THAT(ReadPcdBin(Temp("absent.pcd.bin")),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("absent.pcd.bin")));
}

}  // namespace
}  // namespace bevel::nuscenes
