// Samples to model tensors. Keyframes that several windows of a batch share are copied (and
// later encoded) once. LibTorch header: learning/ internal.
#ifndef BEVEL_LEARNING_BATCH_H_
#define BEVEL_LEARNING_BATCH_H_

#include <vector>

#include <torch/torch.h>

#include "absl/status/statusor.h"

#include "learning/model.h"
#include "learning/window_dataset.h"

namespace bevel::learning {

struct Batch {
  ModelInputs inputs;
  torch::Tensor targets;  // B x 2, normalized
};

// Samples of `indices` under `noise`, built on `threads` threads (one crop rasterizer each);
// the result does not depend on the thread count.
std::vector<Sample> MakeSamples(const WindowDataset& data, const std::vector<size_t>& indices,
                                const estimation::BoxNoise& noise, int threads);

// The same with given input boxes per window (a detector's), tracks[i] for window indices[i].
std::vector<Sample> MakeSamplesFromTracks(const WindowDataset& data,
                                          const std::vector<size_t>& indices,
                                          const std::vector<estimation::Track>& tracks,
                                          int threads);

// ModelInputs.padding of `samples` (each padded to t_count frames); undefined when every one is
// whole.
torch::Tensor PaddingMask(const std::vector<Sample>& samples, int64_t t_count);

// Fails on a sample whose status is not OK, or a keyframe that cannot be loaded (streamed
// datasets only).
absl::StatusOr<Batch> Collate(const WindowDataset& data, const ModelConfig& model,
                              const std::vector<Sample>& samples);

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_BATCH_H_
