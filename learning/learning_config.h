// Resolution of the learning configs: every default made explicit (so that a run directory's
// config.textproto says everything) and every range checked, errors naming the field.
#ifndef BEVEL_LEARNING_LEARNING_CONFIG_H_
#define BEVEL_LEARNING_LEARNING_CONFIG_H_

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "datasets/nuscenes/point_cloud.h"
#include "learning/learning.pb.h"

namespace bevel::learning {

// The covariance head's log Cholesky diagonal is clamped to this range (normalized units), in
// training (model.h GaussianNll) and decoding (window_dataset.h DecodeCovariance) alike: a
// scale between 0.0025 and 55 target stds.
inline constexpr double kMinLogScale = -6.0, kMaxLogScale = 4.0;

absl::Status ResolveModelConfig(ModelConfig* config);
absl::Status ResolveInputConfig(InputConfig* config);
// The point-file limit `config` (resolved) sets, for nuscenes::SweepOptions.
nuscenes::PointFileLimit PointFileLimitOf(const InputConfig& config);
absl::Status ResolveTrainConfig(TrainConfig* config);

// The width of the per-frame fusion, the Transformer's d_model.
int FusionWidth(const ModelConfig& config);

// InputConfig.min_frames, with unset or 0 read as num_frames.
int MinFrames(const InputConfig& config);

// Parameters and buffers (float32 values) of the model `model` describes for `input`, counted
// from the config as learning/model.cc builds it, without building it.
double ModelValueCount(const ModelConfig& model, const InputConfig& input);

// Whether `model` (resolved) fits `input` (resolved) before anything is allocated: every BEV
// stage and crop layer halves a grid of more than one cell, and the model holds at most
// ModelConfig.max_parameters values. InvalidArgument naming the field.
absl::Status CheckModelFitsInput(const ModelConfig& model, const InputConfig& input);

// Whether a checkpoint was made with these (resolved) input, model and train configs. Its own
// input and train configs are resolved first, so that one from before a field existed, which
// holds it unset, still matches; an error when they do not resolve.
absl::StatusOr<bool> SameConfigs(const CheckpointMeta& saved, const InputConfig& input,
                                 const ModelConfig& model, const TrainConfig& train);

// Whether two model configs build the same network, so that one's weights can start the
// other's training: every field but the prior (which only says what the output is added to),
// the parameter cap and the covariance head (uncertainty), which the trainer starts fresh or
// drops.
bool SameArchitecture(const ModelConfig& a, const ModelConfig& b);

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_LEARNING_CONFIG_H_
