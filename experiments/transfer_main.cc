// The detector-transfer diagnostic for a dataroot, a checkpoint and a results file.
//   bazel run //experiments:transfer -- --config=FILE
//       --checkpoint=runs/demo/checkpoint.pt --results=detections.json --out=DIR
// Without --results, the built-in synthetic detector's file is written and used.
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/results.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "experiments/detector_transfer.h"
#include "experiments/pipeline.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto (default: experiments/configs/demo.textproto).");
ABSL_FLAG(std::string, checkpoint, "runs/demo/checkpoint.pt", "The pretrained model.");
ABSL_FLAG(std::string, results, "",
          "A nuScenes detection or tracking results file (default: the synthetic detector's).");
ABSL_FLAG(std::string, out, "runs/transfer", "Run directory.");

namespace {

absl::Status Run() {
  namespace ex = bevel::experiments;
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(ex::OpenedRun run, ex::OpenRun(absl::GetFlag(FLAGS_config),
                                                        "experiments/configs/demo.textproto", out));
  auto& [config, nusc, index, staged] = run;
  const std::string& dir = staged.path();  // committed to `out` when the step has succeeded
  bevel::nuscenes::Results results;
  if (absl::GetFlag(FLAGS_results).empty()) {
    BEVEL_ASSIGN_OR_RETURN(results, bevel::synthetic::SyntheticDetections(
                                        *nusc, config.transfer().synthetic_detector()));
    BEVEL_RETURN_IF_ERROR(
        bevel::nuscenes::WriteResults(absl::StrCat(dir, "/detections.json"), results));
  } else {
    BEVEL_ASSIGN_OR_RETURN(results, bevel::nuscenes::ReadResults(
                                        bevel::ResolveUserPath(absl::GetFlag(FLAGS_results))));
  }
  for (const std::string& problem : bevel::nuscenes::ValidateResults(results, nusc.get())) {
    std::fprintf(stderr, "results: %s\n", problem.c_str());
  }
  BEVEL_ASSIGN_OR_RETURN(auto windows,
                         ex::ResolveSplit(*nusc, index, config, ex::FinalSplit(config)));
  BEVEL_ASSIGN_OR_RETURN(
      const ex::ModelOnWindows model,
      ex::LoadModelOnWindows(*nusc, bevel::ResolveUserPath(absl::GetFlag(FLAGS_checkpoint)),
                             windows, ex::Threads(config)));
  BEVEL_ASSIGN_OR_RETURN(auto rows, ex::RunTransfer(*nusc, config, model, windows, results, dir));
  const std::string md = ex::TransferMarkdown(rows);
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(absl::StrCat(dir, "/report.md"), md));
  BEVEL_RETURN_IF_ERROR(bevel::WriteJsonAtomically(
      absl::StrCat(dir, "/report.json"), bevel::Json{{"transfer", ex::TransferJson(rows)}}));
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  std::printf("%s\nwrote %s: report.md, report.json, refined_results.json\n", md.c_str(),
              out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Detector transfer: matched windows, frozen-encoder fine-tuning, a refined "
                     "results file.\n"
                     "Usage: transfer [--config=FILE] [--checkpoint=FILE] [--results=FILE] "
                     "[--out=DIR]");
  return bevel::ExitWith(Run());
}
