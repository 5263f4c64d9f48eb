#include "estimation/fused_tracker.h"

#include <algorithm>

#include "Eigen/Cholesky"
#include "estimation/estimators.h"

namespace bevel::estimation {
namespace {

// The Kalman update with measurement z = H x + noise of covariance R (Joseph form, so that P
// stays symmetric positive semi-definite whatever the gain's rounding).
void Correct(const Eigen::Matrix<double, 2, 4>& H, const Eigen::Vector2d& z,
             const Eigen::Matrix2d& R, Eigen::Vector4d* x, Eigen::Matrix4d* P) {
  const Eigen::Matrix2d S = H * (*P) * H.transpose() + R;
  const Eigen::Matrix<double, 4, 2> K = (*P) * H.transpose() * S.inverse();
  *x += K * (z - H * (*x));
  const Eigen::Matrix4d I_KH = Eigen::Matrix4d::Identity() - K * H;
  *P = I_KH * (*P) * I_KH.transpose() + K * R * K.transpose();
}

}  // namespace

FusedTracker::FusedTracker(const EstimatorConfig& config) : config_(config) {}

Eigen::Vector4d FusedTracker::Update(const FusedMeasurement& m) {
  Eigen::Matrix<double, 2, 4> H_position = Eigen::Matrix<double, 2, 4>::Zero();
  H_position(0, 0) = H_position(1, 1) = 1;
  Eigen::Matrix<double, 2, 4> H_velocity = Eigen::Matrix<double, 2, 4>::Zero();
  H_velocity(0, 2) = H_velocity(1, 3) = 1;
  if (!started_) {
    // As kalman_rts starts: the first centre with its variances, the velocity unknown.
    x_ << m.centre_xy, 0, 0;
    P_ = Eigen::Vector4d(m.centre_covariance(0, 0), m.centre_covariance(1, 1),
                         config_.initial_velocity_var(), config_.initial_velocity_var())
             .asDiagonal();
    started_ = true;
    last_us_ = m.timestamp_us;
  } else {
    const double dt = std::max(config_.min_dt_s(), 1e-6 * (m.timestamp_us - last_us_));
    Eigen::Matrix4d F = Eigen::Matrix4d::Identity();
    F(0, 2) = F(1, 3) = dt;
    x_ = F * x_;
    P_ = F * P_ * F.transpose() + ConstantVelocityProcessNoise(config_.sigma_a_mps2(), dt);
    last_us_ = std::max(last_us_, m.timestamp_us);
    Correct(H_position, m.centre_xy, m.centre_covariance, &x_, &P_);
  }
  if (m.velocity_mps.has_value()) {
    Correct(H_velocity, *m.velocity_mps, m.velocity_covariance, &x_, &P_);
  }
  return x_;
}

}  // namespace bevel::estimation
