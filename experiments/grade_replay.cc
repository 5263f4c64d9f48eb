#include "experiments/grade_replay.h"

#include <cmath>
#include <limits>
#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/results.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "experiments/paper_grade.h"
#include "experiments/track_replay.h"

namespace bevel::experiments {
namespace {

std::string GradeLabel(const std::string& grade) {
  return grade.empty() ? "default detector" : absl::StrCat(grade, " grade");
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

absl::StatusOr<GradeRun> ReplayGrade(const nuscenes::NuScenes& nusc, const std::string& grade,
                                     const nuscenes::Results& all_tracks,
                                     const std::string& checkpoint_path,
                                     const std::vector<std::string>& scenes,
                                     const GradeReplayOptions& options) {
  GradeRun run;
  BEVEL_ASSIGN_OR_RETURN(run.tracks, nuscenes::ResultsOfScenes(nusc, all_tracks, scenes));
  ReplayOptions replay;
  replay.refiner.num_threads = options.num_threads;
  replay.scenes.insert(scenes.begin(), scenes.end());
  ReplaySummary summary;
  BEVEL_ASSIGN_OR_RETURN(run.refined, RefineTracking(nusc, run.tracks, checkpoint_path, replay,
                                                     &summary, &run.outcomes));
  BEVEL_ASSIGN_OR_RETURN(run.row, CompareWithDevkit(nusc, run.tracks, run.refined, &run.outcomes,
                                                    scenes, "car", options.bootstrap));
  run.row.label = absl::StrCat(GradeLabel(grade), options.model_label);
  if (!options.out_dir.empty()) {
    const std::string name = grade.empty() ? "default" : grade;
    const std::string& dir = options.out_dir;
    BEVEL_RETURN_IF_ERROR(
        nuscenes::WriteResults(absl::StrCat(dir, "/tracks_", name, ".json"), run.tracks));
    BEVEL_RETURN_IF_ERROR(
        nuscenes::WriteResults(absl::StrCat(dir, "/refined_tracks_", name, ".json"), run.refined));
    BEVEL_ASSIGN_OR_RETURN(const nuscenes::DetectionEvalConfig eval,
                           nuscenes::DetectionEvalConfigNamed("detection_cvpr_2019"));
    BEVEL_RETURN_IF_ERROR(
        nuscenes::WriteMetricsSummary(absl::StrCat(dir, "/metrics_", name, "_before.json"),
                                      run.row.before, eval, run.tracks.meta_json));
    BEVEL_RETURN_IF_ERROR(
        nuscenes::WriteMetricsSummary(absl::StrCat(dir, "/metrics_", name, "_after.json"),
                                      run.row.after, eval, run.refined.meta_json));
  }
  if (options.progress) {
    const nuscenes::ClassDetectionMetrics* b = run.row.before.Find("car");
    const nuscenes::ClassDetectionMetrics* a = run.row.after.Find("car");
    options.progress(absl::StrFormat(
        "%s: car AVE %.3f -> %.3f m/s, %.1f %% of %d car boxes refined", run.row.label,
        b->tp_errors[nuscenes::kVelErr], a->tp_errors[nuscenes::kVelErr],
        100 * run.row.RefinedShare(), run.row.class_boxes));
  }
  return run;
}

absl::StatusOr<std::vector<DevkitComparison>> ReplayGrades(
    const nuscenes::NuScenes& nusc, const std::vector<std::string>& grades,
    const synthetic::SyntheticDetectorConfig& detector, const std::string& checkpoint_path,
    const std::vector<std::string>& scenes, const GradeReplayOptions& options) {
  std::vector<DevkitComparison> rows;
  for (const std::string& grade : grades) {
    // Made once, for the scored scenes and the tuning ones.
    BEVEL_ASSIGN_OR_RETURN(const nuscenes::Results all_tracks, GradeTracks(nusc, grade, detector));
    BEVEL_ASSIGN_OR_RETURN(GradeRun run,
                           ReplayGrade(nusc, grade, all_tracks, checkpoint_path, scenes, options));
    rows.push_back(run.row);
    if (options.tune_scenes.empty()) continue;
    GradeReplayOptions tune_options = options;
    tune_options.out_dir.clear();
    BEVEL_ASSIGN_OR_RETURN(
        const GradeRun tune_run,
        ReplayGrade(nusc, grade, all_tracks, checkpoint_path, options.tune_scenes, tune_options));
    BEVEL_ASSIGN_OR_RETURN(const double w, TuneTrackerWeight(nusc, tune_run, options.tune_scenes));
    const nuscenes::Results blended = BlendWithTracker(run, w);
    BEVEL_ASSIGN_OR_RETURN(DevkitComparison row,
                           CompareWithDevkit(nusc, run.tracks, blended, &run.outcomes, scenes,
                                             "car", options.bootstrap));
    row.label = absl::StrCat(run.row.label, ", blended with the tracker's (weight ", w,
                             ", tuned on ", options.tune_label, ")");
    if (options.progress) {
      options.progress(absl::StrFormat("%s: car AVE %.3f m/s", row.label,
                                       row.after.Find("car")->tp_errors[nuscenes::kVelErr]));
    }
    if (!options.out_dir.empty()) {
      BEVEL_RETURN_IF_ERROR(
          nuscenes::WriteResults(absl::StrCat(options.out_dir, "/blended_tracks_",
                                              grade.empty() ? "default" : grade, ".json"),
                                 blended));
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

nuscenes::Results BlendWithTracker(const GradeRun& run, double tracker_weight) {
  nuscenes::Results out = run.refined;
  for (const std::string& token : out.samples) {
    auto outcomes = run.outcomes.find(token);
    if (outcomes == run.outcomes.end()) continue;
    std::vector<nuscenes::ResultBox>& boxes = out.boxes[token];
    const std::vector<nuscenes::ResultBox>& own = run.tracks.boxes.at(token);
    for (size_t b = 0; b < boxes.size() && b < outcomes->second.size(); ++b) {
      if (outcomes->second[b] != "refined") continue;
      if (!std::isfinite(own[b].velocity[0]) || !std::isfinite(own[b].velocity[1])) continue;
      for (int k = 0; k < 2; ++k) {
        boxes[b].velocity[k] =
            (1 - tracker_weight) * boxes[b].velocity[k] + tracker_weight * own[b].velocity[k];
      }
    }
  }
  return out;
}

absl::StatusOr<double> TuneTrackerWeight(const nuscenes::NuScenes& nusc, const GradeRun& run,
                                         const std::vector<std::string>& scenes) {
  BEVEL_ASSIGN_OR_RETURN(const nuscenes::DetectionEvalConfig config,
                         nuscenes::DetectionEvalConfigNamed("detection_cvpr_2019"));
  double best_weight = 0, best_ave = std::numeric_limits<double>::infinity();
  for (int step = 0; step <= 20; ++step) {
    const double w = step / 20.0;
    BEVEL_ASSIGN_OR_RETURN(
        const nuscenes::DetectionMetrics m,
        nuscenes::EvaluateDetections(nusc, BlendWithTracker(run, w), scenes, config));
    const double ave = m.Find("car")->tp_errors[nuscenes::kVelErr];
    if (ave < best_ave) {
      best_ave = ave;
      best_weight = w;
    }
  }
  return best_weight;
}

}  // namespace bevel::experiments
