// RefineTracksOffline on the tiny synthetic dataset with a random offline checkpoint: each box's
// velocity is the Predictor's on the labelled offline tracker window of that box (an
// independent route: windows matched to annotations, their ego frame turned to global by the
// pose's own quaternion); no annotation is read; every box is accounted for; the static split
// sets whole standing tracks to 0 with the standing attribute; a causal checkpoint is refused.
#include "experiments/offline_refine.h"

#include <cstdlib>
#include <map>

#include "absl/strings/str_cat.h"
#include "base/geometry/rigid_transform.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/sweeps.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "estimation/tracker_windows.h"
#include "gmock/gmock.h"
#include "google/protobuf/text_format.h"
#include "gtest/gtest.h"
#include "learning/predictor.h"
#include "learning/refiner/test/refiner_testing.h"

namespace bevel::experiments {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

struct Fixture {
  std::unique_ptr<nuscenes::NuScenes> nusc, bare;  // bare: loaded without annotations
  nuscenes::Results tracks;
  std::string offline, causal;  // checkpoints
};

const Fixture& TheFixture() {
  static Fixture* f = [] {
    auto* out = new Fixture;
    const std::string tmp = std::getenv("TEST_TMPDIR");
    auto check = [](const absl::Status& status) {
      if (!status.ok()) {
        std::fprintf(stderr, "setup: %s\n", status.ToString().c_str());
        std::abort();
      }
    };
    auto config = synthetic::PresetConfig("tiny", 7);
    check(config.status());
    check(synthetic::GenerateDataset(*config, tmp + "/tiny").status());
    auto nusc = nuscenes::NuScenes::Load(tmp + "/tiny", "v1.0-synthetic-tiny");
    check(nusc.status());
    out->nusc = *std::move(nusc);
    nuscenes::LoadOptions load;
    load.annotations = false;
    auto bare = nuscenes::NuScenes::Load(tmp + "/tiny", "v1.0-synthetic-tiny", load);
    check(bare.status());
    out->bare = *std::move(bare);
    synthetic::SyntheticDetectorConfig detector;
    detector.set_grade("lidar");
    check(synthetic::ResolveDetectorConfig(&detector));
    auto tracks = synthetic::SyntheticTracks(*out->nusc, detector);
    check(tracks.status());
    out->tracks = *std::move(tracks);
    out->tracks.source = "tracks.json";
    learning::InputConfig input;
    learning::ModelConfig model;
    const bool ok =
        google::protobuf::TextFormat::ParseFromString(
            "num_frames: 4 min_frames: 2 bev { extent_m: 100 cell_size_m: 4 } "
            "crop { size_cells: 16 cell_size_m: 1 }",
            &input) &&
        google::protobuf::TextFormat::ParseFromString(
            "bev_stem_channels: 8 bev_stage_channels: [8, 16] bev_blocks_per_stage: 1 "
            "bev_pool_cells: 2 bev_embed_dim: 16 crop_channels: [8, 16] crop_pool_cells: 2 "
            "crop_embed_dim: 16 box_embed_dim: 16 transformer_ffn_dim: 32 head_hidden_dim: 32 "
            "uncertainty: true",
            &model);
    if (!ok) std::abort();
    out->causal = tmp + "/causal.pt";
    check(refiner::testing::SaveRandomCheckpoint(out->causal, input, model, 3, {"car"}));
    input.set_num_future_frames(1);  // 2 + 1 + 1
    out->offline = tmp + "/offline.pt";
    check(refiner::testing::SaveRandomCheckpoint(out->offline, input, model, 3, {"car"}));
    return out;
  }();
  return *f;
}

// (sample token, tracking id) -> the car box.
std::map<std::pair<std::string, std::string>, const nuscenes::ResultBox*> Cars(
    const nuscenes::Results& r) {
  std::map<std::pair<std::string, std::string>, const nuscenes::ResultBox*> out;
  for (const auto& [token, boxes] : r.boxes) {
    for (const nuscenes::ResultBox& b : boxes) {
      if (b.name == "car") out[{token, b.tracking_id}] = &b;
    }
  }
  return out;
}

TEST(OfflineRefineTest, EachBoxIsThePredictorsVelocityOnItsLabelledWindow) {
  const Fixture& f = TheFixture();
  OfflineOptions options;
  options.static_split = false;
  OfflineSummary summary;
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results refined,
                       RefineTracksOffline(*f.bare, f.tracks, f.offline, options, &summary));
  // The independent route: labelled offline windows of the same file, on the full dataset.
  ASSERT_OK_AND_ASSIGN(auto predictor, learning::Predictor::Load(f.offline));
  estimation::TrackerWindowConfig config;
  config.num_frames = 4;
  config.num_future_frames = 1;
  config.max_abs_xy_m = 50;
  std::vector<std::string> scenes;
  for (const auto& s : f.nusc->scenes()) scenes.push_back(s.name);
  ASSERT_OK_AND_ASSIGN(const estimation::TrackerWindows windows,
                       estimation::BuildTrackerWindows(*f.nusc, f.tracks, scenes, "all", config));
  ASSERT_GT(windows.tracks.size(), 20u);
  ASSERT_OK_AND_ASSIGN(auto data, predictor->BuildDataset(*f.nusc, windows.tracks, 2));
  std::vector<estimation::Track> inputs;
  for (const auto& w : windows.tracks) inputs.push_back(w.input);
  std::vector<Eigen::Matrix2d> covariances;
  ASSERT_OK_AND_ASSIGN(const std::vector<Eigen::Vector2d> v,
                       predictor->PredictTracks(*data, inputs, 32, &covariances));
  const auto cars = Cars(refined);
  const auto before = Cars(f.tracks);
  int shrunk = 0;
  for (size_t i = 0; i < windows.tracks.size(); ++i) {
    const nuscenes::Window& w = *windows.tracks[i].window;
    const std::string& token = w.frames(nuscenes::TargetFrameOf(w)).sample_token();
    const int32_t sample = f.nusc->FindSample(*nuscenes::Token::Parse(token));
    const geometry::RigidTransform global_from_ego = nuscenes::GlobalFromEgo(
        *f.nusc, f.nusc->sample_data()[f.nusc->SampleDataOf(sample, "LIDAR_TOP")]);
    const Eigen::Vector3d expected =
        global_from_ego.rotation() * Eigen::Vector3d(v[i].x(), v[i].y(), 0.0);
    const nuscenes::ResultBox& box = *cars.at({token, windows.track_ids[i]});
    EXPECT_NEAR(box.velocity[0], expected.x(), 1e-5) << "window " << w.id();
    EXPECT_NEAR(box.velocity[1], expected.y(), 1e-5) << "window " << w.id();
    ASSERT_TRUE(box.velocity_covariance.has_value());
    const Eigen::Matrix2d R = global_from_ego.rotation().topLeftCorner<2, 2>();
    const Eigen::Matrix2d c = R * covariances[i] * R.transpose();
    const std::array<double, 3> expected_c = {c(0, 0), c(0, 1), c(1, 1)};
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR((*box.velocity_covariance)[k], expected_c[k],
                  1e-5 * (1 + std::abs(expected_c[k])));
    }
    shrunk += w.frames_size() < 4;
  }
  EXPECT_GT(shrunk, 0);
  // Every car accounted for, and the boxes without a window as they were.
  int64_t counted = 0;
  for (const auto& [outcome, n] : summary.outcomes) counted += n;
  EXPECT_EQ(counted, static_cast<int64_t>(before.size()));
  EXPECT_EQ(summary.other_class, summary.boxes - counted);
  EXPECT_GE(summary.outcomes.at("refined"), static_cast<int64_t>(windows.tracks.size()));
  EXPECT_GT(summary.shrunk, 0);
  EXPECT_GT(summary.outcomes.at("short_history"), 0);
  EXPECT_EQ(summary.num_future_frames, 1);
  int unchanged = 0;
  for (const auto& [key, box] : before) {
    const nuscenes::ResultBox& after = *cars.at(key);
    unchanged += after.velocity == box->velocity;
    EXPECT_EQ(after.attribute_name, box->attribute_name);
  }
  EXPECT_GE(unchanged, summary.outcomes.at("short_history") + summary.outcomes["out_of_range"]);
  EXPECT_FALSE(summary.scenes.empty());
  for (const SceneCost& s : summary.scenes) {
    EXPECT_GT(s.keyframes, 0);
    EXPECT_GT(s.rss_mb, 0);
  }
  // With the annotations loaded: the same file, to the bit.
  OfflineSummary again;
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results with_annotations,
                       RefineTracksOffline(*f.nusc, f.tracks, f.offline, options, &again));
  ASSERT_OK_AND_ASSIGN(const std::string a, nuscenes::ResultsToJson(refined));
  ASSERT_OK_AND_ASSIGN(const std::string b, nuscenes::ResultsToJson(with_annotations));
  EXPECT_EQ(a, b);
}

TEST(OfflineRefineTest, StaticTracksGetZeroAndTheStandingAttribute) {
  const Fixture& f = TheFixture();
  OfflineSummary summary;
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results refined,
                       RefineTracksOffline(*f.bare, f.tracks, f.offline, {}, &summary));
  int64_t parked = 0, moving = 0;
  for (const auto& [key, box] : Cars(refined)) {
    if (box->attribute_name == "vehicle.parked") {
      ++parked;
      EXPECT_EQ(box->velocity[0], 0.0);
      EXPECT_EQ(box->velocity[1], 0.0);
      EXPECT_FALSE(box->velocity_covariance.has_value());
    }
    moving += box->attribute_name == "vehicle.moving";
  }
  EXPECT_EQ(parked, summary.static_boxes);
  EXPECT_GT(parked, 0);  // the tiny world has parked cars
  EXPECT_GT(moving, 0);
  EXPECT_GT(summary.tracks_by_state.at("static"), 0);
  EXPECT_GT(summary.tracks_by_state.at("dynamic"), 0);
}

TEST(OfflineRefineTest, ACausalCheckpointAClassTwiceAndANonTrackingFileAreRefused) {
  const Fixture& f = TheFixture();
  OfflineSummary summary;
  EXPECT_THAT(RefineTracksOffline(*f.bare, f.tracks, f.causal, {}, &summary).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("causal checkpoint")));
  OfflineOptions twice;
  twice.tracking_names = {"car", "car"};
  EXPECT_THAT(RefineTracksOffline(*f.bare, f.tracks, f.offline, twice, &summary).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("given twice")));
  nuscenes::Results detections = f.tracks;
  detections.tracking = false;
  EXPECT_THAT(RefineTracksOffline(*f.bare, detections, f.offline, {}, &summary).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not a tracking")));
}

}  // namespace
}  // namespace bevel::experiments
