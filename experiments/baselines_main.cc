// The classical baselines on the held-out windows, with the same noisy boxes for every method.
//   bazel run //experiments:baselines -- [--config=FILE] [--dataroot=D --version=V] --out=DIR
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/windows.h"
#include "experiments/offline_report.h"
#include "experiments/pipeline.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto (default: "
          "experiments/configs/demo.textproto: the synthetic mini dataset).");
ABSL_FLAG(std::string, dataroot, "", "Overrides the config's dataroot.");
ABSL_FLAG(std::string, version, "", "Overrides the config's version.");
ABSL_FLAG(std::string, out, "runs/baselines", "Run directory.");

namespace {

absl::Status Run() {
  // --dataroot and --version are part of the run's config, recorded and compared as such.
  auto data_flags = [](bevel::experiments::ExperimentConfig* config) {
    if (!absl::GetFlag(FLAGS_dataroot).empty()) {
      config->mutable_data()->set_dataroot(bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot)));
      config->mutable_data()->set_synthetic_preset("");
    }
    if (!absl::GetFlag(FLAGS_version).empty()) {
      config->mutable_data()->set_version(absl::GetFlag(FLAGS_version));
    }
  };
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(
      bevel::experiments::OpenedRun run,
      bevel::experiments::OpenRun(absl::GetFlag(FLAGS_config), "experiments/configs/demo.textproto",
                                  out, data_flags));
  auto& [config, nusc, index, staged] = run;
  const std::string& dir = staged.path();  // committed to `out` when the step has succeeded
  const std::string& split = bevel::experiments::FinalSplit(config);
  BEVEL_ASSIGN_OR_RETURN(auto windows,
                         bevel::experiments::ResolveSplit(*nusc, index, config, split));
  BEVEL_ASSIGN_OR_RETURN(auto results,
                         bevel::experiments::EvaluateBaselines(*nusc, windows, config));
  if (results.empty()) {
    return absl::FailedPreconditionError(absl::StrCat("no windows in split '", split,
                                                      "'; the windows built:\n",
                                                      bevel::nuscenes::WindowSummaryText(index)));
  }
  const std::vector<std::string> methods = bevel::experiments::BaselineNames(config);
  BEVEL_RETURN_IF_ERROR(bevel::experiments::WriteReports(
      bevel::experiments::EvaluateMethods(results, methods, config), results, config,
      absl::StrCat("Baselines on ", config.data().version(), " ", split), dir));
  const int future = config.windows().num_future_frames();
  if (future > 0) {
    // Offline windows: every method against itself on the window cut at its target.
    BEVEL_ASSIGN_OR_RETURN(const std::string md,
                           bevel::experiments::WriteOfflineReport(
                               results, methods, bevel::experiments::EvaluationOptions(config),
                               config.windows().num_frames(), future, dir));
    std::printf("%s\n", md.c_str());
  }
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  BEVEL_RETURN_IF_ERROR(bevel::experiments::PrintReport(out));
  std::printf("wrote %s: report.md, report.json, windows.csv, config.textproto%s\n", out.c_str(),
              future > 0 ? ", offline.md" : "");
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Runs FD, Kalman + RTS and the Ceres fits on the held-out windows.\n"
                     "Usage: baselines [--config=FILE] [--dataroot=D --version=V] [--out=DIR]");
  return bevel::ExitWith(Run());
}
