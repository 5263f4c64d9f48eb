// Two results files of the same boxes with other velocities (a tracker's and the refiner's)
// scored by the devkit per class on a split's scenes, with the paired difference of their
// velocity errors and its 95 % intervals over instances and over scenes
// (experiments/devkit_score.h), one row per class. Reads annotations only to score. Writes
// DIR/report.md, report.json and config.txt, all or nothing.
//   bazel run //experiments:compare_results -- --dataroot=data/synthetic
//       --version=v1.0-synthetic-bench --split=test --before=tracks.json
//       --after=refined.json --out=DIR
#include <algorithm>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "experiments/devkit_score.h"

ABSL_FLAG(std::string, dataroot, "data/synthetic", "The dataroot.");
ABSL_FLAG(std::string, version, "v1.0-synthetic-bench", "The version under --dataroot.");
ABSL_FLAG(std::string, split, "test",
          "The scenes scored (the dataroot's splits.textproto first, then the official ones).");
ABSL_FLAG(std::string, before, "", "The first results file, e.g. a tracker's (required).");
ABSL_FLAG(std::string, after, "",
          "The second results file: the same boxes, e.g. the refiner's (required).");
ABSL_FLAG(std::string, classes,
          "car,truck,bus,trailer,construction_vehicle,pedestrian,motorcycle,bicycle",
          "Comma-separated devkit classes, one row each (the classes whose velocity mAVE "
          "averages by default).");
ABSL_FLAG(int, bootstrap_resamples, 2000, "Bootstrap resamples (seed 1).");
ABSL_FLAG(std::string, out, "runs/compare", "Output directory; replaced whole on success.");

namespace {

namespace ex = bevel::experiments;
namespace nu = bevel::nuscenes;

absl::Status Run() {
  for (const auto& [flag, value] : {std::pair{"--before", absl::GetFlag(FLAGS_before)},
                                    std::pair{"--after", absl::GetFlag(FLAGS_after)}}) {
    if (value.empty()) return absl::InvalidArgumentError(absl::StrCat(flag, " is required"));
  }
  std::vector<std::string> classes = absl::StrSplit(absl::GetFlag(FLAGS_classes), ',');
  for (const std::string& name : classes) {
    const std::vector<std::string>& all = nu::DetectionClasses();
    if (std::find(all.begin(), all.end(), name) == all.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--classes: '", name, "' is not one of the devkit's detection classes"));
    }
  }
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(const nu::Results before,
                         nu::ReadResults(bevel::ResolveUserPath(absl::GetFlag(FLAGS_before))));
  BEVEL_ASSIGN_OR_RETURN(const nu::Results after,
                         nu::ReadResults(bevel::ResolveUserPath(absl::GetFlag(FLAGS_after))));
  BEVEL_ASSIGN_OR_RETURN(auto nusc,
                         nu::NuScenes::Load(bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot)),
                                            absl::GetFlag(FLAGS_version)));
  BEVEL_ASSIGN_OR_RETURN(const std::vector<std::string> scenes,
                         nu::EvalSplitScenes(*nusc, absl::GetFlag(FLAGS_split)));
  // Replaced whole: never a directory with files of anyone else.
  BEVEL_RETURN_IF_ERROR(bevel::CheckOnlyOwnFiles(
      out,
      [](const std::string& name) {
        return name == "report.md" || name == "report.json" || name == "config.txt";
      },
      "compare_results"));
  BEVEL_ASSIGN_OR_RETURN(bevel::StagedDirectory staged, bevel::StagedDirectory::Begin(out, true));
  const bevel::estimation::BootstrapConfig bootstrap{absl::GetFlag(FLAGS_bootstrap_resamples), 0.95,
                                                     1};
  std::vector<ex::DevkitComparison> rows;
  for (const std::string& name : classes) {
    BEVEL_ASSIGN_OR_RETURN(rows.emplace_back(), ex::CompareWithDevkit(*nusc, before, after, nullptr,
                                                                      scenes, name, bootstrap));
    rows.back().label = name;
    std::fprintf(stderr, "%s: %lld pairs of %lld instances\n", name.c_str(),
                 static_cast<long long>(rows.back().pairs),
                 static_cast<long long>(rows.back().instances));
  }
  const std::string md = absl::StrCat(
      "# Per class: `", absl::GetFlag(FLAGS_before), "` against `", absl::GetFlag(FLAGS_after),
      "`\n\n", absl::GetFlag(FLAGS_version), " split ", absl::GetFlag(FLAGS_split), " (",
      scenes.size(), " scenes); each row's AVE is its class's, mAVE and NDS the files' own\n\n",
      ex::DevkitComparisonMarkdown(rows), "\n## By true attribute\n\n",
      ex::AttributeTableMarkdown(rows));
  BEVEL_RETURN_IF_ERROR(ex::WriteComparisonReport(
      staged.path(), md, rows,
      absl::StrCat(
          "dataroot: ", absl::GetFlag(FLAGS_dataroot), "\nversion: ", absl::GetFlag(FLAGS_version),
          "\nsplit: ", absl::GetFlag(FLAGS_split), "\nbefore: ", absl::GetFlag(FLAGS_before),
          "\nafter: ", absl::GetFlag(FLAGS_after), "\nclasses: ", absl::GetFlag(FLAGS_classes),
          "\nbootstrap_resamples: ", absl::GetFlag(FLAGS_bootstrap_resamples), "\n")));
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  std::printf("%s\nwrote %s\n", md.c_str(), out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Scores two results files per class with paired velocity intervals.\n"
                     "Usage: compare_results --before=FILE --after=FILE [--split=test] "
                     "[--classes=car,...] --out=DIR");
  return bevel::ExitWith(Run());
}
