// Training per SPEC.md section 10: AdamW, cosine decay, gradient clipping, accumulation, Huber
// loss on the normalized target, fixed seeds; a checkpoint after every epoch, written
// atomically, from which an interrupted run resumes to the same weights as an uninterrupted
// one (each epoch's shuffling, noise and dropout are seeded by (seed, epoch) alone).
//
//   TrainSetup setup;
//   setup.meta = ...;  // input, model, train, normalization, run_config
//   auto meta = Train(setup, *train_data, val_data.get());
#ifndef BEVEL_LEARNING_TRAINER_H_
#define BEVEL_LEARNING_TRAINER_H_

#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "estimation/estimation.pb.h"
#include "learning/distributed.h"
#include "learning/learning.pb.h"
#include "learning/window_dataset.h"

namespace bevel::learning {

struct TrainSetup {
  // Resolved input, model and train configs, the training split's normalization (already
  // applied to the datasets) and the run's config text.
  CheckpointMeta meta;
  // Training noise; each epoch draws with EpochNoiseSeed(seed, epoch) when resample_noise.
  estimation::NoiseConfig train_noise;
  // Validation noise: the evaluation draw, fixed.
  estimation::NoiseConfig val_noise;
  // Where checkpoints go; empty: none are written (data-parallel ranks other than 0).
  std::string checkpoint_path;
  // Read when resuming (default: checkpoint_path): every rank resumes from rank 0's checkpoint.
  std::string resume_path;
  // Data-parallel training (one process when world_size is 1): every rank trains on its slice
  // of each global batch of batch_size x world_size windows (the same permutation on every
  // rank, seeded by (seed, epoch)); rank 0's initial weights are broadcast; gradients are
  // averaged over the ranks before each step, weighted so that a step equals one process's on
  // the whole global batch. BatchNorm statistics are per rank (docs/distributed.md).
  DistributedEnv distributed;
  // Called after each checkpoint is written (a run step commits its directory there).
  std::function<absl::Status()> after_checkpoint;
  // Continue from checkpoint_path when it exists (its configs must match).
  bool resume = false;
  // Start from these weights (a pretrained checkpoint of the same network: learning_config.h
  // SameArchitecture, frames and channels) instead of a fresh initialization; its optimizer
  // state, history and normalization are not used.
  std::string init_checkpoint;
  // > 0: return once this many epochs are done (an interruption, for tests).
  int stop_after_epochs = 0;
  bool show_progress = true;
  // Fixed input boxes per window (a detector's), index-aligned with the datasets; when set
  // they replace the noise model (fine-tuning on a detector).
  const std::vector<estimation::Track>* train_tracks = nullptr;
  const std::vector<estimation::Track>* val_tracks = nullptr;
};

// Returns the final meta (history included). `val` may be null.
absl::StatusOr<CheckpointMeta> Train(const TrainSetup& setup, const WindowDataset& train,
                                     const WindowDataset* val);

// LibTorch's intra-op threads for a config on this machine: TrainConfig.intra_op_threads, or
// the cores (shared by local_world_size ranks) less the data threads, at least 1.
int IntraOpThreads(const TrainConfig& config, int local_world_size);

// The device, precision, intra-op threads and CPU kernels (cpu_kernels.h) a config gets on
// this machine, in words: what the numbers depend on besides the config.
std::string DescribeDevice(const TrainConfig& config, int local_world_size);

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_TRAINER_H_
