// Writes the synthetic nuScenes-format dataroot (see datasets/synthetic/generator.h).
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"

ABSL_FLAG(std::string, preset, "tiny",
          "tiny (tests, seconds), mini (the demo, 10 scenes of 20 s) "
          "or trainval-tables (850 scenes of tables, no point files).");
ABSL_FLAG(uint64_t, seed, 1, "World seed: the same seed gives byte-identical files.");
ABSL_FLAG(std::string, out, "data/synthetic",
          "Dataroot to write (relative paths are taken from "
          "where `bazel run` was started).");
ABSL_FLAG(std::string, config, "",
          "Optional SyntheticConfig text proto whose fields override "
          "the preset's.");
ABSL_FLAG(int32_t, threads, 2, "Worker threads (the output does not depend on it).");

namespace {

absl::Status Run() {
  BEVEL_ASSIGN_OR_RETURN(
      bevel::synthetic::SyntheticConfig config,
      bevel::synthetic::PresetConfig(absl::GetFlag(FLAGS_preset), absl::GetFlag(FLAGS_seed)));
  if (!absl::GetFlag(FLAGS_config).empty()) {
    bevel::synthetic::SyntheticConfig overrides;
    BEVEL_RETURN_IF_ERROR(
        bevel::LoadTextProto(bevel::ResolveUserPath(absl::GetFlag(FLAGS_config)), &overrides));
    config.MergeFrom(overrides);
  }
  config.set_num_threads(absl::GetFlag(FLAGS_threads));
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  std::fprintf(stderr, "make_synthetic_nuscenes: %s, seed %llu, %d scenes -> %s\n",
               config.preset().c_str(), static_cast<unsigned long long>(config.seed()),
               config.num_scenes(), out.c_str());
  BEVEL_ASSIGN_OR_RETURN(
      bevel::synthetic::GenerationReport report,
      bevel::synthetic::GenerateDataset(config, out, [](int done, int total, const std::string& s) {
        std::fprintf(stderr, "  [%d/%d] %s\n", done, total, s.c_str());
      }));
  std::printf(
      "wrote %s/%s: %lld samples, %lld sample_data, %lld annotations, %.1f M lidar "
      "points (%.1f M rays)\n",
      out.c_str(), report.version.c_str(), static_cast<long long>(report.samples),
      static_cast<long long>(report.sample_data), static_cast<long long>(report.annotations),
      1e-6 * report.lidar_points, 1e-6 * report.rays);
  std::printf("%-24s %8s %8s %8s  (instances)\n", "category", "train", "val", "test");
  for (const auto& [category, n] : report.instances_per_category) {
    std::printf("%-24s %8lld %8lld %8lld\n", category.c_str(), static_cast<long long>(n[0]),
                static_cast<long long>(n[1]), static_cast<long long>(n[2]));
  }
  if (report.removed_point_files > 0) {
    std::printf("removed %lld point files of an earlier generation of preset %s\n",
                static_cast<long long>(report.removed_point_files), config.preset().c_str());
  }
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Writes a synthetic nuScenes-format dataroot with a simulated LIDAR_TOP.\n"
                     "Usage: make_synthetic_nuscenes --preset=tiny|mini|trainval-tables "
                     "[--seed=N] [--out=DIR]");
  return bevel::ExitWith(Run());
}
