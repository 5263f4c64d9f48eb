// What a streamed keyframe costs when it is not held (InputConfig.keyframe_memory_mib > 0):
// reading and decoding its BEV from the cache and accumulating and tiling its crop sweeps, at
// the paper's grid, on the synthetic tiny dataset (generated once into $TMPDIR).
//   bazel run -c opt //experiments:keyframe_stream_benchmark
#include <cstdio>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/textproto.h"
#include "benchmark/benchmark.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "experiments/experiment.pb.h"
#include "learning/learning_config.h"
#include "learning/window_dataset.h"

namespace bevel::learning {
namespace {

void Die(const absl::Status& status) {
  std::fprintf(stderr, "%s\n", status.ToString().c_str());
  std::exit(1);
}

void BM_StreamedKeyframeMiss(benchmark::State& state) {
  const char* tmp = std::getenv("TMPDIR");
  const std::string root = absl::StrCat(tmp ? tmp : "/tmp", "/bevel-stream-benchmark");
  auto version = synthetic::EnsureDataset("tiny", 3, root);
  if (!version.ok()) Die(version.status());
  auto nusc = nuscenes::NuScenes::Load(root, *version);
  if (!nusc.ok()) Die(nusc.status());
  nuscenes::WindowConfig wc;
  wc.set_split_file("splits.textproto");
  if (absl::Status s = nuscenes::ResolveWindowConfig(&wc); !s.ok()) Die(s);
  auto index = nuscenes::BuildWindows(**nusc, wc);
  if (!index.ok()) Die(index.status());
  std::vector<const nuscenes::Window*> windows;
  for (const auto& w : index->windows()) windows.push_back(&w);

  experiments::ExperimentConfig paper;
  if (absl::Status s = LoadTextProto("experiments/configs/paper.textproto", &paper); !s.ok()) {
    Die(s);
  }
  InputConfig input = paper.input();
  input.set_bev_cache_dir(absl::StrCat(root, "/bev_cache"));
  input.set_keyframe_memory_mib(1);  // less than one keyframe: every load below misses
  ModelConfig model = paper.model();
  if (absl::Status s = ResolveInputConfig(&input); !s.ok()) Die(s);
  if (absl::Status s = ResolveModelConfig(&model); !s.ok()) Die(s);
  auto data = WindowDataset::Build(**nusc, windows, input, model, 2);  // fills the cache
  if (!data.ok()) Die(data.status());
  const size_t n = (*data)->keyframes().size();
  size_t k = 0, bytes = 0;
  for (auto _ : state) {
    auto kf = (*data)->GetKeyframe(static_cast<int32_t>(k++ % n));
    if (!kf.ok()) Die(kf.status());
    bytes = ((*kf)->bev.size() + (*kf)->crop_points.size()) * sizeof(float);
    benchmark::DoNotOptimize(kf->get());
  }
  state.counters["keyframes"] = static_cast<double>(n);
  state.counters["MB_per_keyframe"] = bytes / 1e6;
}
BENCHMARK(BM_StreamedKeyframeMiss)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace bevel::learning
