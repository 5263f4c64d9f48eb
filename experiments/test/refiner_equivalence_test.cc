// The online refiner (learning/refiner) against the offline Predictor on the same windows and
// the same input boxes: the synthetic detector's boxes matched to the windows, fed to the
// refiner keyframe by keyframe as a tracker would feed them (one track per instance), and
// given to Predictor::PredictTracks per window. The velocities agree to 1e-5 m/s for each
// prior with shared keyframes and with every window rebuilt from the sweeps, and to 1e-3 m/s
// with kept crop embeddings (the default; measured 6e-5 to 7e-5 here).
#include <cstdlib>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "bevel/refiner.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "estimation/detector_matching.h"
#include "estimation/tracker_windows.h"
#include "experiments/pipeline.h"
#include "experiments/track_replay.h"
#include "gtest/gtest.h"
#include "learning/predictor.h"
#include "learning/refiner/test/refiner_testing.h"

namespace bevel::experiments {
namespace {

// A kept crop was centred through the transforms of the call that made it: its points can fall
// into the next cell over, and the velocity moves by far less than this (issue 26 allows
// 0.01 m/s for reduced precision).
constexpr double kReusedCropsTolerance = 1e-3;

// The demo's input and model sizes on the tiny synthetic dataset.
constexpr char kConfig[] = R"txt(
name: "refiner_equivalence_test"
data { dataroot: "DATAROOT" version: "v1.0-synthetic-tiny" synthetic_preset: "tiny" }
windows { split_file: "splits.textproto" }
input {
  bev { extent_m: 100 cell_size_m: 2.0 }
  crop { size_cells: 32 cell_size_m: 0.5 }
}
model {
  bev_stem_channels: 16 bev_stage_channels: [24, 32, 48, 64] bev_blocks_per_stage: 1
  bev_pool_cells: 2 bev_embed_dim: 16 crop_channels: [16, 32, 64] crop_pool_cells: 4
  crop_embed_dim: 64 box_embed_dim: 32 transformer_ffn_dim: 256 head_hidden_dim: 128
}
)txt";

struct Scene {
  ExperimentConfig config;
  std::unique_ptr<nuscenes::NuScenes> nusc;
  nuscenes::WindowIndex index;
  std::vector<estimation::WindowTracks> windows;
  nuscenes::Results detections;
  std::vector<estimation::DetectorWindow> matched;
};

const Scene& TheScene() {
  static Scene* scene_data = [] {
    auto* s = new Scene;
    const std::string tmp = std::getenv("TEST_TMPDIR");
    const std::string path = absl::StrCat(tmp, "/config.textproto");
    const std::string text = absl::StrReplaceAll(kConfig, {{"DATAROOT", tmp + "/data"}});
    auto check = [](const absl::Status& status) {
      if (!status.ok()) {
        std::fprintf(stderr, "setup: %s\n", status.ToString().c_str());
        std::abort();
      }
    };
    check(WriteFileAtomically(path, text));
    auto config = LoadExperimentConfig(path, "");
    check(config.status());
    s->config = *config;
    auto nusc = LoadData(s->config.data());
    check(nusc.status());
    s->nusc = *std::move(nusc);
    auto index = PrepareWindows(*s->nusc, &s->config, tmp);
    check(index.status());
    s->index = *std::move(index);
    for (const char* split : {"train", "val"}) {
      auto windows = ResolveSplit(*s->nusc, s->index, s->config, split);
      check(windows.status());
      s->windows.insert(s->windows.end(), windows->begin(), windows->end());
    }
    synthetic::SyntheticDetectorConfig detector;
    detector.set_miss_probability(0);
    detector.set_occlusion_gain(0);
    auto detections = synthetic::SyntheticDetections(*s->nusc, detector);
    check(detections.status());
    s->detections = *std::move(detections);
    estimation::MatchConfig match;
    match.threshold_m = 5;
    match.min_score = 0.05;
    estimation::MatchSummary summary;
    auto matched =
        estimation::MatchWindows(*s->nusc, s->windows, s->detections, match, "LIDAR_TOP", &summary);
    check(matched.status());
    s->matched = *std::move(matched);
    return s;
  }();
  return *scene_data;
}

// The refiner's velocities at each window's final keyframe (global, m/s), fed the matched
// detections as tracks with the instance as track id.
std::map<std::pair<int32_t, std::string>, refiner::Result> RunRefiner(const Scene& s,
                                                                      const std::string& checkpoint,
                                                                      bool share_keyframes,
                                                                      bool reuse_crops) {
  const nuscenes::NuScenes& nusc = *s.nusc;
  std::map<int32_t, std::map<std::string, nuscenes::ResultBox>> boxes;  // sample -> instance
  for (const estimation::DetectorWindow& dw : s.matched) {
    for (const auto& [token, box] : dw.matched) {
      const int32_t sample = nusc.FindSample(*nuscenes::Token::Parse(token));
      boxes[sample][dw.window->instance_token()] = s.detections.boxes.at(token)[box];
    }
  }
  refiner::Options options;
  options.num_threads = 2;
  options.share_keyframes = share_keyframes;
  options.reuse_crop_embeddings = reuse_crops;
  auto refiner = refiner::Refiner::Create(checkpoint, options);
  EXPECT_OK(refiner.status());
  std::map<std::pair<int32_t, std::string>, refiner::Result> out;
  const TracksAt tracks_at = [&](int32_t sample) -> absl::StatusOr<std::vector<refiner::Track>> {
    std::vector<refiner::Track> tracks;
    for (const auto& [instance, box] : boxes[sample]) {
      refiner::Track t = TrackOf(box);
      t.track_id = instance;  // one track per instance, as a perfect tracker would give
      tracks.push_back(t);
    }
    return tracks;
  };
  EXPECT_OK(ReplayScenes(nusc, "LIDAR_TOP", refiner->get(), tracks_at,
                         [&](int32_t sample, const std::vector<refiner::Track>&,
                             const std::vector<refiner::Result>& results) {
                           for (const refiner::Result& r : results) {
                             out[{sample, r.track_id}] = r;
                           }
                         }));
  return out;
}

class RefinerEquivalenceTest : public ::testing::TestWithParam<learning::ModelConfig::Prior> {};

TEST_P(RefinerEquivalenceTest, EqualsThePredictorOnTheSameBoxes) {
  const Scene& s = TheScene();
  ASSERT_GE(s.matched.size(), 12u);  // enough tracks to compare (14 on the tiny world)
  const std::string checkpoint = absl::StrCat(std::getenv("TEST_TMPDIR"), "/checkpoint_",
                                              learning::ModelConfig::Prior_Name(GetParam()), ".pt");
  learning::ModelConfig model = s.config.model();
  model.set_prior(GetParam());
  ASSERT_OK(refiner::testing::SaveRandomCheckpoint(checkpoint, s.config.input(), model, 5));

  // The Predictor, window by window, on the matched boxes.
  std::vector<estimation::WindowTracks> windows;
  std::vector<estimation::Track> tracks;
  for (const estimation::DetectorWindow& dw : s.matched) {
    windows.push_back(s.windows[dw.resolved]);
    tracks.push_back(dw.boxes);
  }
  ASSERT_OK_AND_ASSIGN(auto predictor, learning::Predictor::Load(checkpoint));
  ASSERT_OK_AND_ASSIGN(auto data, predictor->BuildDataset(*s.nusc, windows, 2));
  ASSERT_OK_AND_ASSIGN(const std::vector<Eigen::Vector2d> offline,
                       predictor->PredictTracks(*data, tracks));

  // Kept crop embeddings (the default), shared keyframes alone, every window rebuilt.
  for (const auto& [share, reuse] : {std::pair{true, true}, {true, false}, {false, false}}) {
    const auto online = RunRefiner(s, checkpoint, share, reuse);
    double max_diff = 0;
    for (size_t i = 0; i < s.matched.size(); ++i) {
      const nuscenes::Window& w = *s.matched[i].window;
      const std::string& final_token = w.frames(w.frames_size() - 1).sample_token();
      const int32_t sample = s.nusc->FindSample(*nuscenes::Token::Parse(final_token));
      auto it = online.find({sample, w.instance_token()});
      ASSERT_NE(it, online.end()) << "window " << w.id();
      const refiner::Result& r = it->second;
      ASSERT_EQ(r.outcome, refiner::Outcome::kRefined) << "window " << w.id() << ": " << r.reason;
      ASSERT_TRUE(r.prior_mps.has_value());
      // The Predictor's velocity is in the final ego frame: into the global frame.
      const nuscenes::EgoPose& ego =
          s.nusc->ego_poses()[s.nusc->sample_data()[s.nusc->SampleDataOf(sample, "LIDAR_TOP")]
                                  .ego_pose];
      const Eigen::Matrix3d R = geometry::ToEigenQuaternion(ego.rotation).toRotationMatrix();
      const Eigen::Vector3d v = R * Eigen::Vector3d(offline[i].x(), offline[i].y(), 0);
      const double tolerance = reuse ? kReusedCropsTolerance : 1e-5;
      EXPECT_NEAR(r.velocity_mps[0], v.x(), tolerance)
          << "window " << w.id() << " share " << share << " reuse " << reuse;
      EXPECT_NEAR(r.velocity_mps[1], v.y(), tolerance)
          << "window " << w.id() << " share " << share << " reuse " << reuse;
      max_diff = std::max(
          {max_diff, std::abs(r.velocity_mps[0] - v.x()), std::abs(r.velocity_mps[1] - v.y())});
    }
    std::printf(
        "%s, share_keyframes %d, reuse_crop_embeddings %d: %zu windows, largest difference %.3g "
        "m/s\n",
        learning::ModelConfig::Prior_Name(GetParam()).c_str(), share, reuse, s.matched.size(),
        max_diff);
  }
}

INSTANTIATE_TEST_SUITE_P(Priors, RefinerEquivalenceTest,
                         ::testing::Values(learning::ModelConfig::FINITE_DIFFERENCE,
                                           learning::ModelConfig::KALMAN_RTS,
                                           learning::ModelConfig::LIDAR_REFIT_KALMAN));

// A tracker's output as it is (the synthetic tracker: misses, false positives, id switches)
// with the DETECTOR prior and windows from a track's first keyframe on: the refiner fed the
// tracking file keyframe by keyframe against the Predictor on the tracker windows
// (estimation/tracker_windows.h) of the same boxes, 1 to 4 frames each.
TEST(RefinerEquivalenceTest, ShortWindowsWithTheDetectorPriorEqualThePredictor) {
  const Scene& s = TheScene();
  synthetic::SyntheticDetectorConfig detector;
  detector.set_grade("camera");
  ASSERT_OK(synthetic::ResolveDetectorConfig(&detector));
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results tracks,
                       synthetic::SyntheticTracks(*s.nusc, detector));
  learning::InputConfig input = s.config.input();
  input.set_min_frames(1);
  learning::ModelConfig model = s.config.model();
  model.set_prior(learning::ModelConfig::DETECTOR);
  const std::string checkpoint = absl::StrCat(std::getenv("TEST_TMPDIR"), "/checkpoint_short.pt");
  ASSERT_OK(refiner::testing::SaveRandomCheckpoint(checkpoint, input, model, 6));

  std::vector<std::string> scenes;
  for (const auto& scene : s.nusc->scenes()) scenes.push_back(scene.name);
  estimation::TrackerWindowConfig tc;
  tc.min_frames = 1;
  tc.max_abs_xy_m = 0.5 * input.bev().extent_m();
  ASSERT_OK_AND_ASSIGN(const estimation::TrackerWindows windows,
                       estimation::BuildTrackerWindows(*s.nusc, tracks, scenes, "all", tc));
  ASSERT_OK_AND_ASSIGN(auto predictor, learning::Predictor::Load(checkpoint));
  ASSERT_OK_AND_ASSIGN(auto data, predictor->BuildDataset(*s.nusc, windows.tracks, 2));
  std::vector<estimation::Track> inputs;
  for (const auto& w : windows.tracks) inputs.push_back(w.input);
  ASSERT_OK_AND_ASSIGN(const std::vector<Eigen::Vector2d> offline,
                       predictor->PredictTracks(*data, inputs));

  refiner::Options options;
  options.num_threads = 2;
  ASSERT_OK_AND_ASSIGN(auto refiner, refiner::Refiner::Create(checkpoint, options));
  EXPECT_EQ(refiner->min_frames(), 1);
  std::map<std::pair<int32_t, std::string>, refiner::Result> online;
  const TracksAt tracks_at = [&](int32_t sample) -> absl::StatusOr<std::vector<refiner::Track>> {
    std::vector<refiner::Track> out;
    auto it = tracks.boxes.find(s.nusc->samples()[sample].token.ToString());
    if (it == tracks.boxes.end()) return out;
    for (const nuscenes::ResultBox& b : it->second) {
      if (b.name == "car") out.push_back(TrackOf(b));
    }
    return out;
  };
  ASSERT_OK(ReplayScenes(*s.nusc, "LIDAR_TOP", refiner.get(), tracks_at,
                         [&](int32_t sample, const std::vector<refiner::Track>&,
                             const std::vector<refiner::Result>& results) {
                           for (const refiner::Result& r : results)
                             online[{sample, r.track_id}] = r;
                         }));
  std::map<int, int> by_frames;
  double max_diff = 0;
  for (size_t i = 0; i < windows.tracks.size(); ++i) {
    const nuscenes::Window& w = *windows.tracks[i].window;
    const std::string& final_token = w.frames(w.frames_size() - 1).sample_token();
    const int32_t sample = s.nusc->FindSample(*nuscenes::Token::Parse(final_token));
    // TrackOf names a track by its class and its id.
    auto it = online.find({sample, absl::StrCat("car/", windows.track_ids[i])});
    ASSERT_NE(it, online.end()) << "window " << w.id();
    const refiner::Result& r = it->second;
    ASSERT_EQ(r.outcome, refiner::Outcome::kRefined) << "window " << w.id() << ": " << r.reason;
    EXPECT_EQ(r.history_frames >= 4 ? 4 : r.history_frames, w.frames_size());
    const nuscenes::EgoPose& ego =
        s.nusc->ego_poses()[s.nusc->sample_data()[s.nusc->SampleDataOf(sample, "LIDAR_TOP")]
                                .ego_pose];
    const Eigen::Matrix3d R = geometry::ToEigenQuaternion(ego.rotation).toRotationMatrix();
    const Eigen::Vector3d v = R * Eigen::Vector3d(offline[i].x(), offline[i].y(), 0);
    EXPECT_NEAR(r.velocity_mps[0], v.x(), kReusedCropsTolerance) << "window " << w.id();
    EXPECT_NEAR(r.velocity_mps[1], v.y(), kReusedCropsTolerance) << "window " << w.id();
    max_diff = std::max(
        {max_diff, std::abs(r.velocity_mps[0] - v.x()), std::abs(r.velocity_mps[1] - v.y())});
    ++by_frames[w.frames_size()];
  }
  for (int n = 1; n <= 4; ++n) EXPECT_GT(by_frames[n], 0) << n << " frames";
  std::printf(
      "DETECTOR, windows of 1-4 frames: %zu windows (%d/%d/%d/%d), largest difference "
      "%.3g m/s\n",
      windows.tracks.size(), by_frames[1], by_frames[2], by_frames[3], by_frames[4], max_diff);
}

}  // namespace
}  // namespace bevel::experiments
