// Ray casting speed of the simulated LIDAR_TOP on one core: one full sweep (32 beams x the
// config's azimuth steps) of a mini-preset scene, through the 2D grid acceleration structure.
//   bazel run -c opt //datasets/synthetic/test:lidar_benchmark
#include <cmath>

#include "base/geometry/rigid_transform.h"
#include "benchmark/benchmark.h"
#include "datasets/synthetic/lidar_sim.h"
#include "datasets/synthetic/presets.h"
#include "datasets/synthetic/world.h"

namespace bevel::synthetic {
namespace {

void BM_SimulateSweep(benchmark::State& state) {
  const auto config = *PresetConfig("mini");
  const World world = MakeWorld(config, 0);
  Raycaster caster(world);
  Rng rng(1);
  const geometry::RigidTransform lidar = geometry::RigidTransform::FromNuScenes(
      {0.943713, 0.0, 1.84023}, geometry::QuaternionFromYaw(-M_PI / 2));
  double t = 2.0;
  size_t points = 0;
  const int64_t rays_before = caster.rays_cast();
  for (auto _ : state) {
    const LidarSweep sweep = SimulateSweep(world, config.lidar(), lidar, t, &caster, &rng);
    points = sweep.points.size() / 5;
    t += 0.05;
    benchmark::DoNotOptimize(sweep.points.data());
  }
  const double rays = static_cast<double>(caster.rays_cast() - rays_before);
  state.counters["rays_per_second"] = benchmark::Counter(rays, benchmark::Counter::kIsRate);
  state.counters["points_per_sweep"] = points;
  state.SetItemsProcessed(static_cast<int64_t>(rays));
}

BENCHMARK(BM_SimulateSweep)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace bevel::synthetic
