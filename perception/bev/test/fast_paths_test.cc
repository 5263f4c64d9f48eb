// The rasterizer's fast paths (the quotient's floor from a product, the log1p table, crops from
// spans written in place and normalized as they are written) give byte-identical images to the
// rasterizer before them (reference_rasterizer.h), on a real keyframe, on points placed exactly
// on cell and height-bin edges, and on random crops.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "base/geometry/rigid_transform.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/point_cloud.h"
#include "gtest/gtest.h"
#include "perception/bev/bev_rasterizer.h"
#include "perception/bev/test/reference_rasterizer.h"

namespace bevel::bev {
namespace {

BevConfig Resolved(BevConfig config) {
  EXPECT_OK(ResolveBevConfig(&config));
  return config;
}

// Byte equality (so that -0 and 0, or two NaNs, are told apart as memcmp would).
void ExpectSameBytes(const std::vector<float>& a, const std::vector<float>& b) {
  ASSERT_EQ(a.size(), b.size());
  size_t differ = 0, first = a.size();
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::memcmp(&a[i], &b[i], sizeof(float)) != 0) {
      ++differ;
      if (first == a.size()) first = i;
    }
  }
  EXPECT_EQ(differ, 0u) << "first at " << first << ": " << a[first] << " vs " << b[first];
}

// Points on the grid's cell edges, on the height bins' edges and a hair either side of both,
// mixed with uniform ones; x, y, z as float32, as the rasterizer reads them.
std::vector<float> EdgePoints(const BevConfig& c, int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uniform(-0.6, 0.6);
  std::uniform_int_distribution<int> cell(-5, static_cast<int>(c.extent_m() / c.cell_size_m()) + 5);
  std::uniform_int_distribution<int> bin(-2, c.num_height_bins() + 2);
  std::uniform_int_distribution<int> kind(0, 3);
  std::vector<float> out;
  for (int i = 0; i < n; ++i) {
    auto coordinate = [&]() -> float {
      const double edge = 0.5 * c.extent_m() - cell(rng) * c.cell_size_m();
      switch (kind(rng)) {
        case 0:
          return static_cast<float>(edge);
        case 1:
          return std::nextafter(static_cast<float>(edge), 1e9f);
        case 2:
          return std::nextafter(static_cast<float>(edge), -1e9f);
        default:
          return static_cast<float>(uniform(rng) * c.extent_m());
      }
    };
    const float x = coordinate(), y = coordinate();
    const double z_edge = c.bin_min_z_m() + bin(rng) * c.bin_size_m();
    float z = static_cast<float>(z_edge);
    if (kind(rng) == 1) z = std::nextafter(z, 1e9f);
    if (kind(rng) == 2) z = static_cast<float>(uniform(rng) * 12);
    out.insert(out.end(), {x, y, z, static_cast<float>(i % 256)});
  }
  return out;
}

TEST(FastPathsTest, FullBevOfARealKeyframeIsByteIdentical) {
  ASSERT_OK_AND_ASSIGN(
      nuscenes::PointCloud cloud,
      nuscenes::ReadPcdBin("external/shared/fixtures/nuscenes-real/"
                           "n015-2018-07-24-11-22-45+0800__LIDAR_TOP__1532402927647951.pcd.bin"));
  const auto T_ego_from_lidar = geometry::RigidTransform::FromNuScenes(
      {0.943713, 0.0, 1.84023},
      {0.7077955119163518, -0.006492242056004365, 0.010646214713995808, -0.7063073142877817});
  T_ego_from_lidar.TransformPoints(cloud.xyzi.data(), cloud.size(), 4);
  // The paper's grid and the CPU configs' coarser one.
  for (double cell : {0.2, 2.0}) {
    BevConfig c;
    c.set_cell_size_m(cell);
    c = Resolved(c);
    BevImage fast, reference;
    BevRasterizer(c).Rasterize(cloud.xyzi.data(), cloud.size(), 4, &fast);
    ReferenceBevRasterizer(c).Rasterize(cloud.xyzi.data(), cloud.size(), 4, &reference);
    EXPECT_EQ(fast.channels, reference.channels);
    ExpectSameBytes(fast.data, reference.data);
  }
}

TEST(FastPathsTest, PointsOnCellAndBinEdgesLandInTheSameCells) {
  for (double cell : {0.2, 0.5, 2.0, 0.1}) {
    BevConfig c;
    c.set_cell_size_m(cell);
    c.set_extent_m(cell == 0.1 ? 40 : 100);
    c = Resolved(c);
    const std::vector<float> points = EdgePoints(c, 200000, 7);
    BevImage fast, reference;
    BevRasterizer rasterizer(c);
    rasterizer.Rasterize(points.data(), points.size() / 4, 4, &fast);
    // A second call reuses the scratch memory: the same image again.
    rasterizer.Rasterize(points.data(), points.size() / 4, 4, &fast);
    ReferenceBevRasterizer(c).Rasterize(points.data(), points.size() / 4, 4, &reference);
    ExpectSameBytes(fast.data, reference.data);
  }
}

// A crop's coordinates are doubles (the point less the centre), which can sit within an ulp of
// a cell edge, where a product by the inverse cell size and the division floor differently: at
// 0.2 and 0.1 m cells about one in twenty such values does. Crops of yaw 0 centred so that the
// points fall there.
TEST(FastPathsTest, CropCoordinatesWithinAnUlpOfACellEdge) {
  for (double cell : {0.2, 0.1}) {
    BevConfig bev;
    bev.set_cell_size_m(cell);
    bev.set_extent_m(40);
    bev = Resolved(bev);
    CropConfig crop;
    crop.set_size_cells(64);
    crop.set_cell_size_m(cell);
    ASSERT_OK(ResolveCropConfig(&crop));
    const BevConfig grid = CropGridConfig(bev, crop);
    const double half = 0.5 * grid.extent_m();
    const std::vector<float> point = {1.0f, -2.0f, 0.5f, 10.0f};
    BevRasterizer fast(grid);
    ReferenceBevRasterizer reference(grid);
    for (int k = 1; k < 64; ++k) {
      for (int j = -3; j <= 3; ++j) {
        // u = p - cx = half - k * cell, moved by j ulps.
        double a = k * cell;
        for (int q = 0; q < std::abs(j); ++q) a = std::nextafter(a, j > 0 ? 1e9 : -1e9);
        const double cx = point[0] - (half - a), cy = point[1] - (half - a);
        BevImage got, expected;
        fast.RasterizeCrop(point.data(), 1, 4, cx, cy, 0.0, &got);
        reference.RasterizeCrop(point.data(), 1, 4, cx, cy, 0.0, &expected);
        ExpectSameBytes(got.data, expected.data);
      }
    }
  }
}

TEST(FastPathsTest, CropsFromSpansNormalizedInPlaceEqualCropThenNormalize) {
  BevConfig bev = Resolved(BevConfig());
  CropConfig crop;
  ASSERT_OK(ResolveCropConfig(&crop));
  const BevConfig grid = CropGridConfig(bev, crop);
  const std::vector<float> points = EdgePoints(bev, 100000, 11);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> centre(-40, 40), yaw(-M_PI, M_PI);
  std::uniform_int_distribution<size_t> cut(0, points.size() / 4);
  BevRasterizer fast(grid);
  ReferenceBevRasterizer reference(grid);
  // Statistics with a zero std (taken as 1, as Normalize does) and nonzero means.
  ChannelStats stats;
  for (int k = 0; k < NumChannels(grid); ++k) {
    stats.add_mean(0.1 * k - 0.3);
    stats.add_std(k == 2 ? 0.0 : 0.5 + 0.05 * k);
  }
  std::vector<float> out(static_cast<size_t>(NumChannels(grid)) * fast.size_cells() *
                         fast.size_cells());
  int occupied_crops = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const double cx = centre(rng), cy = centre(rng), heading = yaw(rng);
    BevImage expected;
    reference.RasterizeCrop(points.data(), points.size() / 4, 4, cx, cy, heading, &expected);
    occupied_crops += std::any_of(expected.data.begin(), expected.data.begin() + expected.plane(),
                                  [](float v) { return v != 0; });
    // Unnormalized, from one buffer.
    BevImage image;
    fast.RasterizeCrop(points.data(), points.size() / 4, 4, cx, cy, heading, &image);
    ExpectSameBytes(image.data, expected.data);
    // Normalized, from three spans of the same points cut at random places.
    size_t a = cut(rng), b = cut(rng);
    if (a > b) std::swap(a, b);
    const std::vector<PointSpan> spans = {{points.data(), a},
                                          {points.data() + 4 * a, b - a},
                                          {points.data() + 4 * b, points.size() / 4 - b}};
    std::fill(out.begin(), out.end(), 42.0f);  // whatever was there is overwritten
    ASSERT_OK(fast.RasterizeCrop(spans, 4, cx, cy, heading, &stats, out.data()));
    ASSERT_OK(Normalize(stats, &expected));
    ExpectSameBytes(out, expected.data);
  }
  EXPECT_GT(occupied_crops, 150);  // the comparison saw points, not only empty crops
  ChannelStats wrong;
  wrong.add_mean(0);
  wrong.add_std(1);
  EXPECT_FALSE(fast.RasterizeCrop({}, 4, 0, 0, 0, &wrong, out.data()).ok());
}

}  // namespace
}  // namespace bevel::bev
