// Prepares an experiment: data (generated when synthetic and absent), the window index with
// its summary, and the training split's normalization statistics; `train --out=<the same DIR>`
// reads the index and the statistics from there.
//   bazel run //experiments:prepare -- --config=FILE --out=DIR
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/windows.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "learning/window_dataset.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto (default: experiments/configs/demo.textproto).");
ABSL_FLAG(std::string, out, "runs/prepare", "Run directory.");
ABSL_FLAG(int32_t, shard, 0, "With --num_shards > 1: this machine's shard, 0..num_shards-1.");
ABSL_FLAG(int32_t, num_shards, 1,
          "Sharded preparation: fill only this shard's part of the BEV cache "
          "(input.bev_cache_dir, shared by the shards) and write nothing else; then run "
          "prepare once without it, which reads the cache. Files are identical to an "
          "unsharded run's.");

namespace {

// One shard of the training keyframes' BEV cache: no run directory, nothing else written.
absl::Status RunShard(int shard, int num_shards) {
  namespace ex = bevel::experiments;
  BEVEL_ASSIGN_OR_RETURN(
      ex::ExperimentConfig config,
      ex::LoadExperimentConfig(absl::GetFlag(FLAGS_config), "experiments/configs/demo.textproto"));
  BEVEL_ASSIGN_OR_RETURN(ex::DataAndWindows data, ex::LoadDataAndWindows(&config, 0));
  BEVEL_ASSIGN_OR_RETURN(
      const auto counts,
      bevel::learning::WindowDataset::FillBevCache(
          *data.nusc, ex::WindowsOf(data.index, config.train_split()), config.input(),
          config.model(), shard, num_shards, ex::Threads(config), [&](size_t done, size_t total) {
            std::fprintf(stderr, "  shard %d: %zu/%zu keyframes\n", shard, done, total);
          }));
  std::printf("shard %d of %d: %zu of the %zu training keyframes' BEVs are in %s\n", shard,
              num_shards, counts.first, counts.second, config.input().bev_cache_dir().c_str());
  return absl::OkStatus();
}

absl::Status Run() {
  namespace ex = bevel::experiments;
  if (absl::GetFlag(FLAGS_num_shards) > 1 || absl::GetFlag(FLAGS_shard) != 0) {
    return RunShard(absl::GetFlag(FLAGS_shard), absl::GetFlag(FLAGS_num_shards));
  }
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(ex::OpenedRun run, ex::OpenRun(absl::GetFlag(FLAGS_config),
                                                        "experiments/configs/demo.textproto", out));
  auto& [config, nusc, index, staged] = run;
  const std::string& dir = staged.path();  // committed to `out` when the step has succeeded
  std::printf("%s\n", bevel::nuscenes::WindowSummaryText(index).c_str());
  BEVEL_ASSIGN_OR_RETURN(
      auto train, bevel::learning::WindowDataset::Build(
                      *nusc, ex::WindowsOf(index, config.train_split()), config.input(),
                      config.model(), ex::Threads(config), [](size_t done, size_t total) {
                        std::fprintf(stderr, "  %zu/%zu keyframes rasterized\n", done, total);
                      }));
  // The statistics train reads from this directory (the same training noise draw it would use).
  BEVEL_ASSIGN_OR_RETURN(const auto normalization, ex::TrainingNormalization(*train, config));
  BEVEL_RETURN_IF_ERROR(ex::WriteNormalization(dir, normalization, config));
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  std::printf(
      "wrote %s: config.textproto, windows.pb, windows_summary.txt, "
      "normalization.textproto (%zu training keyframes, %zu windows)\n",
      out.c_str(), train->keyframes().size(), train->size());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Builds an experiment's windows and normalization statistics.\n"
                     "Usage: prepare [--config=FILE] [--out=DIR] [--shard=I --num_shards=N]");
  return bevel::ExitWith(Run());
}
