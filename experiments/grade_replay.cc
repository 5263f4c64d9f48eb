#include "experiments/grade_replay.h"

#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/results.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "experiments/paper_grade.h"
#include "experiments/track_replay.h"
#include "tools/base/file.h"
#include "tools/base/status_macros.h"

namespace bevel::experiments {
namespace {

std::string GradeLabel(const std::string& grade) {
  return grade.empty() ? "default detector" : absl::StrCat(grade, " grade");
}

absl::Status WriteSummary(const nuscenes::DetectionMetrics& m, const nuscenes::Results& results,
                          const std::string& path) {
  BEVEL_ASSIGN_OR_RETURN(const nuscenes::DetectionEvalConfig config,
                         nuscenes::DetectionEvalConfigNamed("detection_cvpr_2019"));
  BEVEL_ASSIGN_OR_RETURN(const std::string text,
                         nuscenes::MetricsSummaryJson(m, config, results.meta_json));
  return WriteFileAtomically(path, text);
}

}  // namespace

absl::StatusOr<nuscenes::Results> GradeTracks(const nuscenes::NuScenes& nusc,
                                              const std::string& grade,
                                              const synthetic::SyntheticDetectorConfig& detector) {
  if (grade == "paper") return PaperGradeTracks(nusc, estimation::NoiseConfig(), detector.seed());
  synthetic::SyntheticDetectorConfig config = detector;
  if (!grade.empty()) {
    // A resolved detector sets every field; the grade starts from its own preset.
    config.Clear();
    config.set_seed(detector.seed());
    config.set_grade(grade);
  }
  BEVEL_RETURN_IF_ERROR(synthetic::ResolveDetectorConfig(&config));
  return synthetic::SyntheticTracks(nusc, config);
}

absl::StatusOr<std::vector<DevkitComparison>> ReplayGrades(
    const nuscenes::NuScenes& nusc, const std::vector<std::string>& grades,
    const synthetic::SyntheticDetectorConfig& detector, const std::string& checkpoint_path,
    const std::vector<std::string>& scenes, const GradeReplayOptions& options) {
  std::vector<DevkitComparison> rows;
  for (const std::string& grade : grades) {
    BEVEL_ASSIGN_OR_RETURN(const nuscenes::Results all, GradeTracks(nusc, grade, detector));
    BEVEL_ASSIGN_OR_RETURN(const nuscenes::Results tracks,
                           nuscenes::ResultsOfScenes(nusc, all, scenes));
    ReplayOptions replay;
    replay.refiner.num_threads = options.num_threads;
    replay.scenes.insert(scenes.begin(), scenes.end());
    ReplaySummary summary;
    std::map<std::string, std::vector<std::string>> outcomes;
    BEVEL_ASSIGN_OR_RETURN(
        const nuscenes::Results refined,
        RefineTracking(nusc, tracks, checkpoint_path, replay, &summary, &outcomes));
    BEVEL_ASSIGN_OR_RETURN(
        DevkitComparison row,
        CompareWithDevkit(nusc, tracks, refined, &outcomes, scenes, "car", options.bootstrap));
    row.label = GradeLabel(grade);
    if (!options.out_dir.empty()) {
      const std::string name = grade.empty() ? "default" : grade;
      const std::string& dir = options.out_dir;
      BEVEL_RETURN_IF_ERROR(
          nuscenes::WriteResults(absl::StrCat(dir, "/tracks_", name, ".json"), tracks));
      BEVEL_RETURN_IF_ERROR(
          nuscenes::WriteResults(absl::StrCat(dir, "/refined_tracks_", name, ".json"), refined));
      BEVEL_RETURN_IF_ERROR(
          WriteSummary(row.before, tracks, absl::StrCat(dir, "/metrics_", name, "_before.json")));
      BEVEL_RETURN_IF_ERROR(
          WriteSummary(row.after, refined, absl::StrCat(dir, "/metrics_", name, "_after.json")));
    }
    if (options.progress) {
      const nuscenes::ClassDetectionMetrics* b = row.before.Find("car");
      const nuscenes::ClassDetectionMetrics* a = row.after.Find("car");
      options.progress(absl::StrFormat(
          "%s: car AVE %.3f -> %.3f m/s, %.1f %% of %d car boxes refined", row.label,
          b->tp_errors[nuscenes::kVelErr], a->tp_errors[nuscenes::kVelErr],
          100 * row.RefinedShare(), row.class_boxes));
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

}  // namespace bevel::experiments
