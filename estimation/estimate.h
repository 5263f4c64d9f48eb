// What every velocity estimator returns, and the LiDAR returns a point-based one reads: the
// types the estimator registry (estimation/estimator_registry.h) and the estimators share.
#ifndef BEVEL_ESTIMATION_ESTIMATE_H_
#define BEVEL_ESTIMATION_ESTIMATE_H_

#include <cmath>
#include <cstdint>
#include <vector>

#include "Eigen/Core"

namespace bevel::estimation {

// The LiDAR returns around one frame's noisy box, in the final keyframe's ego frame.
struct TargetPoints {
  std::vector<Eigen::Vector3d> xyz;
  // Per point: the keyframe's time minus its sweep's time, s (0 for the keyframe sweep).
  std::vector<double> time_lag_s;
};

// Why an estimate is not a plain fit; a bit set (only the point-based estimators set any).
enum LidarFlag : uint32_t {
  kLidarOk = 0,
  kTooFewPoints = 1u << 0,        // fewer than min_points target points: the noisy box is used
  kOneSide = 1u << 1,             // points on one side only: yaw and one extent from that side
  kOversized = 1u << 2,           // the cluster is longer than a vehicle: the noisy box is used
  kRegistrationFailed = 1u << 3,  // ICP found too few correspondences: the pair is skipped
  kFallback = 1u << 4,            // the window's velocity did not come from the points
};

struct Estimate {
  Eigen::Vector2d velocity = Eigen::Vector2d::Zero();  // final ego frame, m/s
  uint32_t flags = kLidarOk;                           // the union over the frames used
  // The velocity's covariance, (m/s)^2, from the estimators that keep one (a Kalman filter's);
  // NaN from the others.
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Constant(std::nan(""));
};

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_ESTIMATE_H_
