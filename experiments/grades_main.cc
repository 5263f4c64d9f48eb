// Each detector grade's tracker (datasets/synthetic SyntheticDetectorConfig.grade, and the paper
// grade) replayed through the online refiner of a checkpoint, no annotation read, then scored
// before and after by the devkit's detection metrics with a paired bootstrap over instances
// (experiments/grade_replay.h). Writes DIR/report.md, report.json, config.txt and each grade's
// files and metrics_summary.json, all or nothing. The benchmark runs the same on its test split.
//   bazel run //experiments:grades -- --dataroot=data/synthetic
//       --version=v1.0-synthetic-bench --split=test --checkpoint=FILE --out=DIR
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/nuscenes.h"
#include "experiments/grade_replay.h"

ABSL_FLAG(std::string, dataroot, "data/synthetic", "The dataroot.");
ABSL_FLAG(std::string, version, "v1.0-synthetic-bench", "The version under --dataroot.");
ABSL_FLAG(std::string, split, "test",
          "The scenes scored (the dataroot's splits.textproto first, then the official ones).");
ABSL_FLAG(std::string, checkpoint, "", "The model (required).");
ABSL_FLAG(std::string, grades, "lidar,camera,paper,default",
          "Comma-separated grades; 'default' is the detector with no grade.");
ABSL_FLAG(uint64_t, seed, 11, "The detectors' seed (SyntheticDetectorConfig.seed).");
ABSL_FLAG(int, threads, 2, "Threads for the refiner.");
ABSL_FLAG(int, bootstrap_resamples, 2000, "Bootstrap resamples (seed 1).");
ABSL_FLAG(std::string, out, "runs/grades", "Output directory; replaced whole on success.");
ABSL_FLAG(std::string, tune_split, "",
          "When set (e.g. val): per grade, the weight of a blend of the refined velocity with "
          "the tracker's own is tuned on this split's scenes (BlendWithTracker), then scored on "
          "--split beside the unblended refiner.");

namespace {

namespace ex = bevel::experiments;

absl::Status Run() {
  if (absl::GetFlag(FLAGS_checkpoint).empty()) {
    return absl::InvalidArgumentError("--checkpoint is required");
  }
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  const std::string checkpoint = bevel::ResolveUserPath(absl::GetFlag(FLAGS_checkpoint));
  std::vector<std::string> grades;
  for (absl::string_view g : absl::StrSplit(absl::GetFlag(FLAGS_grades), ',')) {
    grades.push_back(g == "default" ? "" : std::string(g));
  }
  BEVEL_ASSIGN_OR_RETURN(auto nusc, bevel::nuscenes::NuScenes::Load(
                                        bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot)),
                                        absl::GetFlag(FLAGS_version)));
  BEVEL_ASSIGN_OR_RETURN(const std::vector<std::string> scenes,
                         bevel::nuscenes::EvalSplitScenes(*nusc, absl::GetFlag(FLAGS_split)));
  // Replaced whole: never a directory with files of anyone else.
  BEVEL_RETURN_IF_ERROR(bevel::CheckOnlyOwnFiles(
      out,
      [](const std::string& name) {
        if (name == "report.md" || name == "report.json" || name == "config.txt") return true;
        for (const char* prefix : {"tracks_", "refined_tracks_", "metrics_"}) {
          if (absl::StartsWith(name, prefix) && absl::EndsWith(name, ".json")) return true;
        }
        return false;
      },
      "grades"));
  // Staged whole: a failure removes the staging copy and leaves --out as it was.
  BEVEL_ASSIGN_OR_RETURN(bevel::StagedDirectory staged, bevel::StagedDirectory::Begin(out, true));
  ex::GradeReplayOptions options;
  options.num_threads = absl::GetFlag(FLAGS_threads);
  options.bootstrap = {absl::GetFlag(FLAGS_bootstrap_resamples), 0.95, 1};
  options.out_dir = staged.path();
  options.progress = [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); };
  bevel::synthetic::SyntheticDetectorConfig detector;
  detector.set_seed(absl::GetFlag(FLAGS_seed));
  if (!absl::GetFlag(FLAGS_tune_split).empty()) {
    BEVEL_ASSIGN_OR_RETURN(options.tune_scenes, bevel::nuscenes::EvalSplitScenes(
                                                    *nusc, absl::GetFlag(FLAGS_tune_split)));
    options.tune_label = absl::GetFlag(FLAGS_tune_split);
  }
  BEVEL_ASSIGN_OR_RETURN(const std::vector<ex::DevkitComparison> rows,
                         ex::ReplayGrades(*nusc, grades, detector, checkpoint, scenes, options));
  const std::string md =
      absl::StrCat("# Detector grades through the online refiner\n\n`", checkpoint, "` on ",
                   absl::GetFlag(FLAGS_version), " split ", absl::GetFlag(FLAGS_split), " (",
                   scenes.size(), " scenes), detector seed ", absl::GetFlag(FLAGS_seed), "\n\n",
                   ex::DevkitComparisonMarkdown(rows));
  BEVEL_RETURN_IF_ERROR(ex::WriteComparisonReport(
      staged.path(), md, rows,
      absl::StrCat("dataroot: ", absl::GetFlag(FLAGS_dataroot),
                   "\nversion: ", absl::GetFlag(FLAGS_version),
                   "\nsplit: ", absl::GetFlag(FLAGS_split), "\ncheckpoint: ", checkpoint,
                   "\ngrades: ", absl::GetFlag(FLAGS_grades), "\nseed: ", absl::GetFlag(FLAGS_seed),
                   "\nbootstrap_resamples: ", absl::GetFlag(FLAGS_bootstrap_resamples), "\n")));
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  std::printf("%s\nwrote %s\n", md.c_str(), out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Replays each detector grade's tracker through the online refiner and scores "
                     "it with the devkit's detection metrics.\nUsage: grades --checkpoint=FILE "
                     "[--dataroot=D --version=V --split=NAME --out=DIR]");
  return bevel::ExitWith(Run());
}
