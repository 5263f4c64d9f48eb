// The README's main command: the end-to-end pipeline on the built-in synthetic dataset.
//   bazel run //experiments:demo [-- --out=runs/demo] [--config=FILE]
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/windows.h"
#include "experiments/pipeline.h"
#include "tools/base/cli.h"
#include "tools/base/file.h"
#include "tools/base/status_macros.h"
#include "tools/base/textproto.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto (default: "
          "experiments/configs/demo.textproto).");
ABSL_FLAG(std::string, out, "runs/demo",
          "Run directory (relative paths are taken from where "
          "`bazel run` was started).");

namespace {

absl::Status Run() {
  BEVEL_ASSIGN_OR_RETURN(bevel::experiments::ExperimentConfig config,
                         bevel::experiments::LoadExperimentConfig(
                             absl::GetFlag(FLAGS_config), "experiments/configs/demo.textproto"));
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(out));
  BEVEL_RETURN_IF_ERROR(bevel::WriteTextProto(absl::StrCat(out, "/config.textproto"), config));

  std::fprintf(stderr, "[1/2] data: %s/%s\n", config.data().dataroot().c_str(),
               config.data().version().c_str());
  BEVEL_ASSIGN_OR_RETURN(auto nusc, bevel::experiments::LoadData(config.data()));
  std::fprintf(stderr, "[2/2] windows\n");
  BEVEL_ASSIGN_OR_RETURN(bevel::nuscenes::WindowIndex index,
                         bevel::experiments::PrepareWindows(*nusc, &config, out));
  std::printf("%s\n", bevel::nuscenes::WindowSummaryText(index).c_str());
  std::printf("run directory: %s (config.textproto, windows.pb, windows_summary.txt)\n",
              out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Runs bevel end to end on the built-in synthetic dataset.\n"
                     "Usage: demo [--out=runs/demo] [--config=FILE]");
  return bevel::ExitWith(Run());
}
