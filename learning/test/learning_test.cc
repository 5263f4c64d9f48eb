// Tests of the model, the dataset, the trainer, checkpoints and inference, on the synthetic
// tiny dataset.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numeric>
#include <random>

#include <torch/torch.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "base/textproto.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "estimation/box_noise.h"
#include "estimation/estimators.h"
#include "estimation/lidar_estimators.h"
#include "estimation/target_points.h"
#include "estimation/tracker_windows.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "learning/batch.h"
#include "learning/checkpoint.h"
#include "learning/learning_config.h"
#include "learning/model.h"
#include "learning/predictor.h"
#include "learning/test/small_model.h"
#include "learning/trainer.h"
#include "learning/window_dataset.h"

namespace bevel::learning {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

std::string TmpPath(const std::string& name) {
  return absl::StrCat(std::getenv("TEST_TMPDIR"), "/", name);
}

InputConfig SmallInput() {
  InputConfig input;
  input.mutable_bev()->set_extent_m(100);
  input.mutable_bev()->set_cell_size_m(4);  // 25 x 25
  input.mutable_crop()->set_size_cells(16);
  input.mutable_crop()->set_cell_size_m(1.0);
  EXPECT_OK(ResolveInputConfig(&input));
  return input;
}

estimation::NoiseConfig Noise() {
  estimation::NoiseConfig n;
  EXPECT_OK(estimation::ResolveNoiseConfig(&n));
  return n;
}

ModelInputs RandomInputs(const ModelConfig& m, int batch, int keyframes, int bev_cells,
                         int crop_cells) {
  ModelInputs in;
  in.bev = torch::randn({keyframes, 22, bev_cells, bev_cells});
  in.bev_index = torch::randint(0, keyframes, {batch, 4}, torch::kInt64);
  in.crops = torch::randn({batch, 4, 22, crop_cells, crop_cells});
  in.boxes = torch::randn({batch, 4, kBoxFeatures});
  (void)m;
  return in;
}

TEST(ModelTest, OutputShapes) {
  torch::manual_seed(0);
  for (const auto& [use_bev, use_crop] :
       std::vector<std::pair<bool, bool>>{{true, true}, {false, true}, {true, false}}) {
    ModelConfig m = SmallModel();
    m.set_use_bev(use_bev);
    m.set_use_crop(use_crop);
    TemporalVelocityPredictor model(m, 4, 22);
    ModelInputs in = RandomInputs(m, 3, 5, 25, 16);
    EXPECT_EQ(model->forward(in).sizes(), (std::vector<int64_t>{3, 2}));
    if (use_bev) {
      EXPECT_EQ(model->EncodeBev(in.bev).sizes(), (std::vector<int64_t>{5, 16}));
    }
  }
}

TEST(ModelTest, CovarianceHeadAddsThreeColumnsThatOnlyItsLikelihoodTrains) {
  torch::manual_seed(0);
  ModelConfig m = SmallModel();
  m.set_uncertainty(true);
  TemporalVelocityPredictor model(m, 4, 22);
  const ModelInputs in = RandomInputs(m, 3, 5, 25, 16);
  EXPECT_EQ(model->forward(in).sizes(), (std::vector<int64_t>{3, OutputWidth(m)}));
  EXPECT_EQ(OutputWidth(m), 5);
  EXPECT_EQ(OutputWidth(SmallModel()), 2);
  // The config's value count includes the head, as the built model's.
  InputConfig input = SmallInput();
  ASSERT_OK(ResolveInputConfig(&input));
  TemporalVelocityPredictor plain(SmallModel(), 4, 22);
  EXPECT_EQ(ModelValueCount(m, input) - ModelValueCount(SmallModel(), input),
            static_cast<double>(CountParameters(*model) - CountParameters(*plain)));

  // Known value: L = [[2, 0], [0.5, 1]], r = (2, 1.5): z = (1, 1), NLL = 1 + log 2.
  torch::Tensor out = torch::tensor({{0.f, 0.f, std::log(2.f), 0.f, 0.5f}}).requires_grad_(true);
  const torch::Tensor target = torch::tensor({{2.f, 1.5f}});
  const torch::Tensor nll = GaussianNll(out, target);
  EXPECT_NEAR(nll.item<double>(), 1 + std::log(2.0), 1e-6);
  nll.backward();
  // The mean is detached: the likelihood moves the covariance alone.
  EXPECT_EQ(out.grad()[0][0].item<float>(), 0.f);
  EXPECT_EQ(out.grad()[0][1].item<float>(), 0.f);
  EXPECT_NE(out.grad()[0][2].item<float>(), 0.f);

  // Decoded: the normalization's stds scale the factor, the checkpoint's scale the covariance.
  Normalization n;
  for (double v : {0.0, 0.0}) n.add_target_mean(v);
  for (double v : {2.0, 3.0}) n.add_target_std(v);
  const float unit[3] = {0.f, 0.f, 0.f};
  const Eigen::Matrix2d c = DecodeCovariance(n, unit, 1.5);
  EXPECT_DOUBLE_EQ(c(0, 0), 1.5 * 4);
  EXPECT_DOUBLE_EQ(c(1, 1), 1.5 * 9);
  EXPECT_DOUBLE_EQ(c(0, 1), 0);
  const float correlated[3] = {0.f, 0.f, 1.f};  // L = [[1, 0], [1, 1]]: Sigma = [[1, 1], [1, 2]]
  const Eigen::Matrix2d d = DecodeCovariance(n, correlated, 1.0);
  EXPECT_DOUBLE_EQ(d(0, 1), 2 * 3 * 1.0);
  EXPECT_DOUBLE_EQ(d(1, 1), 9 * 2.0);
  const float huge[3] = {100.f, -100.f, 0.f};  // clamped, never inf or 0
  const Eigen::Matrix2d e = DecodeCovariance(n, huge, 1.0);
  EXPECT_NEAR(e(0, 0), 4 * std::exp(2 * kMaxLogScale), 1e-6 * e(0, 0));
  EXPECT_NEAR(e(1, 1), 9 * std::exp(2 * kMinLogScale), 1e-12);
}

TEST(ModelTest, PaperConfigurationHasAbout4point5MParameters) {
  ModelConfig m;
  ASSERT_OK(ResolveModelConfig(&m));
  EXPECT_EQ(FusionWidth(m), 448);
  TemporalVelocityPredictor model(m, 4, 22);
  const int64_t n = CountParameters(*model);
  EXPECT_GT(n, 4.3e6) << n;
  EXPECT_LT(n, 4.7e6) << n;
  // The Transformer alone, by hand: per layer, in/out projections and the FFN with biases,
  // two LayerNorms.
  const int64_t d = 448, f = 512;
  const int64_t layer = 3 * d * d + 3 * d + d * d + d + d * f + f + f * d + d + 4 * d;
  int64_t temporal = 0;
  for (const auto& p : model->named_parameters()) {
    if (p.key().rfind("temporal.", 0) == 0) temporal += p.value().numel();
  }
  EXPECT_EQ(temporal, 2 * layer + 4 * d);
}

TEST(ModelTest, SharedKeyframesEncodedOnceGiveTheSameOutput) {
  torch::manual_seed(1);
  ModelConfig m = SmallModel();
  TemporalVelocityPredictor model(m, 4, 22);
  model->SetTraining(false);
  torch::NoGradGuard no_grad;
  ModelInputs shared = RandomInputs(m, 4, 3, 25, 16);
  // The same batch with every frame's keyframe copied out: 16 BEVs instead of 3.
  ModelInputs copied = shared;
  copied.bev = shared.bev.index_select(0, shared.bev_index.reshape({-1}));
  copied.bev_index = torch::arange(16, torch::kInt64).reshape({4, 4});
  EXPECT_TRUE(torch::allclose(model->forward(shared), model->forward(copied), 1e-5, 1e-6));
}

// Padding frames (Sample.valid_frames) change nothing: not the other frames' attention, not the
// mean; a frame of the window itself does.
TEST(ModelTest, PaddingFramesAreMaskedOut) {
  torch::manual_seed(2);
  ModelConfig m = SmallModel();
  TemporalVelocityPredictor model(m, 4, 22);
  model->SetTraining(false);
  torch::NoGradGuard no_grad;
  ModelInputs in = RandomInputs(m, 3, 5, 25, 16);
  in.padding = torch::zeros({3, 4}, torch::kBool);
  in.padding.index_put_({0, torch::indexing::Slice(0, 2)}, true);  // window 0: 2 frames
  in.padding.index_put_({1, torch::indexing::Slice(0, 3)}, true);  // window 1: 1 frame
  const torch::Tensor out = model->forward(in);
  ModelInputs changed = in;
  changed.boxes = in.boxes.clone();
  changed.crops = in.crops.clone();
  changed.bev_index = in.bev_index.clone();
  changed.boxes.index_put_({0, 0}, 7.0);
  changed.crops.index_put_({1, 2}, -3.0);
  changed.bev_index.index_put_({0, 1}, (in.bev_index[0][1].item<int64_t>() + 1) % 5);
  EXPECT_TRUE(torch::allclose(out, model->forward(changed), 1e-5, 1e-6));
  // The unpadded window 2 is as it is without any mask.
  ModelInputs unmasked = in;
  unmasked.padding = torch::Tensor();
  EXPECT_TRUE(torch::allclose(out[2], model->forward(unmasked)[2], 1e-5, 1e-6));
  // A window's own frame matters.
  changed.boxes.index_put_({0, 3}, 7.0);
  EXPECT_FALSE(torch::allclose(out[0], model->forward(changed)[0], 1e-3, 1e-4));
}

TEST(ModelTest, FreezeRejectsUnknownNames) {
  TemporalVelocityPredictor model(SmallModel(), 4, 22);
  EXPECT_THROW(model->Freeze({"nope"}), std::invalid_argument);
}

TEST(ConfigTest, ErrorsNameTheField) {
  ModelConfig m = SmallModel();
  m.set_transformer_heads(5);  // 48 is not a multiple of 5
  EXPECT_THAT(ResolveModelConfig(&m),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("transformer_heads")));
  TrainConfig t;
  t.add_freeze("bev");
  EXPECT_THAT(ResolveTrainConfig(&t),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("TrainConfig.freeze")));
  TrainConfig lr;
  lr.set_learning_rate(-1);
  EXPECT_THAT(ResolveTrainConfig(&lr),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("learning_rate")));
  // Infinity and NaN are outside every domain, not "> 0".
  for (double bad : {std::numeric_limits<double>::infinity(), std::nan(""), 50.0}) {
    TrainConfig t;
    t.set_learning_rate(bad);
    EXPECT_THAT(ResolveTrainConfig(&t), StatusIs(absl::StatusCode::kInvalidArgument,
                                                 HasSubstr("TrainConfig.learning_rate")))
        << bad;
    TrainConfig clip;
    clip.set_grad_clip_norm(bad == 50.0 ? -1 : bad);
    EXPECT_THAT(ResolveTrainConfig(&clip), StatusIs(absl::StatusCode::kInvalidArgument,
                                                    HasSubstr("TrainConfig.grad_clip_norm")))
        << bad;
  }
  // A grid that would not fit is an error naming the fields and the memory, before any
  // allocation.
  InputConfig huge = SmallInput();
  huge.mutable_bev()->set_extent_m(1e5);
  huge.mutable_bev()->set_cell_size_m(0.01);
  EXPECT_THAT(ResolveInputConfig(&huge),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("BevConfig.extent_m / cell_size_m"), HasSubstr("MiB"),
                             HasSubstr("max_bev_mib"))));
  InputConfig crop = SmallInput();
  crop.mutable_crop()->set_size_cells(100000);
  EXPECT_THAT(ResolveInputConfig(&crop),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("CropConfig.size_cells")));
}

// The count from the config is the built model's, parameters and buffers, for every branch
// layout: the bound is checked on the same numbers that would be allocated.
TEST(ConfigTest, ModelValueCountIsTheBuiltModels) {
  ModelConfig paper;
  ASSERT_OK(ResolveModelConfig(&paper));
  InputConfig paper_input;
  ASSERT_OK(ResolveInputConfig(&paper_input));
  std::vector<std::pair<ModelConfig, InputConfig>> configs = {{SmallModel(), SmallInput()},
                                                              {paper, paper_input}};
  for (const auto& [use_bev, use_crop, blocks] :
       {std::tuple{false, true, 1}, {true, false, 1}, {true, true, 3}, {false, false, 1}}) {
    ModelConfig m = SmallModel();
    m.set_use_bev(use_bev);
    m.set_use_crop(use_crop);
    m.set_bev_blocks_per_stage(blocks);
    m.set_transformer_layers(3);
    configs.push_back({m, SmallInput()});
  }
  for (const auto& [m, input] : configs) {
    TemporalVelocityPredictor model(m, input.num_frames(), bev::NumChannels(input.bev()));
    int64_t built = CountParameters(*model);
    for (const torch::Tensor& b : model->buffers()) built += b.numel();
    EXPECT_EQ(ModelValueCount(m, input), static_cast<double>(built)) << m.DebugString();
    EXPECT_OK(CheckModelFitsInput(m, input));
  }
}

TEST(ConfigTest, ModelsThatDoNotFitTheirInputAreRefusedBeforeTheyAreBuilt) {
  const InputConfig input = SmallInput();  // a 25-cell BEV, a 16-cell crop
  ModelConfig stages = SmallModel();
  for (int i = 0; i < 20000; ++i) stages.add_bev_stage_channels(8);
  ASSERT_OK(ResolveModelConfig(&stages));
  // The stem gives 13 cells, stages 1-4 give 7, 4, 2, 1: stage 5 would start on one cell.
  EXPECT_THAT(
      CheckModelFitsInput(stages, input),
      StatusIs(absl::StatusCode::kInvalidArgument,
               AllOf(HasSubstr("ModelConfig.bev_stage_channels"), HasSubstr("layer 5 of 20002"))));
  stages.mutable_bev_stage_channels()->Truncate(4);
  EXPECT_OK(CheckModelFitsInput(stages, input));
  ModelConfig crop = SmallModel();
  crop.clear_crop_channels();
  for (int i = 0; i < 5; ++i) crop.add_crop_channels(8);  // 16, 8, 4, 2, 1
  EXPECT_THAT(CheckModelFitsInput(crop, input),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("ModelConfig.crop_channels"), HasSubstr("layer 5 of 5"))));
  ModelConfig wide = SmallModel();
  wide.set_transformer_ffn_dim(1 << 30);
  ASSERT_OK(ResolveModelConfig(&wide));
  EXPECT_THAT(CheckModelFitsInput(wide, input), StatusIs(absl::StatusCode::kInvalidArgument,
                                                         HasSubstr("ModelConfig.max_parameters")));
  ModelConfig limit = SmallModel();
  limit.set_max_parameters(int64_t{1} << 40);
  EXPECT_THAT(ResolveModelConfig(&limit), StatusIs(absl::StatusCode::kInvalidArgument,
                                                   HasSubstr("ModelConfig.max_parameters")));
  // The crop points' range reaches every crop of a target on the grid.
  InputConfig near = SmallInput();
  near.set_crop_point_range_m(60);  // 50 m to the grid's edge and a 22.6 m crop diagonal
  EXPECT_THAT(ResolveInputConfig(&near), StatusIs(absl::StatusCode::kInvalidArgument,
                                                  HasSubstr("InputConfig.crop_point_range_m")));
}

// A sample of n frames padded so that its target lands where the model has it: at the front
// for a causal window, at both ends for an offline one that is short on either side.
TEST(PadFramesTest, TheTargetKeepsItsPlace) {
  auto sample = [](int n) {
    Sample s;
    for (int k = 0; k < n; ++k) {
      s.keyframes.push_back(10 + k);
      for (int d = 0; d < 10; ++d) s.boxes.push_back(100 * k + d);
      s.crops.insert(s.crops.end(), {static_cast<float>(k), static_cast<float>(-k)});
    }
    return s;
  };
  auto mask = [](const Sample& s, int t_count) {
    const torch::Tensor m = PaddingMask({s}, t_count);
    std::vector<int> out;
    for (int k = 0; k < t_count; ++k) out.push_back(m.defined() ? m[0][k].item<bool>() : 0);
    return out;
  };
  // Causal: 3 frames to 4, one in front.
  Sample causal = sample(3);
  PadFrames(4, &causal);
  EXPECT_EQ(causal.keyframes, (std::vector<int32_t>{10, 10, 11, 12}));
  EXPECT_EQ(causal.valid_frames, 3);
  EXPECT_EQ(causal.pad_back, 0);
  EXPECT_EQ(mask(causal, 4), (std::vector<int>{1, 0, 0, 0}));
  // Offline, 3 + 1 + 3: one frame before the target and two after it. Two copies of the first
  // frame in front and one of the last behind put the target (keyframe 11) at index 3.
  Sample offline = sample(4);
  PadFrames(7, &offline, /*num_future_frames=*/3, /*target=*/1);
  EXPECT_EQ(offline.keyframes, (std::vector<int32_t>{10, 10, 10, 11, 12, 13, 13}));
  EXPECT_EQ(offline.keyframes[3], 11);
  EXPECT_EQ(offline.valid_frames, 4);
  EXPECT_EQ(offline.pad_back, 1);
  ASSERT_EQ(offline.boxes.size(), 70u);
  EXPECT_EQ(offline.boxes[0], 0);     // frame 0's first feature, copied
  EXPECT_EQ(offline.boxes[30], 100);  // the target's
  EXPECT_EQ(offline.boxes[60], 300);  // the last frame's, copied
  EXPECT_EQ(offline.crops, (std::vector<float>{0, 0, 0, 0, 0, 0, 1, -1, 2, -2, 3, -3, 3, -3}));
  EXPECT_EQ(mask(offline, 7), (std::vector<int>{1, 1, 0, 0, 0, 0, 1}));
  // A whole window is left as it is, unmasked.
  Sample whole = sample(7);
  PadFrames(7, &whole, 3, 3);
  EXPECT_EQ(whole.keyframes.size(), 7u);
  EXPECT_FALSE(PaddingMask({whole}, 7).defined());
  // More frames before the target than the model has: left unpadded (Collate refuses it).
  Sample long_past = sample(5);
  PadFrames(7, &long_past, 3, 4);
  EXPECT_EQ(long_past.keyframes.size(), 5u);
}

TEST(BoxFeaturesTest, KnownValues) {
  estimation::Track track(3);
  for (int k = 0; k < 3; ++k) {
    track[k].timestamp_us = 1000000 + k * 500000;
    track[k].box = {1.0 + 2.0 * k * k, -1.0 * k, 0.5, 4.5, 1.9, 1.6, 0.1 * k};
  }
  const std::vector<float> f = BoxFeatures(track, 0.05);
  ASSERT_EQ(f.size(), 30u);
  // Frame 0 uses the forward difference: x 1 -> 3 over 0.5 s.
  EXPECT_FLOAT_EQ(f[7], 0.5f);
  EXPECT_FLOAT_EQ(f[8], 4.0f);
  EXPECT_FLOAT_EQ(f[9], -2.0f);
  // Frame 2: x 3 -> 9 over 0.5 s; the box itself.
  EXPECT_FLOAT_EQ(f[20], 9.0f);
  EXPECT_FLOAT_EQ(f[21], -2.0f);
  EXPECT_FLOAT_EQ(f[23], 4.5f);
  EXPECT_FLOAT_EQ(f[24], 1.9f);
  EXPECT_FLOAT_EQ(f[26], 0.2f);
  EXPECT_FLOAT_EQ(f[28], 12.0f);
  EXPECT_FLOAT_EQ(f[29], -2.0f);
}

// The tiny synthetic dataset, its windows, and normalized train and val datasets.
class TinyTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string root = TmpPath("tiny");
    auto config = synthetic::PresetConfig("tiny", 3);
    ASSERT_OK(config.status());
    ASSERT_OK(synthetic::GenerateDataset(*config, root).status());
    auto nusc = nuscenes::NuScenes::Load(root, "v1.0-synthetic-tiny");
    ASSERT_OK(nusc.status());
    nusc_ = nusc->release();
    nuscenes::WindowConfig wc;
    wc.set_split_file("splits.textproto");
    ASSERT_OK(nuscenes::ResolveWindowConfig(&wc));
    auto index = nuscenes::BuildWindows(*nusc_, wc);
    ASSERT_OK(index.status());
    index_ = new nuscenes::WindowIndex(*std::move(index));
  }
  static void TearDownTestSuite() {
    delete nusc_;
    delete index_;
  }

  static std::vector<const nuscenes::Window*> Split(const std::string& name) {
    std::vector<const nuscenes::Window*> out;
    for (const auto& w : index_->windows()) {
      if (w.split() == name) out.push_back(&w);
    }
    return out;
  }

  struct Data {
    std::unique_ptr<WindowDataset> train, val;
    Normalization normalization;
  };
  static Data MakeData(const ModelConfig& model) {
    Data d;
    auto train = WindowDataset::Build(*nusc_, Split("train"), SmallInput(), model, 2);
    auto val = WindowDataset::Build(*nusc_, Split("val"), SmallInput(), model, 2);
    EXPECT_OK(train.status());
    EXPECT_OK(val.status());
    d.train = *std::move(train);
    d.val = *std::move(val);
    estimation::NoiseConfig noise = Noise();
    noise.set_seed(99);
    auto normalization = d.train->ComputeNormalization(noise, 2);
    EXPECT_OK(normalization.status());
    d.normalization = *normalization;
    EXPECT_OK(d.train->SetNormalization(d.normalization));
    EXPECT_OK(d.val->SetNormalization(d.normalization));
    return d;
  }

  static TrainSetup Setup(const Data& d, const ModelConfig& model, int epochs,
                          const std::string& checkpoint) {
    TrainSetup s;
    *s.meta.mutable_input() = SmallInput();
    *s.meta.mutable_model() = model;
    TrainConfig t;
    t.set_epochs(epochs);
    t.set_batch_size(8);
    t.set_accumulation_steps(2);
    t.set_learning_rate(2e-3);
    EXPECT_OK(ResolveTrainConfig(&t));
    *s.meta.mutable_train() = t;
    *s.meta.mutable_normalization() = d.normalization;
    s.train_noise = Noise();
    s.train_noise.set_seed(5);
    s.val_noise = Noise();
    s.checkpoint_path = checkpoint;
    s.show_progress = false;
    return s;
  }

  static nuscenes::NuScenes* nusc_;
  static nuscenes::WindowIndex* index_;
};
nuscenes::NuScenes* TinyTest::nusc_ = nullptr;
nuscenes::WindowIndex* TinyTest::index_ = nullptr;

// Every tensor of a checkpoint's model, by name.
std::map<std::string, torch::Tensor> Weights(const std::string& checkpoint) {
  CheckpointMeta meta;
  auto model = LoadCheckpoint(checkpoint, &meta);
  EXPECT_OK(model.status());
  std::map<std::string, torch::Tensor> out;
  for (const auto& p : (*model)->named_parameters()) out[p.key()] = p.value();
  for (const auto& b : (*model)->named_buffers()) out[b.key()] = b.value();
  return out;
}

TEST_F(TinyTest, DatasetHasWindowsSharedKeyframesAndNoGroundTruthInInputs) {
  Data d = MakeData(SmallModel());
  ASSERT_GT(d.train->size(), 4u);
  ASSERT_GT(d.val->size(), 0u);
  // Windows overlap with stride 1, so keyframes are shared.
  EXPECT_LT(d.train->keyframes().size(), d.train->size() * 4);
  EXPECT_EQ(d.train->keyframes()[0].bev.size(), 22u * 25 * 25);

  // The box features are the noisy boxes: another noise seed changes them, the label stays.
  bev::BevRasterizer rasterizer(d.train->crop_grid());
  estimation::NoiseConfig a = Noise(), b = Noise();
  b.set_seed(a.seed() + 1);
  const Sample sa = d.train->MakeSample(0, estimation::BoxNoise(a), &rasterizer);
  const Sample sb = d.train->MakeSample(0, estimation::BoxNoise(b), &rasterizer);
  EXPECT_NE(sa.boxes, sb.boxes);
  EXPECT_NE(sa.crops, sb.crops);
  EXPECT_EQ(sa.label, sb.label);
  // Decoding the normalized target gives the label back: target = label - FD prior.
  const float target[2] = {sa.target[0], sa.target[1]};
  EXPECT_NEAR((d.train->Decode(target, sa) - sa.label).norm(), 0.0, 1e-4);
  EXPECT_NEAR((sa.prior - estimation::FiniteDifference(sa.noisy)).norm(), 0.0, 1e-12);
}

// Offline windows (issue 32): 2 past keyframes, the target, 2 future. The frames are seen from
// the target's ego frame, the prior is at the target, and a causal model's input refuses them.
TEST_F(TinyTest, AnOfflineWindowIsSeenFromItsTarget) {
  nuscenes::WindowConfig wc;
  wc.set_split_file("splits.textproto");
  wc.set_num_frames(5);
  wc.set_num_future_frames(2);
  ASSERT_OK(nuscenes::ResolveWindowConfig(&wc));
  ASSERT_OK_AND_ASSIGN(const nuscenes::WindowIndex index, nuscenes::BuildWindows(*nusc_, wc));
  std::vector<const nuscenes::Window*> windows;
  for (const auto& w : index.windows()) {
    if (w.split() == "train") windows.push_back(&w);
  }
  ASSERT_GT(windows.size(), 2u);
  InputConfig input = SmallInput();
  input.set_num_frames(5);
  input.set_min_frames(5);
  input.set_num_future_frames(2);
  ASSERT_OK(ResolveInputConfig(&input));
  ASSERT_OK_AND_ASSIGN(auto data, WindowDataset::Build(*nusc_, windows, input, SmallModel(), 2));
  const DatasetWindow& w = data->window(0);
  ASSERT_EQ(w.frames.size(), 5u);
  EXPECT_NEAR(w.frames[2].theta_rad, 0.0, 1e-12);  // the inverse of a pose times the pose
  EXPECT_NEAR(w.frames[2].tx_m, 0.0, 1e-9);
  EXPECT_NEAR(w.frames[2].ty_m, 0.0, 1e-9);
  EXPECT_NEAR(w.truth[2].ego_xy.norm(), 0.0, 1e-9);
  // The ego moves: the other frames' transforms are not the identity.
  EXPECT_GT(std::hypot(w.frames[4].tx_m, w.frames[4].ty_m), 0.1);
  bev::BevRasterizer rasterizer(data->crop_grid());
  const Sample s = data->MakeSample(0, estimation::BoxNoise(Noise()), &rasterizer);
  EXPECT_EQ(s.prior, estimation::FiniteDifference(s.noisy, 2));
  EXPECT_NE(s.prior, estimation::FiniteDifference(s.noisy));
  // A causal model's input (num_future_frames 0) refuses these windows, naming one.
  InputConfig causal = input;
  causal.clear_num_future_frames();
  EXPECT_THAT(WindowDataset::Build(*nusc_, windows, causal, SmallModel(), 2).status(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr(absl::StrCat("window ", windows[0]->id(),
                                              " has 2 frames before its target and 2 after"))));
  // A window short of a future frame (a track's end) is padded at the back, so that its target
  // stays at index 2 of 5.
  nuscenes::Window shrunk = *windows[0];
  shrunk.mutable_frames()->RemoveLast();
  InputConfig shorter = input;
  shorter.set_min_frames(4);
  ASSERT_OK(ResolveInputConfig(&shorter));
  ASSERT_OK_AND_ASSIGN(auto short_data,
                       WindowDataset::Build(*nusc_, {&shrunk}, shorter, SmallModel(), 1));
  Data d = MakeData(SmallModel());
  ASSERT_OK(short_data->SetNormalization(d.normalization));
  const Sample padded = short_data->MakeSample(0, estimation::BoxNoise(Noise()), &rasterizer);
  ASSERT_OK(padded.status);
  ASSERT_EQ(padded.keyframes.size(), 5u);
  EXPECT_EQ(padded.valid_frames, 4);
  EXPECT_EQ(padded.pad_back, 1);
  EXPECT_EQ(padded.keyframes[2], short_data->window(0).frames[2].keyframe);
  EXPECT_EQ(padded.keyframes[4], padded.keyframes[3]);
  EXPECT_EQ(padded.prior, estimation::FiniteDifference(padded.noisy, 2));
}

// `json` (a sample_annotation.json) with every record's translation moved by up to 0.4 m a
// record, differently for each: the truth and every label velocity change, nothing else.
std::string MoveAnnotations(const std::string& json) {
  const std::string kKey = "\"translation\":[";
  std::string out;
  size_t at = 0;
  for (int record = 0;; ++record) {
    const size_t key = json.find(kKey, at);
    if (key == std::string::npos) break;
    const size_t begin = key + kKey.size(), end = json.find(']', begin);
    out.append(json, at, begin - at);
    double xyz[3];
    EXPECT_EQ(std::sscanf(json.c_str() + begin, "%lf,%lf,%lf", &xyz[0], &xyz[1], &xyz[2]), 3);
    xyz[0] += 0.4 * std::sin(1.3 * record);
    xyz[1] += 0.4 * std::cos(2.1 * record);
    absl::StrAppendFormat(&out, "%.17g,%.17g,%.17g", xyz[0], xyz[1], xyz[2]);
    at = end;
  }
  out.append(json, at, std::string::npos);
  return out;
}

// What would catch a leak of the ground truth into the inputs: the same sweep files and the same
// input boxes, the annotations alone moved (truth and labels), and every input the model or a
// prior sees stays the same bit for bit: the keyframes' BEVs, the crops, the box features and
// the priors (finite difference, LiDAR refit, and the tracker's own velocity).
TEST_F(TinyTest, InputsAreBitIdenticalWhenOnlyTheAnnotationsMove) {
  namespace fs = std::filesystem;
  const std::string original = TmpPath("tiny"), moved = TmpPath("tiny_moved");
  fs::remove_all(moved);
  // Hard links: the sweep files are the same files; the table written below replaces its link.
  fs::copy(original, moved, fs::copy_options::recursive | fs::copy_options::create_hard_links);
  const std::string table = moved + "/v1.0-synthetic-tiny/sample_annotation.json";
  ASSERT_OK_AND_ASSIGN(const std::string json, ReadFileToString(table));
  ASSERT_OK(WriteFileAtomically(table, MoveAnnotations(json)));
  ASSERT_OK_AND_ASSIGN(auto moved_nusc, nuscenes::NuScenes::Load(moved, "v1.0-synthetic-tiny"));
  nuscenes::WindowConfig wc;
  wc.set_split_file("splits.textproto");
  ASSERT_OK(nuscenes::ResolveWindowConfig(&wc));
  ASSERT_OK_AND_ASSIGN(nuscenes::WindowIndex moved_index, nuscenes::BuildWindows(*moved_nusc, wc));
  std::vector<const nuscenes::Window*> moved_train;
  for (const auto& w : moved_index.windows()) {
    if (w.split() == "train") moved_train.push_back(&w);
  }

  InputConfig input = SmallInput();
  input.mutable_lidar();
  ASSERT_OK(ResolveInputConfig(&input));
  for (const ModelConfig::Prior prior :
       {ModelConfig::FINITE_DIFFERENCE, ModelConfig::LIDAR_REFIT_KALMAN, ModelConfig::DETECTOR}) {
    SCOPED_TRACE(ModelConfig::Prior_Name(prior));
    ModelConfig model = SmallModel();
    model.set_prior(prior);
    ASSERT_OK_AND_ASSIGN(auto a, WindowDataset::Build(*nusc_, Split("train"), input, model, 2));
    ASSERT_OK_AND_ASSIGN(auto b, WindowDataset::Build(*moved_nusc, moved_train, input, model, 2));

    std::map<int32_t, const Keyframe*> bev_of_sample;
    for (const Keyframe& k : b->keyframes()) bev_of_sample[k.sample] = &k;
    int keyframes_compared = 0;
    for (const Keyframe& k : a->keyframes()) {
      auto it = bev_of_sample.find(k.sample);
      if (it == bev_of_sample.end()) continue;
      EXPECT_TRUE(k.bev == it->second->bev) << "keyframe of sample " << k.sample;
      EXPECT_TRUE(k.crop_points == it->second->crop_points) << "keyframe of sample " << k.sample;
      ++keyframes_compared;
    }
    EXPECT_GT(keyframes_compared, 4);

    std::map<int32_t, size_t> moved_window;
    for (size_t j = 0; j < b->size(); ++j) moved_window[b->window(j).window.id()] = j;
    bev::BevRasterizer rasterizer(a->crop_grid());
    const estimation::BoxNoise noise(Noise());
    int windows_compared = 0, labels_moved = 0;
    for (size_t i = 0; i < a->size(); ++i) {
      auto it = moved_window.find(a->window(i).window.id());
      if (it == moved_window.end()) continue;  // the moved truth left the speed or range filter
      // One input track for both: the original truth's noisy boxes, with a made-up tracker
      // velocity at each frame for the DETECTOR prior.
      estimation::Track boxes = a->MakeSample(i, noise, &rasterizer).noisy;
      for (size_t k = 0; k < boxes.size(); ++k)
        boxes[k].velocity_mps = Eigen::Vector2d(1.0 + k, -0.5 * k);
      const Sample sa = a->MakeSampleFromTrack(i, boxes, &rasterizer);
      const Sample sb = b->MakeSampleFromTrack(it->second, boxes, &rasterizer);
      ASSERT_OK(sa.status);
      ASSERT_OK(sb.status);
      const int32_t id = a->window(i).window.id();
      EXPECT_TRUE(sa.crops == sb.crops) << id;
      EXPECT_TRUE(sa.boxes == sb.boxes) << id;
      EXPECT_TRUE(sa.prior.x() == sb.prior.x() && sa.prior.y() == sb.prior.y()) << id;
      EXPECT_EQ(sa.keyframes.size(), sb.keyframes.size()) << id;
      labels_moved += sa.label != sb.label;
      ++windows_compared;
    }
    EXPECT_GT(windows_compared, 4);
    // The test means something only if the truth did move under the same inputs.
    EXPECT_GT(labels_moved, windows_compared / 2);
    std::printf("%s: %d keyframes and %d windows compared, %d labels moved\n",
                ModelConfig::Prior_Name(prior).c_str(), keyframes_compared, windows_compared,
                labels_moved);
  }
}

// The no-yaw ablation sees no heading: the same boxes turned any way give the same inputs,
// while the full model's inputs change.
TEST_F(TinyTest, NoYawInputsDoNotDependOnTheHeading) {
  const InputConfig input = SmallInput();
  for (const bool use_yaw : {false, true}) {
    SCOPED_TRACE(use_yaw ? "use_yaw" : "no yaw");
    ModelConfig model = SmallModel();
    model.set_use_yaw(use_yaw);
    ASSERT_OK_AND_ASSIGN(auto data, WindowDataset::Build(*nusc_, Split("train"), input, model, 2));
    bev::BevRasterizer rasterizer(data->crop_grid());
    const estimation::BoxNoise noise(Noise());
    int compared = 0, changed = 0;
    for (size_t i = 0; i < data->size() && compared < 8; ++i) {
      const estimation::Track boxes = data->MakeSample(i, noise, &rasterizer).noisy;
      estimation::Track turned = boxes;
      for (size_t k = 0; k < turned.size(); ++k) turned[k].box.yaw += 0.7 + 0.3 * k;
      const Sample a = data->MakeSampleFromTrack(i, boxes, &rasterizer);
      const Sample b = data->MakeSampleFromTrack(i, turned, &rasterizer);
      ASSERT_OK(a.status);
      ASSERT_OK(b.status);
      const bool same = a.crops == b.crops && a.boxes == b.boxes && a.prior == b.prior;
      if (!use_yaw) {
        EXPECT_TRUE(same) << "window " << i;
      }
      changed += !same;
      ++compared;
    }
    EXPECT_EQ(compared, 8);
    if (use_yaw) {
      EXPECT_EQ(changed, compared);
    }
  }
}

// The LiDAR prior is the lidar_refit_kalman baseline on the same noisy boxes: the dataset's
// keyframe-sweep points (planar frame changes) against TargetPointSource's (3D ego poses).
TEST_F(TinyTest, LidarPriorIsTheLidarRefitBaseline) {
  ModelConfig model = SmallModel();
  model.set_prior(ModelConfig::LIDAR_REFIT_KALMAN);
  InputConfig input = SmallInput();
  input.mutable_lidar();
  ASSERT_OK(ResolveInputConfig(&input));
  for (const int64_t memory_mib : {0, 1}) {  // in memory, and streamed
    input.set_keyframe_memory_mib(memory_mib);
    ASSERT_OK_AND_ASSIGN(auto data, WindowDataset::Build(*nusc_, Split("train"), input, model, 2));
    const estimation::BoxNoise noise(Noise());
    const estimation::TargetPointSource source(*nusc_, input.lidar());
    bev::BevRasterizer rasterizer(data->crop_grid());
    int compared = 0;
    for (size_t i = 0; i < data->size(); ++i) {
      const Sample s = data->MakeSample(i, noise, &rasterizer);
      ASSERT_OK(s.status);
      ASSERT_OK_AND_ASSIGN(auto points, source.Gather(data->window(i).window, s.noisy));
      const Eigen::Vector2d baseline =
          estimation::RefitKalmanEstimate(input.lidar(), input.estimators(), s.noisy, points)
              .velocity;
      EXPECT_LT((s.prior - baseline).norm(), 0.02) << "window " << i;
      EXPECT_TRUE(s.prior.allFinite());
      // Not the FD prior.
      EXPECT_GT((s.prior - estimation::FiniteDifference(s.noisy)).norm(), 1e-6);
      ++compared;
    }
    EXPECT_GT(compared, 3);
  }
}

TEST(KeyframeTest, CropsFromNearbyTilesEqualCropsFromAllPoints) {
  // Random points around the ego, tiled; crops at many poses read only the tiles they overlap.
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> xy(-60, 60), z(-2, 4), intensity(0, 255);
  std::vector<float> points;
  for (int i = 0; i < 20000; ++i)
    points.insert(points.end(), {xy(rng), xy(rng), z(rng), intensity(rng)});
  Keyframe kf;
  TileCropPoints(points, 200, &kf);
  EXPECT_EQ(kf.crop_points.size(), points.size());
  // One point far away is dropped and does not size the tile grid: at most 2 x 200 m of tiles.
  std::vector<float> far = points;
  far.insert(far.end(), {1e6f, -1e6f, 0.0f, 1.0f});
  Keyframe bounded;
  TileCropPoints(far, 200, &bounded);
  EXPECT_EQ(bounded.crop_points, kf.crop_points);
  EXPECT_EQ(bounded.tile_rows, kf.tile_rows);
  EXPECT_LE(bounded.tile_rows, static_cast<int>(400 / Keyframe::kCropTileM) + 1);
  const InputConfig input = SmallInput();
  bev::BevRasterizer rasterizer(bev::CropGridConfig(input.bev(), input.crop()));
  const double radius = (0.5 * std::sqrt(2.0) * 16 + 1) * 1.0;
  for (const auto& [cx, cy, yaw] : std::vector<std::array<double, 3>>{
           {0, 0, 0}, {10.3, -7.9, 0.7}, {-55, 58, 2.5}, {31, 4, -1.2}, {70, 70, 0.3}}) {
    bev::BevImage all, near;
    rasterizer.RasterizeCrop(points.data(), points.size() / 4, 4, cx, cy, yaw, &all);
    std::vector<bev::PointSpan> spans;
    kf.SpansNear(cx, cy, radius, &spans);
    size_t subset = 0;
    for (const bev::PointSpan& span : spans) subset += span.count;
    EXPECT_LT(subset, points.size() / 4);
    near.data.assign(all.data.size(), 0.0f);
    ASSERT_OK(rasterizer.RasterizeCrop(spans, 4, cx, cy, yaw, nullptr, near.data.data()));
    EXPECT_EQ(all.data, near.data) << cx << ", " << cy;
  }
}

TEST_F(TinyTest, BevCacheIsWrittenOnceAndReadBack) {
  const ModelConfig model = SmallModel();
  InputConfig cached = SmallInput();
  cached.set_bev_cache_dir(TmpPath("bev_cache"));
  ASSERT_OK_AND_ASSIGN(auto plain,
                       WindowDataset::Build(*nusc_, Split("train"), SmallInput(), model, 2));
  ASSERT_OK_AND_ASSIGN(auto first, WindowDataset::Build(*nusc_, Split("train"), cached, model, 2));
  ASSERT_OK_AND_ASSIGN(auto second, WindowDataset::Build(*nusc_, Split("train"), cached, model, 2));
  ASSERT_EQ(first->keyframes().size(), plain->keyframes().size());
  for (size_t k = 0; k < plain->keyframes().size(); ++k) {
    const auto& a = plain->keyframes()[k].bev;
    const auto& b = first->keyframes()[k].bev;
    EXPECT_EQ(b, second->keyframes()[k].bev) << k;  // the first run trains on what it cached
    for (size_t i = 0; i < a.size(); ++i) {
      ASSERT_NEAR(b[i], a[i], std::abs(a[i]) / 2048 + 1e-7) << k << " " << i;
    }
  }
  // A corrupt cache file is an error naming it, not a silent re-rasterization.
  for (const auto& entry : std::filesystem::directory_iterator(TmpPath("bev_cache"))) {
    std::ofstream(entry.path()) << "junk";
    break;
  }
  EXPECT_THAT(WindowDataset::Build(*nusc_, Split("train"), cached, model, 2).status(),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr(".bevc")));
}

TEST_F(TinyTest, StreamedKeyframesGiveTheSameNormalizationSamplesAndBatches) {
  const ModelConfig model = SmallModel();
  for (const bool use_cache : {false, true}) {
    InputConfig in_memory = SmallInput();
    if (use_cache) in_memory.set_bev_cache_dir(TmpPath("stream_cache"));
    InputConfig streamed = in_memory;
    // Two of the tiny dataset's keyframes (about 1.7 MB each, mostly crop points) fit in 4 MiB:
    // most loads evict another one.
    streamed.set_keyframe_memory_mib(4);
    ASSERT_OK_AND_ASSIGN(auto a, WindowDataset::Build(*nusc_, Split("train"), in_memory, model, 2));
    ASSERT_OK_AND_ASSIGN(auto b, WindowDataset::Build(*nusc_, Split("train"), streamed, model, 2));
    ASSERT_TRUE(b->streamed());
    ASSERT_GE(b->keyframes().size(), 8u);
    EXPECT_TRUE(b->keyframes()[0].bev.empty());  // nothing held but the sample
    ASSERT_OK_AND_ASSIGN(const Normalization na, a->ComputeNormalization(Noise(), 2));
    ASSERT_OK_AND_ASSIGN(const Normalization nb, b->ComputeNormalization(Noise(), 2));
    EXPECT_EQ(na.SerializeAsString(), nb.SerializeAsString()) << use_cache;
    ASSERT_OK(a->SetNormalization(na));
    ASSERT_OK(b->SetNormalization(nb));
    for (size_t k = 0; k < a->keyframes().size(); ++k) {
      ASSERT_OK_AND_ASSIGN(auto kf, b->GetKeyframe(static_cast<int32_t>(k)));
      EXPECT_EQ(kf->bev, a->keyframes()[k].bev) << k;
      EXPECT_EQ(kf->crop_points, a->keyframes()[k].crop_points) << k;
    }
    std::vector<size_t> all(a->size());
    for (size_t i = 0; i < all.size(); ++i) all[i] = i;
    const estimation::BoxNoise noise(Noise());
    const std::vector<Sample> sa = MakeSamples(*a, all, noise, 2);
    const std::vector<Sample> sb = MakeSamples(*b, all, noise, 2);
    for (size_t i = 0; i < all.size(); ++i) {
      ASSERT_OK(sb[i].status);
      EXPECT_EQ(sa[i].crops, sb[i].crops) << i;
      EXPECT_EQ(sa[i].boxes, sb[i].boxes) << i;
    }
    // Held within the budget, and fewer than all.
    EXPECT_LE(b->keyframe_bytes_held(), size_t{4} << 20);
    EXPECT_GE(b->keyframes_held(), 1u);
    EXPECT_LT(b->keyframes_held(), b->keyframes().size());
    ASSERT_OK_AND_ASSIGN(const Batch ba, Collate(*a, model, sa));
    ASSERT_OK_AND_ASSIGN(const Batch bb, Collate(*b, model, sb));
    EXPECT_TRUE(torch::equal(ba.inputs.bev, bb.inputs.bev));
    EXPECT_TRUE(torch::equal(ba.inputs.crops, bb.inputs.crops));
    if (!use_cache) continue;
    // A cache file spoilt after the build: the keyframe's next load fails, naming the file, and
    // the sample that needed it cannot be collated.
    for (const auto& entry : std::filesystem::directory_iterator(TmpPath("stream_cache"))) {
      std::ofstream(entry.path()) << "junk";
    }
    const std::vector<Sample> spoilt = MakeSamples(*b, all, noise, 2);
    EXPECT_THAT(Collate(*b, model, spoilt).status(),
                StatusIs(absl::StatusCode::kDataLoss, HasSubstr(".bevc")));
  }
}

TEST_F(TinyTest, ShortRunLowersValidationLossAndIsDeterministic) {
  const ModelConfig model = SmallModel();
  Data d = MakeData(model);
  TrainSetup setup = Setup(d, model, 12, TmpPath("run_a.pt"));
  // Few steps an epoch on tiny: a higher rate gets past the first flat epochs.
  setup.meta.mutable_train()->set_learning_rate(6e-3);
  ASSERT_OK_AND_ASSIGN(CheckpointMeta a, Train(setup, *d.train, d.val.get()));
  ASSERT_EQ(a.history_size(), 12);
  for (int e = 0; e < 12; ++e) {
    std::printf("epoch %d: train %.4f val %.4f\n", e + 1, a.history(e).train_loss(),
                a.history(e).val_loss());
  }
  // The training loss falls; the tiny world's one validation scene is noisy (jittered labels,
  // occlusions), so its loss must fall below the first epoch's at some epoch, not at the last.
  EXPECT_LT(a.history(11).train_loss(), a.history(0).train_loss());
  double best_val = a.history(0).val_loss();
  for (int e = 1; e < 12; ++e) best_val = std::min(best_val, a.history(e).val_loss());
  EXPECT_LT(best_val, a.history(0).val_loss());

  setup.checkpoint_path = TmpPath("run_b.pt");
  ASSERT_OK_AND_ASSIGN(CheckpointMeta b, Train(setup, *d.train, d.val.get()));
  for (int e = 0; e < 12; ++e) {
    EXPECT_EQ(a.history(e).train_loss(), b.history(e).train_loss()) << "epoch " << e + 1;
    EXPECT_EQ(a.history(e).val_loss(), b.history(e).val_loss()) << "epoch " << e + 1;
  }
}

// Windows from the synthetic tracker's output (estimation/tracker_windows.h) with the DETECTOR
// prior: the tracker's boxes under any noise, its velocity as the prior and as the box
// features' (vx, vy), windows of 1 to 4 frames padded at the front, and a model that trains
// and predicts on them.
TEST_F(TinyTest, TrackerWindowsTrainWithTheirOwnBoxesAndTheDetectorPrior) {
  synthetic::SyntheticDetectorConfig detector;
  detector.set_grade("lidar");
  ASSERT_OK(synthetic::ResolveDetectorConfig(&detector));
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results tracks,
                       synthetic::SyntheticTracks(*nusc_, detector));
  std::vector<std::string> scenes;
  for (const auto& scene : nusc_->scenes()) scenes.push_back(scene.name);
  estimation::TrackerWindowConfig tc;
  tc.min_frames = 1;
  ASSERT_OK_AND_ASSIGN(const estimation::TrackerWindows windows,
                       estimation::BuildTrackerWindows(*nusc_, tracks, scenes, "train", tc));
  ASSERT_GT(windows.tracks.size(), 40u);
  ModelConfig model = SmallModel();
  model.set_prior(ModelConfig::DETECTOR);
  InputConfig input = SmallInput();
  input.set_min_frames(1);
  ASSERT_OK(ResolveInputConfig(&input));
  ASSERT_OK_AND_ASSIGN(auto data, WindowDataset::Build(*nusc_, windows.tracks, input, model, 2));
  ASSERT_OK_AND_ASSIGN(const Normalization norm, data->ComputeNormalization(Noise(), 2));
  ASSERT_OK(data->SetNormalization(norm));

  bev::BevRasterizer rasterizer(data->crop_grid());
  estimation::NoiseConfig a = Noise(), b = Noise();
  b.set_seed(a.seed() + 1);
  std::map<int, int> by_frames;
  for (size_t i = 0; i < data->size(); ++i) {
    const estimation::WindowTracks& w = windows.tracks[i];
    const Sample sa = data->MakeSample(i, estimation::BoxNoise(a), &rasterizer);
    const Sample sb = data->MakeSample(i, estimation::BoxNoise(b), &rasterizer);
    ASSERT_OK(sa.status);
    EXPECT_EQ(sa.boxes, sb.boxes) << "window " << i;  // no noise on a tracker's boxes
    EXPECT_EQ(sa.prior, w.input.back().velocity_mps);
    const int n = static_cast<int>(w.input.size());
    EXPECT_EQ(sa.valid_frames, n);
    ASSERT_EQ(sa.keyframes.size(), 4u);
    ASSERT_EQ(sa.boxes.size(), 40u);
    for (int k = 0; k < 4 - n; ++k) {
      EXPECT_EQ(sa.keyframes[k], sa.keyframes[4 - n]);
      EXPECT_TRUE(std::equal(sa.boxes.begin() + 10 * k, sa.boxes.begin() + 10 * k + 10,
                             sa.boxes.begin() + 10 * (4 - n)));
    }
    // The final (vx, vy) feature is the tracker's velocity, normalized.
    const double vx = w.input.back().velocity_mps.x();
    EXPECT_NEAR(sa.boxes[38], (vx - norm.box_mean(8)) / norm.box_std(8), 1e-4);
    ++by_frames[n];
  }
  EXPECT_GT(by_frames[1], 0);
  EXPECT_GT(by_frames[2], 0);
  EXPECT_GT(by_frames[4], 0);

  std::vector<size_t> all(data->size());
  std::iota(all.begin(), all.end(), 0);
  ASSERT_OK_AND_ASSIGN(const Batch batch,
                       Collate(*data, model, MakeSamples(*data, all, estimation::BoxNoise(a), 2)));
  ASSERT_TRUE(batch.inputs.padding.defined());
  int64_t padded = 0;
  for (const auto& [n, count] : by_frames) padded += static_cast<int64_t>(4 - n) * count;
  EXPECT_EQ(batch.inputs.padding.sum().item<int64_t>(), padded);

  Data d;
  d.normalization = norm;
  TrainSetup setup = Setup(d, model, 2, TmpPath("tracker.pt"));
  *setup.meta.mutable_input() = input;
  ASSERT_OK_AND_ASSIGN(const CheckpointMeta meta, Train(setup, *data, nullptr));
  EXPECT_TRUE(std::isfinite(meta.history(1).train_loss()));
  ASSERT_OK_AND_ASSIGN(auto predictor, Predictor::Load(TmpPath("tracker.pt")));
  std::vector<estimation::Track> inputs;
  for (const auto& w : windows.tracks) inputs.push_back(w.input);
  ASSERT_OK_AND_ASSIGN(const std::vector<Eigen::Vector2d> v,
                       predictor->PredictTracks(*data, inputs));
  for (const Eigen::Vector2d& x : v) EXPECT_TRUE(x.allFinite());
}

TEST_F(TinyTest, ResumedRunEndsWithTheSameWeights) {
  const ModelConfig model = SmallModel();
  Data d = MakeData(model);
  TrainSetup whole = Setup(d, model, 3, TmpPath("whole.pt"));
  ASSERT_OK(Train(whole, *d.train, d.val.get()).status());

  TrainSetup part = Setup(d, model, 3, TmpPath("resumed.pt"));
  part.stop_after_epochs = 1;  // interrupted after the first epoch's checkpoint
  ASSERT_OK_AND_ASSIGN(CheckpointMeta first, Train(part, *d.train, d.val.get()));
  EXPECT_EQ(first.epochs_done(), 1);
  part.stop_after_epochs = 0;
  part.resume = true;
  ASSERT_OK_AND_ASSIGN(CheckpointMeta resumed, Train(part, *d.train, d.val.get()));
  EXPECT_EQ(resumed.epochs_done(), 3);
  EXPECT_EQ(resumed.history_size(), 3);

  const auto w1 = Weights(TmpPath("whole.pt")), w2 = Weights(TmpPath("resumed.pt"));
  ASSERT_EQ(w1.size(), w2.size());
  for (const auto& [name, tensor] : w1) {
    EXPECT_TRUE(torch::equal(tensor, w2.at(name))) << name;
  }

  // A different config does not resume silently.
  TrainSetup other = part;
  other.meta.mutable_train()->set_learning_rate(1e-4);
  EXPECT_THAT(Train(other, *d.train, d.val.get()).status(),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("cannot resume")));
}

TEST_F(TinyTest, CheckpointRoundTripGivesBitIdenticalPredictions) {
  const ModelConfig model = SmallModel();
  Data d = MakeData(model);
  TrainSetup setup = Setup(d, model, 2, TmpPath("roundtrip.pt"));
  ASSERT_OK(Train(setup, *d.train, d.val.get()).status());

  // In memory: the loaded model's own forward pass on the validation windows.
  CheckpointMeta meta;
  ASSERT_OK_AND_ASSIGN(TemporalVelocityPredictor net, LoadCheckpoint(setup.checkpoint_path, &meta));
  net->SetTraining(false);
  std::vector<size_t> all(d.val->size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = i;
  const std::vector<Sample> samples =
      MakeSamples(*d.val, all, estimation::BoxNoise(setup.val_noise), 1);
  torch::Tensor y;
  {
    torch::NoGradGuard no_grad;
    ASSERT_OK_AND_ASSIGN(const Batch batch, Collate(*d.val, model, samples));
    y = net->forward(batch.inputs).contiguous();
  }
  // Saved again and loaded by the predictor, which rebuilds the dataset from the checkpoint.
  ASSERT_OK(SaveCheckpoint(TmpPath("roundtrip2.pt"), meta, net, nullptr));
  ASSERT_OK_AND_ASSIGN(auto predictor, Predictor::Load(TmpPath("roundtrip2.pt")));
  ASSERT_OK_AND_ASSIGN(auto data, predictor->BuildDataset(*nusc_, Split("val"), 2));
  // The same batch as above: batch composition changes float rounding inside the kernels.
  ASSERT_OK_AND_ASSIGN(
      const std::vector<Eigen::Vector2d> v,
      predictor->Predict(*data, setup.val_noise, static_cast<int>(samples.size())));
  ASSERT_EQ(v.size(), samples.size());
  for (size_t i = 0; i < v.size(); ++i) {
    const Eigen::Vector2d expected = d.val->Decode(y.data_ptr<float>() + 2 * i, samples[i]);
    EXPECT_EQ(v[i].x(), expected.x()) << i;
    EXPECT_EQ(v[i].y(), expected.y()) << i;
  }
}

TEST_F(TinyTest, ANonFiniteLossStopsTrainingNamingTheStep) {
  const ModelConfig model = SmallModel();
  Data d = MakeData(model);
  TrainSetup setup = Setup(d, model, 1, TmpPath("nan.pt"));
  // Fixed input boxes with one NaN coordinate: the loss of its batch is NaN.
  std::vector<estimation::Track> tracks;
  for (size_t i = 0; i < d.train->size(); ++i) tracks.push_back(d.train->window(i).truth);
  for (auto& track : tracks) track[1].box.h = std::nan("");  // a box feature only
  setup.train_tracks = &tracks;
  setup.show_progress = false;
  EXPECT_THAT(Train(setup, *d.train, nullptr).status(),
              StatusIs(absl::StatusCode::kFailedPrecondition,
                       AllOf(HasSubstr("epoch 1, batch 1"), HasSubstr("loss is nan"))));
  EXPECT_FALSE(FileExists(TmpPath("nan.pt")));  // no checkpoint of a broken run
}

TEST_F(TinyTest, FrozenSubmodulesDoNotChange) {
  const ModelConfig model = SmallModel();
  Data d = MakeData(model);
  TrainSetup setup = Setup(d, model, 2, TmpPath("frozen.pt"));
  setup.meta.mutable_train()->add_freeze("bev_encoder");
  setup.meta.mutable_train()->add_freeze("crop_encoder");
  ASSERT_OK(Train(setup, *d.train, d.val.get()).status());
  // The trainer's initial weights: the same seed, the same construction.
  torch::manual_seed(setup.meta.train().seed());
  TemporalVelocityPredictor initial(model, 4, 22);
  std::map<std::string, torch::Tensor> before;
  for (const auto& p : initial->named_parameters()) before[p.key()] = p.value();
  for (const auto& b : initial->named_buffers()) before[b.key()] = b.value();
  int frozen = 0, changed = 0;
  for (const auto& [name, tensor] : Weights(setup.checkpoint_path)) {
    const bool is_frozen =
        name.rfind("bev_encoder.", 0) == 0 || name.rfind("crop_encoder.", 0) == 0;
    if (is_frozen) {
      ++frozen;
      EXPECT_TRUE(torch::equal(tensor, before.at(name))) << name;  // BatchNorm statistics too
    } else if (!torch::equal(tensor, before.at(name))) {
      ++changed;
    }
  }
  EXPECT_GT(frozen, 10);
  EXPECT_GT(changed, 10);
}

// A warm start (TrainSetup.init_checkpoint) from a model of another prior: the frozen encoders
// keep the pretrained weights, not the seed's fresh ones; a network of another width is refused.
TEST_F(TinyTest, WarmStartBeginsFromAPretrainedNetworkOfAnotherPrior) {
  const ModelConfig fd_model = SmallModel();
  Data fd_data = MakeData(fd_model);
  TrainSetup pretrain = Setup(fd_data, fd_model, 1, TmpPath("pretrained.pt"));
  pretrain.meta.mutable_train()->set_seed(7);
  ASSERT_OK(Train(pretrain, *fd_data.train, nullptr).status());

  ModelConfig kalman_model = fd_model;
  kalman_model.set_prior(ModelConfig::KALMAN_RTS);
  EXPECT_TRUE(SameArchitecture(fd_model, kalman_model));
  Data kalman_data = MakeData(kalman_model);
  TrainSetup warm = Setup(kalman_data, kalman_model, 1, TmpPath("warm.pt"));
  warm.init_checkpoint = pretrain.checkpoint_path;
  warm.meta.mutable_train()->add_freeze("bev_encoder");
  warm.meta.mutable_train()->add_freeze("crop_encoder");
  ASSERT_OK(Train(warm, *kalman_data.train, nullptr).status());
  const auto pretrained = Weights(pretrain.checkpoint_path);
  int frozen = 0, changed = 0;
  for (const auto& [name, tensor] : Weights(warm.checkpoint_path)) {
    if (name.rfind("bev_encoder.", 0) == 0 || name.rfind("crop_encoder.", 0) == 0) {
      ++frozen;
      EXPECT_TRUE(torch::equal(tensor, pretrained.at(name))) << name;
    } else if (!torch::equal(tensor, pretrained.at(name))) {
      ++changed;  // trained on from the pretrained values
    }
  }
  EXPECT_GT(frozen, 10);
  EXPECT_GT(changed, 10);
  // Without the warm start the same seed's encoders are its fresh ones, not the pretrained.
  torch::manual_seed(warm.meta.train().seed());
  TemporalVelocityPredictor fresh(kalman_model, 4, 22);
  int differ = 0;
  for (const auto& p : fresh->named_parameters()) {
    if (p.key().rfind("bev_encoder.", 0) == 0 && !torch::equal(p.value(), pretrained.at(p.key()))) {
      ++differ;
    }
  }
  EXPECT_GT(differ, 5);

  ModelConfig wider = kalman_model;
  wider.set_box_embed_dim(kalman_model.box_embed_dim() * 2);
  EXPECT_FALSE(SameArchitecture(fd_model, wider));
  TrainSetup mismatched = Setup(kalman_data, wider, 1, TmpPath("mismatched.pt"));
  mismatched.init_checkpoint = pretrain.checkpoint_path;
  EXPECT_THAT(Train(mismatched, *kalman_data.train, nullptr).status(),
              StatusIs(absl::StatusCode::kFailedPrecondition,
                       AllOf(HasSubstr("pretrained.pt"), HasSubstr("differs"))));
  EXPECT_FALSE(FileExists(TmpPath("mismatched.pt")));
}

// A covariance head added to a trained model with everything else frozen: the velocities stay
// the trained model's to the bit, the covariances are finite and positive definite, and the
// head is the only part that changed.
TEST_F(TinyTest, CovarianceHeadOnAFrozenTrainedModelKeepsItsVelocities) {
  const ModelConfig plain = SmallModel();
  Data d = MakeData(plain);
  TrainSetup pretrain = Setup(d, plain, 1, TmpPath("plain.pt"));
  ASSERT_OK(Train(pretrain, *d.train, nullptr).status());

  ModelConfig with_head = plain;
  with_head.set_uncertainty(true);
  TrainSetup head = Setup(d, with_head, 2, TmpPath("with_head.pt"));
  head.init_checkpoint = pretrain.checkpoint_path;
  for (const char* name : {"bev_encoder", "crop_encoder", "box_encoder", "temporal", "head"}) {
    head.meta.mutable_train()->add_freeze(name);
  }
  ASSERT_OK(Train(head, *d.train, d.val.get()).status());
  const auto before = Weights(pretrain.checkpoint_path);
  int head_tensors = 0;
  for (const auto& [name, tensor] : Weights(head.checkpoint_path)) {
    if (name.rfind("uncertainty.", 0) == 0) {
      ++head_tensors;
      continue;
    }
    EXPECT_TRUE(torch::equal(tensor, before.at(name))) << name;
  }
  EXPECT_EQ(head_tensors, 4);  // two Linear layers

  ASSERT_OK_AND_ASSIGN(auto p_plain, Predictor::Load(pretrain.checkpoint_path));
  ASSERT_OK_AND_ASSIGN(auto p_head, Predictor::Load(head.checkpoint_path));
  ASSERT_OK_AND_ASSIGN(auto data, p_plain->BuildDataset(*nusc_, Split("val"), 2));
  std::vector<Eigen::Matrix2d> none, covariances;
  ASSERT_OK_AND_ASSIGN(const auto v_plain, p_plain->Predict(*data, head.val_noise, 16, &none));
  ASSERT_OK_AND_ASSIGN(const auto v_head, p_head->Predict(*data, head.val_noise, 16, &covariances));
  ASSERT_EQ(v_plain.size(), v_head.size());
  ASSERT_GT(v_plain.size(), 5u);
  for (size_t i = 0; i < v_plain.size(); ++i) {
    EXPECT_EQ(v_plain[i], v_head[i]) << i;
    EXPECT_FALSE(none[i].allFinite()) << i;  // no head, no covariance
    const Eigen::Matrix2d& c = covariances[i];
    EXPECT_TRUE(c.allFinite()) << i;
    EXPECT_GT(c(0, 0), 0) << i;
    EXPECT_GT(c.determinant(), 0) << i;
    EXPECT_DOUBLE_EQ(c(0, 1), c(1, 0)) << i;
  }
  // A head dropped again: a warm start from the covariance model into a plain one.
  TrainSetup drop = Setup(d, plain, 1, TmpPath("dropped.pt"));
  drop.init_checkpoint = head.checkpoint_path;
  ASSERT_OK(Train(drop, *d.train, nullptr).status());
  for (const auto& [name, tensor] : Weights(drop.checkpoint_path)) {
    EXPECT_EQ(name.rfind("uncertainty.", 0), std::string::npos) << name;
  }
}

TEST_F(TinyTest, BadCheckpointsAreErrorsNamingTheFile) {
  EXPECT_THAT(Predictor::Load(TmpPath("missing.pt")).status(),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("missing.pt")));
  std::ofstream(TmpPath("garbage.pt")) << "not a checkpoint";
  EXPECT_THAT(Predictor::Load(TmpPath("garbage.pt")).status(),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("garbage.pt")));

  // A few bytes changed inside one tensor's data: the file still reads as an archive, and the
  // checksum catches it.
  const ModelConfig model = SmallModel();
  torch::manual_seed(3);
  TemporalVelocityPredictor net(model, 4, 22);
  CheckpointMeta meta;
  *meta.mutable_model() = model;
  meta.mutable_input()->set_num_frames(4);
  for (int c = 0; c < 22; ++c) meta.mutable_normalization()->mutable_bev()->add_mean(0);
  const std::string good = TmpPath("good.pt"), bad = TmpPath("corrupted.pt");
  ASSERT_OK(SaveCheckpoint(good, meta, net, nullptr));
  CheckpointMeta read;
  ASSERT_OK(LoadCheckpoint(good, &read).status());
  std::string bytes = *ReadFileToString(good);
  // The largest parameter's first 64 bytes, found in the file (tensors are stored uncompressed).
  torch::Tensor largest;
  for (const auto& p : net->named_parameters()) {
    if (!largest.defined() || p.value().numel() > largest.numel()) largest = p.value();
  }
  const torch::Tensor data = largest.detach().contiguous();
  const std::string pattern(static_cast<const char*>(data.data_ptr()), 64);
  const size_t at = bytes.find(pattern);
  ASSERT_NE(at, std::string::npos);
  for (size_t i = 8; i < 24; ++i) bytes[at + i] = static_cast<char>(~bytes[at + i]);
  ASSERT_OK(WriteFileAtomically(bad, bytes));
  EXPECT_THAT(LoadCheckpoint(bad, &read).status(),
              StatusIs(absl::StatusCode::kDataLoss,
                       AllOf(HasSubstr("corrupted.pt"), HasSubstr("checksum"))));
}

}  // namespace
}  // namespace bevel::learning
