// A constant-velocity Kalman tracker that fuses a velocity measurement with its covariance
// (the refiner's, learning/refiner Result.velocity_covariance_mps2) beside each keyframe's box
// centre: what a tracker does with a refined velocity it can trust. Causal: the state at a
// keyframe uses that keyframe and the ones before it, as an online tracker's does. One frame
// throughout (the caller's; global for a whole track).
//
//   FusedTracker tracker(estimator_config);
//   for (const FusedMeasurement& m : track) v.push_back(tracker.Update(m).tail<2>());
#ifndef BEVEL_ESTIMATION_FUSED_TRACKER_H_
#define BEVEL_ESTIMATION_FUSED_TRACKER_H_

#include <cstdint>
#include <optional>

#include "Eigen/Core"
#include "estimation/estimation.pb.h"

namespace bevel::estimation {

struct FusedMeasurement {
  int64_t timestamp_us = 0;
  Eigen::Vector2d centre_xy = Eigen::Vector2d::Zero();              // m
  Eigen::Matrix2d centre_covariance = Eigen::Matrix2d::Identity();  // m^2
  // A velocity measurement at the same time, m/s, with its covariance, (m/s)^2.
  std::optional<Eigen::Vector2d> velocity_mps;
  Eigen::Matrix2d velocity_covariance = Eigen::Matrix2d::Identity();
};

class FusedTracker {
 public:
  // The process noise (sigma_a_mps2), the first velocity's variance (initial_velocity_var) and
  // the shortest step (min_dt_s) are EstimatorConfig's, as kalman_rts has them.
  explicit FusedTracker(const EstimatorConfig& config);

  // Predicts to m's time (a time before the last is taken as the last), then updates with its
  // centre and, when given, its velocity; returns the filtered state (px, py, vx, vy).
  Eigen::Vector4d Update(const FusedMeasurement& m);

  bool started() const { return started_; }
  const Eigen::Vector4d& state() const { return x_; }
  const Eigen::Matrix4d& covariance() const { return P_; }

 private:
  EstimatorConfig config_;
  bool started_ = false;
  int64_t last_us_ = 0;
  Eigen::Vector4d x_ = Eigen::Vector4d::Zero();
  Eigen::Matrix4d P_ = Eigen::Matrix4d::Identity();
};

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_FUSED_TRACKER_H_
