// BEV and crop rasterization speed on one core, on synthetic LIDAR_TOP sweeps.
//   bazel run -c opt //perception/bev:bev_benchmark
#include <cmath>
#include <map>

#include "benchmark/benchmark.h"
#include "datasets/synthetic/lidar_sim.h"
#include "datasets/synthetic/presets.h"
#include "datasets/synthetic/world.h"
#include "perception/bev/bev_rasterizer.h"
#include "perception/bev/test/reference_rasterizer.h"

namespace bevel::bev {
namespace {

// `sweeps` simulated sweeps in the ego frame of the last one, 5 floats a point.
const std::vector<float>& Points(int sweeps) {
  static auto* cache = new std::map<int, std::vector<float>>();
  auto& points = (*cache)[sweeps];
  if (!points.empty()) return points;
  const auto config = *synthetic::PresetConfig("mini");
  const synthetic::World world = synthetic::MakeWorld(config, 0);
  synthetic::Raycaster caster(world);
  synthetic::Rng rng(1);
  const geometry::RigidTransform lidar = geometry::RigidTransform::FromNuScenes(
      {0.943713, 0.0, 1.84023}, geometry::QuaternionFromYaw(-M_PI / 2));
  const double t_ref = 2.0;
  const geometry::RigidTransform T_ego_from_global = world.ego.PoseAt(t_ref).inverse();
  for (int k = 0; k < sweeps; ++k) {
    const double t = t_ref - 0.05 * k;
    const auto sweep = synthetic::SimulateSweep(world, config.lidar(), lidar, t, &caster, &rng);
    const geometry::RigidTransform T = T_ego_from_global * world.ego.PoseAt(t) * lidar;
    for (size_t i = 0; i + 4 < sweep.points.size(); i += 5) {
      const Eigen::Vector3d p =
          T * Eigen::Vector3d(sweep.points[i], sweep.points[i + 1], sweep.points[i + 2]);
      points.insert(points.end(),
                    {static_cast<float>(p.x()), static_cast<float>(p.y()),
                     static_cast<float>(p.z()), sweep.points[i + 3], sweep.points[i + 4]});
    }
  }
  return points;
}

// Rasterizer is BevRasterizer, or ReferenceBevRasterizer (the code before its fast paths,
// measured beside it on the same machine and run; the same bytes out, fast_paths_test).
template <typename Rasterizer>
void BM_FullBev(benchmark::State& state) {
  BevConfig config;
  (void)ResolveBevConfig(&config);
  Rasterizer rasterizer(config);
  const std::vector<float>& points = Points(10);
  const size_t n = points.size() / 5;
  BevImage image;
  for (auto _ : state) {
    rasterizer.Rasterize(points.data(), n, 5, &image);
    benchmark::DoNotOptimize(image.data.data());
  }
  state.counters["points"] = static_cast<double>(n);
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(n));
  state.SetBytesProcessed(state.iterations() * static_cast<int64_t>(image.data.size() * 4));
}
BENCHMARK_TEMPLATE(BM_FullBev, BevRasterizer)->Name("BM_FullBev")->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_FullBev, ReferenceBevRasterizer)
    ->Name("BM_FullBevReference")
    ->Unit(benchmark::kMillisecond);

template <typename Rasterizer>
void BM_Crop64(benchmark::State& state) {
  BevConfig bev;
  (void)ResolveBevConfig(&bev);
  CropConfig crop;
  (void)ResolveCropConfig(&crop);
  Rasterizer rasterizer(CropGridConfig(bev, crop));
  const std::vector<float>& points = Points(3);
  const size_t n = points.size() / 5;
  BevImage image;
  for (auto _ : state) {
    rasterizer.RasterizeCrop(points.data(), n, 5, 12.0, 3.0, 0.5, &image);
    benchmark::DoNotOptimize(image.data.data());
  }
  state.counters["points"] = static_cast<double>(n);
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(n));
  state.SetBytesProcessed(state.iterations() * static_cast<int64_t>(image.data.size() * 4));
}
BENCHMARK_TEMPLATE(BM_Crop64, BevRasterizer)->Name("BM_Crop64")->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_Crop64, ReferenceBevRasterizer)
    ->Name("BM_Crop64Reference")
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace bevel::bev
