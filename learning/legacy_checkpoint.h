// Checkpoints of earlier bevel builds: LibTorch archives, with the "BEVELCKPT1" header or none.
// For //tools:convert_checkpoint only, on files the user trusts: LibTorch's parser aborts on
// some corrupt archives, which is why learning/checkpoint.h no longer reads them.
// LibTorch header: learning/ internal.
#ifndef BEVEL_LEARNING_LEGACY_CHECKPOINT_H_
#define BEVEL_LEARNING_LEGACY_CHECKPOINT_H_

#include <string>

#include <torch/torch.h>

#include "absl/status/statusor.h"
#include "learning/learning.pb.h"
#include "learning/model.h"

namespace bevel::learning {

absl::StatusOr<TemporalVelocityPredictor> LoadLegacyCheckpoint(const std::string& path,
                                                               CheckpointMeta* meta);
absl::Status LoadLegacyOptimizerState(const std::string& path, torch::optim::Optimizer* optimizer);

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_LEGACY_CHECKPOINT_H_
