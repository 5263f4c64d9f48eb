#include "datasets/synthetic/keyframe_stats.h"

#include <cstdlib>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "base/status_matchers.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "gtest/gtest.h"

namespace bevel::synthetic {
namespace {

constexpr char kRealKeyframe[] =
    "external/shared/fixtures/nuscenes-real/"
    "n015-2018-07-24-11-22-45+0800__LIDAR_TOP__1532402927647951.pcd.bin";

TEST(KeyframeStatsTest, RealKeyframe) {
  // Counted independently when the fixture arrived: every one of 32 x 1084 firings is in the
  // file, 26,659 of them beyond 1 m.
  ASSERT_OK_AND_ASSIGN(const KeyframeStats s, ComputeKeyframeStats(kRealKeyframe));
  EXPECT_EQ(s.points_in_file, 34688);
  EXPECT_EQ(s.points, 26659);
  EXPECT_NEAR(s.ground_fraction, 0.622, 0.002);
  EXPECT_NEAR(s.range_p50_m, 9.0, 0.1);
  EXPECT_EQ(s.points_per_ring[0], 191);
  EXPECT_NEAR(s.intensity_mean, 18.7, 0.1);
}

TEST(KeyframeStatsTest, GeneratedKeyframesLookLikeTheRealOne) {
  // The tiny world's keyframes against the real one, statistic by statistic, within bands that
  // the world before its realism knobs missed (ground 0.79, lowest ring unhidden, intensity
  // mean 11).
  const std::string dir = absl::StrCat(std::getenv("TEST_TMPDIR"), "/tiny");
  ASSERT_OK(GenerateDataset(*PresetConfig("tiny", 1), dir).status());
  ASSERT_OK_AND_ASSIGN(const KeyframeStats real, ComputeKeyframeStats(kRealKeyframe));
  std::vector<KeyframeStats> all;
  for (const auto& e : std::filesystem::directory_iterator(dir + "/samples/LIDAR_TOP")) {
    ASSERT_OK_AND_ASSIGN(KeyframeStats s, ComputeKeyframeStats(e.path().string()));
    all.push_back(std::move(s));
  }
  ASSERT_EQ(all.size(), 16u);
  const KeyframeStats m = MeanStats(all);
  std::printf("%s", KeyframeStatsTable({{"real", real}, {"tiny, mean", m}}).c_str());
  EXPECT_EQ(m.points_in_file, real.points_in_file);
  EXPECT_NEAR(m.points, real.points, 0.2 * real.points);
  EXPECT_NEAR(m.ground_fraction, real.ground_fraction, 0.1);
  EXPECT_NEAR(m.range_p50_m, real.range_p50_m, 0.3 * real.range_p50_m);
  EXPECT_NEAR(m.fraction_within_10m, real.fraction_within_10m, 0.1);
  EXPECT_LT(m.points_per_ring[0], 0.7 * m.points_per_ring[12]);  // the ego hides the lowest ring
  EXPECT_NEAR(m.intensity_mean, real.intensity_mean, 0.3 * real.intensity_mean);
  EXPECT_NEAR(m.intensity_p50, real.intensity_p50, 4);
}

}  // namespace
}  // namespace bevel::synthetic
