// Trains the residual model of an experiment config and writes the checkpoint.
//   bazel run //experiments:train -- --config=FILE --out=DIR [--resume]
// Data-parallel: the same command in every process, with torchrun's RANK, WORLD_SIZE,
// MASTER_ADDR, MASTER_PORT (and LOCAL_RANK, LOCAL_WORLD_SIZE) set, e.g. by
//   tools/launch.sh 2 -- bazel-bin/experiments/train --config=FILE --out=DIR
// Rank 0 owns DIR; rank r > 0 writes only its log, DIR.rank<r>.log (docs/distributed.md).
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/status_macros.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "learning/distributed.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto (default: experiments/configs/demo.textproto).");
ABSL_FLAG(std::string, out, "runs/train", "Run directory.");
ABSL_FLAG(bool, resume, false, "Continue from <out>/checkpoint.pt when it exists.");

namespace {

// A rank other than 0: the same config, data and windows as rank 0, nothing written but its
// log; rank 0's committed run directory is where it resumes from.
absl::Status RunWorker(const bevel::learning::DistributedEnv& env, const std::string& out) {
  namespace ex = bevel::experiments;
  BEVEL_RETURN_IF_ERROR(ex::LogToRankFile(out, env.rank));
  BEVEL_ASSIGN_OR_RETURN(
      ex::ExperimentConfig config,
      ex::LoadExperimentConfig(absl::GetFlag(FLAGS_config), "experiments/configs/demo.textproto"));
  BEVEL_ASSIGN_OR_RETURN(ex::DataAndWindows data, ex::LoadDataAndWindows(&config, env.timeout_s));
  // No run directory of its own: it writes nothing (TrainModel's worker path).
  BEVEL_ASSIGN_OR_RETURN(const bevel::learning::CheckpointMeta meta,
                         ex::TrainModel(*data.nusc, data.index, config, "",
                                        absl::GetFlag(FLAGS_resume), nullptr, env, out));
  std::fprintf(stderr, "rank %d: trained %d epochs\n", env.rank, meta.epochs_done());
  return absl::OkStatus();
}

absl::Status Run() {
  namespace ex = bevel::experiments;
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(const bevel::learning::DistributedEnv env,
                         bevel::learning::DistributedEnvFromEnvironment());
  if (!env.is_main()) return RunWorker(env, out);
  BEVEL_ASSIGN_OR_RETURN(ex::OpenedRun run, ex::OpenRun(absl::GetFlag(FLAGS_config),
                                                        "experiments/configs/demo.textproto", out));
  const std::string& dir = run.dir.path();  // committed to `out` when training has succeeded
  // Each epoch's checkpoint is committed: a killed run resumes (--resume) from the last one.
  BEVEL_ASSIGN_OR_RETURN(auto meta,
                         ex::TrainModel(
                             *run.nusc, run.index, run.config, dir, absl::GetFlag(FLAGS_resume),
                             [&run] { return run.dir.CommitAndContinue(); }, env));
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
