// Cache prepared keyframes or rasterize them on the fly? (docs/bev_cache.md)
// At the paper's grid (500 x 500 x 22) on synthetic keyframes with 10 sweeps:
//   BM_OnTheFly: read the 10 .pcd.bin sweeps, accumulate them into the ego frame, rasterize;
//   BM_CacheWrite: encode as sparse half precision and write the file atomically;
//   BM_CacheRead: read the cache file and decode it to the dense float32 BEV;
//   BM_DenseRead: read a dense float32 BEV file (22 MB), for reference.
// Files are read warm from the page cache, as in a training epoch on a machine with the RAM.
//   bazel run -c opt //perception/bev:bev_cache_benchmark
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "benchmark/benchmark.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/sweeps.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "perception/bev/bev_cache.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::bev {
namespace {

struct Data {
  std::unique_ptr<nuscenes::NuScenes> nusc;
  std::string dir;
};

const Data& Tiny() {
  static const Data* data = [] {
    const char* tmp = std::getenv("TMPDIR");
    auto* d = new Data;
    const std::string root = absl::StrCat(tmp ? tmp : "/tmp", "/bevel-cache-benchmark");
    if (!FileExists(absl::StrCat(root, "/v1.0-synthetic-tiny/synthetic.textproto"))) {
      auto config = synthetic::PresetConfig("tiny", 1);
      if (!synthetic::GenerateDataset(*config, root).ok()) std::abort();
    }
    d->nusc = *nuscenes::NuScenes::Load(root, "v1.0-synthetic-tiny");
    d->dir = root;
    return d;
  }();
  return *data;
}

BevConfig Paper() {
  BevConfig c;
  (void)ResolveBevConfig(&c);
  return c;
}

// A keyframe late in the first scene, so that all 10 sweeps exist.
int32_t Sample() { return 6; }

BevImage Rasterized() {
  nuscenes::SweepOptions options;
  options.frame = nuscenes::SweepFrame::kReferenceEgo;
  options.nsweeps = 10;
  auto cloud = nuscenes::AccumulateSweeps(*Tiny().nusc, Sample(), options);
  BevRasterizer rasterizer(Paper());
  BevImage image;
  rasterizer.Rasterize(cloud->xyzi.data(), cloud->size(), 4, &image);
  return image;
}

void BM_OnTheFly(benchmark::State& state) {
  BevRasterizer rasterizer(Paper());
  nuscenes::SweepOptions options;
  options.frame = nuscenes::SweepFrame::kReferenceEgo;
  options.nsweeps = 10;
  BevImage image;
  size_t points = 0;
  for (auto _ : state) {
    auto cloud = nuscenes::AccumulateSweeps(*Tiny().nusc, Sample(), options);
    rasterizer.Rasterize(cloud->xyzi.data(), cloud->size(), 4, &image);
    points = cloud->size();
    benchmark::DoNotOptimize(image.data.data());
  }
  state.counters["points"] = points;
  state.counters["bytes_read"] = points * 20.0;  // .pcd.bin: 5 float32 a point
  state.SetItemsProcessed(state.iterations());
}

void BM_CacheWrite(benchmark::State& state) {
  const BevImage image = Rasterized();
  const std::string path = absl::StrCat(Tiny().dir, "/keyframe.bevc");
  size_t bytes = 0;
  for (auto _ : state) {
    const std::string encoded = EncodeSparseHalf(image);
    bytes = encoded.size();
    if (!WriteFileAtomically(path, encoded).ok()) std::abort();
  }
  state.counters["bytes_per_keyframe"] = bytes;
  state.SetItemsProcessed(state.iterations());
}

void BM_CacheRead(benchmark::State& state) {
  const BevImage image = Rasterized();
  const std::string path = absl::StrCat(Tiny().dir, "/keyframe.bevc");
  if (!WriteFileAtomically(path, EncodeSparseHalf(image)).ok()) std::abort();
  BevImage decoded;
  size_t occupied = 0;
  for (auto _ : state) {
    auto bytes = ReadFileToString(path);
    if (!DecodeSparseHalf(*bytes, path, &decoded).ok()) std::abort();
    benchmark::DoNotOptimize(decoded.data.data());
  }
  for (size_t i = 0; i < image.plane(); ++i) occupied += image.data[i] != 0;
  state.counters["bytes_per_keyframe"] = static_cast<double>(EncodeSparseHalf(image).size());
  state.counters["occupied_cells"] = occupied;
  state.SetItemsProcessed(state.iterations());
}

void BM_DenseRead(benchmark::State& state) {
  const BevImage image = Rasterized();
  const std::string path = absl::StrCat(Tiny().dir, "/keyframe.f32");
  const std::string raw(reinterpret_cast<const char*>(image.data.data()),
                        image.data.size() * sizeof(float));
  if (!WriteFileAtomically(path, raw).ok()) std::abort();
  for (auto _ : state) {
    auto bytes = ReadFileToString(path);
    benchmark::DoNotOptimize(bytes->data());
  }
  state.counters["bytes_per_keyframe"] = raw.size();
  state.SetItemsProcessed(state.iterations());
}

BENCHMARK(BM_OnTheFly)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CacheWrite)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CacheRead)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DenseRead)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace bevel::bev
