// Exports box velocities, multi-sweep point clouds and camera visibility for Python users and
// for cross-checking against the devkit (see datasets/nuscenes/export.h for the files).
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "base/cli.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/export.h"
#include "datasets/nuscenes/nuscenes.h"

ABSL_FLAG(std::string, dataroot, "", "nuScenes dataroot (the folder holding <version>/).");
ABSL_FLAG(std::string, version, "v1.0-mini",
          "Table folder under the dataroot, e.g. "
          "v1.0-trainval or v1.0-synthetic-mini.");
ABSL_FLAG(std::string, out, "", "Output directory.");
ABSL_FLAG(int32_t, samples, 10,
          "Keyframes to export point clouds and visibility for: the first "
          "N by scene name, then timestamp (-1: all).");
ABSL_FLAG(int32_t, nsweeps, 10,
          "Sweeps per keyframe, the keyframe included (the devkit's "
          "nsweeps).");

namespace {

absl::Status Run() {
  if (absl::GetFlag(FLAGS_dataroot).empty() || absl::GetFlag(FLAGS_out).empty()) {
    return absl::InvalidArgumentError("--dataroot and --out are required (see --help)");
  }
  const std::string dataroot = bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot));
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  bevel::nuscenes::LoadOptions load;
  load.verbose = true;
  BEVEL_ASSIGN_OR_RETURN(
      auto nusc, bevel::nuscenes::NuScenes::Load(dataroot, absl::GetFlag(FLAGS_version), load));
  bevel::nuscenes::ExportOptions options;
  options.samples = absl::GetFlag(FLAGS_samples);
  options.nsweeps = absl::GetFlag(FLAGS_nsweeps);
  BEVEL_ASSIGN_OR_RETURN(
      bevel::nuscenes::ExportSummary s,
      bevel::nuscenes::ExportForPython(*nusc, options, out, [](int done, int total) {
        std::fprintf(stderr, "\r  multisweep %d/%d", done, total);
        if (done == total) std::fprintf(stderr, "\n");
      }));
  std::printf(
      "wrote %s: velocities.csv (%lld annotations, %lld NaN), multisweep/ (%d keyframes, "
      "%lld points), visibility.csv (%lld rows)\n",
      out.c_str(), static_cast<long long>(s.annotations), static_cast<long long>(s.nan_velocities),
      s.samples, static_cast<long long>(s.points), static_cast<long long>(s.visibility_rows));
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Exports nuScenes labels, multi-sweep clouds and visibility as CSV and .npy.\n"
                     "Usage: nuscenes_export --dataroot=D --version=V --out=DIR [--samples=N] "
                     "[--nsweeps=10]");
  return bevel::ExitWith(Run());
}
