// The model's steps of an experiment: build the train and validation datasets, compute the
// training split's normalization, train with checkpoints, and score the model from its
// checkpoint on the evaluation windows next to the baselines.
#ifndef BEVEL_EXPERIMENTS_MODEL_STEPS_H_
#define BEVEL_EXPERIMENTS_MODEL_STEPS_H_

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.pb.h"
#include "estimation/evaluation.h"
#include "estimation/window_tracks.h"
#include "experiments/experiment.pb.h"
#include "learning/distributed.h"
#include "learning/learning.pb.h"
#include "learning/predictor.h"
#include "learning/window_dataset.h"

namespace bevel::experiments {

inline constexpr char kModelName[] = "residual_model";

// The run directory's normalization statistics of the training split, as prepare writes them
// and train reads them. The file's first line is a comment holding NormalizationDigest.
inline constexpr char kNormalizationFile[] = "normalization.textproto";
inline constexpr char kDigestPrefix[] = "# made from config digest ";
// The training noise draw the statistics are computed under (the evaluation draw stays unseen).
estimation::NoiseConfig TrainingNoise(const ExperimentConfig& config);
absl::StatusOr<learning::Normalization> TrainingNormalization(const learning::WindowDataset& train,
                                                              const ExperimentConfig& config);
// A hash of every config value the statistics depend on.
std::string NormalizationDigest(const ExperimentConfig& config);
absl::Status WriteNormalization(const std::string& run_dir,
                                const learning::Normalization& normalization,
                                const ExperimentConfig& config);
// nullopt when the run directory holds none; an error when it holds one made from another
// config.
absl::StatusOr<std::optional<learning::Normalization>> ReadPreparedNormalization(
    const std::string& run_dir, const ExperimentConfig& config);

// Trains on config.train_split, validating on config.eval_split (never config.test_split),
// with the normalization prepare wrote into `run_dir` (computed and written there when there
// is none), writing <run_dir>/checkpoint.pt after every epoch (resuming from it when `resume`)
// and calling `after_checkpoint` then.
//
// Data-parallel (`distributed.world_size` > 1): rank 0 does all of the above; another rank
// writes nothing, reads the normalization and (when resuming) the checkpoint from `rank0_dir`
// (rank 0's committed run directory) and computes the normalization itself when there is none
// there (the same numbers: it is deterministic); `run_dir` is then unused.
absl::StatusOr<learning::CheckpointMeta> TrainModel(
    const nuscenes::NuScenes& nusc, const nuscenes::WindowIndex& index,
    const ExperimentConfig& config, const std::string& run_dir, bool resume,
    const std::function<absl::Status()>& after_checkpoint = nullptr,
    const learning::DistributedEnv& distributed = {}, const std::string& rank0_dir = "");

// A checkpoint with its dataset of the run's evaluation windows, built once and used for every
// model estimate of the run: both box-noise modes and detector transfer.
struct ModelOnWindows {
  std::string checkpoint;
  std::unique_ptr<learning::Predictor> predictor;
  std::unique_ptr<learning::WindowDataset> data;  // index-aligned with the windows
};
absl::StatusOr<ModelOnWindows> LoadModelOnWindows(
    const nuscenes::NuScenes& nusc, const std::string& checkpoint,
    const std::vector<estimation::WindowTracks>& windows, int threads);
// The same for a predictor already loaded from `checkpoint` (read once by a caller that needed
// its meta first).
absl::StatusOr<ModelOnWindows> ModelOnWindowsOf(
    const nuscenes::NuScenes& nusc, const std::string& checkpoint,
    std::unique_ptr<learning::Predictor> predictor,
    const std::vector<estimation::WindowTracks>& windows, int threads);

// Adds the model's estimate from each window's input track, named `method`, to `results` (the
// results of EvaluateBaselines on the same windows), with its covariance where the model has
// the covariance head. `windows` may be `model`'s windows with
// their inputs drawn again (estimation::RedrawInputs).
absl::Status AddModelEstimates(const ModelOnWindows& model,
                               const std::vector<estimation::WindowTracks>& windows,
                               const std::string& method,
                               std::vector<estimation::WindowResult>* results);

// The figures of a run: loss per epoch, velocity curves of representative instances and the
// error distribution per method, as PNGs under <run_dir>/figures/.
absl::Status WriteFigures(const std::vector<estimation::WindowResult>& results,
                          const std::vector<std::string>& methods,
                          const learning::CheckpointMeta* meta, const std::string& run_dir);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_MODEL_STEPS_H_
