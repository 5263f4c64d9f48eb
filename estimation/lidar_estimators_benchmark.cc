// What each point-based estimator costs per window, on real (synthetic tiny) windows: the
// target points' gathering from the sweep files, and each estimator on gathered points.
// The tiny dataset is generated once into $TMPDIR.
//   bazel run -c opt //estimation:lidar_estimators_benchmark
#include <cstdio>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "benchmark/benchmark.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/generator.h"
#include "estimation/box_noise.h"
#include "estimation/estimator_registry.h"
#include "estimation/estimators.h"
#include "estimation/lidar_estimators.h"
#include "estimation/lidar_fusion.h"
#include "estimation/target_points.h"
#include "estimation/track.h"

namespace bevel::estimation {
namespace {

void Die(const absl::Status& status) {
  std::fprintf(stderr, "%s\n", status.ToString().c_str());
  std::exit(1);
}

struct Data {
  std::unique_ptr<nuscenes::NuScenes> nusc;
  nuscenes::WindowIndex index;
  std::vector<Track> noisy;
  std::vector<std::vector<TargetPoints>> points;
  LidarEstimatorConfig lidar;
  EstimatorConfig estimators;
};

const Data& GetData() {
  static const Data* data = [] {
    auto* d = new Data;
    const char* tmp = std::getenv("TMPDIR");
    const std::string root = absl::StrCat(tmp ? tmp : "/tmp", "/bevel-lidar-benchmark");
    auto version = synthetic::EnsureDataset("tiny", 3, root);
    if (!version.ok()) Die(version.status());
    auto nusc = nuscenes::NuScenes::Load(root, *version);
    if (!nusc.ok()) Die(nusc.status());
    d->nusc = *std::move(nusc);
    nuscenes::WindowConfig wc;
    wc.set_split_file("splits.textproto");
    if (absl::Status s = nuscenes::ResolveWindowConfig(&wc); !s.ok()) Die(s);
    auto index = nuscenes::BuildWindows(*d->nusc, wc);
    if (!index.ok()) Die(index.status());
    d->index = *std::move(index);
    if (absl::Status s = ResolveLidarEstimatorConfig(&d->lidar); !s.ok()) Die(s);
    if (absl::Status s = ResolveEstimatorConfig(&d->estimators); !s.ok()) Die(s);
    NoiseConfig nc;
    if (absl::Status s = ResolveNoiseConfig(&nc); !s.ok()) Die(s);
    const BoxNoise noise(nc);
    const TargetPointSource source(*d->nusc, d->lidar);
    for (const auto& w : d->index.windows()) {
      auto truth = GroundTruthTrack(*d->nusc, w);
      if (!truth.ok()) Die(truth.status());
      d->noisy.push_back(noise.Apply(*truth, w.id()));
      auto pts = source.Gather(w, d->noisy.back());
      if (!pts.ok()) Die(pts.status());
      d->points.push_back(*std::move(pts));
    }
    return d;
  }();
  return *data;
}

// Gathering the points of every window in turn, windows of one track after each other (as the
// baselines visit them), with the keyframe cache the baselines use.
void BM_GatherTargetPoints(benchmark::State& state) {
  const Data& d = GetData();
  size_t i = 0, points = 0;
  std::unique_ptr<TargetPointSource> source;
  for (auto _ : state) {
    if (i % d.noisy.size() == 0) source = std::make_unique<TargetPointSource>(*d.nusc, d.lidar);
    auto pts = source->Gather(d.index.windows(i % d.noisy.size()), d.noisy[i % d.noisy.size()]);
    if (!pts.ok()) Die(pts.status());
    for (const auto& p : *pts) points += p.xyz.size();
    ++i;
  }
  state.counters["points_per_window"] = static_cast<double>(points) / i;
}

void BM_Estimator(benchmark::State& state, const std::string& name) {
  const Data& d = GetData();
  size_t i = 0;
  for (auto _ : state) {
    const size_t w = i++ % d.noisy.size();
    benchmark::DoNotOptimize(
        EstimateByName(name, {d.estimators, d.lidar, d.noisy[w], d.points[w]}));
  }
  state.counters["windows"] = static_cast<double>(d.noisy.size());
}

BENCHMARK(BM_GatherTargetPoints)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Estimator, lidar_refit_kalman, std::string("lidar_refit_kalman"))
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Estimator, lidar_icp, std::string("lidar_icp"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Estimator, lidar_sweep_flow, std::string("lidar_sweep_flow"))
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Estimator, lidar_fused, std::string("lidar_fused"))
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace bevel::estimation
