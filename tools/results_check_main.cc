// Checks a nuScenes detection or tracking results file as the official devkit's loader does:
// prints its errors and its warnings (what the devkit accepts but is not JSON or scores badly),
// each naming the file, the sample token, the box index and the field. Exits non-zero only on
// errors.
//   bazel run //tools:results_check -- --results=FILE [--dataroot=D --version=V]
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"

ABSL_FLAG(std::string, results, "", "The results file (required).");
ABSL_FLAG(std::string, dataroot, "", "A dataroot, to check the samples against.");
ABSL_FLAG(std::string, version, "v1.0-trainval", "The version under --dataroot.");

namespace {

void PrintWarnings(const std::vector<std::string>& warnings) {
  for (const std::string& w : warnings) std::printf("warning: %s\n", w.c_str());
}

absl::Status Run() {
  if (absl::GetFlag(FLAGS_results).empty())
    return absl::InvalidArgumentError("--results is required");
  std::vector<std::string> warnings;
  absl::StatusOr<bevel::nuscenes::Results> read =
      bevel::nuscenes::ReadResults(bevel::ResolveUserPath(absl::GetFlag(FLAGS_results)), &warnings);
  if (!read.ok()) {
    PrintWarnings(warnings);
    std::printf("error: %s\n", std::string(read.status().message()).c_str());
    return absl::InvalidArgumentError("1 error found");
  }
  const bevel::nuscenes::Results& results = *read;
  std::unique_ptr<bevel::nuscenes::NuScenes> nusc;
  if (!absl::GetFlag(FLAGS_dataroot).empty()) {
    // The samples are what a results file is checked against: no annotation is needed (a test
    // split has none).
    bevel::nuscenes::LoadOptions load;
    load.annotations = false;
    BEVEL_ASSIGN_OR_RETURN(
        nusc, bevel::nuscenes::NuScenes::Load(bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot)),
                                              absl::GetFlag(FLAGS_version), load));
  }
  std::map<std::string, size_t> per_class;
  for (const auto& [sample, boxes] : results.boxes) {
    for (const auto& b : boxes) ++per_class[b.name];
  }
  std::printf("%s results: %zu samples, %zu boxes\n", results.tracking ? "tracking" : "detection",
              results.samples.size(), results.num_boxes());
  for (const auto& [name, n] : per_class) std::printf("  %-22s %zu\n", name.c_str(), n);
  const std::vector<std::string> errors =
      bevel::nuscenes::ValidateResults(results, nusc.get(), nullptr, &warnings);
  PrintWarnings(warnings);
  for (const std::string& e : errors) std::printf("error: %s\n", e.c_str());
  std::printf("%zu errors, %zu warnings\n", errors.size(), warnings.size());
  if (!errors.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(errors.size(), " errors found"));
  }
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Validates a nuScenes results file and prints boxes per class.\n"
                     "Usage: results_check --results=FILE [--dataroot=D --version=V]");
  return bevel::ExitWith(Run());
}
