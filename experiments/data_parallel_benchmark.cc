// Data-parallel costs on this machine: the gradient all-reduce of the paper model's 4.47 M
// parameters (and the CPU model's) over c10d's Gloo, and one training step (forward, backward,
// all-reduce, AdamW) of the CPU model on batch 16 per process. Run it as one process, or as
// several with the launcher (every rank runs the same fixed iterations; rank 0 reports):
//   bazel build -c opt //experiments:data_parallel_benchmark
//   bazel-out/k8-opt/bin/experiments/data_parallel_benchmark
//   tools/launch.sh 2 -- bazel-out/k8-opt/bin/experiments/data_parallel_benchmark
#include <torch/torch.h>

#include <cstdio>
#include <memory>

#include "base/parallel.h"
#include "base/textproto.h"
#include "benchmark/benchmark.h"
#include "experiments/experiment.pb.h"
#include "learning/collectives.h"
#include "learning/distributed.h"
#include "learning/learning_config.h"
#include "learning/model.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::learning {
namespace {

learning::Collectives* Comm() {
  static Collectives* comm = [] {
    auto env = DistributedEnvFromEnvironment();
    if (!env.ok()) std::abort();
    if (!env->enabled()) return static_cast<Collectives*>(nullptr);
    auto c = Collectives::Connect(*env);
    if (!c.ok()) {
      std::fprintf(stderr, "%s\n", c.status().ToString().c_str());
      std::abort();
    }
    return c->release();
  }();
  return comm;
}

struct Model {
  ModelConfig config;
  int bev_cells = 0, crop_cells = 0;
};

Model FromConfig(const std::string& name) {
  experiments::ExperimentConfig config;
  if (!LoadTextProto("experiments/configs/" + name, &config).ok() ||
      !ResolveModelConfig(config.mutable_model()).ok() ||
      !ResolveInputConfig(config.mutable_input()).ok()) {
    std::abort();
  }
  return {config.model(), bev::BevCells(config.input().bev()), config.input().crop().size_cells()};
}

// `batch` windows of 4 frames, each frame its own keyframe.
ModelInputs RandomInputs(const Model& m, int batch) {
  ModelInputs in;
  in.bev = torch::randn({batch * 4, 22, m.bev_cells, m.bev_cells});
  in.bev_index = torch::arange(batch * 4, torch::kInt64).reshape({batch, 4});
  in.crops = torch::randn({batch, 4, 22, m.crop_cells, m.crop_cells});
  in.boxes = torch::randn({batch, 4, kBoxFeatures});
  return in;
}

// The all-reduce of a model's gradients alone (AverageGradients, 25 MiB buckets).
void BM_AllReduceGradients(benchmark::State& state, const std::string& config) {
  const Model m = FromConfig(config);
  torch::manual_seed(0);
  TemporalVelocityPredictor model(m.config, 4, 22);
  std::vector<torch::Tensor> params = model->parameters();
  for (torch::Tensor& p : params) p.mutable_grad() = torch::randn_like(p);
  for (auto _ : state) {
    if (Comm() != nullptr && !Comm()->AverageGradients(params).ok()) std::abort();
  }
  state.counters["params"] = CountParameters(*model);
  state.counters["world_size"] = Comm() == nullptr ? 1 : Comm()->env().world_size;
}

// One optimizer step on 16 random windows per process (the demo's batch), the gradients
// averaged as the trainer does (GradientSync: 4 MiB buckets sent during backward).
void BM_TrainStep(benchmark::State& state, const std::string& config) {
  const int world = Comm() == nullptr ? 1 : Comm()->env().world_size;
  torch::set_num_threads(std::max(1, HardwareThreads() / world));
  const Model m = FromConfig(config);
  torch::manual_seed(0);
  TemporalVelocityPredictor model(m.config, 4, 22);
  model->SetTraining(true);
  std::vector<torch::Tensor> params = model->parameters();
  torch::optim::AdamW optimizer(params, torch::optim::AdamWOptions(1e-3));
  const int batch = 16;
  const ModelInputs in = RandomInputs(m, batch);
  const torch::Tensor target = torch::randn({batch, 2});
  // As the trainer does: buckets sent while backward runs.
  std::unique_ptr<GradientSync> sync;
  if (Comm() != nullptr) sync = std::make_unique<GradientSync>(Comm(), params);
  for (auto _ : state) {
    optimizer.zero_grad();
    if (sync != nullptr) sync->Arm();
    torch::nn::functional::huber_loss(model->forward(in), target).backward();
    if (sync != nullptr && !sync->Finish().ok()) std::abort();
    optimizer.step();
  }
  if (sync != nullptr) {
    state.counters["buckets"] = sync->num_buckets();
    state.counters["sent_in_backward"] = sync->overlapped_buckets();
  }
  // Windows per second over all processes, and optimizer steps per second.
  state.counters["windows_per_s"] = benchmark::Counter(
      static_cast<double>(batch * world * state.iterations()), benchmark::Counter::kIsRate);
  state.counters["steps_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["world_size"] = world;
}

// One training step of the paper model (batch 2 per process): how many of its gradient buckets
// go out while backward is still running.
void BM_PaperStepOverlap(benchmark::State& state) {
  const Model m = FromConfig("paper.textproto");
  torch::manual_seed(0);
  TemporalVelocityPredictor model(m.config, 4, 22);
  model->SetTraining(true);
  std::vector<torch::Tensor> params = model->parameters();
  const int batch = 2;
  const ModelInputs in = RandomInputs(m, batch);
  const torch::Tensor target = torch::randn({batch, 2});
  std::unique_ptr<GradientSync> sync;
  if (Comm() != nullptr) sync = std::make_unique<GradientSync>(Comm(), params);
  for (auto _ : state) {
    model->zero_grad();
    if (sync != nullptr) sync->Arm();
    torch::nn::functional::huber_loss(model->forward(in), target).backward();
    if (sync != nullptr && !sync->Finish().ok()) std::abort();
  }
  if (sync != nullptr) {
    state.counters["buckets"] = sync->num_buckets();
    state.counters["sent_in_backward"] = sync->overlapped_buckets();
  }
}

// Fixed iterations: every rank must run the same collectives.
BENCHMARK_CAPTURE(BM_AllReduceGradients, paper, std::string("paper.textproto"))
    ->Iterations(20)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_AllReduceGradients, cpu, std::string("demo.textproto"))
    ->Iterations(100)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_TrainStep, cpu, std::string("demo.textproto"))
    ->Iterations(30)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_PaperStepOverlap)->Iterations(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace bevel::learning

int main(int argc, char** argv) {
  // Rank 0 reports; the others run the same iterations quietly.
  const char* rank = std::getenv("RANK");
  if (rank != nullptr && std::string(rank) != "0") std::freopen("/dev/null", "w", stdout);
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
