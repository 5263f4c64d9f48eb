// The untouched test split: training (per-epoch validation and normalization included) never
// opens a test keyframe. The test scene's LiDAR files are deleted before training, which must
// still succeed; only the final evaluation on the test split needs them, and fails naming one.
// Tuning the classical rivals on val does not need them either.
#include <cstdlib>
#include <filesystem>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "base/textproto.h"
#include "datasets/nuscenes/windows.pb.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "experiments/baseline_tuning.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "gtest/gtest.h"

namespace bevel::experiments {
namespace {

constexpr char kConfig[] = R"txt(
name: "test_split_test"
data { dataroot: "DATAROOT" version: "v1.0-synthetic-tiny" synthetic_preset: "" }
windows { split_file: "splits.textproto" build_splits: ["train", "val", "test"] }
input { bev { extent_m: 100 cell_size_m: 4 } crop { size_cells: 16 cell_size_m: 1 } }
model {
  bev_stem_channels: 8 bev_stage_channels: [8, 16] bev_blocks_per_stage: 1
  bev_pool_cells: 2 bev_embed_dim: 16 crop_channels: [8, 16] crop_pool_cells: 2
  crop_embed_dim: 16 box_embed_dim: 16 transformer_ffn_dim: 32 head_hidden_dim: 32
}
train { epochs: 1 batch_size: 8 accumulation_steps: 1 }
eval_split: "val"
test_split: "test"
)txt";

TEST(TestSplitTest, TrainingNeverOpensATestKeyframe) {
  const std::string tmp = std::getenv("TEST_TMPDIR");
  const std::string dataroot = absl::StrCat(tmp, "/data");
  ASSERT_OK_AND_ASSIGN(synthetic::SyntheticConfig synth, synthetic::PresetConfig("tiny", 4));
  synth.set_num_scenes(4);
  synth.set_num_val_scenes(1);
  synth.set_num_test_scenes(1);
  ASSERT_OK(synthetic::GenerateDataset(synth, dataroot).status());

  // The split file: two train scenes, then one val and one test scene, in that order.
  nuscenes::SceneSplit split;
  ASSERT_OK(LoadTextProto(absl::StrCat(dataroot, "/v1.0-synthetic-tiny/splits.textproto"), &split));
  ASSERT_EQ(split.splits_size(), 3);
  EXPECT_EQ(split.splits(0).scenes_size(), 2);
  EXPECT_EQ(split.splits(1).name(), "val");
  ASSERT_EQ(split.splits(2).name(), "test");
  ASSERT_EQ(split.splits(2).scenes_size(), 1);
  const std::string test_scene = split.splits(2).scenes(0);
  EXPECT_EQ(test_scene, "synthetic-tiny-0004");

  // Withhold every LiDAR file of the test scene, keyframes and sweeps.
  int removed = 0;
  for (const char* dir : {"/samples/LIDAR_TOP", "/sweeps/LIDAR_TOP"}) {
    for (const auto& entry : std::filesystem::directory_iterator(absl::StrCat(dataroot, dir))) {
      if (absl::StartsWith(entry.path().filename().string(), test_scene + "__")) {
        std::filesystem::remove(entry.path());
        ++removed;
      }
    }
  }
  // About (K - 1) S + 1 sweeps; keyframe jitter and lost sweeps move the count a little.
  const int expected = synth.keyframes_per_scene() +
                       (synth.keyframes_per_scene() - 1) * (synth.sweeps_per_keyframe() - 1);
  ASSERT_GT(removed, expected - synth.keyframes_per_scene());
  ASSERT_LT(removed, expected + synth.keyframes_per_scene());

  const std::string path = absl::StrCat(tmp, "/config.textproto");
  ASSERT_OK(WriteFileAtomically(path, absl::StrReplaceAll(kConfig, {{"DATAROOT", dataroot}})));
  ASSERT_OK_AND_ASSIGN(ExperimentConfig config, LoadExperimentConfig(path, ""));
  EXPECT_EQ(FinalSplit(config), "test");
  ASSERT_OK_AND_ASSIGN(auto nusc, LoadData(config.data()));
  ASSERT_OK_AND_ASSIGN(auto index, PrepareWindows(*nusc, &config, tmp));
  ASSERT_FALSE(WindowsOf(index, "test").empty());
  ASSERT_FALSE(WindowsOf(index, "val").empty());

  // Training with validation every epoch and normalization: no test file is needed.
  ASSERT_OK(TrainModel(*nusc, index, config, tmp, false).status());
  // The final evaluation reads the test keyframes: the point-based baselines fail without
  // them, naming the test scene's file; the box-only ones do not need them.
  ASSERT_OK_AND_ASSIGN(auto test_windows, ResolveSplit(*nusc, index, config, "test"));
  const auto with_points = EvaluateBaselines(*nusc, test_windows, config);
  EXPECT_FALSE(with_points.ok());
  EXPECT_TRUE(absl::StrContains(with_points.status().message(), test_scene))
      << with_points.status();
  config.set_lidar_baselines(false);
  ASSERT_OK_AND_ASSIGN(auto results, EvaluateBaselines(*nusc, test_windows, config));
  ASSERT_FALSE(results.empty());
  // So does the model's: without them it fails, naming one.
  const auto evaluated =
      LoadModelOnWindows(*nusc, absl::StrCat(tmp, "/checkpoint.pt"), test_windows, Threads(config));
  EXPECT_FALSE(evaluated.ok());
  EXPECT_TRUE(absl::StrContains(evaluated.status().message(), test_scene)) << evaluated.status();
  // ...while on val it works.
  config.set_lidar_baselines(true);
  ASSERT_OK_AND_ASSIGN(auto val_windows, ResolveSplit(*nusc, index, config, "val"));
  ASSERT_OK_AND_ASSIGN(auto val_results, EvaluateBaselines(*nusc, val_windows, config));
  EXPECT_TRUE(val_results.front().estimates.count("lidar_icp"));
  ASSERT_OK_AND_ASSIGN(
      const ModelOnWindows model,
      LoadModelOnWindows(*nusc, absl::StrCat(tmp, "/checkpoint.pt"), val_windows, Threads(config)));
  EXPECT_OK(AddModelEstimates(model, val_windows, kModelName, &val_results));

  // The classical rivals are tuned on val without a test file, and what the tuning reports for
  // its winners is what the evaluation gives once they are frozen into the config.
  TuningGrid grid;
  grid.fused_sigma_a_mps2 = {0.5, 2.0};
  grid.fused_flow_std_mps = {0.2, 0.8};
  grid.fused_gate_sigma = {2.0, 10.0};
  grid.kalman_sigma_a_mps2 = {0.25, 1.0, 4.0};
  ASSERT_OK_AND_ASSIGN(const BaselineTuning tuning,
                       TuneBaselines(*nusc, val_windows, config, grid, "val"));
  ASSERT_EQ(tuning.fused.size(), 8u);
  ASSERT_EQ(tuning.kalman.size(), 3u);
  for (const TuningRow& r : tuning.fused) {
    EXPECT_GE(r.mean_mps, tuning.fused[tuning.best_fused].mean_mps);
  }
  for (const TuningRow& r : tuning.kalman) {
    EXPECT_GE(r.mean_mps, tuning.kalman[tuning.best_kalman].mean_mps);
  }
  ExperimentConfig frozen = config;
  ASSERT_OK(ParseTextProto(TunedConfigText(tuning), "tuned.textproto", &frozen));
  EXPECT_EQ(frozen.lidar().fused_gate_sigma(), tuning.fused[tuning.best_fused].gate_sigma);
  ASSERT_OK_AND_ASSIGN(auto tuned_results, EvaluateBaselines(*nusc, val_windows, frozen));
  const estimation::Report tuned = EvaluateMethods(
      tuned_results, {"kalman_rts_tuned", "lidar_fused", "lidar_fused_heading"}, frozen);
  EXPECT_NEAR(tuned.methods[0].all.mean, tuning.kalman[tuning.best_kalman].mean_mps, 1e-12);
  EXPECT_NEAR(tuned.methods[1].all.mean, tuning.fused[tuning.best_fused].mean_mps, 1e-12);
  EXPECT_NEAR(tuned.methods[2].all.mean, tuning.fused[tuning.best_fused].heading_mean_mps, 1e-12);
  // On the test windows it would need their files: it fails naming the test scene.
  const auto on_test = TuneBaselines(*nusc, test_windows, config, grid, "test");
  EXPECT_FALSE(on_test.ok());
  EXPECT_TRUE(absl::StrContains(on_test.status().message(), test_scene)) << on_test.status();
}

TEST(TestSplitTest, ConfigsThatWouldTouchTheTestSplitAreRefused) {
  const std::string tmp = std::getenv("TEST_TMPDIR");
  const std::string path = absl::StrCat(tmp, "/bad.textproto");
  const std::string good = absl::StrReplaceAll(kConfig, {{"DATAROOT", tmp}});
  ASSERT_OK(WriteFileAtomically(path, good));
  ASSERT_OK(LoadExperimentConfig(path, "").status());
  const std::vector<std::pair<std::string, std::string>> edits = {
      {"eval_split: \"val\"", "eval_split: \"test\""},
      {"eval_split: \"val\"", "eval_split: \"val\" train_split: \"test\""},
      {"build_splits: [\"train\", \"val\", \"test\"]", "build_splits: [\"train\", \"val\"]"},
      {"eval_split: \"val\"", "eval_split: \"val\" bootstrap_resamples: 10"}};
  for (const auto& [from, to] : edits) {
    ASSERT_TRUE(absl::StrContains(good, from));
    ASSERT_OK(WriteFileAtomically(path, absl::StrReplaceAll(good, {{from, to}})));
    const auto config = LoadExperimentConfig(path, "");
    ASSERT_FALSE(config.ok()) << to;
    // Refused for the reason under test, not as a parse error.
    EXPECT_TRUE(absl::StrContains(config.status().message(), "test_split") ||
                absl::StrContains(config.status().message(), "bootstrap_resamples"))
        << config.status();
  }
}

}  // namespace
}  // namespace bevel::experiments
