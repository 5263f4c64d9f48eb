// Classical velocity estimators on a target's LiDAR points (what a perception engineer would
// compare a learned refiner with): a rectangle refit of every keyframe's points followed by
// Kalman + RTS, keyframe-to-keyframe registration (ICP in Ceres), and the motion within one
// keyframe's accumulated sweeps. Inputs are the points near each noisy box, the ego origins and
// the noisy boxes; never ground truth. Every estimate is finite: a frame or window the points
// cannot support falls back to the noisy boxes and says so in its flags. Registered
// (estimation/estimator_registry.h) as lidar_refit_kalman, lidar_icp and lidar_sweep_flow.
//
//   TargetPoints pts = ...;  // per frame, final ego frame (estimation/target_points.h)
//   Estimate e = RefitKalmanEstimate(config, estimators, noisy, points);
#ifndef BEVEL_ESTIMATION_LIDAR_ESTIMATORS_H_
#define BEVEL_ESTIMATION_LIDAR_ESTIMATORS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "estimation/estimate.h"
#include "estimation/estimation.pb.h"
#include "estimation/track.h"

namespace bevel::estimation {

// Makes every default explicit and checks ranges; errors name the field.
absl::Status ResolveLidarEstimatorConfig(LidarEstimatorConfig* config);

// The keyframe sweep's points: time lags below this (sweeps are 50 ms apart).
inline constexpr double kKeyframeSweepLagS = 0.025;

// The search region around a noisy box: max(l, w) / 2 + margin_m + margin_per_m * range.
double SearchRadius(const LidarEstimatorConfig& config, const TrackFrame& noisy);

// "ok", or the flags' names joined by '+'.
std::string FlagNames(uint32_t flags);

// A rectangle fitted to one frame's target points.
struct BoxFit {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double yaw = 0;
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Identity();
  int points = 0;  // target points after ground removal and clustering
  // The cluster's extent along the fitted yaw and across it, m (0 when the noisy box is used).
  Eigen::Vector2d extent_m = Eigen::Vector2d::Zero();
  uint32_t flags = kLidarOk;
};

// The target's points of one frame: the keyframe sweep (time lag below max_lag_s) inside the
// search region, ground removed, the cluster most supported near the noisy centre.
std::vector<Eigen::Vector2d> TargetCluster(const LidarEstimatorConfig& config,
                                           const TrackFrame& noisy, const TargetPoints& points,
                                           double min_lag_s, double max_lag_s);

// Search-based rectangle fitting (closeness criterion over yaw), the yaw nearest the noisy
// box's modulo 90 degrees, the noisy size as the prior for the edges the sensor cannot see.
BoxFit FitRectangle(const LidarEstimatorConfig& config, const EstimatorConfig& estimators,
                    const TrackFrame& noisy, const std::vector<Eigen::Vector2d>& cluster);

// A planar rigid motion p' = R(theta) p + t.
struct PlanarMotion {
  double theta = 0;
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
  int correspondences = 0;
  // RMS distance of the source points to their nearest target point after the motion, each
  // capped at icp_max_correspondence_m: how well the motion explains the points.
  double rms_m = 0;
  bool ok = false;
  Eigen::Vector2d Apply(const Eigen::Vector2d& p) const;
};
// Robust ICP (point-to-line where the target is line-like) from `source` to `target`,
// starting at `initial`.
PlanarMotion RegisterIcp(const LidarEstimatorConfig& config,
                         const std::vector<Eigen::Vector2d>& source,
                         const std::vector<Eigen::Vector2d>& target, const PlanarMotion& initial);

// Each estimates the velocity at frame `target` (TargetIndex: -1 is the last, a causal
// window's; an offline window's target has frames after it, which the estimate uses too).
//
// Box refit at every frame, then Kalman + RTS with the fits' covariances.
Estimate RefitKalmanEstimate(const LidarEstimatorConfig& config, const EstimatorConfig& estimators,
                             const Track& noisy, const std::vector<TargetPoints>& points,
                             int target = -1);
// Registration of consecutive keyframes' target points, initialised from the noisy boxes'
// motion (and, as further starts, the refitted boxes' motion and the noisy boxes' Kalman
// velocity; the start whose result explains the points best wins), chained from the target
// frame's refitted centre back to the first frame (and on to the last, offline); the velocity
// at the target from a robust fit over the pairs' velocities, linear in time with a prior on the
// acceleration.
Estimate RegistrationEstimate(const LidarEstimatorConfig& config, const EstimatorConfig& estimators,
                              const Track& noisy, const std::vector<TargetPoints>& points,
                              int target = -1);
// The target keyframe alone: its earliest sweeps registered to its latest ones.
Estimate SweepFlowEstimate(const LidarEstimatorConfig& config, const EstimatorConfig& estimators,
                           const Track& noisy, const std::vector<TargetPoints>& points,
                           int target = -1);

// The motion within one keyframe's accumulated sweeps: its earliest flow_sweeps sweeps
// registered to its latest ones, the velocity of the rectangle fitted to the latest ones.
struct SweepFlow {
  Eigen::Vector2d velocity = Eigen::Vector2d::Zero();  // m/s; valid when ok
  // When that velocity holds: the keyframe's time minus this (the sweeps' mid-time), s.
  double mid_lag_s = 0;
  bool ok = false;
  uint32_t flags = kLidarOk;  // why not ok, or the latest sweeps' fit's flags
};
// `frame`: the box whose region and size are used; `velocity_starts` (at least one): the
// registration's starts, the first also moving the earliest sweeps' region back in time.
SweepFlow SweepFlowOfFrame(const LidarEstimatorConfig& config, const EstimatorConfig& estimators,
                           const TrackFrame& frame, const TargetPoints& points,
                           const std::vector<Eigen::Vector2d>& velocity_starts);

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_LIDAR_ESTIMATORS_H_
