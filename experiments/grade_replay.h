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
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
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
  // When set, ReplayGrades adds per grade a row for BlendWithTracker with its weight tuned on
  // these scenes (TuneTrackerWeight), named `tune_label` (e.g. "val") in the row.
  std::vector<std::string> tune_scenes;
  std::string tune_label;
  // Follows the grade in each row's label: which model refined it (e.g. ", FD prior").
  std::string model_label;
};

// A grade's tracking file over the whole dataroot: "paper" (experiments/paper_grade.h, seeded
// with the detector's seed), or the synthetic detector with that grade ("" is `detector` as
// configured; another grade starts from its preset, keeping the detector's seed).
absl::StatusOr<nuscenes::Results> GradeTracks(const nuscenes::NuScenes& nusc,
                                              const std::string& grade,
                                              const synthetic::SyntheticDetectorConfig& detector);

// One grade's replay: its tracking file on the scenes, the refiner's output, each box's
// refiner::OutcomeName, and the devkit comparison of the two.
struct GradeRun {
  nuscenes::Results tracks, refined;
  std::map<std::string, std::vector<std::string>> outcomes;
  DevkitComparison row;
};
// `all_tracks` is the grade's tracking file (GradeTracks); only the samples of `scenes` are
// replayed and scored.
absl::StatusOr<GradeRun> ReplayGrade(const nuscenes::NuScenes& nusc, const std::string& grade,
                                     const nuscenes::Results& all_tracks,
                                     const std::string& checkpoint_path,
                                     const std::vector<std::string>& scenes,
                                     const GradeReplayOptions& options);

// The refined file with every refined box's velocity blended with the tracker's own:
// (1 - tracker_weight) * model + tracker_weight * tracker, where the tracker gives a finite
// one. A fixed weight, chosen on other scenes: no annotation enters.
nuscenes::Results BlendWithTracker(const GradeRun& run, double tracker_weight);

// The weight in {0, 0.05, ..., 1} with the lowest devkit car AVE of BlendWithTracker on
// `scenes` (the tuning split; reads its annotations, as any tuning on val does).
absl::StatusOr<double> TuneTrackerWeight(const nuscenes::NuScenes& nusc, const GradeRun& run,
                                         const std::vector<std::string>& scenes);

// For each grade: GradeTracks restricted to `scenes`, replayed through the refiner of
// `checkpoint_path` (cars only), then CompareWithDevkit on `scenes` for "car". The row's label
// names the grade ("" is the detector as configured). With options.tune_scenes, each grade's
// row is followed by its blended row.
absl::StatusOr<std::vector<DevkitComparison>> ReplayGrades(
    const nuscenes::NuScenes& nusc, const std::vector<std::string>& grades,
    const synthetic::SyntheticDetectorConfig& detector, const std::string& checkpoint_path,
    const std::vector<std::string>& scenes, const GradeReplayOptions& options);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_GRADE_REPLAY_H_
