// Trains the residual model of an experiment config and writes the checkpoint.
//   bazel run //experiments:train -- --config=FILE --out=DIR [--resume]
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "tools/base/cli.h"
#include "tools/base/status_macros.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto (default: experiments/configs/demo.textproto).");
ABSL_FLAG(std::string, out, "runs/train", "Run directory.");
ABSL_FLAG(bool, resume, false, "Continue from <out>/checkpoint.pt when it exists.");

namespace {

absl::Status Run() {
  namespace ex = bevel::experiments;
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(ex::OpenedRun run, ex::OpenRun(absl::GetFlag(FLAGS_config),
                                                        "experiments/configs/demo.textproto", out));
  const std::string& dir = run.dir.path();  // committed to `out` when training has succeeded
  // Each epoch's checkpoint is committed: a killed run resumes (--resume) from the last one.
  BEVEL_ASSIGN_OR_RETURN(
      auto meta, ex::TrainModel(*run.nusc, run.index, run.config, dir, absl::GetFlag(FLAGS_resume),
                                [&run] { return run.dir.CommitAndContinue(); }));
  BEVEL_RETURN_IF_ERROR(ex::WriteFigures({}, {}, &meta, dir));
  BEVEL_RETURN_IF_ERROR(run.dir.Commit());
  std::printf(
      "trained %d epochs (%lld optimizer steps); wrote %s/checkpoint.pt and "
      "figures/loss.png\n",
      meta.epochs_done(), static_cast<long long>(meta.optimizer_steps()), out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Trains the residual velocity model.\n"
                     "Usage: train [--config=FILE] [--out=DIR] [--resume]");
  return bevel::ExitWith(Run());
}
