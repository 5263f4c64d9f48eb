#include "experiments/pipeline.h"

#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <map>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/json.h"
#include "base/parallel.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "estimation/box_noise.h"
#include "estimation/estimator_registry.h"
#include "estimation/estimators.h"
#include "estimation/lidar_estimators.h"
#include "estimation/target_points.h"
#include "estimation/track.h"
#include "estimation/window_tracks.h"
#include "google/protobuf/util/message_differencer.h"
#include "learning/learning_config.h"
#include "perception/bev/bev_rasterizer.h"

ABSL_FLAG(bool, overwrite, false,
          "Replace a run directory that holds the outputs of another config (without it, that "
          "is an error).");

namespace bevel::experiments {

std::vector<const nuscenes::Window*> WindowsOf(const nuscenes::WindowIndex& index,
                                               const std::string& split) {
  std::vector<const nuscenes::Window*> windows;
  for (const nuscenes::Window& w : index.windows()) {
    if (w.split() == split) windows.push_back(&w);
  }
  return windows;
}

int Threads(const ExperimentConfig& config) {
  return config.threads() > 0 ? config.threads() : HardwareThreads();
}

std::vector<std::string> BaselineNames(const ExperimentConfig& config) {
  std::vector<std::string> names = estimation::EstimatorNames(config.lidar_baselines());
  if (config.windows().num_future_frames() > 0) {
    const size_t offline = names.size();
    for (size_t i = 0; i < offline; ++i) names.push_back(names[i] + estimation::kOnlineSuffix);
  }
  return names;
}

const std::string& FinalSplit(const ExperimentConfig& config) {
  return config.test_split().empty() ? config.eval_split() : config.test_split();
}

namespace {

// The config at `path` over its base chain (at most 4 deep).
absl::Status LoadOverlays(const std::string& path, int depth, ExperimentConfig* config) {
  ExperimentConfig overlay;
  BEVEL_RETURN_IF_ERROR(LoadTextProto(path, &overlay));
  if (!overlay.has_base()) {
    *config = std::move(overlay);
    return absl::OkStatus();
  }
  if (depth >= 4) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": base: more than 4 configs deep (a cycle?)"));
  }
  const std::string folder = path.substr(0, path.find_last_of('/') + 1);
  const std::string base_path = absl::StrCat(folder, overlay.base());
  const absl::Status status = LoadOverlays(base_path, depth + 1, config);
  if (!status.ok()) return Annotate(status, absl::StrCat(path, ": base \"", overlay.base(), "\""));
  overlay.clear_base();
  Overlay(overlay, config);
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<learning::ModelConfig> AblatedModel(const ExperimentConfig& config,
                                                   const AblationConfig& ablation) {
  learning::ModelConfig model = config.model();
  Overlay(ablation.model(), &model);
  absl::Status resolved = learning::ResolveModelConfig(&model);
  if (resolved.ok()) resolved = learning::CheckModelFitsInput(model, config.input());
  if (!resolved.ok()) {
    return Annotate(resolved, absl::StrCat("ablation \"", ablation.name(), "\""));
  }
  return model;
}

namespace {

// A grade the synthetic tracker knows, and a sane number of its draws.
absl::Status CheckGradeAndDraws(const std::string& path, const std::string& field,
                                const std::string& grade, int draws) {
  if (grade != "" && grade != "paper") {
    const absl::Status known = synthetic::DetectorGradePreset(grade).status();
    if (!known.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": ", field, ".grade: ", known.message()));
    }
  }
  if (draws < 1 || draws > 100) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", field, ".train_draws (", draws, ") must be in [1, 100]"));
  }
  return absl::OkStatus();
}

// The input config's values derived from the rest (a user value that contradicts one is an
// error, never overwritten), then resolved, and the model's.
absl::Status ResolveInputAndModel(const std::string& path, ExperimentConfig* c) {
  ExperimentConfig& config = *c;
  learning::InputConfig& input = *config.mutable_input();
  if (input.has_num_frames() && input.num_frames() != config.windows().num_frames()) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": input.num_frames (", input.num_frames(), ") differs from windows.num_frames (",
        config.windows().num_frames(), "); set windows.num_frames only"));
  }
  input.set_num_frames(config.windows().num_frames());
  if (input.has_num_future_frames() &&
      input.num_future_frames() != config.windows().num_future_frames()) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": input.num_future_frames (", input.num_future_frames(),
        ") differs from windows.num_future_frames (", config.windows().num_future_frames(),
        "); set windows.num_future_frames only"));
  }
  // Only an offline model's: causal configs and checkpoints stay as they were.
  if (config.windows().num_future_frames() > 0) {
    input.set_num_future_frames(config.windows().num_future_frames());
  }
  // Derived values: a user value that contradicts one is an error, never overwritten.
  if (input.has_reference_channel() &&
      input.reference_channel() != config.windows().reference_channel()) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": input.reference_channel (", input.reference_channel(),
        ") differs from windows.reference_channel (", config.windows().reference_channel(),
        "); set windows.reference_channel only"));
  }
  input.set_reference_channel(config.windows().reference_channel());
  if (input.has_estimators() &&
      input.estimators().SerializeAsString() != config.estimators().SerializeAsString()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": input.estimators differs from estimators; set estimators only"));
  }
  *input.mutable_estimators() = config.estimators();
  BEVEL_RETURN_IF_ERROR(estimation::ResolveLidarEstimatorConfig(config.mutable_lidar()));
  if (input.has_lidar()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": input.lidar is taken from lidar; set lidar only"));
  }
  // Only a LiDAR prior puts it into the checkpoint's input.
  if (config.model().prior() == learning::ModelConfig::LIDAR_REFIT_KALMAN) {
    *input.mutable_lidar() = config.lidar();
  }
  if (!input.bev_cache_dir().empty())
    input.set_bev_cache_dir(ResolveUserPath(input.bev_cache_dir()));
  BEVEL_RETURN_IF_ERROR(learning::ResolveInputConfig(&input));
  BEVEL_RETURN_IF_ERROR(learning::ResolveModelConfig(config.mutable_model()));
  BEVEL_RETURN_IF_ERROR(learning::CheckModelFitsInput(config.model(), input));
  if (input.min_frames() == 1 && config.model().prior() != learning::ModelConfig::DETECTOR) {
    return absl::InvalidArgumentError(absl::StrCat(
        path,
        ": input.min_frames 1 needs model.prior DETECTOR (one box has no finite difference)"));
  }
  return absl::OkStatus();
}

// tracker_training, grade_models and ablations: each resolved and checked.
absl::Status ResolveExtraModels(const std::string& path, ExperimentConfig* c) {
  ExperimentConfig& config = *c;
  if (config.has_tracker_training()) {
    TrackerTrainingConfig& t = *config.mutable_tracker_training();
    FillScalarDefaults(&t);
    BEVEL_RETURN_IF_ERROR(CheckGradeAndDraws(path, "tracker_training", t.grade(), t.train_draws()));
    if (!(t.match_threshold_m() > 0)) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": tracker_training.match_threshold_m (",
                                                     t.match_threshold_m(), ") must be positive"));
    }
    if (t.first_draw() < 0 || t.first_draw() > 1000) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": tracker_training.first_draw (",
                                                     t.first_draw(), ") must be in [0, 1000]"));
    }
  }
  for (int i = 0; i < config.grade_models_size(); ++i) {
    GradeModelConfig& g = *config.mutable_grade_models(i);
    FillScalarDefaults(&g);
    const std::string field = absl::StrCat("grade_models[", i, "]");
    BEVEL_RETURN_IF_ERROR(CheckGradeAndDraws(path, field, g.grade(), g.train_draws()));
    if (g.epochs() < 1 || g.epochs() > 10000) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": ", field, ".epochs (", g.epochs(), ") must be in [1, 10000]"));
    }
    if (!(g.learning_rate() >= 0 && g.learning_rate() <= 1)) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": ", field, ".learning_rate (", g.learning_rate(),
                       ") must be in [0, 1] (0: train.learning_rate)"));
    }
    for (int j = 0; j < i; ++j) {
      if (config.grade_models(j).grade() == g.grade()) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": ", field, ".grade \"", g.grade(),
                                                       "\" is also grade_models[", j, "]'s"));
      }
    }
  }
  for (int i = 0; i < config.ablations_size(); ++i) {
    const AblationConfig& a = config.ablations(i);
    const std::string field = absl::StrCat(path, ": ablations[", i, "]");
    if (a.name().empty() ||
        a.name().find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_") != std::string::npos) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".name \"", a.name(), "\": give one of [a-z0-9_]"));
    }
    for (int j = 0; j < i; ++j) {
      if (config.ablations(j).name() == a.name()) {
        return absl::InvalidArgumentError(
            absl::StrCat(field, ".name \"", a.name(), "\" is also ablations[", j, "]'s"));
      }
    }
    BEVEL_RETURN_IF_ERROR(AblatedModel(config, a).status());
  }
  return absl::OkStatus();
}

// What a run may hold at once: the bootstrap's means and the worker threads' BEV grids.
absl::Status CheckRunLimits(const std::string& path, const ExperimentConfig& config) {
  const learning::InputConfig& input = config.input();
  if (config.bootstrap_resamples() < 100) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": bootstrap_resamples (", config.bootstrap_resamples(), ") must be at least 100"));
  }
  // The bootstrap keeps a mean per resample, method and statistic; past a million resamples
  // the intervals no longer change, but the memory keeps growing.
  constexpr int64_t kMaxResamples = 1'000'000;
  if (config.bootstrap_resamples() > kMaxResamples) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: bootstrap_resamples (%d) would hold %.0f MiB per method and statistic; at most %d",
        path, config.bootstrap_resamples(), 8.0 * config.bootstrap_resamples() / (1 << 20),
        kMaxResamples));
  }
  // Each worker thread rasterizes one keyframe's BEV at a time: together their grids stay
  // within BevConfig.max_bev_mib.
  constexpr int kMaxThreads = 1024;
  if (config.threads() < 0 || config.threads() > kMaxThreads) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": threads (", config.threads(),
                                                   ") must be in 0..", kMaxThreads,
                                                   " (0: every core)"));
  }
  const double bevs_mib = Threads(config) * bev::BevMib(input.bev());
  if (bevs_mib > input.bev().max_bev_mib()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: threads: %d threads rasterizing at once hold %d x %.0f MiB = %.0f MiB of BEV grids; "
        "the limit is input.bev.max_bev_mib = %d MiB (use fewer threads or raise the limit)",
        path, Threads(config), Threads(config), bev::BevMib(input.bev()), bevs_mib,
        input.bev().max_bev_mib()));
  }
  return absl::OkStatus();
}

// The test split is untouched by training and validation, and built.
absl::Status CheckTestSplit(const std::string& path, const ExperimentConfig& config) {
  if (!config.test_split().empty()) {
    if (config.test_split() == config.train_split() || config.test_split() == config.eval_split()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": test_split \"", config.test_split(),
                       "\" is also train_split or eval_split; the test split must stay untouched"));
    }
    const auto& built = config.windows().build_splits();
    if (std::find(built.begin(), built.end(), config.test_split()) == built.end()) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": test_split \"", config.test_split(),
                                                     "\" is not in windows.build_splits"));
    }
  }
  return absl::OkStatus();
}

// The noise scale the Kalman filters' and the Ceres fits' covariances assume is the one the
// boxes are drawn with (noise.scale, resolved): derived, so that an overlay that changes one
// cannot leave the other behind. (second_noise is a scoring mode; the estimators are not
// re-specified for it.)
absl::Status TieNoiseScale(const std::string& path, ExperimentConfig* config) {
  estimation::EstimatorConfig& estimators = *config->mutable_estimators();
  const double scale = config->noise().scale();
  if (estimators.has_noise_scale() && estimators.noise_scale() != scale) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": estimators.noise_scale (", estimators.noise_scale(), ") contradicts noise.scale (",
        scale,
        "): the estimators would assume another box noise than the boxes get; set noise.scale "
        "only"));
  }
  estimators.set_noise_scale(scale);
  return absl::OkStatus();
}

// Loads and resolves; `source` is the file the user named.
absl::StatusOr<ExperimentConfig> LoadAndResolve(const std::string& source,
                                                const std::string& path) {
  ExperimentConfig config;
  BEVEL_RETURN_IF_ERROR(LoadOverlays(source, 0, &config));
  BEVEL_RETURN_IF_ERROR(CheckFinite(config, source));
  if (config.max_repeated_entries() < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        source, ": max_repeated_entries (", config.max_repeated_entries(), ") must be positive"));
  }
  BEVEL_RETURN_IF_ERROR(
      CheckRepeatedSizes(config, config.max_repeated_entries(), source, "max_repeated_entries"));
  DataConfig& data = *config.mutable_data();
  FillScalarDefaults(&data);
  data.set_dataroot(ResolveUserPath(data.dataroot()));
  FillScalarDefaults(&config);
  if (config.has_tracker_training() && !config.tracker_training().init_checkpoint().empty()) {
    TrackerTrainingConfig& tracker = *config.mutable_tracker_training();
    tracker.set_init_checkpoint(ResolveUserPath(tracker.init_checkpoint()));
  }
  config.clear_base();  // resolved: the base's values are in
  BEVEL_RETURN_IF_ERROR(nuscenes::ResolveWindowConfig(config.mutable_windows()));
  BEVEL_RETURN_IF_ERROR(estimation::ResolveNoiseConfig(config.mutable_noise()));
  if (config.has_second_noise()) {
    BEVEL_RETURN_IF_ERROR(estimation::ResolveNoiseConfig(config.mutable_second_noise()));
  }
  BEVEL_RETURN_IF_ERROR(TieNoiseScale(path, &config));
  BEVEL_RETURN_IF_ERROR(estimation::ResolveEstimatorConfig(config.mutable_estimators()));
  BEVEL_RETURN_IF_ERROR(ResolveInputAndModel(path, &config));
  BEVEL_RETURN_IF_ERROR(learning::ResolveTrainConfig(config.mutable_train()));
  BEVEL_RETURN_IF_ERROR(ResolveTransferConfig(config.mutable_transfer()));
  BEVEL_RETURN_IF_ERROR(ResolveExtraModels(path, &config));
  BEVEL_RETURN_IF_ERROR(CheckRunLimits(path, config));
  BEVEL_RETURN_IF_ERROR(CheckTestSplit(path, config));
  return config;
}

}  // namespace

absl::StatusOr<ExperimentConfig> LoadExperimentConfig(const std::string& path,
                                                      const std::string& default_path) {
  const std::string source = path.empty() ? default_path : ResolveUserPath(path);
  absl::StatusOr<ExperimentConfig> config = LoadAndResolve(source, path);
  // Every error names the file, also those of the resolve steps that only know the field.
  if (!config.ok() && !absl::StartsWith(config.status().message(), source) &&
      !absl::StartsWith(config.status().message(), path)) {
    return absl::Status(config.status().code(),
                        absl::StrCat(source, ": ", config.status().message()));
  }
  return config;
}

absl::Status ResolveTransferConfig(TransferConfig* c) {
  if (c->thresholds_m_size() == 0) {
    for (double t : {2.0, 5.0, 10.0}) c->add_thresholds_m(t);
  }
  FillScalarDefaults(c);
  BEVEL_RETURN_IF_ERROR(synthetic::ResolveDetectorConfig(c->mutable_synthetic_detector()));
  for (double t : c->thresholds_m()) {
    if (!(t > 0)) {
      return absl::InvalidArgumentError(absl::StrCat("TransferConfig.thresholds_m: ", t, " <= 0"));
    }
  }
  if (!(c->holdout_fraction() > 0 && c->holdout_fraction() < 1)) {
    return absl::InvalidArgumentError("TransferConfig.holdout_fraction must be in (0, 1)");
  }
  if (c->finetune_epochs() < 1) {
    return absl::InvalidArgumentError("TransferConfig.finetune_epochs must be >= 1");
  }
  return absl::OkStatus();
}

absl::StatusOr<StartedRun> StartRun(const std::string& config_path, const std::string& default_path,
                                    const std::string& out_dir,
                                    const std::function<void(ExperimentConfig*)>& adjust) {
  BEVEL_ASSIGN_OR_RETURN(ExperimentConfig config, LoadExperimentConfig(config_path, default_path));
  if (adjust) adjust(&config);
  // One process at a time per run directory, for as long as this process runs; never a
  // directory of the user's.
  BEVEL_RETURN_IF_ERROR(ClaimRunDirectory(out_dir));
  const std::string path = absl::StrCat(out_dir, "/config.textproto");
  bool replace = false;
  if (FileExists(path)) {
    // A run directory holds one config's outputs: another config is an error, not a mix.
    ExperimentConfig before;
    BEVEL_RETURN_IF_ERROR(LoadTextProto(path, &before));
    std::string difference;
    google::protobuf::util::MessageDifferencer differ;
    differ.ReportDifferencesToString(&difference);
    if (!differ.Compare(before, config)) {
      if (!absl::GetFlag(FLAGS_overwrite)) {
        return absl::FailedPreconditionError(
            absl::StrCat(out_dir, " holds the outputs of another config (", path,
                         " differs: ", difference.substr(0, difference.find('\n')),
                         "); choose another --out, or pass --overwrite to replace that run"));
      }
      std::fprintf(stderr,
                   "%s: --overwrite: the run made with another config is replaced when this "
                   "one succeeds\n",
                   out_dir.c_str());
      replace = true;
    }
  }
  // The step works in a staged copy: its outputs appear together when it commits, and a step
  // that fails or is killed leaves the run directory as it was.
  BEVEL_ASSIGN_OR_RETURN(StagedDirectory dir, StagedDirectory::Begin(out_dir, replace));
  const std::string staged_config = absl::StrCat(dir.path(), "/config.textproto");
  if (!FileExists(staged_config)) BEVEL_RETURN_IF_ERROR(WriteTextProto(staged_config, config));
  BEVEL_RETURN_IF_ERROR(MarkRunDirectory(dir.path()));
  return StartedRun{std::move(config), std::move(dir)};
}

absl::Status PrintReport(const std::string& out_dir) {
  BEVEL_ASSIGN_OR_RETURN(std::string md, ReadFileToString(absl::StrCat(out_dir, "/report.md")));
  std::printf("%s\n", md.substr(0, md.find("\n## Config")).c_str());
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<nuscenes::NuScenes>> LoadData(const DataConfig& data) {
  const std::string tables = absl::StrCat(data.dataroot(), "/", data.version());
  // The generator writes synthetic.textproto last: a version folder without it is what an
  // interrupted generation left, and is generated again.
  const bool unfinished = FileExists(tables) && !data.synthetic_preset().empty() &&
                          data.version().rfind("v1.0-synthetic-", 0) == 0 &&
                          !FileExists(absl::StrCat(tables, "/synthetic.textproto"));
  if (unfinished) {
    std::fprintf(stderr, "%s: an earlier generation did not finish; generating it again\n",
                 tables.c_str());
  }
  if (!FileExists(tables) || unfinished) {
    if (data.synthetic_preset().empty()) {
      return absl::NotFoundError(absl::StrCat(tables,
                                              " does not exist (and the config names no "
                                              "synthetic_preset to generate)"));
    }
    BEVEL_ASSIGN_OR_RETURN(synthetic::SyntheticConfig config,
                           synthetic::PresetConfig(data.synthetic_preset(), data.synthetic_seed()));
    if (synthetic::VersionName(config) != data.version()) {
      return absl::InvalidArgumentError(
          absl::StrCat("DataConfig.version: ", data.version(), " is not what preset ",
                       data.synthetic_preset(), " writes (", synthetic::VersionName(config), ")"));
    }
    std::fprintf(stderr, "generating the synthetic %s dataset into %s\n",
                 data.synthetic_preset().c_str(), data.dataroot().c_str());
    BEVEL_RETURN_IF_ERROR(synthetic::GenerateDataset(
                              config, data.dataroot(),
                              [](int done, int total, const std::string& line) {
                                std::fprintf(stderr, "  [%d/%d] %s\n", done, total, line.c_str());
                              })
                              .status());
  }
  nuscenes::LoadOptions options;
  return nuscenes::NuScenes::Load(data.dataroot(), data.version(), options);
}

absl::StatusOr<DataAndWindows> LoadDataAndWindows(ExperimentConfig* config, double wait_s) {
  const std::string version_dir =
      absl::StrCat(config->data().dataroot(), "/", config->data().version());
  for (double waited = 0; wait_s > 0 && !FileExists(version_dir); waited += 1) {
    if (waited > wait_s) {
      return absl::DeadlineExceededError(
          absl::StrCat(version_dir, " did not appear within ", wait_s, " s (rank 0 makes it)"));
    }
    sleep(1);
  }
  DataAndWindows out;
  BEVEL_ASSIGN_OR_RETURN(out.nusc, LoadData(config->data()));
  char scratch_template[] = "/tmp/bevel-windows-XXXXXX";
  const char* scratch = mkdtemp(scratch_template);
  if (scratch == nullptr) return absl::InternalError("cannot make a scratch directory in /tmp");
  absl::StatusOr<nuscenes::WindowIndex> index = PrepareWindows(*out.nusc, config, scratch);
  RemoveTree(scratch).IgnoreError();
  if (!index.ok()) return index.status();
  out.index = *std::move(index);
  return out;
}

absl::Status LogToRankFile(const std::string& out, int rank) {
  const std::string log = absl::StrCat(out, ".rank", rank, ".log");
  if (std::freopen(log.c_str(), "w", stderr) == nullptr) {
    return absl::PermissionDeniedError(absl::StrCat(log, ": cannot write this rank's log"));
  }
  return absl::OkStatus();
}

absl::StatusOr<nuscenes::WindowIndex> PrepareWindows(const nuscenes::NuScenes& nusc,
                                                     ExperimentConfig* config,
                                                     const std::string& out_dir) {
  // A run directory prepared before for the same data and windows: its index is the one used.
  const std::string prepared = absl::StrCat(out_dir, "/windows.pb");
  if (FileExists(prepared)) {
    BEVEL_ASSIGN_OR_RETURN(nuscenes::WindowIndex index, nuscenes::ReadWindowIndex(prepared));
    if (index.dataroot() == nusc.dataroot() && index.version() == nusc.version() &&
        index.config().SerializeAsString() == config->windows().SerializeAsString()) {
      std::fprintf(stderr, "windows: read %s (%d windows)\n", prepared.c_str(),
                   index.windows_size());
      return index;
    }
    std::fprintf(stderr, "windows: %s was built for other data or windows; building again\n",
                 prepared.c_str());
  }
  BEVEL_ASSIGN_OR_RETURN(nuscenes::WindowIndex index,
                         nuscenes::BuildWindows(nusc, config->windows()));
  BEVEL_RETURN_IF_ERROR(MakeDirectories(out_dir));
  BEVEL_RETURN_IF_ERROR(nuscenes::WriteWindowIndex(out_dir, index));
  return index;
}

absl::StatusOr<OpenedRun> OpenRun(const std::string& config_path, const std::string& default_path,
                                  const std::string& out_dir,
                                  const std::function<void(ExperimentConfig*)>& adjust) {
  BEVEL_ASSIGN_OR_RETURN(StartedRun started, StartRun(config_path, default_path, out_dir, adjust));
  OpenedRun run{std::move(started.config), nullptr, {}, std::move(started.dir)};
  BEVEL_ASSIGN_OR_RETURN(run.nusc, LoadData(run.config.data()));
  BEVEL_ASSIGN_OR_RETURN(run.index, PrepareWindows(*run.nusc, &run.config, run.dir.path()));
  return run;
}

absl::StatusOr<std::vector<estimation::WindowTracks>> ResolveSplit(
    const nuscenes::NuScenes& nusc, const nuscenes::WindowIndex& index,
    const ExperimentConfig& config, const std::string& split) {
  return estimation::ResolveWindows(nusc, WindowsOf(index, split),
                                    config.windows().reference_channel(), config.noise(),
                                    Threads(config));
}

void SetAnnotationState(const nuscenes::NuScenes& nusc, const nuscenes::Window& window,
                        estimation::WindowResult* r) {
  if (window.frames().empty()) return;
  const absl::StatusOr<nuscenes::Token> token =
      nuscenes::Token::Parse(window.frames(nuscenes::TargetFrameOf(window)).annotation_token());
  if (!token.ok()) return;
  const int32_t a = nusc.FindSampleAnnotation(*token);
  if (a == nuscenes::kNone) return;
  const nuscenes::SampleAnnotation& ann = nusc.sample_annotations()[a];
  r->attribute = nusc.AttributeNameOf(ann);
  if (ann.visibility != nuscenes::kNone) {
    // visibility.json's levels, tokens "1".."4".
    const std::string& level = nusc.visibilities()[ann.visibility].level;
    const char* kLevels[] = {"v0-40", "v40-60", "v60-80", "v80-100"};
    for (int k = 0; k < 4; ++k) {
      if (level == kLevels[k]) r->visibility_level = k + 1;
    }
  }
}

namespace {

// Every registered method's estimate of `input` into r, its names ending in `suffix`.
void AddEstimates(const estimation::EstimatorInput& input, bool with_points,
                  const std::string& suffix, estimation::WindowResult* r) {
  for (const auto& [name, e] : estimation::EstimateAll(input, with_points)) {
    r->estimates[name + suffix] = e.velocity;
    if (e.flags != estimation::kLidarOk) r->flags[name + suffix] = e.flags;
    if (e.covariance.allFinite()) r->covariances[name + suffix] = e.covariance;
  }
}

}  // namespace

absl::StatusOr<std::vector<estimation::WindowResult>> EvaluateBaselines(
    const nuscenes::NuScenes& nusc, const std::vector<estimation::WindowTracks>& windows,
    const ExperimentConfig& config) {
  std::vector<estimation::WindowResult> results(windows.size());
  std::vector<absl::Status> status(windows.size());
  const estimation::TargetPointSource points(nusc, config.lidar(),
                                             config.windows().reference_channel());
  ParallelFor(windows.size(), Threads(config), [&](size_t i) {
    const estimation::WindowTracks& w = windows[i];
    estimation::WindowResult& r = results[i];
    r.window_id = w.window->id();
    r.instance_token = w.window->instance_token();
    r.scene_name = w.window->scene_name();
    for (const auto& f : w.window->frames()) r.sample_tokens.push_back(f.sample_token());
    r.truth = w.truth;  // for scoring and figures
    r.noisy = w.input;
    r.label = w.label;
    std::vector<estimation::TargetPoints> near;
    if (config.lidar_baselines()) {
      auto gathered = points.Gather(*w.window, w.input);  // selected by the input boxes alone
      if (!gathered.ok()) {
        status[i] = gathered.status();
        return;
      }
      near = *std::move(gathered);
    }
    const int at = estimation::TargetOf(w);
    if (w.window->has_target_frame()) r.target_frame = at;
    AddEstimates({config.estimators(), config.lidar(), w.input, near, at}, config.lidar_baselines(),
                 "", &r);
    if (static_cast<size_t>(at) + 1 < w.input.size()) {
      // An offline window: the same methods on the window cut at its target, as they would run
      // online, paired with the offline estimates on the same boxes.
      const estimation::Track causal(w.input.begin(), w.input.begin() + at + 1);
      const std::vector<estimation::TargetPoints> causal_points(
          near.begin(), near.begin() + std::min(near.size(), causal.size()));
      AddEstimates({config.estimators(), config.lidar(), causal, causal_points, -1},
                   config.lidar_baselines(), estimation::kOnlineSuffix, &r);
    }
    SetAnnotationState(nusc, *w.window, &r);
  });
  for (const absl::Status& s : status) BEVEL_RETURN_IF_ERROR(s);
  return results;
}

namespace {

// How often the point-based estimators fell back or fitted from one side, per method.
std::string LidarFlagsMarkdown(const std::vector<estimation::WindowResult>& results) {
  std::map<std::string, std::map<std::string, int>> counts;
  for (const auto& r : results) {
    for (const auto& [method, flags] : r.flags) {
      for (uint32_t bit = 1; bit <= estimation::kFallback; bit <<= 1) {
        if (flags & bit) ++counts[method][estimation::FlagNames(bit)];
      }
    }
  }
  if (counts.empty()) return "";
  std::string md = absl::StrCat(
      "## Point-based estimators: flagged windows (of ", results.size(),
      ")\n\nfallback: the window's velocity came from the noisy boxes, not the points; "
      "too_few_points, oversized (a cluster longer than a vehicle), one_side, "
      "registration_failed: frames or pairs of the window.\n\n| Method | Flags |\n|---|---|\n");
  for (const auto& [method, by_flag] : counts) {
    std::vector<std::string> parts;
    for (const auto& [flag, n] : by_flag) parts.push_back(absl::StrCat(flag, " ", n));
    absl::StrAppend(&md, "| ", method, " | ", absl::StrJoin(parts, ", "), " |\n");
  }
  return md + "\n";
}

}  // namespace

estimation::Report EvaluateMethods(const std::vector<estimation::WindowResult>& results,
                                   const std::vector<std::string>& methods,
                                   const ExperimentConfig& config) {
  return estimation::Evaluate(results, methods, EvaluationOptions(config));
}

estimation::EvaluateOptions EvaluationOptions(const ExperimentConfig& config) {
  estimation::EvaluateOptions options;
  options.classical = BaselineNames(config);
  options.bootstrap.seed = config.seed();
  options.bootstrap.resamples = config.bootstrap_resamples();
  return options;
}

absl::Status WriteReports(const estimation::Report& report,
                          const std::vector<estimation::WindowResult>& results,
                          const ExperimentConfig& config, const std::string& title,
                          const std::string& out_dir, const Json& json_extra,
                          const std::string& markdown_extra) {
  // Every estimate is finite, or nothing is written: a NaN would print as "nan m/s" in
  // report.md and windows.csv and pass as a number.
  for (const estimation::WindowResult& r : results) {
    for (const auto& [method, v] : r.estimates) {
      if (!v.allFinite()) {
        return absl::InvalidArgumentError(
            absl::StrCat(out_dir, ": window ", r.window_id, ", method ", method, ": the estimate (",
                         v.x(), ", ", v.y(), ") is not finite; no report was written"));
      }
    }
  }
  Json json = estimation::ReportJson(report);
  if (!json_extra.is_null() && !json_extra.is_object()) {
    return absl::InvalidArgumentError("report.json's extra members must be a JSON object");
  }
  for (const auto& [key, value] : json_extra.items()) {
    // Overwriting a statistic would leave report.json disagreeing with report.md.
    if (json.contains(key)) {
      return absl::InvalidArgumentError(absl::StrCat("report.json already has \"", key, "\""));
    }
    json[key] = value;
  }
  std::vector<std::string> methods;
  for (const auto& m : report.methods) methods.push_back(m.name);
  std::string md = estimation::ReportMarkdown(report, title, ToTextProto(config));
  const std::string flags = LidarFlagsMarkdown(results);
  if (!markdown_extra.empty() || !flags.empty()) {
    const size_t config_at = md.find("\n## Config");
    md.insert(config_at == std::string::npos ? md.size() : config_at + 1,
              absl::StrCat(flags, markdown_extra, markdown_extra.empty() ? "" : "\n"));
  }
  // report.json first: a non-finite statistic fails the write before report.md shows it.
  BEVEL_RETURN_IF_ERROR(WriteJsonAtomically(absl::StrCat(out_dir, "/report.json"), json));
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(absl::StrCat(out_dir, "/report.md"), md));
  return WriteFileAtomically(absl::StrCat(out_dir, "/windows.csv"),
                             estimation::WindowsCsv(results, methods));
}

}  // namespace bevel::experiments
