// The classical rivals tuned with the care the model gets: a grid search on the validation
// split (never the test split) over lidar_fused's knobs (LidarEstimatorConfig.fused_*) and
// kalman_rts_tuned's process noise (EstimatorConfig.tuned_sigma_a_mps2), scored by the mean
// vector error on the validation windows under the config's box noise. The winners are frozen
// in the benchmark's config by hand (docs/tuning.md), so that a config says what it runs.
//
//   BEVEL_ASSIGN_OR_RETURN(BaselineTuning t, TuneBaselines(nusc, val_windows, config, grid));
//   std::string snippet = TunedConfigText(t);  // lidar { ... } estimators { ... }
#ifndef BEVEL_EXPERIMENTS_BASELINE_TUNING_H_
#define BEVEL_EXPERIMENTS_BASELINE_TUNING_H_

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "estimation/evaluation.h"
#include "estimation/window_tracks.h"
#include "experiments/experiment.pb.h"

namespace bevel::experiments {

struct TuningGrid {
  std::vector<double> fused_sigma_a_mps2 = {0.25, 0.5, 1.0, 2.0};
  std::vector<double> fused_flow_std_mps = {0.025, 0.05, 0.1, 0.2, 0.4, 0.8};
  std::vector<double> fused_gate_sigma = {2.0, 2.5, 3.0, 4.0, 5.0, 10.0};
  std::vector<double> kalman_sigma_a_mps2 = {0.1, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0};
};

// One grid point's mean and median vector error (m/s) on the tuning windows.
struct TuningRow {
  double sigma_a_mps2 = 0, flow_std_mps = 0, gate_sigma = 0;  // the latter two: fused only
  double mean_mps = 0, median_mps = 0;
  double heading_mean_mps = 0;  // lidar_fused_heading at the same knobs (fused only)
};

struct BaselineTuning {
  std::string split;
  int windows = 0;
  std::vector<TuningRow> fused;            // every (sigma_a, flow_std, gate), grid order
  std::vector<TuningRow> kalman;           // every sigma_a
  size_t best_fused = 0, best_kalman = 0;  // lowest mean; ties: the earlier
  // kalman_rts at the config's sigma_a_mps2 (SPEC.md section 8's), for comparison.
  double spec_sigma_a_mps2 = 0, spec_kalman_mean_mps = 0;
  // Every classical method at the config's knobs on the same windows (EvaluateBaselines).
  std::vector<std::pair<std::string, estimation::ErrorStats>> at_config;
};

// `windows`: the tuning split's, resolved under config.noise (ResolveSplit). Their points are
// read once; the grid then reuses what lidar_fused measured (FusedParts). `progress` gets a
// line now and then; it may be null.
absl::StatusOr<BaselineTuning> TuneBaselines(
    const nuscenes::NuScenes& nusc, const std::vector<estimation::WindowTracks>& windows,
    const ExperimentConfig& config, const TuningGrid& grid, const std::string& split,
    const std::function<void(const std::string&)>& progress = nullptr);

// The search as Markdown: the winners, kalman_rts_tuned's curve, and lidar_fused's grid.
std::string TuningMarkdown(const BaselineTuning& tuning);

// The winners as the ExperimentConfig fields that freeze them.
std::string TunedConfigText(const BaselineTuning& tuning);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_BASELINE_TUNING_H_
