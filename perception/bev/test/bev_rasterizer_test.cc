#include "perception/bev/bev_rasterizer.h"

#include <cmath>

#include "base/geometry/rigid_transform.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/point_cloud.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::bev {
namespace {

using ::bevel::testing::StatusIs;

BevConfig Paper() {
  BevConfig config;
  EXPECT_OK(ResolveBevConfig(&config));
  return config;
}

BevImage Raster(const std::vector<float>& xyzi, const BevConfig& config = Paper()) {
  BevRasterizer rasterizer(config);
  BevImage image;
  rasterizer.Rasterize(xyzi.data(), xyzi.size() / 4, 4, &image);
  return image;
}

// Occupied cells, from channel 0.
int Occupied(const BevImage& image) {
  int n = 0;
  for (size_t i = 0; i < image.plane(); ++i) n += image.data[i] != 0.0f;
  return n;
}

TEST(BevRasterizerTest, EveryChannelOfOneCellExactly) {
  // Four points in the cell of (10.05, -3.05): row floor((50 - 10.05) / 0.2) = 199, col
  // floor((50 + 3.05) / 0.2) = 265. Heights below the first bin, in bin 4 twice, above the last.
  const BevImage image = Raster({10.05f, -3.05f, -1.5f, 10.f,  //
                                 10.1f, -3.1f, 0.1f, 20.f,     //
                                 10.02f, -3.02f, 0.2f, 30.f,   //
                                 10.19f, -3.19f, 3.5f, 40.f});
  ASSERT_EQ(image.channels, 22);
  ASSERT_EQ(image.rows, 500);
  ASSERT_EQ(image.cols, 500);
  EXPECT_EQ(Occupied(image), 1);
  const int r = 199, c = 265;
  EXPECT_FLOAT_EQ(image.at(0, r, c), std::log1p(4.0));
  EXPECT_FLOAT_EQ(image.at(1, r, c), (-1.5 + 0.1f + 0.2f + 3.5) / 4);
  EXPECT_FLOAT_EQ(image.at(2, r, c), 3.5f);
  EXPECT_FLOAT_EQ(image.at(3, r, c), -1.5f);
  EXPECT_FLOAT_EQ(image.at(4, r, c), 5.0f);
  EXPECT_FLOAT_EQ(image.at(5, r, c), 25.0 / 255.0);
  for (int b = 0; b < 16; ++b) {
    const double expected = b == 0    ? std::log1p(1.0)
                            : b == 4  ? std::log1p(2.0)
                            : b == 15 ? std::log1p(1.0)
                                      : 0.0;
    EXPECT_FLOAT_EQ(image.at(6 + b, r, c), expected) << "bin " << b;
  }
  // Every channel of every other cell is 0.
  double rest = 0;
  for (int ch = 0; ch < image.channels; ++ch) {
    for (int rr = 0; rr < image.rows; ++rr) {
      for (int cc = 0; cc < image.cols; ++cc) {
        if (rr != r || cc != c) rest += std::abs(image.at(ch, rr, cc));
      }
    }
  }
  EXPECT_EQ(rest, 0.0);
}

TEST(BevRasterizerTest, HeightBinEdges) {
  // z = -1.0 starts bin 0; -0.75 starts bin 1; 2.99 is bin 15; 3.0 and up clip to 15.
  const std::vector<std::pair<float, int>> cases = {{-1.0f, 0}, {-0.75f, 1}, {-0.76f, 0},
                                                    {0.0f, 4},  {2.99f, 15}, {3.0f, 15},
                                                    {6.9f, 15}, {-2.9f, 0}};
  for (const auto& [z, bin] : cases) {
    const BevImage image = Raster({1.1f, 1.1f, z, 0.f});
    for (int b = 0; b < 16; ++b) {
      EXPECT_EQ(image.at(6 + b, 244, 244) != 0.0f, b == bin) << "z " << z << " bin " << b;
    }
  }
}

TEST(BevRasterizerTest, CellIndexingRowFromXColFromY) {
  // +x is up the image (row 0 at x just under 50), +y to the left (col 0 at y just under 50).
  const BevImage image = Raster({49.9f, 49.9f, 0.f, 0.f,    //
                                 -49.9f, -49.9f, 0.f, 0.f,  //
                                 49.9f, -49.9f, 0.f, 0.f,   //
                                 0.1f, 0.1f, 0.f, 0.f});
  EXPECT_GT(image.at(0, 0, 0), 0);
  EXPECT_GT(image.at(0, 499, 499), 0);
  EXPECT_GT(image.at(0, 0, 499), 0);
  EXPECT_GT(image.at(0, 249, 249), 0);  // floor((50 - 0.1) / 0.2) = 249
  EXPECT_EQ(Occupied(image), 4);
}

TEST(BevRasterizerTest, PointsOutsideTheGridOrHeightRangeAreDropped) {
  const BevImage image =
      Raster({50.01f, 0.f,    0.f,           0.f,                       // row -1
              -50.f,  0.f,    0.f,           0.f,                       // row 500
              0.f,    50.01f, 0.f,           0.f,                       // col -1
              0.f,    -50.f,  0.f,           0.f,                       // col 500
              5.f,    5.f,    7.01f,         0.f,                       // above 7 m
              5.f,    5.f,    -3.01f,        0.f,                       // below -3 m
              5.f,    5.f,    std::nanf(""), 0.f, 6.f, 6.f, 7.0f, 0.f,  // the ends are kept
              6.f,    6.f,    -3.0f,         0.f});
  EXPECT_EQ(Occupied(image), 1);
  EXPECT_FLOAT_EQ(image.at(0, 220, 220), std::log1p(2.0));
}

TEST(BevRasterizerTest, CropPutsTheHeadingAlongPlusX) {
  // A car at (20, -5) heading 30 degrees: points ahead of it along its heading land above the
  // crop's centre in one column; points to its left land left of the centre.
  BevConfig bev = Paper();
  CropConfig crop;
  ASSERT_OK(ResolveCropConfig(&crop));
  BevRasterizer rasterizer(CropGridConfig(bev, crop));
  const double yaw = M_PI / 6, cx = 20, cy = -5;
  std::vector<float> points;
  // u = t along the heading, v = -0.1 (just right of the centre line).
  for (double t : {1.1, 2.1, 3.1}) {
    points.insert(points.end(),
                  {static_cast<float>(cx + t * std::cos(yaw) + 0.1 * std::sin(yaw)),
                   static_cast<float>(cy + t * std::sin(yaw) - 0.1 * std::cos(yaw)), 0.5f, 0.f});
  }
  // u = 0.1, v = 2.1: to the car's left.
  points.insert(points.end(),
                {static_cast<float>(cx + 0.1 * std::cos(yaw) - 2.1 * std::sin(yaw)),
                 static_cast<float>(cy + 0.1 * std::sin(yaw) + 2.1 * std::cos(yaw)), 0.5f, 0.f});
  BevImage image;
  rasterizer.RasterizeCrop(points.data(), points.size() / 4, 4, cx, cy, yaw, &image);
  ASSERT_EQ(image.rows, 64);
  ASSERT_EQ(image.channels, 22);
  // row floor((8 - u) / 0.25), col floor((8 - v) / 0.25).
  EXPECT_GT(image.at(0, 27, 32), 0);  // t = 1.1
  EXPECT_GT(image.at(0, 23, 32), 0);  // t = 2.1
  EXPECT_GT(image.at(0, 19, 32), 0);  // t = 3.1
  EXPECT_GT(image.at(0, 31, 23), 0);  // u = 0.1, v = 2.1
  EXPECT_EQ(Occupied(image), 4);
}

TEST(BevRasterizerTest, RealKeyframeGivesAPlausibleBev) {
  ASSERT_OK_AND_ASSIGN(
      nuscenes::PointCloud cloud,
      nuscenes::ReadPcdBin("external/shared/fixtures/nuscenes-real/"
                           "n015-2018-07-24-11-22-45+0800__LIDAR_TOP__1532402927647951.pcd.bin"));
  ASSERT_EQ(cloud.size(), 34688u);
  // lidar2ego of the fixture's calibrated_sensor record.
  const auto T_ego_from_lidar = geometry::RigidTransform::FromNuScenes(
      {0.943713, 0.0, 1.84023},
      {0.7077955119163518, -0.006492242056004365, 0.010646214713995808, -0.7063073142877817});
  T_ego_from_lidar.TransformPoints(cloud.xyzi.data(), cloud.size(), 4);
  int in_range = 0, near_ground = 0;
  for (size_t i = 0; i < cloud.size(); ++i) {
    const double x = cloud.x(i), y = cloud.y(i), z = cloud.z(i);
    const bool in = std::floor((50 - x) / 0.2) >= 0 && std::floor((50 - x) / 0.2) < 500 &&
                    std::floor((50 - y) / 0.2) >= 0 && std::floor((50 - y) / 0.2) < 500 &&
                    z >= -3 && z <= 7;
    in_range += in;
    near_ground += in && std::abs(z) < 0.5;
  }
  const BevImage image = Raster(cloud.xyzi);
  double counted = 0;
  for (size_t i = 0; i < image.plane(); ++i) counted += std::round(std::expm1(image.data[i]));
  EXPECT_EQ(counted, in_range);
  EXPECT_GT(in_range, 30000);
  // Most returns are ground, near z = 0 m in the ego frame.
  EXPECT_GT(near_ground, in_range / 2);
  // Occupied cells' mean height has its median near the ground.
  std::vector<float> heights;
  for (size_t i = 0; i < image.plane(); ++i) {
    if (image.data[i] != 0) heights.push_back(image.data[image.plane() + i]);
  }
  std::nth_element(heights.begin(), heights.begin() + heights.size() / 2, heights.end());
  EXPECT_NEAR(heights[heights.size() / 2], 0.0, 0.3);
}

TEST(ChannelStatsTest, MeanAndStdOverOccupiedCellsAndNormalize) {
  BevImage a = Raster({1.1f, 1.1f, 1.0f, 51.f, 3.1f, 3.1f, 3.0f, 102.f});
  ChannelStatsAccumulator stats(22);
  stats.Add(a);
  const ChannelStats s = stats.Finish();
  EXPECT_EQ(s.cells(), 2);
  EXPECT_NEAR(s.mean(1), 2.0, 1e-6);  // mean z over the two cells
  EXPECT_NEAR(s.std(1), 1.0, 1e-6);
  EXPECT_NEAR(s.mean(5), 0.3, 1e-6);
  ASSERT_OK(Normalize(s, &a));
  EXPECT_NEAR(a.at(1, 244, 244), -1.0, 1e-6);
  EXPECT_NEAR(a.at(1, 234, 234), 1.0, 1e-6);
  EXPECT_EQ(a.at(1, 0, 0), 0.0f);  // empty cells stay 0
  ChannelStats wrong;
  EXPECT_THAT(Normalize(wrong, &a),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("channels")));
}

TEST(BevConfigTest, BadFieldsAreNamed) {
  BevConfig c;
  c.set_cell_size_m(0.3);  // 100 / 0.3 is no whole number
  EXPECT_THAT(ResolveBevConfig(&c),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("extent_m")));
  c = BevConfig();
  c.set_max_z_m(-5);
  EXPECT_THAT(ResolveBevConfig(&c),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("max_z_m")));
  CropConfig crop;
  crop.set_nsweeps(0);
  EXPECT_THAT(ResolveCropConfig(&crop),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("nsweeps")));
}

}  // namespace
}  // namespace bevel::bev
