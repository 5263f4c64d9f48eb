// Latency of the online refiner (learning/refiner): one Refine call at a new keyframe (its BEV
// built and encoded, then N tracks' windows), for N = 1, 10 and 50 tracks, 1 and 2 threads,
// the CPU (demo) and the paper configurations; against rebuilding every window's keyframes
// from the sweeps for every track, as the paper's per-sample code does; and the memory the
// refiner holds after 100 keyframes. Random weights (the time does not depend on training),
// a made-up stream of 34,720-point sweeps (a nuScenes LIDAR_TOP sweep's size) at 20 Hz with a
// keyframe every tenth.
//   tools/run_benchmarks.sh, or bazel run -c opt //experiments:refiner_benchmark
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "base/textproto.h"
#include "benchmark/benchmark.h"
#include "bevel/refiner.h"
#include "experiments/experiment.pb.h"
#include "learning/refiner/test/refiner_testing.h"

namespace bevel::refiner {
namespace {

constexpr size_t kPointsPerSweep = 34720;
constexpr int64_t kSweepUs = 50000;
constexpr int kSweepsPerKeyframe = 10;

// A checkpoint of experiments/configs/<name> with random weights, written once per process.
const std::string& CheckpointOf(const std::string& name) {
  static std::map<std::string, std::string>* paths = new std::map<std::string, std::string>;
  auto it = paths->find(name);
  if (it != paths->end()) return it->second;
  experiments::ExperimentConfig config;
  const char* tmp = std::getenv("TMPDIR");
  const std::string path =
      std::string(tmp != nullptr ? tmp : "/tmp") + "/bevel_refiner_benchmark_" + name + ".pt";
  absl::Status s = LoadTextProto("experiments/configs/" + name, &config);
  if (s.ok()) s = testing::SaveRandomCheckpoint(path, config.input(), config.model(), 1);
  if (!s.ok()) {
    std::fprintf(stderr, "refiner_benchmark: %s\n", s.ToString().c_str());
    std::abort();
  }
  return (*paths)[name] = path;
}

// The made-up world: the ego drives along +x at 8 m/s; N cars keep up with it, each on its own
// slow loop around its own spot within 40 m (so that every track stays on the BEV grid, and
// refined, for as long as the benchmark runs); every sweep has the same number of points, most
// of them near.
class Stream {
 public:
  Stream(int num_tracks, uint64_t seed) : rng_(seed) {
    std::uniform_real_distribution<double> u(-1, 1);
    for (int i = 0; i < num_tracks; ++i) {
      cars_.push_back({30 * u(rng_), 30 * u(rng_), 3.14 * u(rng_), 0.2 + 0.1 * u(rng_)});
    }
    points_.resize(4 * kPointsPerSweep);
  }

  // Adds the sweeps up to and including the next keyframe's; returns its tracks.
  std::vector<Track> NextKeyframe(Refiner* refiner, int64_t* keyframe_us) {
    std::uniform_real_distribution<float> u(0, 1);
    for (int s = 0; s < kSweepsPerKeyframe; ++s) {
      ++sweep_;
      for (size_t p = 0; p < kPointsPerSweep; ++p) {
        const float r = 2.5f + 67.5f * u(rng_) * u(rng_), a = 6.2831853f * u(rng_);
        points_[4 * p] = r * std::cos(a);
        points_[4 * p + 1] = r * std::sin(a);
        points_[4 * p + 2] = -2.0f + 3.0f * u(rng_);
        points_[4 * p + 3] = 100.0f * u(rng_);
      }
      Pose pose;
      pose.translation_m = {8.0 * Seconds(), 0.0, 0.0};
      if (!refiner->AddSweep(points_.data(), kPointsPerSweep, pose, TimestampUs()).ok()) {
        std::abort();
      }
    }
    *keyframe_us = TimestampUs();
    std::vector<Track> tracks;
    for (size_t i = 0; i < cars_.size(); ++i) {
      const Car& c = cars_[i];
      Track t;
      t.track_id = "car-" + std::to_string(i);
      const double phase = c.phase + c.rate * Seconds();
      t.box.center_m = {8.0 * Seconds() + c.x + 8 * std::cos(phase), c.y + 8 * std::sin(phase),
                        0.8};
      t.box.size_wlh_m = {1.9, 4.5, 1.6};
      tracks.push_back(t);
    }
    return tracks;
  }

 private:
  struct Car {
    double x, y, phase, rate;  // loop centre (m, from the ego), phase (rad), rate (rad/s)
  };
  double Seconds() const { return 1e-6 * static_cast<double>(sweep_ * kSweepUs); }
  int64_t TimestampUs() const { return 1'000'000 + sweep_ * kSweepUs; }
  std::mt19937_64 rng_;
  std::vector<Car> cars_;
  std::vector<float> points_;
  int64_t sweep_ = 0;
};

// How a call reuses earlier work: kept crop embeddings and shared keyframes (the default),
// shared keyframes only (every window's T crops rasterized and encoded again), or nothing (every
// window's keyframes rebuilt from the sweeps, as the paper's per-sample code does).
enum class Reuse { kCropsAndKeyframes, kKeyframes, kNothing };

std::unique_ptr<Refiner> MakeRefiner(const std::string& config, int threads, Reuse reuse) {
  Options options;
  options.num_threads = threads;
  options.set_torch_threads = true;
  options.share_keyframes = reuse != Reuse::kNothing;
  options.reuse_crop_embeddings = reuse == Reuse::kCropsAndKeyframes;
  auto refiner = Refiner::Create(CheckpointOf(config), options);
  if (!refiner.ok()) {
    std::fprintf(stderr, "refiner_benchmark: %s\n", refiner.status().ToString().c_str());
    std::abort();
  }
  return *std::move(refiner);
}

// One Refine call at a new keyframe, every track with a full window (refined), in the steady
// state: T keyframes come first, so every track was refined once before the timed calls.
void BM_Refine(benchmark::State& state, const std::string& config, Reuse reuse) {
  const int num_tracks = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  std::unique_ptr<Refiner> refiner = MakeRefiner(config, threads, reuse);
  Stream stream(num_tracks, 7);
  int64_t keyframe_us = 0;
  for (int k = 0; k < refiner->num_frames(); ++k) {
    const std::vector<Track> tracks = stream.NextKeyframe(refiner.get(), &keyframe_us);
    if (!refiner->Refine(keyframe_us, tracks).ok()) std::abort();
  }
  int64_t refined = 0;
  for (auto _ : state) {
    state.PauseTiming();
    const std::vector<Track> tracks = stream.NextKeyframe(refiner.get(), &keyframe_us);
    state.ResumeTiming();
    auto results = refiner->Refine(keyframe_us, tracks);
    if (!results.ok()) std::abort();
    for (const Result& r : *results) refined += r.outcome == Outcome::kRefined;
  }
  state.counters["refined_per_call"] =
      static_cast<double>(refined) / static_cast<double>(state.iterations());
  state.counters["tracks"] = num_tracks;
  state.counters["threads"] = threads;
}

// The memory held after 100 keyframes (1,000 sweeps), N tracks.
void BM_MemoryAfter100Keyframes(benchmark::State& state, const std::string& config) {
  const int num_tracks = static_cast<int>(state.range(0));
  for (auto _ : state) {
    std::unique_ptr<Refiner> refiner = MakeRefiner(config, 2, Reuse::kCropsAndKeyframes);
    Stream stream(num_tracks, 11);
    int64_t keyframe_us = 0;
    MemoryUse after10;
    for (int k = 0; k < 100; ++k) {
      const std::vector<Track> tracks = stream.NextKeyframe(refiner.get(), &keyframe_us);
      if (!refiner->Refine(keyframe_us, tracks).ok()) std::abort();
      if (k == 9) after10 = refiner->BytesHeld();
    }
    const MemoryUse m = refiner->BytesHeld();
    state.counters["MiB_after_10"] = after10.total() / 1048576.0;
    state.counters["MiB_after_100"] = m.total() / 1048576.0;
    state.counters["sweep_MiB"] = m.sweep_bytes / 1048576.0;
    state.counters["keyframe_MiB"] = m.keyframe_bytes / 1048576.0;
    state.counters["track_KiB"] = m.track_bytes / 1024.0;
  }
}

void Args(benchmark::internal::Benchmark* b) {
  for (int threads : {1, 2}) {
    for (int n : {1, 10, 50}) b->Args({n, threads});
  }
  b->ArgNames({"tracks", "threads"})->Unit(benchmark::kMillisecond)->UseRealTime();
}

BENCHMARK_CAPTURE(BM_Refine, cpu_reuse_crops, std::string("demo.textproto"),
                  Reuse::kCropsAndKeyframes)
    ->Apply(Args)
    ->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Refine, cpu_shared, std::string("demo.textproto"), Reuse::kKeyframes)
    ->Apply(Args)
    ->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Refine, cpu_per_window, std::string("demo.textproto"), Reuse::kNothing)
    ->Apply(Args)
    ->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Refine, paper_reuse_crops, std::string("paper.textproto"),
                  Reuse::kCropsAndKeyframes)
    ->Apply(Args)
    ->Iterations(5);
BENCHMARK_CAPTURE(BM_Refine, paper_shared, std::string("paper.textproto"), Reuse::kKeyframes)
    ->Apply(Args)
    ->Iterations(5);
BENCHMARK_CAPTURE(BM_Refine, paper_per_window, std::string("paper.textproto"), Reuse::kNothing)
    ->Apply(Args)
    ->Iterations(1);
BENCHMARK_CAPTURE(BM_MemoryAfter100Keyframes, cpu, std::string("demo.textproto"))
    ->Arg(10)
    ->Arg(50)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_MemoryAfter100Keyframes, paper, std::string("paper.textproto"))
    ->Arg(10)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace bevel::refiner
