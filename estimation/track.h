// A window's box track as the estimators see it: every position in the target keyframe's ego
// frame (the final keyframe's, for a causal window; nuscenes::TargetFrameOf), with each frame's
// own ego origin (the line of sight of its measurement).
#ifndef BEVEL_ESTIMATION_TRACK_H_
#define BEVEL_ESTIMATION_TRACK_H_

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.pb.h"

namespace bevel::estimation {

struct BoxState {
  double x = 0, y = 0, z = 0;  // centre, m
  double l = 0, w = 0, h = 0;  // size, m
  double yaw = 0;              // rad, about +z from +x
};

struct TrackFrame {
  int64_t timestamp_us = 0;
  Eigen::Vector2d ego_xy = Eigen::Vector2d::Zero();  // this frame's ego origin
  BoxState box;
  // The annotation's num_lidar_pts (-1: unknown). Only the box-noise simulation reads it, to
  // make errors grow as a target is occluded; no estimator or model input does.
  int32_t num_lidar_pts = -1;
  // The detector's or tracker's own velocity estimate at this frame (vx, vy in the final
  // keyframe's ego frame, m/s); NaN where it gave none. Noise draws of annotations have none.
  // Only ModelConfig.prior DETECTOR reads it.
  Eigen::Vector2d velocity_mps =
      Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
};

using Track = std::vector<TrackFrame>;

// The ground-truth track of a window (annotation boxes moved into the target keyframe's ego
// frame, through that keyframe's LIDAR_TOP ego pose).
absl::StatusOr<Track> GroundTruthTrack(const nuscenes::NuScenes& nusc,
                                       const nuscenes::Window& window,
                                       const std::string& reference_channel = "LIDAR_TOP");

// The index of the frame a velocity is estimated at: `target`, or the last frame when it is
// negative (causal windows). Estimators take the target as an index (nuscenes::TargetFrameOf).
inline size_t TargetIndex(const Track& track, int target) {
  return target < 0 ? track.size() - 1 : static_cast<size_t>(target);
}

inline double SecondsBetween(const TrackFrame& a, const TrackFrame& b) {
  return 1e-6 * static_cast<double>(b.timestamp_us - a.timestamp_us);
}

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_TRACK_H_
