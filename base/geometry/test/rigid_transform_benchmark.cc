// Transforming a 10-sweep cloud (about 350 k points, 5 floats each) between frames: one step of
// every multi-sweep accumulation.
#include <random>
#include <vector>

#include "base/geometry/rigid_transform.h"
#include "benchmark/benchmark.h"

namespace bevel::geometry {
namespace {

void BM_TransformPoints(benchmark::State& state) {
  const std::size_t count = static_cast<std::size_t>(state.range(0));
  std::vector<float> points(count * 5);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> uniform(-50.f, 50.f);
  for (float& v : points) v = uniform(rng);
  const RigidTransform T = RigidTransform::FromNuScenes({1.0, 2.0, 0.5}, QuaternionFromYaw(0.3));
  const RigidTransform T_inverse = T.inverse();
  for (auto _ : state) {
    T.TransformPoints(points.data(), count, 5);
    T_inverse.TransformPoints(points.data(), count, 5);
    benchmark::DoNotOptimize(points.data());
  }
  state.SetItemsProcessed(2 * state.iterations() * static_cast<int64_t>(count));
  state.SetBytesProcessed(2 * state.iterations() * static_cast<int64_t>(count * 3 * sizeof(float)));
}
BENCHMARK(BM_TransformPoints)->Arg(35000)->Arg(350000);

}  // namespace
}  // namespace bevel::geometry
