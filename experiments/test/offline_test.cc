// Offline windows end to end on a synthetic dataset (issue 32): each window's target is its
// middle keyframe; every classical method, box-only and point-based, estimates the velocity
// there from both sides, and again on the same boxes cut at the target, as it runs online. The
// two are checked against independent computations, and the offline report pairs them.
#include <cstdlib>
#include <deque>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "estimation/estimator_registry.h"
#include "estimation/estimators.h"
#include "estimation/window_tracks.h"
#include "experiments/offline_report.h"
#include "experiments/pipeline.h"
#include "gtest/gtest.h"

namespace bevel::experiments {
namespace {

constexpr char kConfig[] = R"txt(
name: "offline_test"
data { dataroot: "DATAROOT" version: "v1.0-synthetic-tiny" synthetic_preset: "" }
windows {
  split_file: "splits.textproto" build_splits: ["train", "val"]
  num_frames: 7 num_future_frames: 3
}
eval_split: "val"
)txt";

TEST(OfflineTest, EveryMethodAtTheTargetAndOnTheWindowCutThere) {
  const std::string tmp = std::getenv("TEST_TMPDIR");
  const std::string dataroot = absl::StrCat(tmp, "/data");
  ASSERT_OK_AND_ASSIGN(synthetic::SyntheticConfig synth, synthetic::PresetConfig("tiny", 6));
  synth.set_num_scenes(3);
  synth.set_num_val_scenes(1);
  synth.set_num_test_scenes(0);
  ASSERT_OK(synthetic::GenerateDataset(synth, dataroot).status());
  const std::string path = absl::StrCat(tmp, "/config.textproto");
  ASSERT_OK(WriteFileAtomically(path, absl::StrReplaceAll(kConfig, {{"DATAROOT", dataroot}})));
  ASSERT_OK_AND_ASSIGN(ExperimentConfig config, LoadExperimentConfig(path, ""));
  ASSERT_OK_AND_ASSIGN(auto nusc, LoadData(config.data()));
  ASSERT_OK_AND_ASSIGN(auto index, PrepareWindows(*nusc, &config, tmp));
  ASSERT_OK_AND_ASSIGN(auto windows, ResolveSplit(*nusc, index, config, "train"));
  ASSERT_GE(windows.size(), 10u);

  // The names: every registered method, then each again online.
  const std::vector<std::string> offline = estimation::EstimatorNames(config.lidar_baselines());
  const std::vector<std::string> names = BaselineNames(config);
  ASSERT_EQ(names.size(), 2 * offline.size());
  EXPECT_EQ(names[offline.size()], offline[0] + estimation::kOnlineSuffix);

  ASSERT_OK_AND_ASSIGN(auto results, EvaluateBaselines(*nusc, windows, config));
  ASSERT_EQ(results.size(), windows.size());
  double offline_error = 0, online_error = 0;
  for (size_t i = 0; i < results.size(); ++i) {
    const estimation::WindowResult& r = results[i];
    ASSERT_EQ(r.target_frame, 3);
    for (const std::string& name : names) ASSERT_EQ(r.estimates.count(name), 1u) << name;
    // Independently: Kalman + RTS's smoothed state at the target, and its last state on the
    // first four boxes.
    const estimation::Track& input = windows[i].input;
    ASSERT_EQ(input.size(), 7u);
    const Eigen::Vector2d smoothed =
        estimation::KalmanRtsStates(config.estimators(), input)[3].tail<2>();
    const estimation::Track cut(input.begin(), input.begin() + 4);
    const Eigen::Vector2d causal =
        estimation::KalmanRtsStates(config.estimators(), cut).back().tail<2>();
    EXPECT_EQ(r.estimates.at("kalman_rts"), smoothed);
    EXPECT_EQ(r.estimates.at("kalman_rts_online"), causal);
    EXPECT_EQ(r.estimates.at("fd"), estimation::FiniteDifference(input, 3));
    EXPECT_EQ(r.estimates.at("fd_online"), estimation::FiniteDifference(cut));
    // The label is the target's, in the target's ego frame, where it stands at ego_xy 0.
    EXPECT_EQ(r.label, windows[i].label);
    EXPECT_EQ(r.truth[3].ego_xy, Eigen::Vector2d::Zero());
    for (const std::string& name : names) EXPECT_TRUE(r.estimates.at(name).allFinite()) << name;
    offline_error += (r.estimates.at("kalman_rts") - r.label).norm();
    online_error += (r.estimates.at("kalman_rts_online") - r.label).norm();
  }
  EXPECT_LT(offline_error, online_error);

  // The windows cut at their targets: causal windows of the same ids and the same boxes up to
  // the target, which the baselines' online estimates equal.
  std::deque<nuscenes::Window> protos;
  const std::vector<estimation::WindowTracks> cut = estimation::CutAtTargets(windows, &protos);
  ASSERT_EQ(cut.size(), windows.size());
  ExperimentConfig causal_config = config;
  causal_config.mutable_windows()->set_num_future_frames(0);
  ASSERT_OK_AND_ASSIGN(auto causal_results, EvaluateBaselines(*nusc, cut, causal_config));
  for (size_t i = 0; i < cut.size(); ++i) {
    EXPECT_EQ(cut[i].window->id(), windows[i].window->id());
    EXPECT_FALSE(cut[i].window->has_target_frame());
    ASSERT_EQ(cut[i].window->frames_size(), 4);
    EXPECT_EQ(cut[i].window->frames(3).annotation_token(),
              windows[i].window->frames(3).annotation_token());
    ASSERT_EQ(cut[i].input.size(), 4u);
    for (size_t k = 0; k < 4; ++k) EXPECT_EQ(cut[i].input[k].box.x, windows[i].input[k].box.x);
    EXPECT_EQ(cut[i].label, windows[i].label);
    for (const std::string& name : offline) {
      EXPECT_EQ(causal_results[i].estimates.at(name),
                results[i].estimates.at(name + estimation::kOnlineSuffix))
          << name << " window " << i;
    }
  }

  // The report: one row per method, the paired difference offline minus online.
  const std::vector<OfflineRow> rows = OfflineRows(results, offline, EvaluationOptions(config));
  ASSERT_EQ(rows.size(), offline.size());
  for (const OfflineRow& row : rows) {
    double offline_sum = 0, online_sum = 0;
    for (const estimation::WindowResult& r : results) {
      offline_sum += (r.estimates.at(row.method) - r.label).norm();
      online_sum += (r.estimates.at(row.method + estimation::kOnlineSuffix) - r.label).norm();
    }
    const double n = static_cast<double>(results.size());
    EXPECT_NEAR(row.offline_mean_mps, offline_sum / n, 1e-9) << row.method;
    EXPECT_NEAR(row.online_mean_mps, online_sum / n, 1e-9) << row.method;
    EXPECT_NEAR(row.paired.mean_mps, (offline_sum - online_sum) / n, 1e-9) << row.method;
    EXPECT_LE(row.paired.ci.lo, row.paired.mean_mps);
    EXPECT_GE(row.paired.ci.hi, row.paired.mean_mps);
  }
  const std::string md = OfflineMarkdown(rows, 3, 3);
  EXPECT_NE(md.find("3 past keyframes, the target, 3 future"), std::string::npos);
  EXPECT_NE(md.find("| kalman_rts |"), std::string::npos);
  // The binaries pass every name, the twins' too, which add no row.
  ASSERT_OK_AND_ASSIGN(const std::string written,
                       WriteOfflineReport(results, names, EvaluationOptions(config), 7, 3, tmp));
  EXPECT_EQ(written, md);
  ASSERT_OK_AND_ASSIGN(const std::string on_disk, ReadFileToString(tmp + "/offline.md"));
  EXPECT_EQ(on_disk, md);
}

}  // namespace
}  // namespace bevel::experiments
