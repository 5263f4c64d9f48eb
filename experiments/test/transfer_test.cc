// The transfer diagnostic end to end on the tiny synthetic dataset: a short pretraining, the
// synthetic detector, fine-tuning with frozen encoders, and the refined results file.
#include "experiments/detector_transfer.h"

#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "experiments/pipeline.h"
#include "experiments/training.h"
#include "gtest/gtest.h"
#include "learning/checkpoint.h"
#include "tools/base/file.h"
#include "tools/base/status_matchers.h"
#include "tools/base/textproto.h"

namespace bevel::experiments {
namespace {

TEST(TransferTest, FineTunesWithFrozenEncodersAndRefinesOnlyVelocities) {
  const std::string tmp = std::getenv("TEST_TMPDIR");
  const std::string path = absl::StrCat(tmp, "/transfer.textproto");
  // A "txt" raw string: clang-format would reformat a "pb" one, quotes included.
  const std::string text = absl::StrReplaceAll(R"txt(
name: "transfer_test"
data { dataroot: "DATAROOT" version: "v1.0-synthetic-tiny" synthetic_preset: "tiny" }
windows { split_file: "splits.textproto" }
input { bev { extent_m: 100 cell_size_m: 4 } crop { size_cells: 16 cell_size_m: 1 } }
model {
  bev_stem_channels: 8 bev_stage_channels: [8, 16] bev_blocks_per_stage: 1
  bev_pool_cells: 2 bev_embed_dim: 16 crop_channels: [8, 16] crop_pool_cells: 2
  crop_embed_dim: 16 box_embed_dim: 16 transformer_ffn_dim: 32 head_hidden_dim: 32
}
train { epochs: 2 batch_size: 8 accumulation_steps: 1 }
# tiny has few val windows; this tests the mechanics
eval_split: "train"
# The synthetic detector misses and scores low the occluded targets; this tests the mechanics,
# so it sees them all.
transfer {
  thresholds_m: [5] finetune_epochs: 2 min_score: 0.05
  synthetic_detector { miss_probability: 0 occlusion_gain: 0 }
}
)txt",
                                               {{"DATAROOT", absl::StrCat(tmp, "/data")}});
  ASSERT_OK(WriteFileAtomically(path, text));
  ASSERT_OK_AND_ASSIGN(ExperimentConfig config, LoadExperimentConfig(path, ""));
  ASSERT_OK_AND_ASSIGN(auto nusc, LoadData(config.data()));
  ASSERT_OK_AND_ASSIGN(auto index, PrepareWindows(*nusc, &config, tmp));
  ASSERT_OK(TrainModel(*nusc, index, config, tmp, false).status());
  const std::string checkpoint = absl::StrCat(tmp, "/checkpoint.pt");

  ASSERT_OK_AND_ASSIGN(
      const nuscenes::Results detections,
      synthetic::SyntheticDetections(*nusc, config.transfer().synthetic_detector()));
  EXPECT_TRUE(nuscenes::ValidateResults(detections, nusc.get()).empty());
  ASSERT_OK_AND_ASSIGN(auto rows, RunTransfer(*nusc, index, config, checkpoint, detections, tmp));
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_GT(rows[0].target_frames, 0);
  EXPECT_LE(rows[0].matched_frames, rows[0].target_frames);
  EXPECT_GT(rows[0].complete_windows, 0);
  EXPECT_NE(TransferJson(rows).find("\"kalman_rts_mps\""), std::string::npos);

  // Frozen encoders bit-identical to the pretrained ones; the rest moved.
  learning::CheckpointMeta a, b;
  ASSERT_OK_AND_ASSIGN(auto pretrained, learning::LoadCheckpoint(checkpoint, &a));
  ASSERT_OK_AND_ASSIGN(auto tuned,
                       learning::LoadCheckpoint(absl::StrCat(tmp, "/transfer_5m.pt"), &b));
  auto tensors = [](learning::TemporalVelocityPredictor& m) {
    std::map<std::string, torch::Tensor> out;
    for (const auto& p : m->named_parameters()) out[p.key()] = p.value();
    for (const auto& p : m->named_buffers()) out[p.key()] = p.value();
    return out;
  };
  const auto before = tensors(pretrained), after = tensors(tuned);
  int frozen = 0, moved = 0;
  for (const auto& [name, t] : before) {
    if (name.rfind("bev_encoder.", 0) == 0 || name.rfind("crop_encoder.", 0) == 0) {
      ++frozen;
      EXPECT_TRUE(torch::equal(t, after.at(name))) << name;
    } else {
      moved += !torch::equal(t, after.at(name));
    }
  }
  EXPECT_GT(frozen, 0);
  EXPECT_GT(moved, 0);

  // The refined file: the input with some car velocities replaced, nothing else.
  ASSERT_OK_AND_ASSIGN(nuscenes::Results refined,
                       nuscenes::ReadResults(absl::StrCat(tmp, "/refined_results.json")));
  ASSERT_EQ(refined.samples, detections.samples);
  EXPECT_EQ(refined.meta_json, detections.meta_json);
  int changed = 0;
  for (const std::string& s : detections.samples) {
    const auto& in = detections.boxes.at(s);
    const auto& out = refined.boxes.at(s);
    ASSERT_EQ(in.size(), out.size());
    for (size_t i = 0; i < in.size(); ++i) {
      EXPECT_EQ(in[i].translation, out[i].translation);
      EXPECT_EQ(in[i].size_wlh, out[i].size_wlh);
      EXPECT_EQ(in[i].rotation, out[i].rotation);
      EXPECT_EQ(in[i].name, out[i].name);
      EXPECT_EQ(in[i].score, out[i].score);
      EXPECT_EQ(in[i].attribute_name, out[i].attribute_name);
      if (in[i].velocity != out[i].velocity) {
        ++changed;
        EXPECT_EQ(out[i].name, "car");
      }
    }
  }
  EXPECT_GT(changed, 0);
  EXPECT_LE(changed, rows[0].complete_windows);
}

}  // namespace
}  // namespace bevel::experiments
