// Speed of the TemporalVelocityPredictor on this machine's CPU, for the CPU (demo) and the
// paper configurations: inference per window, training windows per second, and the saving
// from encoding each keyframe's full BEV once when several targets share it.
//   tools/run_benchmarks.sh, or bazel run -c opt //experiments:model_benchmark
#include <torch/torch.h>

#include "base/parallel.h"
#include "base/textproto.h"
#include "benchmark/benchmark.h"
#include "experiments/experiment.pb.h"
#include "learning/learning_config.h"
#include "learning/model.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::learning {
namespace {

struct Setup {
  ModelConfig model;
  int bev_cells, crop_cells;
};

Setup FromConfig(const std::string& name) {
  experiments::ExperimentConfig config;
  const std::string path = "experiments/configs/" + name;
  if (!LoadTextProto(path, &config).ok() || !ResolveModelConfig(config.mutable_model()).ok() ||
      !ResolveInputConfig(config.mutable_input()).ok()) {
    std::fprintf(stderr, "cannot load %s\n", path.c_str());
    std::abort();
  }
  return {config.model(), bev::BevCells(config.input().bev()), config.input().crop().size_cells()};
}

// `windows` targets whose 4 frames come from `keyframes` distinct keyframes in all.
ModelInputs Inputs(const Setup& s, int windows, int keyframes) {
  ModelInputs in;
  in.bev = torch::randn({keyframes, 22, s.bev_cells, s.bev_cells});
  in.bev_index =
      torch::remainder(torch::arange(windows * 4, torch::kInt64), keyframes).reshape({windows, 4});
  in.crops = torch::randn({windows, 4, 22, s.crop_cells, s.crop_cells});
  in.boxes = torch::randn({windows, 4, kBoxFeatures});
  return in;
}

void Inference(benchmark::State& state, const std::string& config, int windows) {
  torch::set_num_threads(HardwareThreads());
  const Setup s = FromConfig(config);
  torch::manual_seed(0);
  TemporalVelocityPredictor model(s.model, 4, 22);
  model->SetTraining(false);
  const ModelInputs in = Inputs(s, windows, 4 * windows);  // no sharing: the worst case
  torch::NoGradGuard no_grad;
  for (auto _ : state) benchmark::DoNotOptimize(model->forward(in));
  state.SetItemsProcessed(state.iterations() * windows);
  // Seconds per window (printed with an SI prefix: m = milliseconds).
  state.counters["s_per_window"] =
      benchmark::Counter(static_cast<double>(windows * state.iterations()),
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["params"] = CountParameters(*model);
}

void TrainStep(benchmark::State& state, const std::string& config, int windows) {
  torch::set_num_threads(HardwareThreads());
  const Setup s = FromConfig(config);
  torch::manual_seed(0);
  TemporalVelocityPredictor model(s.model, 4, 22);
  model->SetTraining(true);
  torch::optim::AdamW optimizer(model->parameters(), torch::optim::AdamWOptions(2e-4));
  const ModelInputs in = Inputs(s, windows, 4 * windows);
  const torch::Tensor target = torch::randn({windows, 2});
  for (auto _ : state) {
    optimizer.zero_grad();
    torch::Tensor loss = torch::nn::functional::huber_loss(
        model->forward(in), target, torch::nn::functional::HuberLossFuncOptions().delta(0.5));
    loss.backward();
    optimizer.step();
  }
  state.SetItemsProcessed(state.iterations() * windows);  // training windows per second
}

// 8 targets seen in the same 4 keyframes: the BEV encoder on 4 keyframes (shared) or on
// 32 copies (once per window and frame).
void SharedKeyframes(benchmark::State& state, const std::string& config, bool shared) {
  torch::set_num_threads(HardwareThreads());
  const Setup s = FromConfig(config);
  torch::manual_seed(0);
  TemporalVelocityPredictor model(s.model, 4, 22);
  model->SetTraining(false);
  ModelInputs in = Inputs(s, 8, 4);
  if (!shared) {
    in.bev = in.bev.index_select(0, in.bev_index.reshape({-1})).contiguous();
    in.bev_index = torch::arange(32, torch::kInt64).reshape({8, 4});
  }
  torch::NoGradGuard no_grad;
  for (auto _ : state) benchmark::DoNotOptimize(model->forward(in));
  state.SetItemsProcessed(state.iterations() * 8);
  state.counters["bev_encodings"] = in.bev.size(0);
}

BENCHMARK_CAPTURE(Inference, Cpu_Batch32, "demo.textproto", 32)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(Inference, Cpu_Batch1, "demo.textproto", 1)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(TrainStep, Cpu_Batch16, "demo.textproto", 16)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(SharedKeyframes, Cpu_Shared, "demo.textproto", true)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(SharedKeyframes, Cpu_PerWindow, "demo.textproto", false)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(Inference, Paper_Batch1, "paper.textproto", 1)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);
BENCHMARK_CAPTURE(TrainStep, Paper_Batch10, "paper.textproto", 10)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(2);
BENCHMARK_CAPTURE(SharedKeyframes, Paper_Shared, "paper.textproto", true)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(2);
BENCHMARK_CAPTURE(SharedKeyframes, Paper_PerWindow, "paper.textproto", false)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(2);

}  // namespace
}  // namespace bevel::learning
