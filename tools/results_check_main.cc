// Checks a nuScenes detection or tracking results file.
//   bazel run //tools:results_check -- --results=FILE [--dataroot=D --version=V]
#include <cstdio>
#include <map>
#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "tools/base/cli.h"
#include "tools/base/status_macros.h"

ABSL_FLAG(std::string, results, "", "The results file (required).");
ABSL_FLAG(std::string, dataroot, "", "A dataroot, to check the samples against.");
ABSL_FLAG(std::string, version, "v1.0-trainval", "The version under --dataroot.");

namespace {

absl::Status Run() {
  if (absl::GetFlag(FLAGS_results).empty())
    return absl::InvalidArgumentError("--results is required");
  BEVEL_ASSIGN_OR_RETURN(auto results, bevel::nuscenes::ReadResults(
                                           bevel::ResolveUserPath(absl::GetFlag(FLAGS_results))));
  std::unique_ptr<bevel::nuscenes::NuScenes> nusc;
  if (!absl::GetFlag(FLAGS_dataroot).empty()) {
    BEVEL_ASSIGN_OR_RETURN(
        nusc, bevel::nuscenes::NuScenes::Load(bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot)),
                                              absl::GetFlag(FLAGS_version)));
  }
  std::map<std::string, size_t> per_class;
  for (const auto& [sample, boxes] : results.boxes) {
    for (const auto& b : boxes) ++per_class[b.name];
  }
  std::printf("%s results: %zu samples, %zu boxes\n", results.tracking ? "tracking" : "detection",
              results.samples.size(), results.num_boxes());
  for (const auto& [name, n] : per_class) std::printf("  %-22s %zu\n", name.c_str(), n);
  const auto problems = bevel::nuscenes::ValidateResults(results, nusc.get());
  for (const std::string& p : problems) std::printf("problem: %s\n", p.c_str());
  if (!problems.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(problems.size(), " problems found"));
  }
  std::printf("no problems found\n");
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Validates a nuScenes results file and prints boxes per class.\n"
                     "Usage: results_check --results=FILE [--dataroot=D --version=V]");
  return bevel::ExitWith(Run());
}
