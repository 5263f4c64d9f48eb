// A tracking results file through estimation::FusedTracker, track by track: at each keyframe
// of a track its box centre (with kalman_rts's measurement covariance from that keyframe's ego
// position) and, where the box carries a velocity_covariance (a refined file's, from a model
// with a covariance head), its velocity as a measurement with that covariance. Each box's
// velocity becomes the tracker's filtered one, and its velocity_covariance the filter's. A track
// restarts where it skips a keyframe. Causal, as an online tracker, and it reads no annotation.
// FusionOptions::smooth makes it offline: Kalman + RTS over each whole run of a track's
// consecutive keyframes, on the centres (estimation::KalmanRtsStates), each box's velocity the
// smoothed one at its keyframe: the offline classical rival of whole-track refinement.
//
//   BEVEL_ASSIGN_OR_RETURN(nuscenes::Results fused,
//                          FuseTracking(nusc, refined, config.estimators(), {}));
#ifndef BEVEL_EXPERIMENTS_TRACK_FUSION_H_
#define BEVEL_EXPERIMENTS_TRACK_FUSION_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "estimation/estimation.pb.h"

namespace bevel::experiments {

struct FusionOptions {
  // false: centres only (the same tracker without the refined velocities, for comparison).
  bool use_velocities = true;
  // Scales the centres' covariance (kalman_rts's, made for annotation boxes): a tracker's boxes
  // err more than that, the camera grade's most, so the scale is tuned on val per grade.
  double centre_noise_scale = 1.0;
  // The classes fused; the other boxes are copied unchanged. Empty: every tracking class.
  std::vector<std::string> tracking_names;
  std::string reference_channel = "LIDAR_TOP";  // whose ego pose a keyframe's centre is seen from
  // Offline: the RTS-smoothed velocity from the whole track, past and future (centres only, so
  // use_velocities must be false).
  bool smooth = false;
};

struct FusionSummary {
  int64_t boxes = 0;           // fused
  int64_t with_velocity = 0;   // of them, with a velocity measurement
  int64_t track_restarts = 0;  // tracks (re)started, first boxes included
};

// `tracking` (a tracking file) fused; `estimators` resolved (its sigma_a_mps2 is the process
// noise). Errors name the scene or the sample.
absl::StatusOr<nuscenes::Results> FuseTracking(const nuscenes::NuScenes& nusc,
                                               const nuscenes::Results& tracking,
                                               const estimation::EstimatorConfig& estimators,
                                               const FusionOptions& options,
                                               FusionSummary* summary = nullptr);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_TRACK_FUSION_H_
