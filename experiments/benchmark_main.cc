// The benchmark (docs/benchmark.md): every method on an untouched test split, with 95 %
// intervals from a bootstrap over instances, the model trained with several seeds. Generates
// the synthetic `bench` dataset when absent, trains one model per seed (validating on val,
// never opening a test keyframe), then evaluates every method, the detector transfer included,
// on test. Run it again and it resumes: finished seeds are kept, an interrupted one continues
// from its last epoch. Data-parallel training: the same command in every process with
// torchrun's environment (tools/launch.sh N -- bazel-bin/experiments/benchmark ...); rank 0
// does everything else.
//   bazel run //experiments:benchmark [-- --config=FILE --out=runs/bench]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "experiments/detector_transfer.h"
#include "experiments/figures.h"
#include "experiments/grade_replay.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "experiments/tracker_scoring.h"
#include "experiments/tracker_training.h"
#include "learning/distributed.h"
#include "learning/learning_config.h"
#include "learning/predictor.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto (default: experiments/configs/bench.textproto).");
ABSL_FLAG(std::string, out, "runs/bench",
          "Run directory (relative paths are taken from where `bazel run` was started). A run "
          "directory holding another config is refused.");

namespace {

namespace ex = bevel::experiments;
using Clock = std::chrono::steady_clock;

std::string ModelName(uint64_t seed) { return absl::StrCat(ex::kModelName, "_seed", seed); }

// One seed's model: its config (that seed alone) and its run directory under the benchmark's.
ex::ExperimentConfig SeedConfig(const ex::ExperimentConfig& config, uint64_t seed) {
  ex::ExperimentConfig c = config;
  c.mutable_train()->set_seed(seed);
  c.clear_train_seeds();
  return c;
}
std::string SeedDir(const std::string& out, uint64_t seed) {
  return absl::StrCat(out, "/seed_", seed);
}

// A model trained where it is used (ExperimentConfig.grade_models): a seed's config trained
// on the grade's tracker output, in grade_<grade>_seed<s>/.
std::string GradeDir(const std::string& out, const std::string& grade, uint64_t seed) {
  return absl::StrCat(out, "/grade_", grade.empty() ? "detector" : grade, "_seed", seed);
}
std::string GradeModelName(const std::string& grade, uint64_t seed) {
  return absl::StrCat(ex::kModelName, "_tracker_", grade.empty() ? "detector" : grade, "_seed",
                      seed);
}
std::string GradeCheckpoint(const std::string& out, const std::string& grade, uint64_t seed) {
  return absl::StrCat(GradeDir(out, grade, seed), "/checkpoint.pt");
}
// A warm start names the committed run's seed model, so that the config, which a resumed run
// compares, names no staging path.
absl::StatusOr<ex::ExperimentConfig> GradeTrainingConfig(const ex::ExperimentConfig& config,
                                                         uint64_t seed,
                                                         const ex::GradeModelConfig& grade,
                                                         const std::string& committed_run) {
  BEVEL_ASSIGN_OR_RETURN(
      ex::ExperimentConfig c,
      ex::TrackerTrainedConfig(SeedConfig(config, seed), grade.grade(), grade.epochs()));
  c.mutable_tracker_training()->set_train_draws(grade.train_draws());
  if (grade.learning_rate() > 0) c.mutable_train()->set_learning_rate(grade.learning_rate());
  if (grade.warm_start()) {
    c.mutable_tracker_training()->set_init_checkpoint(
        absl::StrCat(SeedDir(committed_run, seed), "/checkpoint.pt"));
  }
  return c;
}

// Progress lines with the stage count and, once a seed has trained, the time left.
class Progress {
 public:
  Progress(int stages, size_t seeds) : stages_(stages), seeds_(seeds), start_(Clock::now()) {}
  double elapsed() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  void SeedTrained(double seconds) { seed_seconds_.push_back(seconds); }
  void operator()(const std::string& what) {
    ++stage_;
    std::string eta;
    if (!seed_seconds_.empty()) {
      double per_seed = 0;
      for (double s : seed_seconds_) per_seed += s / seed_seconds_.size();
      const int seeds_left = static_cast<int>(seeds_ - seed_seconds_.size());
      // Evaluation and transfer: measured as about a third of one seed's training on 2 cores.
      eta = absl::StrFormat(", about %.0f min left", (seeds_left + 0.35) * per_seed / 60);
    }
    std::fprintf(stderr, "[bench %d/%d %6.0fs%s] %s\n", stage_, stages_, elapsed(), eta.c_str(),
                 what.c_str());
  }

 private:
  int stage_ = 0;
  const int stages_;
  const size_t seeds_;
  const Clock::time_point start_;
  std::vector<double> seed_seconds_;
};

struct SeedRow {
  uint64_t seed = 0;
  const bevel::estimation::MethodReport* method = nullptr;
  const bevel::estimation::PairedDifference* paired = nullptr;
};

// Whether a seed's checkpoint exists and has all its epochs; another config's is an error.
absl::StatusOr<bool> SeedTrained(const std::string& checkpoint,
                                 const ex::ExperimentConfig& seed_config) {
  if (!bevel::FileExists(checkpoint)) return false;
  BEVEL_ASSIGN_OR_RETURN(auto done, bevel::learning::Predictor::Load(checkpoint));
  const auto& meta = done->meta();
  BEVEL_ASSIGN_OR_RETURN(
      const bool same, bevel::learning::SameConfigs(meta, seed_config.input(), seed_config.model(),
                                                    seed_config.train()));
  if (!same) {
    return absl::FailedPreconditionError(
        absl::StrCat(checkpoint, " was trained with another input, model or training config"));
  }
  return meta.epochs_done() >= seed_config.train().epochs();
}

// A data-parallel rank other than 0: the same seeds' training as rank 0, in the same order,
// reading rank 0's committed seed directories (to skip a finished seed and to resume) and
// writing nothing but its log, <out>.rank<r>.log.
absl::Status RunWorker(const bevel::learning::DistributedEnv& env, ex::ExperimentConfig config,
                       const std::string& out) {
  BEVEL_RETURN_IF_ERROR(ex::LogToRankFile(out, env.rank));
  BEVEL_ASSIGN_OR_RETURN(ex::DataAndWindows data, ex::LoadDataAndWindows(&config, env.timeout_s));
  std::vector<uint64_t> seeds(config.train_seeds().begin(), config.train_seeds().end());
  if (seeds.empty()) seeds.push_back(config.train().seed());
  for (uint64_t seed : seeds) {
    const ex::ExperimentConfig seed_config = SeedConfig(config, seed);
    const std::string rank0_dir = SeedDir(out, seed);
    const std::string checkpoint = absl::StrCat(rank0_dir, "/checkpoint.pt");
    BEVEL_ASSIGN_OR_RETURN(const bool trained, SeedTrained(checkpoint, seed_config));
    if (trained) continue;
    // No run directory of its own: it writes nothing (TrainModel's worker path).
    BEVEL_RETURN_IF_ERROR(ex::TrainModel(*data.nusc, data.index, seed_config, "",
                                         bevel::FileExists(checkpoint), nullptr, env, rank0_dir)
                              .status());
  }
  return absl::OkStatus();
}

double SampleStd(const std::vector<double>& v) {
  if (v.size() < 2) return 0;
  double mean = 0, ss = 0;
  for (double x : v) mean += x / v.size();
  for (double x : v) ss += (x - mean) * (x - mean);
  return std::sqrt(ss / (v.size() - 1));
}

// The seeds' table and spread, as Markdown and as report.json members ("seeds", and
// "seed_spread" when any seed was evaluated).
std::pair<std::string, bevel::Json> SeedSection(const bevel::estimation::Report& report,
                                                const std::vector<uint64_t>& seeds) {
  std::vector<SeedRow> rows;
  for (uint64_t s : seeds) {
    SeedRow row{s};
    for (const auto& m : report.methods) {
      if (m.name == ModelName(s)) row.method = &m;
    }
    for (const auto& d : report.paired) {
      if (d.method == ModelName(s)) row.paired = &d;
    }
    rows.push_back(row);
  }
  std::string md = absl::StrFormat(
      "## The model, seed by seed\n\nEach seed trains its own model (TrainConfig.seed: "
      "initialization, shuffling, dropout and the training noise). Paired difference: mean of "
      "(model error - %s error) on the same test windows.\n\n"
      "| Seed | Mean | Median | P90 | Paired difference to %s | Over scenes | Verdict |\n"
      "|---|---|---|---|---|---|---|\n",
      report.reference, report.reference);
  bevel::Json seed_list = bevel::Json::array();
  std::vector<double> means, diffs;
  int better = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    const SeedRow& r = rows[i];
    if (r.method == nullptr || r.paired == nullptr) continue;
    means.push_back(r.method->all.mean);
    diffs.push_back(r.paired->mean_mps);
    better += r.paired->Verdict() == "better";
    absl::StrAppendFormat(
        &md,
        "| %d | %.3f [%.3f, %.3f] | %.3f | %.3f | %+.3f [%+.3f, %+.3f] | [%+.3f, %+.3f] | %s |\n",
        r.seed, r.method->all.mean, r.method->ci.mean.lo, r.method->ci.mean.hi,
        r.method->all.median, r.method->all.p90, r.paired->mean_mps, r.paired->ci.lo,
        r.paired->ci.hi, r.paired->scene_ci.lo, r.paired->scene_ci.hi,
        bevel::estimation::ShortVerdict(*r.paired));
    seed_list.push_back({{"seed", r.seed},
                         {"method", r.method->name},
                         {"mean_mps", r.method->all.mean},
                         {"paired_mean_mps", r.paired->mean_mps},
                         {"paired_ci_mps", {r.paired->ci.lo, r.paired->ci.hi}},
                         {"paired_scene_ci_mps", {r.paired->scene_ci.lo, r.paired->scene_ci.hi}},
                         {"holds_over_scenes", r.paired->HoldsOverScenes()},
                         {"verdict", r.paired->Verdict()}});
  }
  bevel::Json json = {{"seeds", std::move(seed_list)}};
  double mean_of_means = 0;
  for (double m : means) mean_of_means += m / std::max<size_t>(1, means.size());
  const auto [lo, hi] = std::minmax_element(means.begin(), means.end());
  if (!means.empty()) {
    absl::StrAppendFormat(
        &md,
        "\nSpread over %d seeds: mean error %.3f m/s on average, standard deviation %.3f, "
        "range %.3f-%.3f; %d of %d seeds have a paired interval entirely below 0 (better than "
        "%s)%s.\n",
        means.size(), mean_of_means, SampleStd(means), *lo, *hi, better, means.size(),
        report.reference,
        better == static_cast<int>(means.size()) ? "" : "; the others' contain 0 or lie above it");
    json["seed_spread"] = {{"seeds", means.size()},
                           {"mean_of_means_mps", mean_of_means},
                           {"std_mps", SampleStd(means)},
                           {"min_mps", *lo},
                           {"max_mps", *hi},
                           {"paired_std_mps", SampleStd(diffs)},
                           {"seeds_better", better}};
  }
  return {md, json};
}

// What the trained models depend on.
std::string TrainingPart(const ex::ExperimentConfig& c) {
  ex::ExperimentConfig t;
  *t.mutable_data() = c.data();
  *t.mutable_windows() = c.windows();
  *t.mutable_noise() = c.noise();
  *t.mutable_input() = c.input();
  *t.mutable_model() = c.model();
  *t.mutable_train() = c.train();
  t.set_train_split(c.train_split());
  t.set_eval_split(c.eval_split());
  t.set_test_split(c.test_split());
  *t.mutable_train_seeds() = c.train_seeds();
  return bevel::ToTextProto(t);  // grade_models: each checked against its own directory
}

// Trains `model_config` into `dir` (on this rank alone) unless `dir` holds it done; a
// directory trained with another config is refused.
absl::Status TrainExtraModel(const bevel::nuscenes::NuScenes& nusc,
                             const bevel::nuscenes::WindowIndex& index,
                             const ex::ExperimentConfig& model_config, const std::string& dir,
                             const std::string& entry, bevel::StagedDirectory& staged) {
  const std::string config_path = absl::StrCat(dir, "/config.textproto");
  const std::string text = bevel::ToTextProto(model_config);
  if (bevel::FileExists(config_path)) {
    BEVEL_ASSIGN_OR_RETURN(const std::string held, bevel::ReadFileToString(config_path));
    if (held != text) {
      return absl::FailedPreconditionError(
          absl::StrCat(config_path, " was trained with another config than ", entry,
                       " gives now: resume with that config, or give another --out"));
    }
  }
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(dir));
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(config_path, text));
  const std::string checkpoint = absl::StrCat(dir, "/checkpoint.pt");
  BEVEL_ASSIGN_OR_RETURN(const bool trained, SeedTrained(checkpoint, model_config));
  if (trained) {
    std::fprintf(stderr, "  %s is complete; not training again\n", checkpoint.c_str());
    return absl::OkStatus();
  }
  BEVEL_ASSIGN_OR_RETURN(
      auto meta, ex::TrainModel(nusc, index, model_config, dir, bevel::FileExists(checkpoint),
                                [&staged] { return staged.CommitAndContinue(); }));
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(absl::StrCat(dir, "/figures")));
  BEVEL_RETURN_IF_ERROR(ex::PlotLossCurves(meta, absl::StrCat(dir, "/figures/loss.png")));
  return staged.CommitAndContinue();
}

// An ablation: the first seed's config with the ablation's model, in ablation_<name>/.
std::string AblationDir(const std::string& out, const std::string& name) {
  return absl::StrCat(out, "/ablation_", name);
}
std::string AblationModelName(const std::string& name) {
  return absl::StrCat(ex::kModelName, "_", name);
}
absl::StatusOr<ex::ExperimentConfig> AblationTrainingConfig(const ex::ExperimentConfig& config,
                                                            uint64_t seed,
                                                            const ex::AblationConfig& ablation) {
  ex::ExperimentConfig c = SeedConfig(config, seed);
  BEVEL_ASSIGN_OR_RETURN(*c.mutable_model(), ex::AblatedModel(config, ablation));
  c.set_name(absl::StrCat(config.name(), "_", ablation.name()));
  c.clear_ablations();
  return c;
}

// Trains each of config.grade_models with every seed and config.ablations with the first (on
// this rank alone) unless its directory holds it done.
absl::Status TrainExtraModels(const bevel::nuscenes::NuScenes& nusc,
                              const bevel::nuscenes::WindowIndex& index,
                              const ex::ExperimentConfig& config,
                              const std::vector<uint64_t>& seeds, const std::string& run,
                              bevel::StagedDirectory& staged, Progress& progress) {
  for (const ex::GradeModelConfig& grade : config.grade_models()) {
    for (uint64_t seed : seeds) {
      progress(absl::StrFormat(
          "model trained on the %s grade's tracker output (DETECTOR prior, %d draws, %d "
          "epochs), seed %d",
          grade.grade(), grade.train_draws(), grade.epochs(), seed));
      BEVEL_ASSIGN_OR_RETURN(const ex::ExperimentConfig grade_config,
                             GradeTrainingConfig(config, seed, grade, staged.target()));
      BEVEL_RETURN_IF_ERROR(TrainExtraModel(
          nusc, index, grade_config, GradeDir(run, grade.grade(), seed),
          absl::StrCat("grade_models' ", grade.grade(), " entry, seed ", seed), staged));
    }
  }
  const uint64_t seed = seeds.front();
  for (const ex::AblationConfig& ablation : config.ablations()) {
    progress(absl::StrFormat("ablation %s (%s), seed %d", ablation.name(),
                             ablation.model().ShortDebugString(), seed));
    BEVEL_ASSIGN_OR_RETURN(const ex::ExperimentConfig ablation_config,
                           AblationTrainingConfig(config, seed, ablation));
    BEVEL_RETURN_IF_ERROR(TrainExtraModel(nusc, index, ablation_config,
                                          AblationDir(run, ablation.name()),
                                          absl::StrCat("ablation ", ablation.name()), staged));
  }
  return absl::OkStatus();
}

// Each ablation's model on the test windows, named residual_model_<name>, and the section
// that pairs each with the full model of the same seed.
absl::StatusOr<std::pair<std::string, bevel::Json>> AddAblations(
    const bevel::nuscenes::NuScenes& nusc, const ex::ExperimentConfig& config,
    const std::string& run, uint64_t seed,
    const std::vector<bevel::estimation::WindowTracks>& windows,
    std::vector<bevel::estimation::WindowResult>* results, std::vector<std::string>* methods) {
  if (config.ablations().empty()) return std::make_pair(std::string(), bevel::Json::array());
  std::vector<std::string> compared = {ModelName(seed)};
  for (const ex::AblationConfig& ablation : config.ablations()) {
    BEVEL_ASSIGN_OR_RETURN(
        const ex::ModelOnWindows model,
        ex::LoadModelOnWindows(nusc,
                               absl::StrCat(AblationDir(run, ablation.name()), "/checkpoint.pt"),
                               windows, ex::Threads(config)));
    BEVEL_RETURN_IF_ERROR(
        ex::AddModelEstimates(model, windows, AblationModelName(ablation.name()), results));
    methods->push_back(AblationModelName(ablation.name()));
    compared.push_back(AblationModelName(ablation.name()));
  }
  bevel::estimation::EvaluateOptions options = ex::EvaluationOptions(config);
  options.classical = {ModelName(seed)};  // every ablation against the full model
  const bevel::estimation::Report report = bevel::estimation::Evaluate(*results, compared, options);
  std::string md = absl::StrFormat(
      "\n## Ablations (seed %d)\n\nEach the full model with one change (ablations; "
      "ablation_<name>/), trained with the same seed and data, on the same test windows. "
      "Paired difference: mean of (ablation's error - %s's error); positive: the ablation is "
      "worse, what it removed helped.\n\n| Ablation | Change | Mean | Paired difference to the "
      "full model | Over scenes | Verdict |\n|---|---|---|---|---|---|\n",
      seed, ModelName(seed));
  bevel::Json json = bevel::Json::array();
  for (const ex::AblationConfig& ablation : config.ablations()) {
    const std::string name = AblationModelName(ablation.name());
    for (const auto& d : report.paired) {
      if (d.method != name) continue;
      double mean = 0;
      for (const auto& m : report.methods) {
        if (m.name == name) mean = m.all.mean;
      }
      const std::string change = ablation.model().ShortDebugString();
      absl::StrAppendFormat(&md,
                            "| %s | `%s` | %.3f | %+.3f [%+.3f, %+.3f] | [%+.3f, %+.3f] | %s |\n",
                            ablation.name(), change, mean, d.mean_mps, d.ci.lo, d.ci.hi,
                            d.scene_ci.lo, d.scene_ci.hi, bevel::estimation::ShortVerdict(d));
      json.push_back({{"ablation", ablation.name()},
                      {"mean_mps", mean},
                      {"paired_mean_mps", d.mean_mps},
                      {"paired_ci_mps", {d.ci.lo, d.ci.hi}},
                      {"paired_scene_ci_mps", {d.scene_ci.lo, d.scene_ci.hi}},
                      {"verdict", d.Verdict()}});
    }
  }
  return std::make_pair(md, json);
}

// Each grade's tracker through the refiner of the model trained on it, labelled as such.
absl::StatusOr<std::vector<ex::DevkitComparison>> ReplayGradeModels(
    const bevel::nuscenes::NuScenes& nusc, const ex::ExperimentConfig& config,
    const std::string& run, uint64_t seed, const std::vector<std::string>& scenes,
    ex::GradeReplayOptions options) {
  options.out_dir = absl::StrCat(run, "/grades_detector");
  options.model_label = ", DETECTOR prior (trained on its tracker)";
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(options.out_dir));
  std::vector<ex::DevkitComparison> rows;
  for (const ex::GradeModelConfig& grade : config.grade_models()) {
    BEVEL_ASSIGN_OR_RETURN(
        std::vector<ex::DevkitComparison> graded,
        ex::ReplayGrades(nusc, {grade.grade()}, config.transfer().synthetic_detector(),
                         GradeCheckpoint(run, grade.grade(), seed), scenes, options));
    for (ex::DevkitComparison& row : graded) rows.push_back(std::move(row));
  }
  return rows;
}

// Each grade model on the paper-protocol test windows, beside the FD-prior models: given a
// tracker's velocity (a Kalman filter's up to each frame), as its DETECTOR prior wants.
absl::Status AddGradeModels(const bevel::nuscenes::NuScenes& nusc,
                            const ex::ExperimentConfig& config, const std::string& run,
                            const std::vector<uint64_t>& seeds,
                            const std::vector<bevel::estimation::WindowTracks>& windows,
                            std::vector<bevel::estimation::WindowResult>* results,
                            std::vector<std::string>* methods) {
  std::vector<std::pair<std::string, std::string>> models;
  for (const ex::GradeModelConfig& grade : config.grade_models()) {
    for (uint64_t seed : seeds) {
      models.push_back(
          {GradeModelName(grade.grade(), seed), GradeCheckpoint(run, grade.grade(), seed)});
    }
  }
  return ex::AddModelsOnNoiseWindows(nusc, config, windows, models, results, methods);
}

// A method's row of `report` in report.json: its mean and its paired difference to the
// report's reference, with both intervals and the relative change; null when not scored.
bevel::Json PairedJson(const bevel::estimation::Report& report, const std::string& method) {
  const bevel::estimation::MethodReport* m = nullptr;
  double reference_mean = 0;
  for (const auto& x : report.methods) {
    if (x.name == method) m = &x;
    if (x.name == report.reference) reference_mean = x.all.mean;
  }
  for (const auto& d : report.paired) {
    if (d.method != method || m == nullptr) continue;
    return {{"mean_mps", m->all.mean},
            {"reference", report.reference},
            {"paired_mean_mps", d.mean_mps},
            {"paired_ci_mps", {d.ci.lo, d.ci.hi}},
            {"paired_scene_ci_mps", {d.scene_ci.lo, d.scene_ci.hi}},
            {"change_percent", 100 * d.mean_mps / reference_mean},
            {"verdict", d.Verdict()}};
  }
  return nullptr;
}

// Every method on each grade's tracker output on the test scenes, window by window
// (tracker_<grade>/: the paper's filter at scoring; all/: every box), and the 2 x 2 noise
// table, seed by seed, of the model trained on box noise and the one trained on that grade's
// tracker output.
absl::StatusOr<std::pair<std::string, bevel::Json>> TrackerOutputSection(
    const bevel::nuscenes::NuScenes& nusc, const ex::ExperimentConfig& config,
    const std::string& run, const std::vector<uint64_t>& seeds,
    const bevel::estimation::Report& noise_report, Progress& progress) {
  std::string md =
      "\n## Trained on one noise, tested on the other, seed by seed\n\nColumns: the "
      "paper-protocol test windows (SPEC.md section 7's box noise on annotations, the paper's "
      "filter), and each grade's synthetic tracker on the test scenes: every tracked car matched "
      "to an annotation (the devkit's 2 m), with 4 consecutive keyframes of its own track, its "
      "boxes as they are, labelled by the matched annotation; \"paper filter\" keeps those whose "
      "label speed is in the windows' bounds and whose box is within their distance (the camera "
      "visibility test is not applied). Rows: the model of each seed trained on box noise, and "
      "the one of the same seed trained on the grade's tracker output. Each cell: the model's "
      "mean error; its paired difference to the column's best classical method (the tracker's "
      "own velocity included on tracker output) with the interval over instances and over "
      "scenes; the change in %. On the paper-protocol windows the tracker-trained model gets a "
      "Kalman filter's velocity up to each frame as its tracker velocity.\n";
  bevel::Json json = bevel::Json::array();
  const std::string test = config.test_split();
  for (const ex::GradeModelConfig& grade : config.grade_models()) {
    progress(absl::StrFormat("every method on the %s grade's tracker output on %s", grade.grade(),
                             test));
    BEVEL_ASSIGN_OR_RETURN(
        const bevel::nuscenes::Results tracking,
        ex::GradeTracks(nusc, grade.grade(), config.transfer().synthetic_detector()));
    std::vector<std::pair<std::string, std::string>> models;
    std::vector<ex::NoiseRow> rows;
    for (uint64_t seed : seeds) {
      const std::string grade_name = GradeModelName(grade.grade(), seed);
      models.push_back({ModelName(seed), absl::StrCat(SeedDir(run, seed), "/checkpoint.pt")});
      models.push_back({grade_name, GradeCheckpoint(run, grade.grade(), seed)});
      rows.push_back(
          {absl::StrFormat("box noise (FD prior, %s)", ModelName(seed)), ModelName(seed)});
      rows.push_back(
          {absl::StrFormat("%s tracker output (DETECTOR prior, %s)", grade.grade(), grade_name),
           grade_name});
    }
    BEVEL_ASSIGN_OR_RETURN(const ex::TrackerScoring scoring,
                           ex::ScoreOnTrackerOutput(nusc, config, tracking, test, models));
    const std::string summary = ex::TrackerWindowSummaryText(test, scoring.windows.summary);
    BEVEL_RETURN_IF_ERROR(
        ex::WriteScoredBothWays(scoring, config,
                                absl::StrCat("bevel benchmark: every method on the ", grade.grade(),
                                             " grade's tracker output, ", test),
                                absl::StrCat(run, "/tracker_", grade.grade()),
                                absl::StrCat("## The windows\n\n", summary, "\n")));
    absl::StrAppendFormat(
        &md, "\nThe %s grade (%s; %d scored with the paper's filter; tracker_%s/):\n\n",
        grade.grade(), summary, scoring.filtered.size(), grade.grade());
    absl::StrAppend(
        &md, ex::NoiseTableMarkdown(
                 rows,
                 {{"box noise, paper's windows", &noise_report},
                  {absl::StrCat(grade.grade(), " tracker, paper filter"), &scoring.filtered_report},
                  {absl::StrCat(grade.grade(), " tracker, every box"), &scoring.all_report}}));
    bevel::Json per_model = bevel::Json::object();
    for (const ex::NoiseRow& row : rows) {
      per_model[row.method] = {{"paper_windows", PairedJson(noise_report, row.method)},
                               {"paper_filter", PairedJson(scoring.filtered_report, row.method)},
                               {"every_box", PairedJson(scoring.all_report, row.method)}};
    }
    json.push_back({{"grade", grade.grade()},
                    {"windows", scoring.results.size()},
                    {"filtered_windows", scoring.filtered.size()},
                    {"filtered_reference", scoring.filtered_report.reference},
                    {"all_reference", scoring.all_report.reference},
                    {"models", std::move(per_model)}});
  }
  return std::make_pair(md, json);
}

// Every method on the paper-protocol test windows built again without the paper's filter
// (paper_unfiltered/: the filter at scoring; all/: every window), each seed's model beside the
// best classical method both ways.
absl::StatusOr<std::pair<std::string, bevel::Json>> UnfilteredSection(
    const bevel::nuscenes::NuScenes& nusc, const ex::ExperimentConfig& config,
    const std::string& run, const std::vector<uint64_t>& seeds, Progress& progress) {
  const std::string test = config.test_split();
  progress(absl::StrCat("every method on ", test, "'s paper-protocol windows without the filter"));
  std::vector<std::pair<std::string, std::string>> models;
  std::vector<ex::NoiseRow> rows;
  for (uint64_t seed : seeds) {
    models.push_back({ModelName(seed), absl::StrCat(SeedDir(run, seed), "/checkpoint.pt")});
    rows.push_back({absl::StrFormat("box noise (FD prior, %s)", ModelName(seed)), ModelName(seed)});
  }
  BEVEL_ASSIGN_OR_RETURN(const ex::UnfilteredScoring scoring,
                         ex::ScoreUnfilteredWindows(nusc, config, test, models));
  const std::string about = absl::StrCat("## The windows\n\n```\n", scoring.summary, "```\n");
  BEVEL_RETURN_IF_ERROR(
      ex::WriteScoredBothWays(scoring, config,
                              absl::StrCat("bevel benchmark: every method on ", test,
                                           "'s paper-protocol windows built without the filter"),
                              absl::StrCat(run, "/paper_unfiltered"), about));
  std::string md = absl::StrFormat(
      "\n## The paper's protocol without its filter (%s)\n\nThe same noise draws of "
      "annotations, built again with no speed bound and no camera-visibility test (parked and "
      "unseen cars too; the distance bound, the BEV grid, kept): %d windows; \"paper filter\" "
      "applies the speed and distance bounds at scoring (%d windows; the visibility test is not "
      "applied). paper_unfiltered/ (filter) and paper_unfiltered/all/ (every window) hold the "
      "reports.\n\n",
      test, scoring.results.size(), scoring.filtered.size());
  absl::StrAppend(
      &md, ex::NoiseTableMarkdown(rows, {{"paper filter at scoring", &scoring.filtered_report},
                                         {"every window", &scoring.all_report}}));
  bevel::Json per_model = bevel::Json::object();
  for (const ex::NoiseRow& row : rows) {
    per_model[row.method] = {{"paper_filter", PairedJson(scoring.filtered_report, row.method)},
                             {"every_window", PairedJson(scoring.all_report, row.method)}};
  }
  bevel::Json json = {{"windows", scoring.results.size()},
                      {"filtered_windows", scoring.filtered.size()},
                      {"models", std::move(per_model)}};
  return std::make_pair(md, json);
}

// Holds `out` for this process and opens its staged copy, refusing a directory whose trained
// models `config` would not reproduce. Resuming keeps the trained models, which is sound only
// when everything they depend on is the same; evaluation settings (baselines, bootstrap,
// transfer) may change, as every method is evaluated again anyway.
absl::StatusOr<bevel::StagedDirectory> OpenBenchmarkDirectory(const std::string& out,
                                                              const ex::ExperimentConfig& config) {
  // One benchmark per directory at a time; what a killed one was writing is removed.
  BEVEL_RETURN_IF_ERROR(bevel::ClaimRunDirectory(out));
  const std::string config_path = absl::StrCat(out, "/config.textproto");
  const std::string config_text = bevel::ToTextProto(config);
  if (bevel::FileExists(config_path)) {
    ex::ExperimentConfig held;
    BEVEL_RETURN_IF_ERROR(bevel::LoadTextProto(config_path, &held));
    if (TrainingPart(held) != TrainingPart(config)) {
      return absl::FailedPreconditionError(absl::StrCat(
          config_path,
          " was made with other data, windows, noise, model or training settings: resume with "
          "that config, or give another --out"));
    }
    std::fprintf(stderr, "resuming the benchmark in %s%s\n", out.c_str(),
                 bevel::ToTextProto(held) == config_text
                     ? ""
                     : " (evaluation settings changed: every method is evaluated again)");
  }
  // The benchmark works in a staged copy of its directory, committed after every epoch's
  // checkpoint and every finished seed (what a kill then loses is the work since), and at the
  // end: a killed or failed run never leaves a half-written report.
  BEVEL_ASSIGN_OR_RETURN(bevel::StagedDirectory staged, bevel::StagedDirectory::Begin(out));
  BEVEL_RETURN_IF_ERROR(
      bevel::WriteFileAtomically(absl::StrCat(staged.path(), "/config.textproto"), config_text));
  BEVEL_RETURN_IF_ERROR(bevel::MarkRunDirectory(staged.path()));
  return staged;
}

// Every seed's model (data-parallel when the environment says so: every rank runs this loop);
// a finished one is kept.
absl::Status TrainSeeds(const bevel::nuscenes::NuScenes& nusc,
                        const bevel::nuscenes::WindowIndex& index,
                        const ex::ExperimentConfig& config, const std::vector<uint64_t>& seeds,
                        const bevel::learning::DistributedEnv& env, bevel::StagedDirectory& staged,
                        Progress& progress) {
  const std::string& run = staged.path();
  for (size_t i = 0; i < seeds.size(); ++i) {
    const uint64_t seed = seeds[i];
    progress(absl::StrFormat("model, seed %d (%d of %d): train on %s, validate on %s", seed, i + 1,
                             seeds.size(), config.train_split(), config.eval_split()));
    const Clock::time_point seed_start = Clock::now();
    const ex::ExperimentConfig seed_config = SeedConfig(config, seed);
    const std::string dir = SeedDir(run, seed);
    BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(dir));
    BEVEL_RETURN_IF_ERROR(
        bevel::WriteTextProto(absl::StrCat(dir, "/config.textproto"), seed_config));
    const std::string checkpoint = absl::StrCat(dir, "/checkpoint.pt");
    BEVEL_ASSIGN_OR_RETURN(const bool trained, SeedTrained(checkpoint, seed_config));
    if (trained) {
      std::fprintf(stderr, "  %s is complete; not training again\n", checkpoint.c_str());
      continue;
    }
    BEVEL_ASSIGN_OR_RETURN(auto meta,
                           ex::TrainModel(
                               nusc, index, seed_config, dir, bevel::FileExists(checkpoint),
                               [&staged] { return staged.CommitAndContinue(); }, env));
    BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(absl::StrCat(dir, "/figures")));
    BEVEL_RETURN_IF_ERROR(ex::PlotLossCurves(meta, absl::StrCat(dir, "/figures/loss.png")));
    BEVEL_RETURN_IF_ERROR(staged.CommitAndContinue());
    progress.SeedTrained(std::chrono::duration<double>(Clock::now() - seed_start).count());
  }
  return absl::OkStatus();
}

// Each seed's checkpoint with its dataset of the test windows (normalized with that seed's
// statistics), built once for both noise modes and transfer; its estimates added as
// residual_model_seed<s>.
absl::StatusOr<std::vector<ex::ModelOnWindows>> AddSeedModels(
    const bevel::nuscenes::NuScenes& nusc, const ex::ExperimentConfig& config,
    const std::string& run, const std::vector<uint64_t>& seeds,
    const std::vector<bevel::estimation::WindowTracks>& windows,
    std::vector<bevel::estimation::WindowResult>* results, std::vector<std::string>* methods) {
  std::vector<ex::ModelOnWindows> models;
  for (uint64_t seed : seeds) {
    BEVEL_ASSIGN_OR_RETURN(
        ex::ModelOnWindows model,
        ex::LoadModelOnWindows(nusc, absl::StrCat(SeedDir(run, seed), "/checkpoint.pt"), windows,
                               ex::Threads(SeedConfig(config, seed))));
    models.push_back(std::move(model));
    BEVEL_RETURN_IF_ERROR(ex::AddModelEstimates(models.back(), windows, ModelName(seed), results));
    methods->push_back(ModelName(seed));
  }
  return models;
}

// The second noise mode: every method again on the same test windows under the other boxes
// (second_noise/), and its line for report.md; empty without a second_noise.
absl::StatusOr<std::string> SecondNoiseSection(
    const bevel::nuscenes::NuScenes& nusc, const ex::ExperimentConfig& config,
    const std::string& run, const std::vector<uint64_t>& seeds,
    const std::vector<ex::ModelOnWindows>& models,
    const std::vector<bevel::estimation::WindowTracks>& windows,
    const std::vector<std::string>& methods, Progress& progress) {
  if (!config.has_second_noise()) return std::string();
  const std::string& test = config.test_split();
  progress(absl::StrCat("every method again under the second box-noise mode, on ", test));
  ex::ExperimentConfig second = config;
  *second.mutable_noise() = config.second_noise();
  const auto second_windows = bevel::estimation::RedrawInputs(windows, config.second_noise());
  BEVEL_ASSIGN_OR_RETURN(auto second_results, ex::EvaluateBaselines(nusc, second_windows, second));
  for (size_t i = 0; i < seeds.size(); ++i) {
    BEVEL_RETURN_IF_ERROR(
        ex::AddModelEstimates(models[i], second_windows, ModelName(seeds[i]), &second_results));
  }
  const std::string dir = absl::StrCat(run, "/second_noise");
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(dir));
  const bevel::estimation::Report second_report =
      ex::EvaluateMethods(second_results, methods, second);
  BEVEL_RETURN_IF_ERROR(ex::WriteReports(
      second_report, second_results, second,
      absl::StrCat("bevel benchmark, second box-noise mode: ", config.data().version(), " ", test),
      dir, bevel::Json::object(),
      absl::StrCat("## The noise\n\n```\n", bevel::ToTextProto(config.second_noise()), "```\n")));
  std::string md = absl::StrCat("\nUnder the second box-noise mode (detector-like), against ",
                                second_report.reference, ":");
  for (const bevel::estimation::PairedDifference& d : second_report.paired) {
    if (d.method.rfind(ex::kModelName, 0) != 0) continue;
    absl::StrAppendFormat(&md, " %s %+.3f m/s [%+.3f, %+.3f], over scenes [%+.3f, %+.3f] (%s);",
                          d.method, d.mean_mps, d.ci.lo, d.ci.hi, d.scene_ci.lo, d.scene_ci.hi,
                          bevel::estimation::ShortVerdict(d));
  }
  md += " see second_noise/report.md.\n";
  return md;
}

// The detector transfer with the first seed's model (transfer/).
absl::StatusOr<std::vector<ex::TransferRow>> TransferSection(
    const bevel::nuscenes::NuScenes& nusc, const ex::ExperimentConfig& config,
    const std::string& run, uint64_t seed, const ex::ModelOnWindows& model,
    const std::vector<bevel::estimation::WindowTracks>& windows, Progress& progress) {
  progress(absl::StrFormat("detector transfer on %s with the model of seed %d", config.test_split(),
                           seed));
  const std::string transfer_dir = absl::StrCat(run, "/transfer");
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(transfer_dir));
  BEVEL_ASSIGN_OR_RETURN(
      const bevel::nuscenes::Results detections,
      bevel::synthetic::SyntheticDetections(nusc, config.transfer().synthetic_detector()));
  BEVEL_RETURN_IF_ERROR(
      bevel::nuscenes::WriteResults(absl::StrCat(transfer_dir, "/detections.json"), detections));
  ex::ExperimentConfig transfer_config = config;
  transfer_config.mutable_train()->set_seed(seed);
  return ex::RunTransfer(nusc, transfer_config, model, windows, detections, transfer_dir);
}

// The users' metric: each detector grade's tracker through the online refiner (no annotation
// read), scored by the devkit's detection metrics on the test scenes (grades/,
// grades_detector/), as report.md's section and report.json's rows.
absl::StatusOr<std::pair<std::string, bevel::Json>> GradesSection(
    const bevel::nuscenes::NuScenes& nusc, const ex::ExperimentConfig& config,
    const std::string& run, uint64_t seed, const std::string& checkpoint, Progress& progress) {
  const std::string& test = config.test_split();
  progress(absl::StrFormat("each detector grade's tracker through the refiner on %s", test));
  BEVEL_ASSIGN_OR_RETURN(const std::vector<std::string> test_scenes,
                         bevel::nuscenes::EvalSplitScenes(nusc, test));
  ex::GradeReplayOptions options;
  options.num_threads = ex::Threads(config);
  options.bootstrap = {config.bootstrap_resamples(), 0.95, config.seed()};
  options.out_dir = absl::StrCat(run, "/grades");
  options.progress = [](const std::string& line) { std::fprintf(stderr, "  %s\n", line.c_str()); };
  // The blend with the tracker's own velocity is tuned on the validation scenes.
  BEVEL_ASSIGN_OR_RETURN(options.tune_scenes,
                         bevel::nuscenes::EvalSplitScenes(nusc, config.eval_split()));
  options.tune_label = config.eval_split();
  options.model_label = ", FD prior";
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(options.out_dir));
  BEVEL_ASSIGN_OR_RETURN(
      std::vector<ex::DevkitComparison> rows,
      ex::ReplayGrades(nusc, {"lidar", "camera", "paper", ""},
                       config.transfer().synthetic_detector(), checkpoint, test_scenes, options));
  BEVEL_ASSIGN_OR_RETURN(std::vector<ex::DevkitComparison> grade_model_rows,
                         ReplayGradeModels(nusc, config, run, seed, test_scenes, options));
  for (ex::DevkitComparison& row : grade_model_rows) rows.push_back(std::move(row));
  const std::string md = absl::StrCat(
      "\n## The devkit's detection metrics per detector grade (", test,
      ", no annotation read)\n\nEach grade's tracking file replayed through the online "
      "refiner with the model of seed ",
      seed,
      " (its FD prior), scored before and after as the devkit scores it, and the refined "
      "velocity blended with the tracker's own with a weight tuned on ",
      config.eval_split(),
      "; grades/ holds the files and their metrics_summary.json. The DETECTOR-prior rows "
      "replay a grade with the model of seed ",
      seed, " trained on that grade's tracker output on ", config.train_split(),
      " (grade_models; grade_<grade>_seed<s>/, grades_detector/).\n\n",
      ex::DevkitComparisonMarkdown(rows));
  bevel::Json json = bevel::Json::array();
  for (const ex::DevkitComparison& row : rows) json.push_back(row.ToJson());
  return std::make_pair(md, json);
}

absl::Status Run() {
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(
      ex::ExperimentConfig config,
      ex::LoadExperimentConfig(absl::GetFlag(FLAGS_config), "experiments/configs/bench.textproto"));
  if (config.test_split().empty()) {
    return absl::InvalidArgumentError("the benchmark needs a config with a test_split");
  }
  BEVEL_ASSIGN_OR_RETURN(const bevel::learning::DistributedEnv env,
                         bevel::learning::DistributedEnvFromEnvironment());
  if (!env.is_main()) return RunWorker(env, config, out);
  BEVEL_ASSIGN_OR_RETURN(bevel::StagedDirectory staged, OpenBenchmarkDirectory(out, config));
  const std::string& run = staged.path();
  std::vector<uint64_t> seeds(config.train_seeds().begin(), config.train_seeds().end());
  if (seeds.empty()) seeds.push_back(config.train().seed());
  Progress progress(6 + static_cast<int>(seeds.size()) +
                        config.grade_models_size() * static_cast<int>(seeds.size() + 1) +
                        config.ablations_size() + (config.has_second_noise() ? 1 : 0),
                    seeds.size());

  progress(absl::StrCat("data: ", config.data().dataroot(), "/", config.data().version()));
  BEVEL_ASSIGN_OR_RETURN(auto nusc, ex::LoadData(config.data()));
  BEVEL_ASSIGN_OR_RETURN(auto index, ex::PrepareWindows(*nusc, &config, run));
  std::fprintf(stderr, "%s\n", bevel::nuscenes::WindowSummaryText(index).c_str());
  const std::string& test = config.test_split();

  // Every model first, then the test split: training never reads a test keyframe. The models
  // trained where they are used, on rank 0 alone (the other ranks are done).
  BEVEL_RETURN_IF_ERROR(TrainSeeds(*nusc, index, config, seeds, env, staged, progress));
  BEVEL_RETURN_IF_ERROR(TrainExtraModels(*nusc, index, config, seeds, run, staged, progress));

  progress(absl::StrCat("baselines on ", test));
  // Resolved once: every method, both noise modes and transfer get these windows' tracks.
  BEVEL_ASSIGN_OR_RETURN(auto windows, ex::ResolveSplit(*nusc, index, config, test));
  BEVEL_ASSIGN_OR_RETURN(auto results, ex::EvaluateBaselines(*nusc, windows, config));
  if (results.empty()) {
    return absl::FailedPreconditionError(absl::StrCat("no windows in split '", test,
                                                      "'; the windows built:\n",
                                                      bevel::nuscenes::WindowSummaryText(index)));
  }
  std::vector<std::string> methods = ex::BaselineNames(config);
  BEVEL_ASSIGN_OR_RETURN(const std::vector<ex::ModelOnWindows> models,
                         AddSeedModels(*nusc, config, run, seeds, windows, &results, &methods));
  BEVEL_ASSIGN_OR_RETURN(
      const std::string second_md,
      SecondNoiseSection(*nusc, config, run, seeds, models, windows, methods, progress));
  BEVEL_ASSIGN_OR_RETURN(const auto transfer, TransferSection(*nusc, config, run, seeds[0],
                                                              models[0], windows, progress));
  BEVEL_ASSIGN_OR_RETURN(const auto grades_section, GradesSection(*nusc, config, run, seeds[0],
                                                                  models[0].checkpoint, progress));

  BEVEL_RETURN_IF_ERROR(AddGradeModels(*nusc, config, run, seeds, windows, &results, &methods));
  BEVEL_ASSIGN_OR_RETURN(const auto ablation_section,
                         AddAblations(*nusc, config, run, seeds[0], windows, &results, &methods));
  progress("reports and figures");
  const bevel::estimation::Report report = ex::EvaluateMethods(results, methods, config);
  BEVEL_ASSIGN_OR_RETURN(const auto tracker_section,
                         TrackerOutputSection(*nusc, config, run, seeds, report, progress));
  BEVEL_ASSIGN_OR_RETURN(const auto unfiltered_section,
                         UnfilteredSection(*nusc, config, run, seeds, progress));
  const auto [seed_md, seed_json] = SeedSection(report, seeds);
  const std::string header = absl::StrFormat(
      "Test split \"%s\": %d windows of %d instances; it was read only by this final "
      "evaluation (training validated on \"%s\"). The model is trained with %d seeds.\n",
      test, report.methods.front().all.windows, report.methods.front().instances,
      config.eval_split(), seeds.size());
  bevel::Json extra = {{"test_split", test}, {"validation_split", config.eval_split()}};
  extra.update(seed_json);
  extra["transfer"] = ex::TransferJson(transfer);
  extra["devkit_grades"] = grades_section.second;
  extra["tracker_output"] = tracker_section.second;
  extra["ablations"] = ablation_section.second;
  extra["paper_unfiltered"] = unfiltered_section.second;
  extra["seconds"] = std::lround(progress.elapsed());
  BEVEL_RETURN_IF_ERROR(ex::WriteReports(
      report, results, config,
      absl::StrCat("bevel benchmark: ", config.data().version(), " ", test), run, extra,
      absl::StrCat("## About this run\n\n", header, "\n", seed_md, second_md, "\n",
                   ex::TransferMarkdown(transfer),
                   absl::StrFormat("\nDetector transfer with the model of seed %d; fine-tuned on "
                                   "half of the test instances, scored on the other half.\n",
                                   seeds[0]),
                   grades_section.first, tracker_section.first, unfiltered_section.first,
                   ablation_section.first)));
  std::vector<std::string> shown = ex::BaselineNames(config);
  shown.push_back(ModelName(seeds[0]));
  BEVEL_RETURN_IF_ERROR(ex::WriteFigures(results, shown, nullptr, run));
  BEVEL_RETURN_IF_ERROR(
      ex::PlotPairedDifferences(report, absl::StrCat(run, "/figures/paired_differences.png")));
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  BEVEL_RETURN_IF_ERROR(ex::PrintReport(out));
  std::printf(
      "done in %.0f s. Run directory %s: report.md, report.json, windows.csv, figures/ "
      "(paired_differences.png, error_distribution.png, velocity_curves.png), seed_<s>/, "
      "grade_<grade>_seed<s>/, ablation_<name>/, tracker_<grade>/, paper_unfiltered/, "
      "transfer/, grades/, grades_detector/, config.textproto\n",
      progress.elapsed(), out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Runs the benchmark: every method on the untouched test split, with "
                     "intervals, the model trained with several seeds.\n"
                     "Usage: benchmark [--config=FILE] [--out=runs/bench]");
  return bevel::ExitWith(Run());
}
