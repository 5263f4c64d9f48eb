// The classical box-only velocity estimators of SPEC.md section 8: a window's (noisy) boxes and
// timestamps in, the planar velocity at the target frame out (the final frame of a causal
// window; `target`, an index, for an offline one), in the target keyframe's ego frame, m/s.
// Registered (estimation/estimator_registry.h) as fd, kalman_rts, kalman_rts_tuned (process noise
// tuned_sigma_a_mps2), ceres_cv and ceres_ctrv, in that order.
//
//   Eigen::Vector2d v = KalmanRtsStates(config, noisy_track).back().tail<2>();
#ifndef BEVEL_ESTIMATION_ESTIMATORS_H_
#define BEVEL_ESTIMATION_ESTIMATORS_H_

#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "estimation/estimation.pb.h"
#include "estimation/track.h"

namespace bevel::estimation {

absl::Status ResolveEstimatorConfig(EstimatorConfig* config);

// The measurement covariance of a box centre seen from `ego_xy` (SPEC.md section 8): radial
// variance (radial_std_per_m * s * d)^2 and lateral variance factor * (lateral_std_per_m * s *
// d)^2, rotated by the bearing; d = max(range, 1 m).
Eigen::Matrix2d MeasurementCovariance(const EstimatorConfig& config, const Eigen::Vector2d& z,
                                      const Eigen::Vector2d& ego_xy);

// The process noise of the constant-velocity state (px, py, vx, vy) over dt_s under a white
// acceleration of spread sigma_a_mps2, piecewise constant per step (SPEC.md section 8).
Eigen::Matrix4d ConstantVelocityProcessNoise(double sigma_a_mps2, double dt_s);

// v = (p_T - p_(T-1)) / dt of the last two centres; at an interior target, the central
// difference of its neighbours, and at the first frame, the first two centres' difference.
Eigen::Vector2d FiniteDifference(const Track& track, int target = -1);

// The forward Kalman filter and RTS smoother; returns the smoothed state (px, py, vx, vy) at
// every frame. Measurement covariances: `measurement_covariances` (one per frame) when given,
// else MeasurementCovariance of each box centre.
// `smoothed_covariances`, when given, gets every frame's state covariance (at the final frame
// the smoothed and filtered ones are the same).
std::vector<Eigen::Vector4d> KalmanRtsStates(
    const EstimatorConfig& config, const Track& track,
    const std::vector<Eigen::Matrix2d>* measurement_covariances = nullptr,
    std::vector<Eigen::Matrix4d>* smoothed_covariances = nullptr);

enum class MotionModel { kConstantVelocity, kConstantTurnRate };
// Robust weighted least-squares fit of a motion model to the centres with Ceres; the velocity
// at frame `target` (TargetIndex).
Eigen::Vector2d CeresTrajectoryFit(const EstimatorConfig& config, const Track& track,
                                   MotionModel model, int target = -1);

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_ESTIMATORS_H_
