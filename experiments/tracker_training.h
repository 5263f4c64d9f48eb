// The windows a model trains on when the config asks for tracker training
// (ExperimentConfig.tracker_training): its grade's synthetic tracker over the dataroot
// (GradeTracks), cut into windows on one split's scenes (estimation::BuildTrackerWindows).
#ifndef BEVEL_EXPERIMENTS_TRACKER_TRAINING_H_
#define BEVEL_EXPERIMENTS_TRACKER_TRAINING_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "estimation/tracker_windows.h"
#include "experiments/experiment.pb.h"

namespace bevel::experiments {

// The scene names of `split` under the config's window split (WindowConfig), in scene-table
// order.
absl::StatusOr<std::vector<std::string>> ScenesOfSplit(const nuscenes::NuScenes& nusc,
                                                       const ExperimentConfig& config,
                                                       const std::string& split);

// tracking: GradeTracks of config.tracker_training's grade. Window ids start at first_id.
absl::StatusOr<estimation::TrackerWindows> TrackerTrainingWindows(const nuscenes::NuScenes& nusc,
                                                                  const ExperimentConfig& config,
                                                                  const nuscenes::Results& tracking,
                                                                  const std::string& split,
                                                                  int32_t first_id = 0);

// The grade's tracker over the dataroot `draws` times (seeds transfer.synthetic_detector.seed
// + 0, 1, ...): made once, then cut into windows for every split.
absl::StatusOr<std::vector<nuscenes::Results>> TrackerTrainingTracks(const nuscenes::NuScenes& nusc,
                                                                     const ExperimentConfig& config,
                                                                     int draws);

// The windows of `split` from the first `draws` of `tracks` (TrackerTrainingTracks), each
// draw's windows after the previous one's; a line per draw on stderr.
absl::StatusOr<std::vector<estimation::TrackerWindows>> TrackerTrainingDraws(
    const nuscenes::NuScenes& nusc, const ExperimentConfig& config,
    const std::vector<nuscenes::Results>& tracks, const std::string& split, int draws);

// `config` trained where it is used: on `grade`'s tracker output (tracker_training), the model
// correcting the tracker's velocity (prior DETECTOR) from a track's first keyframe on
// (input.min_frames 1), for `epochs`. The demo's second model; bench_detector_*.textproto are
// the same overlay of bench.textproto.
absl::StatusOr<ExperimentConfig> TrackerTrainedConfig(const ExperimentConfig& config,
                                                      const std::string& grade, int epochs);

// A line for the log: boxes, matches, windows and what was dropped.
std::string TrackerWindowSummaryText(const std::string& split,
                                     const estimation::TrackerWindowSummary& s);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_TRACKER_TRAINING_H_
