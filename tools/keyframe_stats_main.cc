// Holds LIDAR_TOP files against each other, statistic by statistic (see
// datasets/synthetic/keyframe_stats.h): typically the real keyframe in shared/fixtures against
// the keyframes of a synthetic dataroot.
//
//   bazel run //tools:keyframe_stats --
//       --real=../shared/fixtures/nuscenes-real/<file>.pcd.bin
//       --keyframes=data/synthetic/samples/LIDAR_TOP --prefix=synthetic-mini-
// (one command line).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/status_macros.h"
#include "datasets/synthetic/keyframe_stats.h"

ABSL_FLAG(std::string, real, "", "A real LIDAR_TOP .pcd.bin (the first column).");
ABSL_FLAG(std::string, keyframes, "",
          "A folder of .pcd.bin keyframes (a dataroot's samples/LIDAR_TOP): their mean, and the "
          "middle one alone.");
ABSL_FLAG(std::string, prefix, "", "Only keyframes whose file name starts with this.");

namespace {

absl::Status Run() {
  std::vector<std::pair<std::string, bevel::synthetic::KeyframeStats>> columns;
  if (!absl::GetFlag(FLAGS_real).empty()) {
    BEVEL_ASSIGN_OR_RETURN(auto real, bevel::synthetic::ComputeKeyframeStats(
                                          bevel::ResolveUserPath(absl::GetFlag(FLAGS_real))));
    columns.push_back({"real", real});
  }
  if (!absl::GetFlag(FLAGS_keyframes).empty()) {
    const std::string dir = bevel::ResolveUserPath(absl::GetFlag(FLAGS_keyframes));
    std::error_code error;
    std::vector<std::string> files;
    for (const auto& entry : std::filesystem::directory_iterator(dir, error)) {
      const std::string name = entry.path().filename().string();
      if (absl::StartsWith(name, absl::GetFlag(FLAGS_prefix)) && absl::EndsWith(name, ".pcd.bin")) {
        files.push_back(entry.path().string());
      }
    }
    if (error) return absl::NotFoundError(absl::StrCat(dir, ": ", error.message()));
    if (files.empty()) {
      return absl::NotFoundError(
          absl::StrCat(dir, ": no .pcd.bin starting with '", absl::GetFlag(FLAGS_prefix), "'"));
    }
    std::sort(files.begin(), files.end());
    std::vector<bevel::synthetic::KeyframeStats> all;
    for (size_t i = 0; i < files.size(); ++i) {
      BEVEL_ASSIGN_OR_RETURN(auto s, bevel::synthetic::ComputeKeyframeStats(files[i]));
      all.push_back(std::move(s));
      if ((i + 1) % 50 == 0) std::fprintf(stderr, "%zu of %zu keyframes\n", i + 1, files.size());
    }
    columns.push_back(
        {absl::StrCat("mean of ", files.size(), " keyframes"), bevel::synthetic::MeanStats(all)});
    columns.push_back({"one keyframe (the middle file)", all[all.size() / 2]});
  }
  if (columns.empty()) return absl::InvalidArgumentError("give --real, --keyframes or both");
  std::printf("%s", bevel::synthetic::KeyframeStatsTable(columns).c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Statistics of LIDAR_TOP keyframes (ground fraction, ranges, points per "
                     "ring, intensity), side by side.\n"
                     "Usage: keyframe_stats [--real=FILE] [--keyframes=DIR [--prefix=P]]");
  return bevel::ExitWith(Run());
}
