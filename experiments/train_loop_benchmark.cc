// The training loop on real batches (issue "Fast where users wait"): learning::Train for one
// epoch over a synthetic dataset whose windows share keyframes, with the demo's input and model
// sizes, batch 16 and every core, to set beside model_benchmark's TrainStep/Cpu_Batch16 (the
// step alone, on random inputs without shared keyframes). The loop's stages alone, on the same
// dataset: MakeSamples (noise draw, crops, box features, normalization), Collate (the copies
// into tensors), and the step on a real collated batch.
//   bazel run -c opt //experiments:train_loop_benchmark
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <numeric>
#include <vector>

#include <torch/torch.h>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/parallel.h"
#include "benchmark/benchmark.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "estimation/box_noise.h"
#include "experiments/experiment.pb.h"
#include "experiments/pipeline.h"
#include "learning/batch.h"
#include "learning/model.h"
#include "learning/trainer.h"
#include "learning/window_dataset.h"

namespace bevel::experiments {
namespace {

constexpr int kBatch = 16;
constexpr int kEpochs = 4;

void Check(const absl::Status& status, const char* what) {
  if (status.ok()) return;
  std::fprintf(stderr, "%s: %s\n", what, status.ToString().c_str());
  std::abort();
}

// A 4-scene, 40-keyframe synthetic world (about 17 s to generate), its train windows under the
// demo's config, normalized. Built once per process.
struct Data {
  ExperimentConfig config;
  std::unique_ptr<nuscenes::NuScenes> nusc;
  nuscenes::WindowIndex index;
  std::unique_ptr<learning::WindowDataset> train;
  learning::Normalization normalization;
};

const Data& TheData() {
  static Data* data = [] {
    auto* d = new Data;
    auto config = LoadExperimentConfig("experiments/configs/demo.textproto", "");
    Check(config.status(), "demo config");
    d->config = *config;
    const std::string root = absl::StrCat(std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp",
                                          "/bevel_train_loop_benchmark");
    Check(RemoveTree(root), "clean");
    auto synthetic = synthetic::PresetConfig("tiny", 5);
    Check(synthetic.status(), "preset");
    synthetic->set_num_scenes(4);
    synthetic->set_keyframes_per_scene(40);
    Check(synthetic::GenerateDataset(*synthetic, root).status(), "generate");
    auto nusc = nuscenes::NuScenes::Load(root, "v1.0-synthetic-tiny");
    Check(nusc.status(), "load");
    d->nusc = *std::move(nusc);
    auto index = nuscenes::BuildWindows(*d->nusc, d->config.windows());
    Check(index.status(), "windows");
    d->index = *std::move(index);
    auto train =
        learning::WindowDataset::Build(*d->nusc, WindowsOf(d->index, "train"), d->config.input(),
                                       d->config.model(), HardwareThreads());
    Check(train.status(), "dataset");
    d->train = *std::move(train);
    auto normalization = d->train->ComputeNormalization(d->config.noise(), HardwareThreads());
    Check(normalization.status(), "normalization");
    d->normalization = *normalization;
    Check(d->train->SetNormalization(d->normalization), "normalize");
    std::fprintf(stderr, "train loop benchmark: %zu windows, %zu keyframes\n", d->train->size(),
                 d->train->keyframes().size());
    return d;
  }();
  return *data;
}

std::vector<size_t> FirstBatch() {
  std::vector<size_t> indices(kBatch);
  std::iota(indices.begin(), indices.end(), 0);
  return indices;
}

// Four epochs of the trainer as `train` runs it (prefetching, batching, the step, the loss;
// its setup, the model's initialization, shared over them), with the demo's training config at
// batch 16 and no validation or checkpoint.
void BM_TrainLoop(benchmark::State& state) {
  const Data& d = TheData();
  learning::TrainSetup setup;
  *setup.meta.mutable_input() = d.config.input();
  *setup.meta.mutable_model() = d.config.model();
  learning::TrainConfig train = d.config.train();
  train.set_epochs(kEpochs);
  train.set_batch_size(kBatch);
  train.set_accumulation_steps(1);
  train.set_validate(false);
  train.set_data_threads(static_cast<int>(state.range(0)));
  train.set_intra_op_threads(static_cast<int>(state.range(1)));
  *setup.meta.mutable_train() = train;
  *setup.meta.mutable_normalization() = d.normalization;
  setup.train_noise = d.config.noise();
  setup.val_noise = d.config.noise();
  setup.show_progress = false;
  for (auto _ : state) {
    auto meta = learning::Train(setup, *d.train, nullptr);
    Check(meta.status(), "train");
  }
  state.SetItemsProcessed(state.iterations() * kEpochs * static_cast<int64_t>(d.train->size()));
  state.counters["threads"] = torch::get_num_threads();
}

void BM_MakeSamples(benchmark::State& state) {
  const Data& d = TheData();
  const estimation::BoxNoise noise(d.config.noise());
  const std::vector<size_t> indices = FirstBatch();
  for (auto _ : state) {
    benchmark::DoNotOptimize(learning::MakeSamples(*d.train, indices, noise, HardwareThreads()));
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}

void BM_Collate(benchmark::State& state) {
  const Data& d = TheData();
  const std::vector<learning::Sample> samples = learning::MakeSamples(
      *d.train, FirstBatch(), estimation::BoxNoise(d.config.noise()), HardwareThreads());
  for (auto _ : state) {
    auto batch = learning::Collate(*d.train, d.config.model(), samples);
    Check(batch.status(), "collate");
    benchmark::DoNotOptimize(batch->inputs.boxes.data_ptr());
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}

// The step alone on a real batch (its windows share keyframes, so fewer BEVs are encoded than
// TrainStep's random inputs).
void BM_TrainStepRealBatch(benchmark::State& state) {
  const Data& d = TheData();
  torch::set_num_threads(HardwareThreads());
  auto batch = learning::Collate(
      *d.train, d.config.model(),
      learning::MakeSamples(*d.train, FirstBatch(), estimation::BoxNoise(d.config.noise()),
                            HardwareThreads()));
  Check(batch.status(), "collate");
  torch::manual_seed(0);
  learning::TemporalVelocityPredictor model(d.config.model(), d.train->num_frames(),
                                            d.train->channels());
  model->SetTraining(true);
  torch::optim::AdamW optimizer(model->parameters(), torch::optim::AdamWOptions(1e-3));
  for (auto _ : state) {
    optimizer.zero_grad();
    torch::Tensor loss =
        torch::nn::functional::huber_loss(model->forward(batch->inputs), batch->targets,
                                          torch::nn::functional::HuberLossFuncOptions().delta(0.5));
    loss.backward();
    optimizer.step();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
  state.counters["bev_rows"] = static_cast<double>(batch->inputs.bev.size(0));
}

// Wall-clock rates: the loop and MakeSamples use several threads.
// The arguments are TrainConfig.data_threads (1, the default; 0: the trainer builds each batch
// itself; 2) and intra_op_threads (0, the default: the cores less the data threads; 2: both
// cores for the step, as before the default).
BENCHMARK(BM_TrainLoop)
    ->Args({1, 0})
    ->Args({1, 2})
    ->Args({0, 0})
    ->Args({2, 0})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(2)
    ->UseRealTime();
BENCHMARK(BM_MakeSamples)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Collate)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_TrainStepRealBatch)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace bevel::experiments
