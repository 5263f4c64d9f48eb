#include "experiments/model_steps.h"

#include <chrono>
#include <cstdio>
#include <functional>
#include <optional>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/results.h"
#include "experiments/figures.h"
#include "experiments/pipeline.h"
#include "experiments/tracker_training.h"
#include "learning/checkpoint.h"
#include "learning/predictor.h"
#include "learning/trainer.h"
#include "learning/window_dataset.h"

namespace bevel::experiments {
namespace {

learning::ProgressFn KeyframeProgress(const std::string& what) {
  return [what](size_t done, size_t total) {
    std::fprintf(stderr, "  %s: %zu/%zu keyframes rasterized\n", what.c_str(), done, total);
  };
}

// The windows of `split` as a dataset: the window index's (noise drawn on annotations), or
// with tracker_training its grade's tracker windows from `tracks` (TrackerTrainingTracks).
absl::StatusOr<std::unique_ptr<learning::WindowDataset>> BuildSplitDataset(
    const nuscenes::NuScenes& nusc, const nuscenes::WindowIndex& index,
    const ExperimentConfig& config, const std::vector<nuscenes::Results>& tracks,
    const std::string& split) {
  if (!config.has_tracker_training()) {
    return learning::WindowDataset::Build(nusc, WindowsOf(index, split), config.input(),
                                          config.model(), Threads(config), KeyframeProgress(split));
  }
  const int draws = split == config.train_split() ? config.tracker_training().train_draws() : 1;
  BEVEL_ASSIGN_OR_RETURN(const std::vector<estimation::TrackerWindows> drawn,
                         TrackerTrainingDraws(nusc, config, tracks, split, draws));
  std::vector<estimation::WindowTracks> windows;  // pointing into `drawn`
  for (const estimation::TrackerWindows& d : drawn) {
    windows.insert(windows.end(), d.tracks.begin(), d.tracks.end());
  }
  return learning::WindowDataset::Build(nusc, windows, config.input(), config.model(),
                                        Threads(config), KeyframeProgress(split));
}

}  // namespace

estimation::NoiseConfig TrainingNoise(const ExperimentConfig& config) {
  estimation::NoiseConfig noise = config.noise();
  noise.set_seed(learning::EpochNoiseSeed(config.noise().seed() ^ config.train().seed(), -1));
  return noise;
}

absl::StatusOr<learning::Normalization> TrainingNormalization(const learning::WindowDataset& train,
                                                              const ExperimentConfig& config) {
  return train.ComputeNormalization(TrainingNoise(config), Threads(config));
}

std::string NormalizationDigest(const ExperimentConfig& config) {
  // Everything the statistics depend on: the data, the windows, the model's inputs and prior,
  // and the training noise draw.
  ExperimentConfig part;
  *part.mutable_data() = config.data();
  *part.mutable_windows() = config.windows();
  *part.mutable_input() = config.input();
  *part.mutable_model() = config.model();
  *part.mutable_noise() = TrainingNoise(config);
  part.set_train_split(config.train_split());
  if (config.has_tracker_training()) {
    *part.mutable_tracker_training() = config.tracker_training();
    *part.mutable_transfer()->mutable_synthetic_detector() = config.transfer().synthetic_detector();
  }
  return absl::StrCat(absl::Hex(std::hash<std::string>()(ToTextProto(part)), absl::kZeroPad16));
}

absl::Status WriteNormalization(const std::string& run_dir,
                                const learning::Normalization& normalization,
                                const ExperimentConfig& config) {
  return WriteFileAtomically(
      absl::StrCat(run_dir, "/", kNormalizationFile),
      absl::StrCat(kDigestPrefix, NormalizationDigest(config), "\n", ToTextProto(normalization)));
}

absl::StatusOr<std::optional<learning::Normalization>> ReadPreparedNormalization(
    const std::string& run_dir, const ExperimentConfig& config) {
  const std::string path = absl::StrCat(run_dir, "/", kNormalizationFile);
  if (!FileExists(path)) return std::nullopt;
  BEVEL_ASSIGN_OR_RETURN(const std::string text, ReadFileToString(path));
  const std::string expected = absl::StrCat(kDigestPrefix, NormalizationDigest(config));
  if (text.compare(0, expected.size(), expected) != 0 || text.size() <= expected.size() ||
      text[expected.size()] != '\n') {
    return absl::FailedPreconditionError(absl::StrCat(
        path,
        ": made from another data, window, input, model, noise or training-seed config than "
        "this run's (its first line is not \"",
        expected, "\"); run prepare again or use another --out"));
  }
  learning::Normalization normalization;
  BEVEL_RETURN_IF_ERROR(ParseTextProto(text, path, &normalization));
  return normalization;
}

absl::StatusOr<learning::CheckpointMeta> TrainModel(
    const nuscenes::NuScenes& nusc, const nuscenes::WindowIndex& index,
    const ExperimentConfig& config, const std::string& run_dir, bool resume,
    const std::function<absl::Status()>& after_checkpoint,
    const learning::DistributedEnv& distributed, const std::string& rank0_dir) {
  const bool main_rank = distributed.is_main();
  const std::string& shared_dir = main_rank || rank0_dir.empty() ? run_dir : rank0_dir;
  if (!config.test_split().empty() && config.eval_split() == config.test_split()) {
    return absl::InvalidArgumentError("training would validate on the test split");
  }
  const auto t0 = std::chrono::steady_clock::now();
  // The tracker's draws, made once for both splits (validation reads the first).
  std::vector<nuscenes::Results> tracks;
  if (config.has_tracker_training()) {
    BEVEL_ASSIGN_OR_RETURN(
        tracks, TrackerTrainingTracks(nusc, config, config.tracker_training().train_draws()));
  }
  BEVEL_ASSIGN_OR_RETURN(auto train,
                         BuildSplitDataset(nusc, index, config, tracks, config.train_split()));
  BEVEL_ASSIGN_OR_RETURN(auto val,
                         BuildSplitDataset(nusc, index, config, tracks, config.eval_split()));
  if (train->size() == 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("no windows in the training split \"", config.train_split(), "\""));
  }
  // Statistics from the training split only: the ones prepare wrote into the run directory,
  // or computed now and written there.
  BEVEL_ASSIGN_OR_RETURN(std::optional<learning::Normalization> prepared,
                         ReadPreparedNormalization(shared_dir, config));
  learning::Normalization normalization;
  if (config.tracker_training().init_normalization()) {
    const std::string& init = config.tracker_training().init_checkpoint();
    if (init.empty()) {
      return absl::InvalidArgumentError(
          "tracker_training.init_normalization needs tracker_training.init_checkpoint");
    }
    BEVEL_ASSIGN_OR_RETURN(const learning::CheckpointMeta meta, learning::ReadCheckpointMeta(init));
    normalization = meta.normalization();
    std::fprintf(stderr, "  normalization: %s's\n", init.c_str());
  } else if (prepared.has_value()) {
    normalization = *std::move(prepared);
    std::fprintf(stderr, "  normalization: read %s/%s\n", shared_dir.c_str(), kNormalizationFile);
  } else {
    BEVEL_ASSIGN_OR_RETURN(normalization, TrainingNormalization(*train, config));
    if (main_rank) BEVEL_RETURN_IF_ERROR(WriteNormalization(run_dir, normalization, config));
  }
  const estimation::NoiseConfig train_noise = TrainingNoise(config);
  BEVEL_RETURN_IF_ERROR(train->SetNormalization(normalization));
  BEVEL_RETURN_IF_ERROR(val->SetNormalization(normalization));
  std::fprintf(stderr,
               "  datasets: %zu train windows, %zu val windows, %zu + %zu keyframes, %.1f s\n",
               train->size(), val->size(), train->keyframes().size(), val->keyframes().size(),
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());

  learning::TrainSetup setup;
  *setup.meta.mutable_input() = config.input();
  *setup.meta.mutable_model() = config.model();
  *setup.meta.mutable_train() = config.train();
  *setup.meta.mutable_normalization() = normalization;
  setup.meta.set_run_config(ToTextProto(config));
  setup.meta.add_detection_names(nuscenes::DetectionNameOf(config.windows().category()));
  setup.train_noise = train_noise;
  setup.val_noise = config.noise();
  setup.checkpoint_path = main_rank ? absl::StrCat(run_dir, "/checkpoint.pt") : "";
  setup.resume_path = absl::StrCat(shared_dir, "/checkpoint.pt");
  setup.resume = resume;
  if (config.has_tracker_training())
    setup.init_checkpoint = config.tracker_training().init_checkpoint();
  setup.after_checkpoint = main_rank ? after_checkpoint : nullptr;
  setup.distributed = distributed;
  std::fprintf(stderr, "  training on %s%s\n",
               learning::DescribeDevice(config.train(), distributed.local_world_size).c_str(),
               distributed.enabled()
                   ? absl::StrCat(", rank ", distributed.rank, " of ", distributed.world_size,
                                  " (global batch ",
                                  config.train().batch_size() * distributed.world_size, ")")
                         .c_str()
                   : "");
  return learning::Train(setup, *train, val.get());
}

absl::StatusOr<ModelOnWindows> LoadModelOnWindows(
    const nuscenes::NuScenes& nusc, const std::string& checkpoint,
    const std::vector<estimation::WindowTracks>& windows, int threads) {
  BEVEL_ASSIGN_OR_RETURN(auto predictor, learning::Predictor::Load(checkpoint));
  return ModelOnWindowsOf(nusc, checkpoint, std::move(predictor), windows, threads);
}

absl::StatusOr<ModelOnWindows> ModelOnWindowsOf(
    const nuscenes::NuScenes& nusc, const std::string& checkpoint,
    std::unique_ptr<learning::Predictor> predictor,
    const std::vector<estimation::WindowTracks>& windows, int threads) {
  ModelOnWindows model;
  model.checkpoint = checkpoint;
  model.predictor = std::move(predictor);
  BEVEL_ASSIGN_OR_RETURN(model.data, model.predictor->BuildDataset(nusc, windows, threads,
                                                                   KeyframeProgress("evaluation")));
  return model;
}

absl::Status AddModelEstimates(const ModelOnWindows& model,
                               const std::vector<estimation::WindowTracks>& windows,
                               const std::string& method,
                               std::vector<estimation::WindowResult>* results) {
  if (windows.size() != model.data->size() || results->size() != windows.size()) {
    return absl::InternalError(absl::StrCat("AddModelEstimates: ", windows.size(), " windows, ",
                                            model.data->size(), " in the model's dataset, ",
                                            results->size(), " results"));
  }
  std::vector<estimation::Track> inputs;
  inputs.reserve(windows.size());
  for (size_t i = 0; i < windows.size(); ++i) {
    if (windows[i].window->id() != model.data->window(i).window.id() ||
        (*results)[i].window_id != windows[i].window->id()) {
      return absl::InternalError(absl::StrCat("AddModelEstimates: row ", i, " is window ",
                                              windows[i].window->id(), " here and ",
                                              model.data->window(i).window.id(), " there"));
    }
    inputs.push_back(windows[i].input);
  }
  std::vector<Eigen::Matrix2d> covariances;
  BEVEL_ASSIGN_OR_RETURN(
      const std::vector<Eigen::Vector2d> v,
      model.predictor->PredictTracks(*model.data, inputs, /*batch_size=*/32, &covariances));
  for (size_t i = 0; i < windows.size(); ++i) {
    (*results)[i].estimates[method] = v[i];
    if (covariances[i].allFinite()) (*results)[i].covariances[method] = covariances[i];
  }
  return absl::OkStatus();
}

absl::Status WriteFigures(const std::vector<estimation::WindowResult>& results,
                          const std::vector<std::string>& methods,
                          const learning::CheckpointMeta* meta, const std::string& run_dir) {
  const std::string dir = absl::StrCat(run_dir, "/figures");
  BEVEL_RETURN_IF_ERROR(MakeDirectories(dir));
  if (meta != nullptr && meta->history_size() > 0) {
    BEVEL_RETURN_IF_ERROR(PlotLossCurves(*meta, absl::StrCat(dir, "/loss.png")));
  }
  BEVEL_RETURN_IF_ERROR(PlotVelocityCurves(results, methods, dir, /*max_instances=*/4));
  return PlotErrorDistribution(results, methods, absl::StrCat(dir, "/error_distribution.png"));
}

}  // namespace bevel::experiments
