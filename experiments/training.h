// The model's steps of an experiment: build the train and validation datasets, compute the
// training split's normalization, train with checkpoints, and score the model from its
// checkpoint on the evaluation windows next to the baselines.
#ifndef BEVEL_EXPERIMENTS_TRAINING_H_
#define BEVEL_EXPERIMENTS_TRAINING_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.pb.h"
#include "estimation/evaluation.h"
#include "experiments/experiment.pb.h"
#include "learning/learning.pb.h"

namespace bevel::experiments {

inline constexpr char kModelName[] = "residual_model";

// Trains on config.train_split, validating on config.eval_split (never config.test_split),
// writing <run_dir>/checkpoint.pt after every epoch (resuming from it when `resume`).
absl::StatusOr<learning::CheckpointMeta> TrainModel(const nuscenes::NuScenes& nusc,
                                                    const nuscenes::WindowIndex& index,
                                                    const ExperimentConfig& config,
                                                    const std::string& run_dir, bool resume);

// Adds the checkpoint's estimate on the windows of `split`, named `method`, to every result
// (the results of EvaluateBaselines on that split: same windows, same noisy boxes).
absl::Status AddModelEstimates(const nuscenes::NuScenes& nusc, const nuscenes::WindowIndex& index,
                               const ExperimentConfig& config, const std::string& checkpoint,
                               const std::string& split, const std::string& method,
                               std::vector<estimation::WindowResult>* results);

// The figures of a run: loss per epoch, velocity curves of representative instances and the
// error distribution per method, as PNGs under <run_dir>/figures/.
absl::Status WriteFigures(const std::vector<estimation::WindowResult>& results,
                          const std::vector<std::string>& methods,
                          const learning::CheckpointMeta* meta, const std::string& run_dir);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_TRAINING_H_
