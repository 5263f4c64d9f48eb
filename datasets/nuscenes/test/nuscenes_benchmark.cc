// Loader, multi-sweep and detection-metrics speed.
//   bazel run -c opt //datasets/nuscenes/test:nuscenes_benchmark
// The load case reads trainval-scale tables: those of BEVEL_TRAINVAL_DATAROOT (with
// BEVEL_TRAINVAL_VERSION, default v1.0-trainval) when set, else the synthetic
// trainval-tables preset, generated once into $TMPDIR/bevel-benchmark (about a minute).
#include <sys/resource.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "benchmark/benchmark.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/point_cloud.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/sweeps.h"
#include "datasets/nuscenes/table_writer.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"

namespace bevel::nuscenes {
namespace {

double PeakRssGb() {
  rusage usage;
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1e6;  // kB -> GB
}

std::pair<std::string, std::string> TrainvalTables() {
  if (const char* root = std::getenv("BEVEL_TRAINVAL_DATAROOT")) {
    const char* version = std::getenv("BEVEL_TRAINVAL_VERSION");
    return {root, version ? version : "v1.0-trainval"};
  }
  const char* tmp = std::getenv("TMPDIR");
  const std::string root = absl::StrCat(tmp ? tmp : "/tmp", "/bevel-benchmark");
  const std::string version = "v1.0-synthetic-trainval-tables";
  if (!FileExists(absl::StrCat(root, "/", version, "/synthetic.textproto"))) {
    std::fprintf(stderr, "generating the trainval-tables preset into %s ...\n", root.c_str());
    auto config = synthetic::PresetConfig("trainval-tables");
    auto report = synthetic::GenerateDataset(*config, root);
    if (!report.ok()) {
      std::fprintf(stderr, "%s\n", report.status().ToString().c_str());
      std::exit(1);
    }
  }
  return {root, version};
}

// The same tables with sample_data, ego_pose, sample_annotation, sample and instance each in
// its own random order: the loader's neighbour hints all miss and every link is hashed, the
// worst case for a dataset whose files keep no useful order. Written once beside the others.
std::pair<std::string, std::string> ShuffledTrainvalTables() {
  const auto [root, version] = TrainvalTables();
  const std::string shuffled = version + "-shuffled";
  const std::string done = absl::StrCat(root, "/", shuffled, "/written");
  if (!FileExists(done)) {
    std::fprintf(stderr, "writing %s/%s ...\n", root.c_str(), shuffled.c_str());
    auto nusc = NuScenes::Load(root, version);
    if (!nusc.ok()) {
      std::fprintf(stderr, "%s\n", nusc.status().ToString().c_str());
      std::exit(1);
    }
    Tables tables = (*nusc)->tables();  // filenames point into *nusc, alive until written
    std::mt19937 rng(1);
    std::shuffle(tables.sample_data.begin(), tables.sample_data.end(), rng);
    std::shuffle(tables.ego_pose.begin(), tables.ego_pose.end(), rng);
    std::shuffle(tables.sample_annotation.begin(), tables.sample_annotation.end(), rng);
    std::shuffle(tables.sample.begin(), tables.sample.end(), rng);
    std::shuffle(tables.instance.begin(), tables.instance.end(), rng);
    absl::Status s = WriteTables(root, shuffled, tables);
    if (s.ok()) s = WriteFileAtomically(done, "all 13 tables\n");
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.ToString().c_str());
      std::exit(1);
    }
  }
  return {root, shuffled};
}

void LoadTables(benchmark::State& state, const std::string& root, const std::string& version) {
  // Peak memory is measured in a fresh process: generating the tables above costs more.
  const double rss_before = PeakRssGb();
  int64_t records = 0;
  for (auto _ : state) {
    LoadOptions options;
    options.num_threads = static_cast<int>(state.range(0));
    auto nusc = NuScenes::Load(root, version, options);
    if (!nusc.ok()) {
      state.SkipWithError(nusc.status().ToString().c_str());
      return;
    }
    records = static_cast<int64_t>((*nusc)->sample_data().size() + (*nusc)->ego_poses().size() +
                                   (*nusc)->sample_annotations().size());
  }
  state.counters["records"] = static_cast<double>(records);
  state.counters["peak_rss_GB"] = PeakRssGb();
  state.counters["rss_before_GB"] = rss_before;
  state.SetItemsProcessed(state.iterations() * records);
}

void BM_LoadTrainvalTables(benchmark::State& state) {
  const auto [root, version] = TrainvalTables();
  LoadTables(state, root, version);
}
BENCHMARK(BM_LoadTrainvalTables)
    ->Arg(1)
    ->Arg(2)
    ->Iterations(2)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

void BM_LoadShuffledTrainvalTables(benchmark::State& state) {
  const auto [root, version] = ShuffledTrainvalTables();
  LoadTables(state, root, version);
}
BENCHMARK(BM_LoadShuffledTrainvalTables)
    ->Arg(2)
    ->Iterations(2)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

// The detection metrics of a val-scale results file: the trainval-tables preset's val split
// (as many samples as nuScenes' val), every annotation of a detection class detected with a
// 0.3 m offset per axis and a noisy velocity, and two false positives per sample. Loading is
// not timed.
void BM_EvaluateValSplit(benchmark::State& state) {
  const auto [root, version] = TrainvalTables();
  auto nusc = NuScenes::Load(root, version);
  if (!nusc.ok()) {
    state.SkipWithError(nusc.status().ToString().c_str());
    return;
  }
  auto scenes = EvalSplitScenes(**nusc, "val");
  auto config = DetectionEvalConfigNamed("detection_cvpr_2019");
  auto tokens = SampleTokensOfScenes(**nusc, scenes.ok() ? *scenes : std::vector<std::string>{});
  if (!scenes.ok() || !config.ok() || !tokens.ok()) {
    state.SkipWithError("no val split");
    return;
  }
  std::mt19937_64 rng(1);
  std::normal_distribution<double> noise(0.0, 0.3);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  Results results;
  results.meta_json =
      R"({"use_camera":false,"use_lidar":true,"use_radar":false,"use_map":false,"use_external":false})";
  for (const std::string& token : *tokens) {
    results.samples.push_back(token);
    std::vector<ResultBox>& boxes = results.boxes[token];
    const int32_t sample = (*nusc)->FindSample(Token::FromStringOrDie(token));
    for (int32_t a : (*nusc)->SampleAnnotations(sample)) {
      const SampleAnnotation& ann = (*nusc)->sample_annotations()[a];
      if ((*nusc)->CategoryNameOf(ann) != "vehicle.car") continue;
      ResultBox b;
      b.sample_token = token;
      b.translation = {ann.translation[0] + noise(rng), ann.translation[1] + noise(rng),
                       ann.translation[2]};
      b.size_wlh = {ann.size_wlh[0], ann.size_wlh[1], ann.size_wlh[2]};
      b.rotation = ann.rotation;
      const Eigen::Vector3d v = BoxVelocity(**nusc, a);
      b.velocity = {v.allFinite() ? v.x() + noise(rng) : 0, v.allFinite() ? v.y() + noise(rng) : 0};
      b.name = "car";
      b.score = uniform(rng);
      b.attribute_name = "vehicle.moving";
      boxes.push_back(b);
    }
    for (int i = 0; i < 2 && !boxes.empty(); ++i) {
      ResultBox fp = boxes.front();
      fp.translation[0] += 20 + 10 * uniform(rng);
      fp.score = 0.5 * uniform(rng);
      boxes.push_back(fp);
    }
  }
  for (auto _ : state) {
    auto metrics = EvaluateDetections(**nusc, results, *scenes, *config);
    if (!metrics.ok()) {
      state.SkipWithError(metrics.status().ToString().c_str());
      return;
    }
    benchmark::DoNotOptimize(metrics->nd_score);
  }
  state.counters["samples"] = static_cast<double>(results.samples.size());
  state.counters["boxes"] = static_cast<double>(results.num_boxes());
}
BENCHMARK(BM_EvaluateValSplit)->Iterations(3)->Unit(benchmark::kMillisecond)->UseRealTime();

// 10 sweeps of 35 k points each into the keyframe's frame, one core.
void BM_Accumulate10Sweeps(benchmark::State& state) {
  constexpr int kSweeps = 10, kPoints = 35'000;
  std::vector<PointCloud> clouds(kSweeps);
  uint64_t x = 12345;
  auto next = [&] {
    x = x * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<float>((x >> 40) & 0xffff) / 65535.f;
  };
  for (auto& cloud : clouds) {
    cloud.xyzi.resize(4 * kPoints);
    for (int i = 0; i < kPoints; ++i) {
      cloud.xyzi[4 * i] = 160 * next() - 80;
      cloud.xyzi[4 * i + 1] = 160 * next() - 80;
      cloud.xyzi[4 * i + 2] = 6 * next() - 3;
      cloud.xyzi[4 * i + 3] = 255 * next();
    }
  }
  std::vector<const PointCloud*> sweeps;
  std::vector<Eigen::Matrix4d> transforms;
  std::vector<double> lags;
  for (int k = 0; k < kSweeps; ++k) {
    sweeps.push_back(&clouds[k]);
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    T.block<3, 3>(0, 0) = Eigen::AngleAxisd(0.01 * k, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T(0, 3) = -0.5 * k;
    transforms.push_back(T);
    lags.push_back(0.05 * k);
  }
  PointCloud out;
  for (auto _ : state) {
    AccumulateLoaded(sweeps, transforms, lags, 1.0, &out);
    benchmark::DoNotOptimize(out.xyzi.data());
  }
  state.counters["points_out"] = static_cast<double>(out.size());
  state.SetItemsProcessed(state.iterations() * kSweeps * kPoints);
  state.SetBytesProcessed(state.iterations() * kSweeps * kPoints * 16 * 2);
}
BENCHMARK(BM_Accumulate10Sweeps)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace bevel::nuscenes
