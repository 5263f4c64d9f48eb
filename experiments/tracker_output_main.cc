// Scores trained models beside every classical method on a grade's synthetic tracker output
// (experiments/tracker_scoring.h): the windows of the benchmark's "trained on one noise, tested
// on the other" section, for models trained outside it. report.md holds the paper's filter at
// scoring, all/report.md every box, paper_windows/report.md the paper-protocol windows of the
// same scenes (a DETECTOR-prior model given a Kalman filter's velocity up to each frame); each
// with every method's paired difference to the best classical one, over instances and over
// scenes. noise_table.md puts each model's three cells side by side.
//   bazel run //experiments:tracker_output -- --grade=lidar --out=runs/tracker_lidar
//       --models=fresh=runs/a/checkpoint.pt,warm=runs/b/checkpoint.pt
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/results.h"
#include "estimation/calibration.h"
#include "estimation/evaluation.h"
#include "estimation/standing.h"
#include "experiments/figures.h"
#include "experiments/grade_replay.h"
#include "experiments/offline_report.h"
#include "experiments/pipeline.h"
#include "experiments/tracker_scoring.h"
#include "experiments/tracker_training.h"
#include "learning/checkpoint.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto for the data, windows and detector (default: "
          "experiments/configs/bench.textproto).");
ABSL_FLAG(std::string, grade, "lidar",
          "The synthetic detector's grade whose tracker output is scored: lidar, camera, paper, "
          "or \"\" for the config's transfer.synthetic_detector.");
ABSL_FLAG(std::string, models, "",
          "Comma-separated name=checkpoint pairs, each a method of the report (required).");
ABSL_FLAG(std::string, tracking_files, "",
          "Comma-separated name=FILE pairs: tracking files of the same boxes (refine_tracks' or "
          "fuse_tracks' output), each a method after the models, its velocity at each window's "
          "box.");
ABSL_FLAG(std::string, classical_tracking_files, "",
          "The same for files no model made (fuse_tracks --centres_only): classical rivals.");
ABSL_FLAG(double, standing_test, 0,
          "With P in (0, 1): each model with a covariance also as <name>_standing, its velocity "
          "set to 0 where 0 lies inside its own P ellipse (a tracker's standing test).");
ABSL_FLAG(std::string, pair_with, "",
          "A method every other one is also paired with (paired_<method>.md, every window and the "
          "paper's filter), e.g. the refined file against the fused tracker.");
ABSL_FLAG(std::string, split, "", "The scenes scored (default: the config's test_split).");
ABSL_FLAG(std::string, out, "runs/tracker_output", "Run directory.");

namespace {

namespace ex = bevel::experiments;

bool ValidName(const std::string& name) {
  if (name.empty()) return false;
  for (char c : name) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_') return false;
  }
  return true;
}

// --models (and the files' flags) as (name, path) pairs: names unique and not a classical
// method's; `taken` gathers them.
absl::StatusOr<std::vector<std::pair<std::string, std::string>>> ParsePairs(
    const std::string& name, const std::string& flag, std::set<std::string>* taken_names) {
  std::set<std::string>& taken = *taken_names;
  std::vector<std::pair<std::string, std::string>> models;
  for (const absl::string_view entry : absl::StrSplit(flag, ',', absl::SkipEmpty())) {
    const std::vector<std::string> parts = absl::StrSplit(entry, absl::MaxSplits('=', 1));
    if (parts.size() != 2 || !ValidName(parts[0]) || parts[1].empty()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "--", name, ": \"", entry, "\" is not name=path (a name of letters, digits and _)"));
    }
    if (!taken.insert(parts[0]).second) {
      return absl::InvalidArgumentError(absl::StrCat(
          "--", name, ": the name \"", parts[0], "\" is taken (twice, or a classical method's)"));
    }
    models.push_back({parts[0], bevel::ResolveUserPath(parts[1])});
  }
  return models;
}

// Each file of `pairs`, read and checked against the dataroot.
absl::Status ReadTrackingFiles(const std::vector<std::pair<std::string, std::string>>& pairs,
                               const bevel::nuscenes::NuScenes& nusc,
                               std::vector<bevel::nuscenes::Results>* out) {
  for (const auto& [name, path] : pairs) {
    absl::StatusOr<bevel::nuscenes::Results> r = bevel::nuscenes::ReadCheckedResults(path, nusc);
    if (!r.ok()) {
      return absl::Status(r.status().code(), absl::StrCat(name, ": ", r.status().message()));
    }
    out->push_back(*std::move(r));
  }
  return absl::OkStatus();
}

// Every classical method and each model on the paper-protocol windows of `split`.
absl::StatusOr<bevel::estimation::Report> ScorePaperWindows(
    const bevel::nuscenes::NuScenes& nusc, const bevel::nuscenes::WindowIndex& index,
    const ex::ExperimentConfig& config, const std::string& split,
    const std::vector<std::pair<std::string, std::string>>& models, const std::string& dir) {
  BEVEL_ASSIGN_OR_RETURN(const auto windows, ex::ResolveSplit(nusc, index, config, split));
  BEVEL_ASSIGN_OR_RETURN(auto results, ex::EvaluateBaselines(nusc, windows, config));
  if (results.empty()) {
    return absl::FailedPreconditionError(absl::StrCat("no windows in split '", split, "'"));
  }
  std::vector<std::string> methods = ex::BaselineNames(config);
  BEVEL_RETURN_IF_ERROR(
      ex::AddModelsOnNoiseWindows(nusc, config, windows, models, &results, &methods));
  bevel::estimation::Report report = ex::EvaluateMethods(results, methods, config);
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(dir));
  BEVEL_RETURN_IF_ERROR(ex::WriteReports(
      report, results, config, absl::StrCat("bevel: the paper-protocol windows of ", split), dir));
  return report;
}

// standing.md and .json: every method on the standing targets among every window.
// calibration.md, .json and figures/reliability.png: every method that gives a covariance.
// `dof`: each model's predictive shape (CheckpointMeta.velocity_dof); other methods Gaussian.
absl::Status WriteTrustReports(const ex::TrackerScoring& scoring,
                               const ex::ExperimentConfig& config,
                               const std::map<std::string, double>& dof, const std::string& dir) {
  bevel::estimation::StandingOptions standing_options;
  standing_options.bootstrap = ex::EvaluationOptions(config).bootstrap;
  const bevel::estimation::StandingReport standing =
      bevel::estimation::ScoreStanding(scoring.results, scoring.methods, standing_options);
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(
      dir + "/standing.md", absl::StrCat("# Standing targets, every window\n\n",
                                         bevel::estimation::StandingMarkdown(standing))));
  BEVEL_RETURN_IF_ERROR(bevel::WriteJsonAtomically(dir + "/standing.json",
                                                   bevel::estimation::StandingJson(standing)));
  std::vector<bevel::estimation::CalibrationReport> calibration;
  for (const std::string& method : scoring.methods) {
    const auto shape = dof.find(method);
    bevel::estimation::CalibrationReport r = bevel::estimation::Calibrate(
        scoring.results, method, {0, 0.5, 2, 5, 10}, shape == dof.end() ? 0 : shape->second);
    if (r.all.windows > 0) calibration.push_back(std::move(r));
  }
  if (calibration.empty()) return absl::OkStatus();
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(
      dir + "/calibration_windows.csv",
      bevel::estimation::CalibrationCsv(scoring.results, scoring.methods)));
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(
      dir + "/calibration.md",
      absl::StrCat("# Calibration of every method with a covariance, every window\n\n",
                   bevel::estimation::CalibrationMarkdown(calibration))));
  BEVEL_RETURN_IF_ERROR(bevel::WriteJsonAtomically(
      dir + "/calibration.json", bevel::estimation::CalibrationJson(calibration)));
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(dir + "/figures"));
  // The speed panel shows the first model (in report order) with a covariance.
  std::string focus;
  for (const bevel::estimation::CalibrationReport& r : calibration) {
    if (focus.empty() && dof.count(r.method) > 0) focus = r.method;
  }
  return ex::PlotReliability(calibration, focus, dir + "/figures/reliability.png");
}

// paired_<method>.md: every method's paired difference to `method`, every window and under the
// paper's filter (nothing when `method` is empty).
absl::Status WritePairedWith(const ex::TrackerScoring& scoring, const ex::ExperimentConfig& config,
                             const std::string& method, const std::string& dir) {
  if (method.empty()) return absl::OkStatus();
  if (std::find(scoring.methods.begin(), scoring.methods.end(), method) == scoring.methods.end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--pair_with: no method \"", method, "\" among the scored ones"));
  }
  bevel::estimation::EvaluateOptions options = ex::EvaluationOptions(config);
  options.classical = {method};
  std::string text = absl::StrCat("# Every method paired with ", method, "\n\n");
  for (const auto& [title, results] :
       std::vector<std::pair<std::string, const std::vector<bevel::estimation::WindowResult>*>>{
           {"every window", &scoring.results}, {"the paper's filter", &scoring.filtered}}) {
    if (results->empty()) continue;
    const bevel::estimation::Report report =
        bevel::estimation::Evaluate(*results, scoring.methods, options);
    absl::StrAppend(&text, "## ", title,
                    "\n\n| method | mean difference, m/s | 95 % interval, "
                    "instances | 95 % interval, scenes | verdict |\n|---|---|---|---|---|\n");
    for (const bevel::estimation::PairedDifference& d : report.paired) {
      absl::StrAppend(&text,
                      absl::StrFormat("| %s | %+.4f | [%+.4f, %+.4f] | [%+.4f, %+.4f] | %s |\n",
                                      d.method, d.mean_mps, d.ci.lo, d.ci.hi, d.scene_ci.lo,
                                      d.scene_ci.hi, bevel::estimation::ShortVerdict(d)));
    }
    absl::StrAppend(&text, "\n");
  }
  return bevel::WriteFileAtomically(absl::StrCat(dir, "/paired_", method, ".md"), text);
}

absl::Status Run() {
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(
      ex::OpenedRun run,
      ex::OpenRun(absl::GetFlag(FLAGS_config), "experiments/configs/bench.textproto", out));
  auto& [config, nusc, index, staged] = run;
  std::set<std::string> taken;
  for (const std::string& method : ex::BaselineNames(config)) taken.insert(method);
  taken.insert(ex::kTrackerMethod);
  BEVEL_ASSIGN_OR_RETURN(const auto models,
                         ParsePairs("models", absl::GetFlag(FLAGS_models), &taken));
  if (models.empty()) return absl::InvalidArgumentError("--models is required");
  BEVEL_ASSIGN_OR_RETURN(const auto file_pairs,
                         ParsePairs("tracking_files", absl::GetFlag(FLAGS_tracking_files), &taken));
  BEVEL_ASSIGN_OR_RETURN(const auto classical_pairs,
                         ParsePairs("classical_tracking_files",
                                    absl::GetFlag(FLAGS_classical_tracking_files), &taken));
  std::vector<bevel::nuscenes::Results> file_results;
  BEVEL_RETURN_IF_ERROR(ReadTrackingFiles(file_pairs, *nusc, &file_results));
  BEVEL_RETURN_IF_ERROR(ReadTrackingFiles(classical_pairs, *nusc, &file_results));
  std::vector<ex::TrackingFileMethod> files;
  for (size_t i = 0; i < file_results.size(); ++i) {
    const bool classical = i >= file_pairs.size();
    files.push_back({classical ? classical_pairs[i - file_pairs.size()].first : file_pairs[i].first,
                     &file_results[i], classical});
  }
  const std::string split =
      absl::GetFlag(FLAGS_split).empty() ? ex::FinalSplit(config) : absl::GetFlag(FLAGS_split);
  const std::string grade = absl::GetFlag(FLAGS_grade);
  BEVEL_ASSIGN_OR_RETURN(const bevel::nuscenes::Results tracking,
                         ex::GradeTracks(*nusc, grade, config.transfer().synthetic_detector()));
  BEVEL_ASSIGN_OR_RETURN(ex::TrackerScoring scoring,
                         ex::ScoreOnTrackerOutput(*nusc, config, tracking, split, models, files));
  std::map<std::string, double> dof;
  for (const auto& [name, checkpoint] : models) {
    BEVEL_ASSIGN_OR_RETURN(const bevel::learning::CheckpointMeta meta,
                           bevel::learning::ReadCheckpointMeta(checkpoint));
    dof[name] = meta.velocity_dof();
  }
  const double standing_p = absl::GetFlag(FLAGS_standing_test);
  if (standing_p != 0) {
    if (!(standing_p > 0 && standing_p < 1)) {
      return absl::InvalidArgumentError(
          absl::StrCat("--standing_test must be in (0, 1), got ", standing_p));
    }
    for (const auto& [name, checkpoint] : models) {
      const std::string tested = absl::StrCat(name, "_standing");
      const int64_t zeroed =
          bevel::estimation::AddStandingTest(name, tested, standing_p, dof[name], &scoring.results);
      if (zeroed == 0 && scoring.results.front().covariances.count(name) == 0) continue;
      scoring.methods.push_back(tested);
      dof[tested] = dof[name];
      std::fprintf(stderr, "  %s: %lld of %zu velocities inside their %g ellipse of 0\n",
                   tested.c_str(), static_cast<long long>(zeroed), scoring.results.size(),
                   standing_p);
    }
    ex::EvaluateBothWays(config, &scoring);
  }
  std::string about = absl::StrCat("## The windows\n\n",
                                   ex::TrackerWindowSummaryText(split, scoring.windows.summary),
                                   "\n\n## The models\n\n");
  for (const auto& [name, checkpoint] : models) {
    absl::StrAppend(&about, "- ", name, ": ", checkpoint, "\n");
  }
  for (const auto& [name, path] : file_pairs) absl::StrAppend(&about, "- ", name, ": ", path, "\n");
  for (const auto& [name, path] : classical_pairs) {
    absl::StrAppend(&about, "- ", name, " (classical): ", path, "\n");
  }
  BEVEL_RETURN_IF_ERROR(ex::WriteScoredBothWays(
      scoring, config,
      absl::StrCat("bevel: every method on the ", grade.empty() ? "configured" : grade,
                   " grade's tracker output, ", split),
      staged.path(), about));
  BEVEL_RETURN_IF_ERROR(WriteTrustReports(scoring, config, dof, staged.path()));
  // Offline windows: every method against its online twin on the same boxes (a model's twin is
  // a method named <model>_online, e.g. the online refiner's file given as a tracking file).
  if (config.windows().num_future_frames() > 0) {
    BEVEL_ASSIGN_OR_RETURN(
        const std::string offline,
        ex::WriteOfflineReport(scoring.results, scoring.methods, ex::EvaluationOptions(config),
                               config.windows().num_frames(), config.windows().num_future_frames(),
                               staged.path()));
    std::printf("%s\n", offline.c_str());
  }
  BEVEL_RETURN_IF_ERROR(
      WritePairedWith(scoring, config, absl::GetFlag(FLAGS_pair_with), staged.path()));
  BEVEL_ASSIGN_OR_RETURN(
      const bevel::estimation::Report paper,
      ScorePaperWindows(*nusc, index, config, split, models, staged.path() + "/paper_windows"));
  std::vector<ex::NoiseRow> rows;
  for (const auto& [name, checkpoint] : models) rows.push_back({name, name});
  const std::string table = ex::NoiseTableMarkdown(
      rows, {{"paper-protocol windows", &paper},
             {absl::StrCat(grade, " tracker, paper filter"), &scoring.filtered_report},
             {absl::StrCat(grade, " tracker, every box"), &scoring.all_report}});
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(staged.path() + "/noise_table.md", table));
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  BEVEL_RETURN_IF_ERROR(ex::PrintReport(out));
  std::printf(
      "%s\nwrote %s: report.md (the paper's filter), all/ (every box), paper_windows/, "
      "noise_table.md, standing.md, calibration.md\n",
      table.c_str(), out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Scores models and the classical methods on a grade's tracker output.\n"
                     "Usage: tracker_output --models=NAME=CKPT[,...] [--grade=lidar] "
                     "[--config=FILE] [--split=S] [--out=DIR]");
  return bevel::ExitWith(Run());
}
