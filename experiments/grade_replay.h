// The synthetic detector's tracker at each grade (datasets/synthetic: SyntheticDetectorConfig
// .grade), replayed through the online refiner with no annotation read, and scored before and
// after by the devkit's detection metrics (experiments/devkit_score.h) on the given scenes.
// The demo and the benchmark both report it.
//
//   BEVEL_ASSIGN_OR_RETURN(std::vector<DevkitComparison> rows,
//       ReplayGrades(nusc, {"lidar", "camera"}, detector, "checkpoint.pt", scenes, options));
#ifndef BEVEL_EXPERIMENTS_GRADE_REPLAY_H_
#define BEVEL_EXPERIMENTS_GRADE_REPLAY_H_

#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/synthetic/synthetic.pb.h"
#include "estimation/bootstrap.h"
#include "experiments/devkit_score.h"

namespace bevel::experiments {

struct GradeReplayOptions {
  int num_threads = 2;
  estimation::BootstrapConfig bootstrap;
  // When set, tracks_<grade>.json and refined_tracks_<grade>.json (the scored scenes' samples)
  // and metrics_<grade>_{before,after}.json (the devkit's metrics_summary.json) go here.
  std::string out_dir;
  // A line per grade replayed (optional).
  std::function<void(const std::string& line)> progress;
};

// A grade's tracking file over the whole dataroot: "paper" (experiments/paper_grade.h, seeded
// with the detector's seed), or the synthetic detector with that grade ("" is `detector` as
// configured; another grade starts from its preset, keeping the detector's seed).
absl::StatusOr<nuscenes::Results> GradeTracks(const nuscenes::NuScenes& nusc,
                                              const std::string& grade,
                                              const synthetic::SyntheticDetectorConfig& detector);

// For each grade: GradeTracks restricted to `scenes`, replayed through the refiner of
// `checkpoint_path` (cars only), then CompareWithDevkit on `scenes` for "car". The row's label
// names the grade ("" is the detector as configured).
absl::StatusOr<std::vector<DevkitComparison>> ReplayGrades(
    const nuscenes::NuScenes& nusc, const std::vector<std::string>& grades,
    const synthetic::SyntheticDetectorConfig& detector, const std::string& checkpoint_path,
    const std::vector<std::string>& scenes, const GradeReplayOptions& options);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_GRADE_REPLAY_H_
