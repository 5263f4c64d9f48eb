#include "experiments/tracker_training.h"

#include <cstdio>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/windows.h"
#include "experiments/grade_replay.h"
#include "learning/learning_config.h"

namespace bevel::experiments {

absl::StatusOr<std::vector<std::string>> ScenesOfSplit(const nuscenes::NuScenes& nusc,
                                                       const ExperimentConfig& config,
                                                       const std::string& split) {
  BEVEL_ASSIGN_OR_RETURN(const auto split_of, nuscenes::SceneSplits(nusc, config.windows()));
  std::vector<std::string> out;
  for (const nuscenes::Scene& scene : nusc.scenes()) {
    auto it = split_of.find(scene.name);
    if (it != split_of.end() && it->second == split) out.push_back(scene.name);
  }
  if (out.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("the dataroot has no scene of the split \"", split, "\""));
  }
  return out;
}

absl::StatusOr<estimation::TrackerWindows> TrackerTrainingWindows(const nuscenes::NuScenes& nusc,
                                                                  const ExperimentConfig& config,
                                                                  const nuscenes::Results& tracking,
                                                                  const std::string& split,
                                                                  int32_t first_id) {
  BEVEL_ASSIGN_OR_RETURN(const std::vector<std::string> scenes, ScenesOfSplit(nusc, config, split));
  estimation::TrackerWindowConfig c;
  // The class of the window config's category: vehicle.car is the devkit's car,
  // human.pedestrian.adult its pedestrian.
  c.category = config.windows().category();
  c.tracking_name = nuscenes::DetectionNameOf(c.category);
  c.num_frames = config.input().num_frames();
  c.num_future_frames = config.windows().num_future_frames();
  c.min_frames = learning::MinFrames(config.input());
  c.match_threshold_m = config.tracker_training().match_threshold_m();
  c.max_time_diff_s = config.windows().max_time_diff_s();
  c.reference_channel = config.windows().reference_channel();
  c.max_abs_xy_m = 0.5 * config.input().bev().extent_m();
  c.first_id = first_id;
  return estimation::BuildTrackerWindows(nusc, tracking, scenes, split, c);
}

namespace {

// The detector seed of tracker draw `d`.
uint64_t DrawSeed(const ExperimentConfig& config, int d) {
  return config.transfer().synthetic_detector().seed() +
         static_cast<uint64_t>(config.tracker_training().first_draw()) + static_cast<uint64_t>(d);
}

}  // namespace

absl::StatusOr<std::vector<nuscenes::Results>> TrackerTrainingTracks(const nuscenes::NuScenes& nusc,
                                                                     const ExperimentConfig& config,
                                                                     int draws) {
  std::vector<nuscenes::Results> out;
  for (int d = 0; d < draws; ++d) {
    synthetic::SyntheticDetectorConfig detector = config.transfer().synthetic_detector();
    detector.set_seed(DrawSeed(config, d));
    BEVEL_ASSIGN_OR_RETURN(out.emplace_back(),
                           GradeTracks(nusc, config.tracker_training().grade(), detector));
  }
  return out;
}

absl::StatusOr<std::vector<estimation::TrackerWindows>> TrackerTrainingDraws(
    const nuscenes::NuScenes& nusc, const ExperimentConfig& config,
    const std::vector<nuscenes::Results>& tracks, const std::string& split, int draws) {
  if (draws > static_cast<int>(tracks.size())) {
    return absl::InternalError(absl::StrCat("TrackerTrainingDraws: ", draws, " draws of ",
                                            tracks.size(), " tracking files"));
  }
  std::vector<estimation::TrackerWindows> out;
  out.reserve(static_cast<size_t>(draws));
  int32_t next_id = 0;
  for (int d = 0; d < draws; ++d) {
    BEVEL_ASSIGN_OR_RETURN(out.emplace_back(),
                           TrackerTrainingWindows(nusc, config, tracks[d], split, next_id));
    next_id += static_cast<int32_t>(out.back().tracks.size());
    std::fprintf(stderr, "  tracker windows (grade \"%s\", seed %llu) %s\n",
                 config.tracker_training().grade().c_str(),
                 static_cast<unsigned long long>(DrawSeed(config, d)),
                 TrackerWindowSummaryText(split, out.back().summary).c_str());
  }
  return out;
}

absl::StatusOr<ExperimentConfig> TrackerTrainedConfig(const ExperimentConfig& config,
                                                      const std::string& grade, int epochs) {
  ExperimentConfig out = config;
  out.set_name(absl::StrCat(config.name(), "_detector_", grade));
  out.mutable_tracker_training()->set_grade(grade);
  FillScalarDefaults(out.mutable_tracker_training());  // resolved, as LoadExperimentConfig does
  out.mutable_model()->set_prior(learning::ModelConfig::DETECTOR);
  out.mutable_input()->set_min_frames(1);
  out.mutable_train()->set_epochs(epochs);
  BEVEL_RETURN_IF_ERROR(learning::ResolveInputConfig(out.mutable_input()));
  return out;
}

std::string TrackerWindowSummaryText(const std::string& split,
                                     const estimation::TrackerWindowSummary& s) {
  return absl::StrFormat(
      "%s: %d tracked boxes, %d matched to an annotation, of them %d with too short a history, "
      "%d with no label velocity, %d outside the BEV grid; %d windows",
      split, s.boxes, s.matched, s.short_history, s.nan_label, s.out_of_range, s.windows);
}

}  // namespace bevel::experiments
