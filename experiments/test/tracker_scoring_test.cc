// The paper-protocol windows built again without the filter (ScoreUnfilteredWindows): every
// window the paper's filter keeps is among them, parked cars are added, and the filter at
// scoring keeps exactly the windows whose label speed and box distance pass it.
#include <algorithm>
#include <cstdlib>
#include <memory>
#include <set>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "base/status_matchers.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "estimation/estimators.h"
#include "estimation/window_tracks.h"
#include "experiments/pipeline.h"
#include "experiments/tracker_scoring.h"
#include "experiments/tracker_training.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::experiments {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

constexpr char kConfig[] = R"txt(
name: "tracker_scoring_test"
data { dataroot: "DATAROOT" version: "v1.0-synthetic-tiny" synthetic_preset: "" }
windows { split_file: "splits.textproto" build_splits: ["train", "val", "test"] }
input { bev { extent_m: 100 cell_size_m: 4 } crop { size_cells: 16 cell_size_m: 1 } }
eval_split: "val"
test_split: "test"
lidar_baselines: false
)txt";

// A tiny dataroot of three scenes (train, val, test) under TEST_TMPDIR/<name>, and kConfig on
// it with `extra` appended.
absl::StatusOr<ExperimentConfig> TinyExperiment(const std::string& name, uint64_t seed,
                                                double pedestrians_per_100m,
                                                const std::string& extra) {
  const std::string tmp = std::getenv("TEST_TMPDIR");
  const std::string dataroot = absl::StrCat(tmp, "/", name);
  BEVEL_ASSIGN_OR_RETURN(synthetic::SyntheticConfig synth, synthetic::PresetConfig("tiny", seed));
  synth.set_num_scenes(3);
  synth.set_num_val_scenes(1);
  synth.set_num_test_scenes(1);
  if (pedestrians_per_100m >= 0)
    synth.mutable_traffic()->set_pedestrians_per_100m(pedestrians_per_100m);
  BEVEL_RETURN_IF_ERROR(synthetic::GenerateDataset(synth, dataroot).status());
  const std::string path = absl::StrCat(tmp, "/", name, ".textproto");
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(
      path, absl::StrCat(absl::StrReplaceAll(kConfig, {{"DATAROOT", dataroot}}), extra)));
  return LoadExperimentConfig(path, "");
}

TEST(UnfilteredWindowsTest, HoldTheFilteredOnesAndParkedCars) {
  const std::string tmp = std::getenv("TEST_TMPDIR");
  ASSERT_OK_AND_ASSIGN(ExperimentConfig config, TinyExperiment("data", 5, -1, ""));
  ASSERT_OK_AND_ASSIGN(auto nusc, LoadData(config.data()));
  ASSERT_OK_AND_ASSIGN(auto index, PrepareWindows(*nusc, &config, absl::StrCat(tmp, "/run")));

  // The config built: speed and visibility off, the distance bound and the frames kept.
  const nuscenes::WindowConfig unfiltered = UnfilteredWindowConfig(config.windows(), "test");
  EXPECT_EQ(unfiltered.min_speed_mps(), 0);
  EXPECT_GT(unfiltered.max_speed_mps(), 1e300);
  EXPECT_EQ(unfiltered.min_visible_cameras(), 0);
  EXPECT_EQ(unfiltered.max_distance_m(), config.windows().max_distance_m());
  EXPECT_EQ(unfiltered.num_frames(), config.windows().num_frames());
  ASSERT_EQ(unfiltered.build_splits_size(), 1);

  ASSERT_OK_AND_ASSIGN(const UnfilteredScoring scoring,
                       ScoreUnfilteredWindows(*nusc, config, "test", {}));
  // Every filtered window, by (instance, final keyframe), is an unfiltered one.
  std::set<std::pair<std::string, std::string>> all;
  int parked = 0;
  for (const estimation::WindowResult& r : scoring.results) {
    all.insert({r.instance_token, r.sample_tokens.back()});
    if (r.label.norm() < config.windows().min_speed_mps()) ++parked;
  }
  int filtered_windows = 0;
  for (const nuscenes::Window* w : WindowsOf(index, "test")) {
    ++filtered_windows;
    EXPECT_TRUE(all.count({w->instance_token(), w->frames().rbegin()->sample_token()}))
        << "window " << w->id() << " is not among the unfiltered windows";
  }
  ASSERT_GT(filtered_windows, 0);
  EXPECT_GT(static_cast<int>(scoring.results.size()), filtered_windows);
  EXPECT_GT(parked, 0) << "no window below the speed bound";
  // The filter at scoring: exactly the windows that pass it, and every method scored.
  int passing = 0;
  for (const estimation::WindowResult& r : scoring.results) {
    passing += PassesPaperFilter(config.windows(), r);
  }
  EXPECT_EQ(static_cast<int>(scoring.filtered.size()), passing);
  EXPECT_LT(passing, static_cast<int>(scoring.results.size()));
  EXPECT_EQ(scoring.methods, BaselineNames(config));
  EXPECT_EQ(scoring.all_report.methods.size(), scoring.methods.size());
  EXPECT_EQ(scoring.filtered_report.methods.front().all.windows, passing);
  EXPECT_NE(scoring.summary.find("removed by speed"), std::string::npos);
}

TEST(TrackerTrainingWindowsTest, AWindowConfigOfPedestriansCutsThePedestriansTracks) {
  // The window config's category picks the tracker's class: human.pedestrian.adult is the
  // devkit's pedestrian (not "adult"), and its windows are pedestrians' tracks and labels.
  ASSERT_OK_AND_ASSIGN(ExperimentConfig config,
                       TinyExperiment("pedestrians", 6, 10,
                                      "windows { category: \"human.pedestrian.adult\" }\n"
                                      "tracker_training { grade: \"lidar\" }\n"));
  ASSERT_OK_AND_ASSIGN(auto nusc, LoadData(config.data()));
  ASSERT_OK_AND_ASSIGN(const std::vector<nuscenes::Results> tracks,
                       TrackerTrainingTracks(*nusc, config, 1));
  ASSERT_OK_AND_ASSIGN(const estimation::TrackerWindows w,
                       TrackerTrainingWindows(*nusc, config, tracks[0], "train"));
  // Every pedestrian box of the train scenes was considered, and no other.
  int64_t pedestrian_boxes = 0;
  std::set<std::string> train_samples;
  ASSERT_OK_AND_ASSIGN(const std::vector<std::string> train_scenes,
                       ScenesOfSplit(*nusc, config, "train"));
  for (const std::string& scene : train_scenes) {
    for (int32_t s : nusc->SceneSamples(nusc->FindSceneByName(scene))) {
      train_samples.insert(nusc->samples()[s].token.ToString());
    }
  }
  for (const auto& [token, boxes] : tracks[0].boxes) {
    if (!train_samples.count(token)) continue;
    for (const nuscenes::ResultBox& b : boxes) pedestrian_boxes += b.name == "pedestrian";
  }
  ASSERT_GT(pedestrian_boxes, 50);
  EXPECT_EQ(w.summary.boxes, pedestrian_boxes);
  ASSERT_GT(w.windows.size(), 10u);
  for (const nuscenes::Window& window : w.windows) {
    const int32_t instance = nusc->FindInstance(*nuscenes::Token::Parse(window.instance_token()));
    ASSERT_NE(instance, nuscenes::kNone);
    EXPECT_EQ(nusc->categories()[nusc->instances()[instance].category].name,
              "human.pedestrian.adult");
  }
}

// A tiny experiment (TinyExperiment's arguments), its lidar tracker's file of draw 1, and that
// file scored on train with itself as the tracking-file method "same_file".
struct OwnFileScoring {
  ExperimentConfig config;
  std::unique_ptr<nuscenes::NuScenes> nusc;
  std::vector<nuscenes::Results> tracks;
  TrackerScoring scoring;
};
absl::StatusOr<OwnFileScoring> ScoreTheTrackersOwnFile(const std::string& name,
                                                       const std::string& extra) {
  OwnFileScoring out;
  BEVEL_ASSIGN_OR_RETURN(out.config, TinyExperiment(name, 7, -1,
                                                    absl::StrCat(extra,
                                                                 "tracker_training { grade: "
                                                                 "\"lidar\" }\n")));
  BEVEL_ASSIGN_OR_RETURN(out.nusc, LoadData(out.config.data()));
  BEVEL_ASSIGN_OR_RETURN(out.tracks, TrackerTrainingTracks(*out.nusc, out.config, 1));
  BEVEL_ASSIGN_OR_RETURN(out.scoring,
                         ScoreOnTrackerOutput(*out.nusc, out.config, out.tracks[0], "train", {},
                                              {{"same_file", &out.tracks[0], true}}));
  return out;
}

// A tracking file scored as a method (TrackingFileMethod) is its velocity at each window's box,
// moved into the window's ego frame: the tracker's own file gives the "tracker" row exactly,
// standing windows carry their attribute, and a file without a window's box is an error.
TEST(TrackingFileMethodTest, TheTrackersOwnFileIsTheTrackerRow) {
  ASSERT_OK_AND_ASSIGN(const OwnFileScoring own, ScoreTheTrackersOwnFile("file_method", ""));
  const auto& [config, nusc, tracks, s] = own;
  ASSERT_GT(s.results.size(), 5u);
  int compared = 0, with_attribute = 0;
  for (const estimation::WindowResult& r : s.results) {
    const Eigen::Vector2d tracker = r.estimates.at(kTrackerMethod);
    const Eigen::Vector2d file = r.estimates.at("same_file");
    with_attribute += !r.attribute.empty();
    if (!file.allFinite()) continue;  // the tracker gave none: its row is the FD
    EXPECT_LT((tracker - file).norm(), 1e-9) << r.window_id;
    ++compared;
  }
  EXPECT_GT(compared, 5);
  EXPECT_EQ(with_attribute, static_cast<int>(s.results.size()));  // cars carry one
  EXPECT_NE(std::find(s.classical.begin(), s.classical.end(), "same_file"), s.classical.end());
  // A file that lacks the boxes.
  nuscenes::Results empty = tracks[0];
  for (auto& [token, boxes] : empty.boxes) boxes.clear();
  EXPECT_THAT(
      ScoreOnTrackerOutput(*nusc, config, tracks[0], "train", {}, {{"empty", &empty, false}})
          .status(),
      StatusIs(absl::StatusCode::kNotFound, HasSubstr("has no car of tracking_id")));
}

// Offline (issue 32): the tracker's windows centred on each matched box (scoring takes whole
// windows only: 3 boxes before the target and 3 after); every method is scored at the target,
// and again on the window cut there.
TEST(TrackingFileMethodTest, OfflineTrackerWindowsAreScoredAtTheirTarget) {
  ASSERT_OK_AND_ASSIGN(
      const OwnFileScoring own,
      ScoreTheTrackersOwnFile("offline", "windows { num_frames: 7 num_future_frames: 3 }\n"));
  const auto& [config, nusc, tracks, s] = own;
  ASSERT_GE(s.results.size(), 3u);
  int compared = 0;
  for (size_t i = 0; i < s.results.size(); ++i) {
    const estimation::WindowResult& r = s.results[i];
    const estimation::Track& input = s.windows.tracks[i].input;
    const int target = estimation::TargetOf(s.windows.tracks[i]);
    ASSERT_EQ(r.target_frame, target);
    ASSERT_EQ(target, 3);
    ASSERT_EQ(input.size(), 7u);
    // Kalman + RTS at the target, and on the boxes up to it.
    EXPECT_EQ(
        r.estimates.at("kalman_rts"),
        Eigen::Vector2d(estimation::KalmanRtsStates(config.estimators(), input)[target].tail<2>()));
    const estimation::Track cut(input.begin(), input.begin() + target + 1);
    EXPECT_EQ(
        r.estimates.at("kalman_rts_online"),
        Eigen::Vector2d(estimation::KalmanRtsStates(config.estimators(), cut).back().tail<2>()));
    // The tracker's own velocity at the target box, as its file gives it.
    const Eigen::Vector2d file = r.estimates.at("same_file");
    if (!file.allFinite()) continue;
    EXPECT_LT((r.estimates.at(kTrackerMethod) - file).norm(), 1e-9) << r.window_id;
    ++compared;
  }
  EXPECT_GE(compared, 3);
}

}  // namespace
}  // namespace bevel::experiments
