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
#include "base/json.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/windows.pb.h"
#include "estimation/window_tracks.h"
#include "experiments/experiment.pb.h"
#include "experiments/model_steps.h"

namespace bevel::experiments {

struct TransferRow {
  double threshold_m = 0;
  int64_t target_frames = 0, matched_frames = 0, complete_windows = 0;
  int64_t windows = 0;  // held-out windows scored; 0 (errors NaN) when either half is empty
  double pretrained_mps = 0, finetuned_mps = 0, detector_mps = 0, fd_mps = 0, kalman_rts_mps = 0;
};

// Runs the diagnostic on the run's evaluation windows with `model` (its checkpoint and its
// dataset of those windows, whose subsets the halves are); fine-tuned checkpoints and the
// refined results file (refined_results.json, from the fine-tuned model of the first threshold)
// go into `out_dir`.
absl::StatusOr<std::vector<TransferRow>> RunTransfer(
    const nuscenes::NuScenes& nusc, const ExperimentConfig& config, const ModelOnWindows& model,
    const std::vector<estimation::WindowTracks>& windows, const nuscenes::Results& results,
    const std::string& out_dir);

// The paper's table-3 layout, and the rows as a JSON array (report.json's "transfer"); a row
// with no windows scored has null errors.
std::string TransferMarkdown(const std::vector<TransferRow>& rows);
Json TransferJson(const std::vector<TransferRow>& rows);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_DETECTOR_TRANSFER_H_
