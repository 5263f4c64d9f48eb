// A tracking results file through a constant-velocity Kalman tracker that fuses each box's
// refined velocity as a measurement with its covariance (experiments/track_fusion.h): the
// velocities of a file refined by a covariance model (refine_tracks, whose boxes carry
// "velocity_covariance"), as a tracker that trusts them as far as they say would carry them.
// Reads no annotation.
//   bazel run //tools:fuse_tracks -- --dataroot=D --version=V --tracking=refined.json
//       --out=fused.json
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "estimation/estimators.h"
#include "experiments/track_fusion.h"

ABSL_FLAG(std::string, dataroot, "", "The dataroot (required).");
ABSL_FLAG(std::string, version, "v1.0-trainval", "The version under --dataroot.");
ABSL_FLAG(std::string, tracking, "", "The tracking results file to fuse (required).");
ABSL_FLAG(std::string, out, "", "The fused tracking results file to write (required).");
ABSL_FLAG(std::string, tracking_names, "",
          "Comma-separated tracking classes to fuse (default: every one); others are copied.");
ABSL_FLAG(double, sigma_a_mps2, -1,
          "The tracker's process noise, m/s^2 (default: EstimatorConfig's tuned_sigma_a_mps2, "
          "kalman_rts_tuned's, tuned on the benchmark's val split).");
ABSL_FLAG(double, centre_noise_scale, 1.0,
          "Scales the centres' measurement covariance (kalman_rts's); tune it on val per grade.");
ABSL_FLAG(bool, centres_only, false,
          "Ignore the boxes' velocities: the same tracker on the centres alone, for comparison.");
ABSL_FLAG(bool, offline, false,
          "With --centres_only: Kalman + RTS over each whole track (its past and future), the "
          "offline classical rival of refine_tracks --offline.");

namespace {

absl::Status Run() {
  for (const auto& [flag, value] :
       std::vector<std::pair<std::string, std::string>>{{"dataroot", absl::GetFlag(FLAGS_dataroot)},
                                                        {"tracking", absl::GetFlag(FLAGS_tracking)},
                                                        {"out", absl::GetFlag(FLAGS_out)}}) {
    if (value.empty()) return absl::InvalidArgumentError(absl::StrCat("--", flag, " is required"));
  }
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  const std::string tracking_path = bevel::ResolveUserPath(absl::GetFlag(FLAGS_tracking));
  BEVEL_RETURN_IF_ERROR(bevel::CheckDistinctPaths({{"--tracking", tracking_path}, {"--out", out}}));
  bevel::estimation::EstimatorConfig estimators;
  BEVEL_RETURN_IF_ERROR(bevel::estimation::ResolveEstimatorConfig(&estimators));
  auto positive = [](const char* flag, double value) {
    return value > 0 && std::isfinite(value)
               ? absl::OkStatus()
               : absl::InvalidArgumentError(
                     absl::StrCat("--", flag, " must be finite and > 0, got ", value));
  };
  const double sigma_a = absl::GetFlag(FLAGS_sigma_a_mps2) < 0 ? estimators.tuned_sigma_a_mps2()
                                                               : absl::GetFlag(FLAGS_sigma_a_mps2);
  BEVEL_RETURN_IF_ERROR(positive("sigma_a_mps2", sigma_a));
  estimators.set_sigma_a_mps2(sigma_a);
  const double centre_noise_scale = absl::GetFlag(FLAGS_centre_noise_scale);
  BEVEL_RETURN_IF_ERROR(positive("centre_noise_scale", centre_noise_scale));
  bevel::nuscenes::LoadOptions load;
  load.annotations = false;  // provably no ground truth
  BEVEL_ASSIGN_OR_RETURN(const auto nusc, bevel::nuscenes::NuScenes::Load(
                                              bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot)),
                                              absl::GetFlag(FLAGS_version), load));
  BEVEL_ASSIGN_OR_RETURN(const bevel::nuscenes::Results tracking,
                         bevel::nuscenes::ReadCheckedResults(tracking_path, *nusc));
  bevel::experiments::FusionOptions options;
  options.use_velocities = !absl::GetFlag(FLAGS_centres_only);
  options.smooth = absl::GetFlag(FLAGS_offline);
  if (options.smooth && options.use_velocities) {
    return absl::InvalidArgumentError("--offline smooths the centres only: add --centres_only");
  }
  options.centre_noise_scale = centre_noise_scale;
  options.tracking_names =
      absl::StrSplit(absl::GetFlag(FLAGS_tracking_names), ',', absl::SkipEmpty());
  bevel::experiments::FusionSummary summary;
  BEVEL_ASSIGN_OR_RETURN(
      const bevel::nuscenes::Results fused,
      bevel::experiments::FuseTracking(*nusc, tracking, estimators, options, &summary));
  BEVEL_RETURN_IF_ERROR(bevel::nuscenes::WriteResults(out, fused));
  std::printf(
      "fuse_tracks: %lld boxes fused (%lld with a velocity measurement), %lld track starts, "
      "sigma_a %g m/s^2, centre noise x %g%s\nwrote %s\n",
      static_cast<long long>(summary.boxes), static_cast<long long>(summary.with_velocity),
      static_cast<long long>(summary.track_restarts), sigma_a, centre_noise_scale,
      options.use_velocities ? ""
      : options.smooth       ? ", centres only, smoothed (offline)"
                             : ", centres only",
      out.c_str());
  if (options.use_velocities && summary.with_velocity == 0) {
    std::fprintf(stderr,
                 "warning: no box carried a velocity_covariance: the file was not refined by a "
                 "model with a covariance head, and only the centres were fused\n");
  }
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Fuses a refined tracking file's velocities, with their covariances, in a "
                     "constant-velocity Kalman tracker, reading no annotation.\n"
                     "Usage: fuse_tracks --dataroot=D --version=V --tracking=FILE --out=FILE");
  return bevel::ExitWith(Run());
}
