// The README's main command: bevel end to end on the built-in synthetic dataset. Generates
// the mini dataset when absent, builds windows, runs the baselines, trains the CPU-sized
// residual model, evaluates every method on the held-out scenes with the same noisy boxes,
// and writes the report, windows.csv, figures and the checkpoint into the run directory.
//   bazel run //experiments:demo [-- --out=runs/demo] [--config=FILE] [--resume]
#include <chrono>
#include <cstdio>
#include <functional>
#include <map>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "experiments/detector_transfer.h"
#include "experiments/devkit_score.h"
#include "experiments/grade_replay.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "experiments/track_replay.h"
#include "experiments/tracker_training.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto (default: experiments/configs/demo.textproto, the "
          "CPU-sized model on the synthetic mini dataset).");
ABSL_FLAG(std::string, out, "runs/demo",
          "Run directory (relative paths are taken from where `bazel run` was started).");
ABSL_FLAG(bool, resume, false,
          "Continue training from <out>/checkpoint.pt when it exists (same config).");

namespace {

using Clock = std::chrono::steady_clock;
namespace ex = bevel::experiments;
namespace nu = bevel::nuscenes;

// The second model's epochs: about the first's optimizer steps in half its epochs would cost
// two minutes more; 20 keep the demo within its time.
constexpr int kDetectorEpochs = 20;

// One model per class (issue 30): beside the car's camera-tracker model, a pedestrian's and a
// bicycle's, on their own tracks with crop cells for their size, for fewer epochs (they have
// fewer windows than cars and the demo keeps within ten minutes).
struct ClassModel {
  const char* name;      // the devkit's detection name
  const char* category;  // the windows' category
  double crop_cell_m;
};
constexpr ClassModel kClassModels[] = {{"pedestrian", "human.pedestrian.adult", 0.25},
                                       {"bicycle", "vehicle.bicycle", 0.25}};
constexpr int kClassEpochs = 12;

absl::Status WriteMetrics(const ex::DevkitComparison& row, const nu::Results& before,
                          const nu::Results& after, const std::string& before_name,
                          const std::string& after_name, const std::string& dir) {
  BEVEL_ASSIGN_OR_RETURN(const nu::DetectionEvalConfig eval,
                         nu::DetectionEvalConfigNamed("detection_cvpr_2019"));
  for (const auto& [metrics, results, name] : {std::tuple(&row.before, &before, before_name),
                                               std::tuple(&row.after, &after, after_name)}) {
    BEVEL_RETURN_IF_ERROR(nu::WriteMetricsSummary(absl::StrCat(dir, "/metrics_", name, ".json"),
                                                  *metrics, eval, results->meta_json));
  }
  return absl::OkStatus();
}

// The detection file against the transfer's refined file, the tracking file against the
// online refiner's, and the camera grade's tracker replayed through the refiner, each scored by
// the devkit's metrics on the scenes of `split`.
absl::StatusOr<std::vector<ex::DevkitComparison>> ScoreAsUsersDo(
    const nu::NuScenes& nusc, const ex::ExperimentConfig& config, const std::string& split,
    const nu::Results& detections, const nu::Results& tracks, const nu::Results& refined_tracks,
    const std::map<std::string, std::vector<std::string>>& outcomes, const std::string& checkpoint,
    const std::string& detector_checkpoint, const std::string& dir) {
  BEVEL_ASSIGN_OR_RETURN(const std::vector<std::string> scenes, nu::EvalSplitScenes(nusc, split));
  const bevel::estimation::BootstrapConfig bootstrap{config.bootstrap_resamples(), 0.95,
                                                     config.seed()};
  BEVEL_ASSIGN_OR_RETURN(const nu::Results refined_results,
                         nu::ReadResults(absl::StrCat(dir, "/refined_results.json")));
  std::vector<ex::DevkitComparison> rows;
  BEVEL_ASSIGN_OR_RETURN(
      rows.emplace_back(),
      ex::CompareWithDevkit(nusc, detections, refined_results, nullptr, scenes, "car", bootstrap));
  rows.back().label = "`detections.json` -> `refined_results.json` (transfer, matched)";
  BEVEL_RETURN_IF_ERROR(
      WriteMetrics(rows.back(), detections, refined_results, "detections", "refined_results", dir));
  BEVEL_ASSIGN_OR_RETURN(
      rows.emplace_back(),
      ex::CompareWithDevkit(nusc, tracks, refined_tracks, &outcomes, scenes, "car", bootstrap));
  rows.back().label = "`tracks.json` -> `refined_tracks.json` (online refiner)";
  BEVEL_RETURN_IF_ERROR(
      WriteMetrics(rows.back(), tracks, refined_tracks, "tracks", "refined_tracks", dir));
  ex::GradeReplayOptions options;
  options.num_threads = ex::Threads(config);
  options.bootstrap = bootstrap;
  options.out_dir = absl::StrCat(dir, "/grades");
  options.progress = [](const std::string& line) { std::fprintf(stderr, "  %s\n", line.c_str()); };
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(options.out_dir));
  options.model_label = " tracker (online refiner, FD prior)";
  BEVEL_ASSIGN_OR_RETURN(std::vector<ex::DevkitComparison> graded,
                         ex::ReplayGrades(nusc, {"camera"}, config.transfer().synthetic_detector(),
                                          checkpoint, scenes, options));
  for (ex::DevkitComparison& row : graded) rows.push_back(std::move(row));
  options.out_dir = absl::StrCat(dir, "/grades_detector");
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(options.out_dir));
  options.model_label =
      " tracker (online refiner, DETECTOR prior, trained on its tracker's output)";
  BEVEL_ASSIGN_OR_RETURN(graded,
                         ex::ReplayGrades(nusc, {"camera"}, config.transfer().synthetic_detector(),
                                          detector_checkpoint, scenes, options));
  for (ex::DevkitComparison& row : graded) rows.push_back(std::move(row));
  return rows;
}

// The synthetic detector as a tracker, replayed through the online refiner, and its score.
struct TrackingReplay {
  bevel::nuscenes::Results tracks, refined_tracks;
  std::map<std::string, std::vector<std::string>> outcomes;
  ex::ReplaySummary summary;
  ex::TrackingScore score;
  std::string markdown;
};
absl::StatusOr<TrackingReplay> ReplayTracking(
    const bevel::nuscenes::NuScenes& nusc, const ex::ExperimentConfig& config,
    const std::vector<bevel::estimation::WindowTracks>& windows, const std::string& checkpoint,
    const std::string& dir) {
  const std::string& split = ex::FinalSplit(config);
  TrackingReplay out;
  BEVEL_ASSIGN_OR_RETURN(
      out.tracks, bevel::synthetic::SyntheticTracks(nusc, config.transfer().synthetic_detector()));
  BEVEL_RETURN_IF_ERROR(
      bevel::nuscenes::WriteResults(absl::StrCat(dir, "/tracks.json"), out.tracks));
  ex::ReplayOptions replay;
  replay.refiner.num_threads = ex::Threads(config);
  BEVEL_ASSIGN_OR_RETURN(
      out.refined_tracks,
      ex::RefineTracking(nusc, out.tracks, checkpoint, replay, &out.summary, &out.outcomes));
  BEVEL_RETURN_IF_ERROR(
      bevel::nuscenes::WriteResults(absl::StrCat(dir, "/refined_tracks.json"), out.refined_tracks));
  std::set<std::string> eval_scenes;
  for (const auto& w : windows) eval_scenes.insert(w.window->scene_name());
  BEVEL_ASSIGN_OR_RETURN(
      out.score, ex::ScoreRefinedTracks(nusc, out.tracks, out.refined_tracks, out.outcomes,
                                        eval_scenes, config.windows().category(), 2.0,
                                        {config.bootstrap_resamples(), 0.95, config.seed()}));
  out.markdown = absl::StrCat(
      "\n## Tracking replay (online refiner)\n\nThe synthetic detector as a tracker (",
      "`tracks.json`: its own track ids, identity switches at ",
      config.transfer().synthetic_detector().id_switch_probability(),
      " per keyframe), replayed scene by scene through the online refiner "
      "(`learning/refiner`, as `bazel run //tools:refine_tracks` does, reading no "
      "annotation); `refined_tracks.json` is the result.\n\n```\n",
      out.summary.ToText(), "```\n\nScored on the ", split, " scenes (", eval_scenes.size(),
      "), refined boxes matched to a ", config.windows().category(), " annotation within 2 m:\n\n",
      out.score.Markdown());
  return out;
}

// Trained where it is used: a model on the camera grade's tracker output of the training
// scenes for `epochs`, correcting that tracker's own velocity from a track's first keyframe on,
// written with its config into `model_dir`; `adjust`, when set, changes the config first.
// Returns its checkpoint.
absl::StatusOr<std::string> TrainOnCameraTracks(
    const bevel::nuscenes::NuScenes& nusc, const bevel::nuscenes::WindowIndex& index,
    const ex::ExperimentConfig& config, int epochs, const std::string& model_dir,
    const std::function<void(ex::ExperimentConfig*)>& adjust = nullptr) {
  BEVEL_ASSIGN_OR_RETURN(ex::ExperimentConfig c,
                         ex::TrackerTrainedConfig(config, "camera", epochs));
  if (adjust) adjust(&c);
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(model_dir));
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(absl::StrCat(model_dir, "/config.textproto"),
                                                   bevel::ToTextProto(c)));
  BEVEL_RETURN_IF_ERROR(ex::TrainModel(nusc, index, c, model_dir, /*resume=*/false).status());
  return absl::StrCat(model_dir, "/checkpoint.pt");
}

// Trains kClassModels on the camera grade's tracker output (per_class/<name>/); returns their
// checkpoints.
absl::StatusOr<std::vector<std::string>> TrainClassModels(const bevel::nuscenes::NuScenes& nusc,
                                                          const bevel::nuscenes::WindowIndex& index,
                                                          const ex::ExperimentConfig& config,
                                                          const std::string& dir) {
  std::vector<std::string> checkpoints;
  for (const ClassModel& cls : kClassModels) {
    BEVEL_ASSIGN_OR_RETURN(
        checkpoints.emplace_back(),
        TrainOnCameraTracks(nusc, index, config, kClassEpochs,
                            absl::StrCat(dir, "/per_class/", cls.name),
                            [&](ex::ExperimentConfig* c) {
                              c->set_name(absl::StrCat(config.name(), "_camera_", cls.name));
                              // The tracker's windows follow the category; `index` only names
                              // the splits.
                              c->mutable_windows()->set_category(cls.category);
                              c->mutable_input()->mutable_crop()->set_cell_size_m(cls.crop_cell_m);
                            }));
  }
  return checkpoints;
}

// The camera grade's tracks of `scenes` replayed through one model per class (the car's
// camera-tracker model and TrainClassModels'), scored by the devkit per class with paired
// intervals; the files go to per_class/.
absl::StatusOr<std::vector<ex::DevkitComparison>> ScorePerClass(
    const bevel::nuscenes::NuScenes& nusc, const ex::ExperimentConfig& config,
    const std::vector<std::string>& scenes, const std::vector<std::string>& checkpoints,
    const std::string& dir) {
  BEVEL_ASSIGN_OR_RETURN(const nu::Results all,
                         ex::GradeTracks(nusc, "camera", config.transfer().synthetic_detector()));
  BEVEL_ASSIGN_OR_RETURN(const nu::Results tracks, nu::ResultsOfScenes(nusc, all, scenes));
  ex::ReplayOptions replay;
  replay.refiner.num_threads = ex::Threads(config);
  replay.scenes.insert(scenes.begin(), scenes.end());
  std::vector<ex::ReplaySummary> summaries;
  BEVEL_ASSIGN_OR_RETURN(const nu::Results refined,
                         ex::RefineTrackingPerClass(nusc, tracks, checkpoints, replay, &summaries));
  BEVEL_RETURN_IF_ERROR(
      nu::WriteResults(absl::StrCat(dir, "/per_class/tracks_camera.json"), tracks));
  BEVEL_RETURN_IF_ERROR(
      nu::WriteResults(absl::StrCat(dir, "/per_class/refined_tracks_camera.json"), refined));
  const bevel::estimation::BootstrapConfig bootstrap{config.bootstrap_resamples(), 0.95,
                                                     config.seed()};
  std::vector<const char*> names{"car"};  // the car's model comes first in `checkpoints`
  for (const ClassModel& cls : kClassModels) names.push_back(cls.name);
  std::vector<ex::DevkitComparison> rows;
  for (const char* name : names) {
    BEVEL_ASSIGN_OR_RETURN(
        rows.emplace_back(),
        ex::CompareWithDevkit(nusc, tracks, refined, nullptr, scenes, name, bootstrap));
    rows.back().label = absl::StrCat("camera grade tracker, one model per class: ", name);
  }
  return rows;
}

absl::Status Run() {
  const Clock::time_point start = Clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(
      ex::StartedRun run,
      ex::StartRun(absl::GetFlag(FLAGS_config), "experiments/configs/demo.textproto", out));
  ex::ExperimentConfig& config = run.config;
  const std::string& dir = run.dir.path();  // committed to `out` when the demo has succeeded

  std::fprintf(stderr, "[1/10 %5.0fs] data: %s/%s\n", elapsed(), config.data().dataroot().c_str(),
               config.data().version().c_str());
  BEVEL_ASSIGN_OR_RETURN(auto nusc, ex::LoadData(config.data()));
  std::fprintf(stderr, "[2/10 %5.0fs] windows\n", elapsed());
  BEVEL_ASSIGN_OR_RETURN(auto index, ex::PrepareWindows(*nusc, &config, dir));
  std::fprintf(stderr, "%s\n", bevel::nuscenes::WindowSummaryText(index).c_str());
  const std::string& split = ex::FinalSplit(config);
  std::fprintf(stderr, "[3/10 %5.0fs] baselines on %s\n", elapsed(), split.c_str());
  // Resolved once: the baselines, the model and transfer all get these windows' tracks.
  BEVEL_ASSIGN_OR_RETURN(auto windows, ex::ResolveSplit(*nusc, index, config, split));
  BEVEL_ASSIGN_OR_RETURN(auto results, ex::EvaluateBaselines(*nusc, windows, config));
  if (results.empty()) {
    return absl::FailedPreconditionError(absl::StrCat("no windows in split '", split,
                                                      "'; the windows built:\n",
                                                      bevel::nuscenes::WindowSummaryText(index)));
  }
  std::fprintf(stderr, "[4/10 %5.0fs] training the residual model\n", elapsed());
  BEVEL_ASSIGN_OR_RETURN(auto meta,
                         ex::TrainModel(*nusc, index, config, dir, absl::GetFlag(FLAGS_resume)));
  std::fprintf(stderr, "[5/10 %5.0fs] evaluating every method from the checkpoint\n", elapsed());
  const std::string checkpoint = absl::StrCat(dir, "/checkpoint.pt");
  BEVEL_ASSIGN_OR_RETURN(const ex::ModelOnWindows model,
                         ex::LoadModelOnWindows(*nusc, checkpoint, windows, ex::Threads(config)));
  BEVEL_RETURN_IF_ERROR(ex::AddModelEstimates(model, windows, ex::kModelName, &results));
  std::vector<std::string> methods = ex::BaselineNames(config);
  methods.push_back(ex::kModelName);
  std::fprintf(stderr, "[6/10 %5.0fs] detector transfer with the synthetic detector\n", elapsed());
  BEVEL_ASSIGN_OR_RETURN(
      const bevel::nuscenes::Results detections,
      bevel::synthetic::SyntheticDetections(*nusc, config.transfer().synthetic_detector()));
  BEVEL_RETURN_IF_ERROR(
      bevel::nuscenes::WriteResults(absl::StrCat(dir, "/detections.json"), detections));
  BEVEL_ASSIGN_OR_RETURN(auto transfer,
                         ex::RunTransfer(*nusc, config, model, windows, detections, dir));
  // The same detector as a tracker (its own ids, with identity switches), replayed through
  // the online refiner frame by frame with no annotation, then scored on the held-out scenes.
  std::fprintf(stderr, "[7/10 %5.0fs] tracking replay through the online refiner\n", elapsed());
  BEVEL_ASSIGN_OR_RETURN(const TrackingReplay replay,
                         ReplayTracking(*nusc, config, windows, checkpoint, dir));
  std::fprintf(stderr, "[8/10 %5.0fs] training on the camera grade's tracker output\n", elapsed());
  BEVEL_ASSIGN_OR_RETURN(
      const std::string detector_checkpoint,
      TrainOnCameraTracks(*nusc, index, config, kDetectorEpochs, dir + "/detector_camera"));
  // The users' metric: the devkit's detection metrics of the four files on the held-out scenes,
  // and the camera grade's tracker replayed through the refiner the same way.
  std::fprintf(stderr, "[9/10 %5.0fs] one model per class: pedestrians and bicycles\n", elapsed());
  BEVEL_ASSIGN_OR_RETURN(std::vector<std::string> class_checkpoints,
                         TrainClassModels(*nusc, index, config, dir));
  class_checkpoints.insert(class_checkpoints.begin(), detector_checkpoint);
  std::fprintf(stderr, "[10/10 %5.0fs] the devkit's detection metrics on %s\n", elapsed(),
               split.c_str());
  BEVEL_ASSIGN_OR_RETURN(
      std::vector<ex::DevkitComparison> devkit,
      ScoreAsUsersDo(*nusc, config, split, detections, replay.tracks, replay.refined_tracks,
                     replay.outcomes, checkpoint, detector_checkpoint, dir));
  BEVEL_ASSIGN_OR_RETURN(const std::vector<std::string> scenes, nu::EvalSplitScenes(*nusc, split));
  BEVEL_ASSIGN_OR_RETURN(const std::vector<ex::DevkitComparison> per_class,
                         ScorePerClass(*nusc, config, scenes, class_checkpoints, dir));
  devkit.insert(devkit.end(), per_class.begin(), per_class.end());
  const std::string devkit_markdown = absl::StrCat(
      "\n## The devkit's detection metrics (car; the last rows one class each)\n\nAs "
      "`bazel run //tools:nuscenes_eval` scores them, on the ",
      split,
      " scenes; `metrics_*.json` hold each file's metrics_summary.json. "
      "The first row's refined boxes were chosen by matching to annotations (the detector "
      "transfer diagnostic); the tracking rows read no annotation before scoring.\n\n",
      ex::DevkitComparisonMarkdown(devkit));
  bevel::Json devkit_json = bevel::Json::array();
  for (const ex::DevkitComparison& row : devkit) devkit_json.push_back(row.ToJson());
  const auto& last = meta.history(meta.history_size() - 1);
  const bevel::Json extra = {
      {"training",
       {{"epochs", meta.epochs_done()},
        {"optimizer_steps", meta.optimizer_steps()},
        {"final_train_loss", last.train_loss()},
        // NaN when training ran without a validation split.
        {"final_val_loss", bevel::FiniteOrNull(last.val_loss())}}},
      {"transfer", ex::TransferJson(transfer)},
      {"tracking_replay", {{"summary", replay.summary.ToJson()}, {"score", replay.score.ToJson()}}},
      {"devkit_metrics", devkit_json}};
  BEVEL_RETURN_IF_ERROR(ex::WriteReports(
      ex::EvaluateMethods(results, methods, config), results, config,
      absl::StrCat("bevel demo: ", config.data().version(), " ", split,
                   split == config.eval_split() ? " (also the per-epoch validation split)" : ""),
      dir, extra, ex::TransferMarkdown(transfer) + replay.markdown + devkit_markdown));
  BEVEL_RETURN_IF_ERROR(ex::WriteFigures(results, methods, &meta, dir));
  BEVEL_RETURN_IF_ERROR(run.dir.Commit());
  BEVEL_RETURN_IF_ERROR(ex::PrintReport(out));
  std::printf(
      "done in %.0f s. Run directory %s: report.md, report.json, windows.csv, "
      "figures/, checkpoint.pt, detections.json, refined_results.json, tracks.json, "
      "refined_tracks.json, metrics_*.json, grades/, detector_camera/, grades_detector/, "
      "per_class/, config.textproto\n",
      elapsed(), out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Runs bevel end to end on the built-in synthetic dataset.\n"
                     "Usage: demo [--out=runs/demo] [--config=FILE] [--resume]");
  return bevel::ExitWith(Run());
}
