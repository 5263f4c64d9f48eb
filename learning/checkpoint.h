// Self-contained checkpoints: the model's weights and buffers, the optimizer's state and a
// CheckpointMeta (configs, normalization, epoch, step, loss history, the run's config).
// Written atomically. LibTorch header: learning/ internal.
#ifndef BEVEL_LEARNING_CHECKPOINT_H_
#define BEVEL_LEARNING_CHECKPOINT_H_

#include <string>

#include <torch/torch.h>

#include "absl/status/statusor.h"
#include "learning/learning.pb.h"
#include "learning/model.h"

namespace bevel::learning {

absl::Status SaveCheckpoint(const std::string& path, const CheckpointMeta& meta,
                            TemporalVelocityPredictor& model, torch::optim::Optimizer* optimizer);

// Whether `meta` describes a model this build may make, before any tensor is made: its configs
// resolve, the model fits its input and ModelConfig.max_parameters (whatever a file says, at
// most 2^27), and the normalization has a mean per BEV channel. DataLoss naming `path`.
absl::Status CheckMetaDescribesAModel(const std::string& path, const CheckpointMeta& meta);

// Reads the meta only.
absl::StatusOr<CheckpointMeta> ReadCheckpointMeta(const std::string& path);

// Builds the model the meta describes and loads its weights (and the optimizer's state when
// `optimizer` is given). Errors name the file.
absl::StatusOr<TemporalVelocityPredictor> LoadCheckpoint(const std::string& path,
                                                         CheckpointMeta* meta);
absl::Status LoadOptimizerState(const std::string& path, torch::optim::Optimizer* optimizer);

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_CHECKPOINT_H_
