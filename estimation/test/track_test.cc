// A window's ground-truth track is seen from its target keyframe's ego frame: the final
// keyframe's for a causal window, the labelled one for an offline window (issue 32).
#include "estimation/track.h"

#include "absl/strings/str_cat.h"
#include "base/status_matchers.h"
#include "base/test_dir.h"
#include "base/textproto.h"
#include "datasets/nuscenes/test/small_dataset.h"
#include "datasets/nuscenes/windows.h"
#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

nuscenes::WindowIndex Windows(const nuscenes::NuScenes& nusc, const std::string& extra) {
  nuscenes::WindowConfig config;
  EXPECT_OK(ParseTextProto(absl::StrCat("split { name: 'train' scenes: 'handmade-0001' } ", extra),
                           "test config", &config));
  EXPECT_OK(nuscenes::ResolveWindowConfig(&config));
  auto index = nuscenes::BuildWindows(nusc, config);
  EXPECT_OK(index.status());
  return index.ok() ? *std::move(index) : nuscenes::WindowIndex();
}

TEST(GroundTruthTrackTest, AnOfflineWindowIsSeenFromItsTarget) {
  // The ego drives along +x at 5 m/s from (100, 200); a car along +x at 8 m/s from (115, 202).
  nuscenes::testing::SmallDataset data(6, 0, 5.0, "handmade-0001");
  data.AddCar({115, 202, 0.8}, {8, 0});
  ASSERT_OK_AND_ASSIGN(
      auto nusc, nuscenes::NuScenes::Load(data.Write(TestDir()), nuscenes::testing::kVersion));
  const nuscenes::WindowIndex offline = Windows(*nusc, "num_frames: 5 num_future_frames: 2");
  const nuscenes::WindowIndex causal = Windows(*nusc, "num_frames: 3");
  ASSERT_EQ(offline.windows_size(), 2);
  ASSERT_EQ(causal.windows_size(), 4);
  ASSERT_OK_AND_ASSIGN(const Track track, GroundTruthTrack(*nusc, offline.windows(0)));
  ASSERT_EQ(track.size(), 5u);
  for (int k = 0; k < 5; ++k) {
    // Keyframe k's ego is 2.5 m per keyframe from the target's (keyframe 2); the car gains
    // 1.5 m per keyframe on the ego and starts 15 m ahead.
    EXPECT_NEAR(track[k].ego_xy.x(), 2.5 * (k - 2), 1e-6) << k;
    EXPECT_NEAR(track[k].ego_xy.y(), 0, 1e-6) << k;
    EXPECT_NEAR(track[k].box.x, 15 + 1.5 * 2 + 4.0 * (k - 2), 1e-6) << k;
    EXPECT_NEAR(track[k].box.y, 2, 1e-6) << k;
  }
  // Its first three frames are the causal window that ends at the target, to the bit.
  ASSERT_OK_AND_ASSIGN(const Track cut, GroundTruthTrack(*nusc, causal.windows(0)));
  ASSERT_EQ(cut.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(cut[k].timestamp_us, track[k].timestamp_us);
    EXPECT_EQ(cut[k].ego_xy, track[k].ego_xy);
    EXPECT_EQ(cut[k].box.x, track[k].box.x);
    EXPECT_EQ(cut[k].box.y, track[k].box.y);
    EXPECT_EQ(cut[k].box.yaw, track[k].box.yaw);
  }
  // A target outside the frames is refused, naming the window.
  nuscenes::Window bad = offline.windows(0);
  bad.set_target_frame(5);
  EXPECT_THAT(GroundTruthTrack(*nusc, bad).status(),
              testing::StatusIs(absl::StatusCode::kInvalidArgument,
                                ::testing::HasSubstr("target_frame 5")));
}

}  // namespace
}  // namespace bevel::estimation
