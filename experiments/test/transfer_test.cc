// The transfer diagnostic end to end on the tiny synthetic dataset: a short pretraining, the
// synthetic detector, fine-tuning with frozen encoders, and the refined results file.
#include "experiments/detector_transfer.h"

#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "base/textproto.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "estimation/box_noise.h"
#include "estimation/detector_matching.h"
#include "estimation/estimators.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "gtest/gtest.h"
#include "learning/checkpoint.h"
#include "learning/predictor.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::experiments {
namespace {

// A track's every field, as bytes: equal strings mean byte-identical boxes.
std::string TrackBytes(const estimation::Track& track) {
  std::string out;
  auto put = [&out](const auto& v) { out.append(reinterpret_cast<const char*>(&v), sizeof(v)); };
  for (const estimation::TrackFrame& f : track) {
    put(f.timestamp_us);
    put(f.ego_xy.x());
    put(f.ego_xy.y());
    for (double v : {f.box.x, f.box.y, f.box.z, f.box.l, f.box.w, f.box.h, f.box.yaw}) put(v);
    put(f.num_lidar_pts);
  }
  return out;
}

// The baselines, the model (through PredictTracks, and through its own noise path, which
// training and validation use) and transfer's matching all see the run's resolved windows.
void ExpectSameInputsForEveryMethod(const nuscenes::NuScenes& nusc, const ExperimentConfig& config,
                                    const std::vector<estimation::WindowTracks>& windows,
                                    const ModelOnWindows& model) {
  ASSERT_FALSE(windows.empty());
  ASSERT_OK_AND_ASSIGN(auto results, EvaluateBaselines(nusc, windows, config));
  ASSERT_OK(AddModelEstimates(model, windows, kModelName, &results));
  ASSERT_OK_AND_ASSIGN(const auto own_noise, model.predictor->Predict(*model.data, config.noise()));
  bev::BevRasterizer crops(model.data->crop_grid());
  const estimation::BoxNoise noise(config.noise());
  for (size_t i = 0; i < windows.size(); ++i) {
    const std::string input = TrackBytes(windows[i].input);
    EXPECT_EQ(TrackBytes(results[i].noisy), input) << i;
    EXPECT_EQ(results[i].estimates.at("fd"), estimation::FiniteDifference(windows[i].input)) << i;
    const learning::Sample given = model.data->MakeSampleFromTrack(i, windows[i].input, &crops);
    EXPECT_EQ(TrackBytes(given.noisy), input) << i;
    const learning::Sample drawn = model.data->MakeSample(i, noise, &crops);
    EXPECT_EQ(TrackBytes(drawn.noisy), input) << i;
    EXPECT_EQ(results[i].estimates.at(kModelName), own_noise[i]) << i;
    EXPECT_NE(input, TrackBytes(windows[i].truth)) << i;  // the input is not the truth
  }
  // Matching for transfer starts from the same truth tracks: a perfect detector (the truth
  // boxes themselves) reproduces them.
  nuscenes::Results perfect;
  perfect.meta_json = "{}";
  for (const auto& a : nusc.sample_annotations()) {
    const std::string sample = nusc.samples()[a.sample].token.ToString();
    if (!perfect.boxes.count(sample)) perfect.samples.push_back(sample);
    nuscenes::ResultBox box;
    box.sample_token = sample;
    box.translation = a.translation;
    box.size_wlh = a.size_wlh;
    box.rotation = a.rotation;
    box.name = "car";
    box.score = 1;
    perfect.boxes[sample].push_back(box);
  }
  estimation::MatchConfig match;
  match.threshold_m = 0.01;
  estimation::MatchSummary summary;
  ASSERT_OK_AND_ASSIGN(auto matched,
                       estimation::MatchWindows(nusc, windows, perfect, match,
                                                config.windows().reference_channel(), &summary));
  ASSERT_FALSE(matched.empty());
  for (const auto& dw : matched) {
    const estimation::Track& truth = windows[dw.resolved].truth;
    ASSERT_EQ(dw.boxes.size(), truth.size());
    for (size_t k = 0; k < truth.size(); ++k) {
      EXPECT_EQ(dw.boxes[k].timestamp_us, truth[k].timestamp_us);
      EXPECT_NEAR(dw.boxes[k].box.x, truth[k].box.x, 1e-9);
      EXPECT_NEAR(dw.boxes[k].box.y, truth[k].box.y, 1e-9);
    }
  }
}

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
  // The run's windows, resolved once and handed to every method.
  ASSERT_OK_AND_ASSIGN(auto windows, ResolveSplit(*nusc, index, config, FinalSplit(config)));
  ASSERT_OK_AND_ASSIGN(const ModelOnWindows model,
                       LoadModelOnWindows(*nusc, checkpoint, windows, 2));
  ExpectSameInputsForEveryMethod(*nusc, config, windows, model);
  ASSERT_OK_AND_ASSIGN(auto rows, RunTransfer(*nusc, config, model, windows, detections, tmp));
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_GT(rows[0].target_frames, 0);
  EXPECT_LE(rows[0].matched_frames, rows[0].target_frames);
  EXPECT_GT(rows[0].complete_windows, 0);
  const Json json = TransferJson(rows);
  ASSERT_EQ(json.size(), 1u);
  EXPECT_EQ(json[0]["threshold_m"], 5.0);
  EXPECT_EQ(json[0]["windows"], rows[0].windows);
  if (rows[0].windows > 0) {
    EXPECT_EQ(json[0]["kalman_rts_mps"], rows[0].kalman_rts_mps);
  }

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
