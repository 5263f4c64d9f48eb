// FuseTracking's offline mode (smooth) on the tiny synthetic dataset's lidar-grade tracks: at a
// track run's last box the RTS-smoothed velocity is the causal filter's (estimation::FusedTracker
// on the same centres: two implementations of the same constant-velocity model), inside a run
// it differs (it reads the future), other classes pass unchanged, and no velocity is fused.
#include <cstdlib>
#include <map>

#include "base/status_matchers.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "estimation/estimators.h"
#include "experiments/track_fusion.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::experiments {
namespace {

using ::bevel::testing::StatusIs;

TEST(TrackFusionTest, SmoothingEndsAtTheFilterAndDiffersInside) {
  const std::string root = std::string(std::getenv("TEST_TMPDIR")) + "/tiny";
  ASSERT_OK_AND_ASSIGN(const auto config, synthetic::PresetConfig("tiny", 5));
  ASSERT_OK(synthetic::GenerateDataset(config, root).status());
  ASSERT_OK_AND_ASSIGN(const auto nusc, nuscenes::NuScenes::Load(root, "v1.0-synthetic-tiny"));
  synthetic::SyntheticDetectorConfig detector;
  detector.set_grade("lidar");
  ASSERT_OK(synthetic::ResolveDetectorConfig(&detector));
  ASSERT_OK_AND_ASSIGN(nuscenes::Results tracks, synthetic::SyntheticTracks(*nusc, detector));
  tracks.source = "tracks.json";
  estimation::EstimatorConfig estimators;
  ASSERT_OK(estimation::ResolveEstimatorConfig(&estimators));
  FusionOptions options;
  options.use_velocities = false;
  options.tracking_names = {"car"};
  FusionSummary filtered_summary, smoothed_summary;
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results filtered,
                       FuseTracking(*nusc, tracks, estimators, options, &filtered_summary));
  options.smooth = true;
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results smoothed,
                       FuseTracking(*nusc, tracks, estimators, options, &smoothed_summary));
  EXPECT_EQ(smoothed_summary.boxes, filtered_summary.boxes);
  EXPECT_EQ(smoothed_summary.track_restarts, filtered_summary.track_restarts);
  // Each car box's (scene order) run position: the last box of a run has no successor at the
  // next keyframe.
  int ends = 0, inside = 0, inside_differ = 0;
  for (int32_t scene = 0; scene < static_cast<int32_t>(nusc->scenes().size()); ++scene) {
    const std::vector<int32_t> samples = nusc->SceneSamples(scene);
    for (size_t j = 0; j < samples.size(); ++j) {
      const std::string token = nusc->samples()[samples[j]].token.ToString();
      if (!tracks.boxes.count(token)) continue;
      std::map<std::string, bool> next;  // ids at the next keyframe
      if (j + 1 < samples.size()) {
        auto it = tracks.boxes.find(nusc->samples()[samples[j + 1]].token.ToString());
        if (it != tracks.boxes.end()) {
          for (const auto& b : it->second) {
            if (b.name == "car") next[b.tracking_id] = true;
          }
        }
      }
      const auto& before = tracks.boxes.at(token);
      for (size_t i = 0; i < before.size(); ++i) {
        if (before[i].name != "car") {
          EXPECT_EQ(smoothed.boxes.at(token)[i].velocity, before[i].velocity);
          continue;
        }
        const auto& f = filtered.boxes.at(token)[i];
        const auto& s = smoothed.boxes.at(token)[i];
        ASSERT_TRUE(s.velocity_covariance.has_value());
        if (!next.count(before[i].tracking_id)) {
          ++ends;
          EXPECT_NEAR(s.velocity[0], f.velocity[0], 1e-6);
          EXPECT_NEAR(s.velocity[1], f.velocity[1], 1e-6);
          for (int k = 0; k < 3; ++k) {
            EXPECT_NEAR((*s.velocity_covariance)[k], (*f.velocity_covariance)[k],
                        1e-6 * (1 + std::abs((*f.velocity_covariance)[k])));
          }
        } else {
          ++inside;
          inside_differ +=
              std::hypot(s.velocity[0] - f.velocity[0], s.velocity[1] - f.velocity[1]) > 1e-6;
        }
      }
    }
  }
  EXPECT_GT(ends, 5);
  EXPECT_GT(inside, 20);
  EXPECT_GT(inside_differ, inside * 9 / 10);
  // Smoothing fuses no velocity.
  options.use_velocities = true;
  EXPECT_THAT(FuseTracking(*nusc, tracks, estimators, options).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("centres only")));
}

}  // namespace
}  // namespace bevel::experiments
