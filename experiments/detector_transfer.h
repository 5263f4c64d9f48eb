// The detector-transfer diagnostic (SPEC.md section 11): a detector's results matched to the
// evaluation windows at several thresholds; the pretrained model, the detector's own
// velocity, FD and Kalman + RTS on the detector's boxes; then fine-tuning with the BEV and
// crop encoders frozen on one half of the instances, scored on the other half. Also writes
// the refined results file.
#ifndef BEVEL_EXPERIMENTS_DETECTOR_TRANSFER_H_
#define BEVEL_EXPERIMENTS_DETECTOR_TRANSFER_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/windows.pb.h"
#include "experiments/experiment.pb.h"

namespace bevel::experiments {

struct TransferRow {
  double threshold_m = 0;
  int64_t target_frames = 0, matched_frames = 0, complete_windows = 0;
  int64_t windows = 0;  // held-out windows scored
  double pretrained_mps = 0, finetuned_mps = 0, detector_mps = 0, fd_mps = 0, kalman_rts_mps = 0;
};

// Runs the diagnostic with the model of `checkpoint`; fine-tuned checkpoints and the refined
// results file (refined_results.json, from the fine-tuned model of the first threshold) go
// into `out_dir`.
absl::StatusOr<std::vector<TransferRow>> RunTransfer(const nuscenes::NuScenes& nusc,
                                                     const nuscenes::WindowIndex& index,
                                                     const ExperimentConfig& config,
                                                     const std::string& checkpoint,
                                                     const nuscenes::Results& results,
                                                     const std::string& out_dir);

// The paper's table-3 layout, and the JSON list "transfer".
std::string TransferMarkdown(const std::vector<TransferRow>& rows);
std::string TransferJson(const std::vector<TransferRow>& rows);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_DETECTOR_TRANSFER_H_
