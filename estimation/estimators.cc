#include "estimation/estimators.h"

#include <cmath>

#include "Eigen/Cholesky"
#include "Eigen/LU"
#include "absl/strings/str_cat.h"
#include "ceres/ceres.h"
#include "estimation/estimator_registry.h"

namespace bevel::estimation {

absl::Status ResolveEstimatorConfig(EstimatorConfig* c) {
  c->set_noise_scale(c->noise_scale());
  c->set_radial_std_per_m(c->radial_std_per_m());
  c->set_lateral_std_per_m(c->lateral_std_per_m());
  c->set_lateral_variance_factor(c->lateral_variance_factor());
  c->set_sigma_a_mps2(c->sigma_a_mps2());
  c->set_initial_velocity_var(c->initial_velocity_var());
  c->set_min_dt_s(c->min_dt_s());
  c->set_robust_loss(c->robust_loss());
  c->set_robust_scale(c->robust_scale());
  c->set_tuned_sigma_a_mps2(c->tuned_sigma_a_mps2());
  if (!(c->noise_scale() > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("EstimatorConfig.noise_scale: ", c->noise_scale(), " must be positive"));
  }
  if (!(c->sigma_a_mps2() > 0) || !(c->initial_velocity_var() > 0) || !(c->min_dt_s() > 0) ||
      !(c->tuned_sigma_a_mps2() > 0)) {
    return absl::InvalidArgumentError(
        "EstimatorConfig.sigma_a_mps2, tuned_sigma_a_mps2, initial_velocity_var and min_dt_s "
        "must be positive");
  }
  if (c->robust_loss() != "cauchy" && c->robust_loss() != "huber") {
    return absl::InvalidArgumentError(absl::StrCat("EstimatorConfig.robust_loss: '",
                                                   c->robust_loss(), "' is not cauchy or huber"));
  }
  return absl::OkStatus();
}

Eigen::Matrix2d MeasurementCovariance(const EstimatorConfig& c, const Eigen::Vector2d& z,
                                      const Eigen::Vector2d& ego_xy) {
  const Eigen::Vector2d rel = z - ego_xy;
  const double range = rel.norm();
  const double d = std::max(range, 1.0);
  const double s = c.noise_scale();
  const double radial = std::pow(c.radial_std_per_m() * s * d, 2);
  const double lateral = c.lateral_variance_factor() * std::pow(c.lateral_std_per_m() * s * d, 2);
  const double bearing = range > 1e-9 ? std::atan2(rel.y(), rel.x()) : 0.0;
  Eigen::Matrix2d R;
  R << std::cos(bearing), -std::sin(bearing), std::sin(bearing), std::cos(bearing);
  return R * Eigen::Vector2d(radial, lateral).asDiagonal() * R.transpose();
}

Eigen::Matrix4d ConstantVelocityProcessNoise(double sigma_a_mps2, double dt_s) {
  const double q = sigma_a_mps2 * sigma_a_mps2, dt = dt_s;
  Eigen::Matrix4d Q = Eigen::Matrix4d::Zero();
  for (int a = 0; a < 2; ++a) {
    Q(a, a) = q * dt * dt * dt * dt / 4;
    Q(a, a + 2) = Q(a + 2, a) = q * dt * dt * dt / 2;
    Q(a + 2, a + 2) = q * dt * dt;
  }
  return Q;
}

Eigen::Vector2d FiniteDifference(const Track& track, int target) {
  const size_t t = TargetIndex(track, target);
  const size_t a = t == 0 ? 0 : t - 1, b = t + 1 < track.size() ? t + 1 : t;
  const double dt = SecondsBetween(track[a], track[b]);
  return Eigen::Vector2d(track[b].box.x - track[a].box.x, track[b].box.y - track[a].box.y) / dt;
}

std::vector<Eigen::Vector4d> KalmanRtsStates(
    const EstimatorConfig& c, const Track& track,
    const std::vector<Eigen::Matrix2d>* measurement_covariances,
    std::vector<Eigen::Matrix4d>* smoothed_covariances) {
  using Mat4 = Eigen::Matrix4d;
  const size_t n = track.size();
  std::vector<Eigen::Vector4d> x_f(n), x_p(n);
  std::vector<Mat4> P_f(n), P_p(n), F(n);
  Eigen::Matrix<double, 2, 4> H = Eigen::Matrix<double, 2, 4>::Zero();
  H(0, 0) = H(1, 1) = 1;
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d z(track[k].box.x, track[k].box.y);
    const Eigen::Matrix2d R = measurement_covariances != nullptr
                                  ? (*measurement_covariances)[k]
                                  : MeasurementCovariance(c, z, track[k].ego_xy);
    if (k == 0) {
      x_f[0] << z, 0, 0;
      P_f[0] = Eigen::Vector4d(R(0, 0), R(1, 1), c.initial_velocity_var(), c.initial_velocity_var())
                   .asDiagonal();
      continue;
    }
    const double dt = std::max(c.min_dt_s(), SecondsBetween(track[k - 1], track[k]));
    Mat4 Fk = Mat4::Identity();
    Fk(0, 2) = Fk(1, 3) = dt;
    const Mat4 Q = ConstantVelocityProcessNoise(c.sigma_a_mps2(), dt);
    F[k] = Fk;
    x_p[k] = Fk * x_f[k - 1];
    P_p[k] = Fk * P_f[k - 1] * Fk.transpose() + Q;
    const Eigen::Matrix2d S = H * P_p[k] * H.transpose() + R;
    const Eigen::Matrix<double, 4, 2> K = P_p[k] * H.transpose() * S.inverse();
    x_f[k] = x_p[k] + K * (z - H * x_p[k]);
    P_f[k] = (Mat4::Identity() - K * H) * P_p[k];
  }
  // Rauch-Tung-Striebel, backwards.
  std::vector<Eigen::Vector4d> x_s = x_f;
  std::vector<Mat4> P_s = P_f;
  for (size_t k = n - 1; k-- > 0;) {
    const Mat4 G = P_f[k] * F[k + 1].transpose() * P_p[k + 1].inverse();
    x_s[k] = x_f[k] + G * (x_s[k + 1] - x_p[k + 1]);
    P_s[k] = P_f[k] + G * (P_s[k + 1] - P_p[k + 1]) * G.transpose();
  }
  if (smoothed_covariances != nullptr) *smoothed_covariances = P_s;
  return x_s;
}

namespace {

// Whitened residual of one centre under a motion model; parameters in the final frame:
// CV: (x, y, vx, vy); CTRV: (x, y, heading, speed, yaw rate).
struct CvResidual {
  double tau, zx, zy;
  Eigen::Matrix2d W;  // R^(-1/2)
  template <typename T>
  bool operator()(const T* p, T* r) const {
    const T ex = p[0] + p[2] * tau - zx, ey = p[1] + p[3] * tau - zy;
    r[0] = W(0, 0) * ex + W(0, 1) * ey;
    r[1] = W(1, 0) * ex + W(1, 1) * ey;
    return true;
  }
};

struct CtrvResidual {
  double tau, zx, zy;
  Eigen::Matrix2d W;
  template <typename T>
  bool operator()(const T* p, T* r) const {
    const T& th = p[2];
    const T& v = p[3];
    const T& w = p[4];
    T x, y;
    if (ceres::abs(w) < T(1e-6)) {  // straight: the limit of the arc as w -> 0
      x = p[0] + v * tau * ceres::cos(th + w * tau / 2.0);
      y = p[1] + v * tau * ceres::sin(th + w * tau / 2.0);
    } else {
      x = p[0] + v / w * (ceres::sin(th + w * tau) - ceres::sin(th));
      y = p[1] - v / w * (ceres::cos(th + w * tau) - ceres::cos(th));
    }
    const T ex = x - zx, ey = y - zy;
    r[0] = W(0, 0) * ex + W(0, 1) * ey;
    r[1] = W(1, 0) * ex + W(1, 1) * ey;
    return true;
  }
};

}  // namespace

Eigen::Vector2d CeresTrajectoryFit(const EstimatorConfig& c, const Track& track, MotionModel model,
                                   int target) {
  const TrackFrame& last = track[TargetIndex(track, target)];  // the parameters' time
  double cv[4] = {last.box.x, last.box.y, 0, 0};
  {
    const Eigen::Vector2d v = FiniteDifference(track, target);
    cv[2] = v.x();
    cv[3] = v.y();
  }
  auto loss = [&]() -> ceres::LossFunction* {
    if (c.robust_loss() == "huber") return new ceres::HuberLoss(c.robust_scale());
    return new ceres::CauchyLoss(c.robust_scale());
  };
  std::vector<CvResidual> terms;
  for (const TrackFrame& f : track) {
    const Eigen::Vector2d z(f.box.x, f.box.y);
    const Eigen::Matrix2d R = MeasurementCovariance(c, z, f.ego_xy);
    const Eigen::Matrix2d W = Eigen::LLT<Eigen::Matrix2d>(R.inverse()).matrixU();  // W^T W = R^-1
    terms.push_back({SecondsBetween(last, f), z.x(), z.y(), W});
  }
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 50;
  options.function_tolerance = 1e-12;
  options.gradient_tolerance = 1e-12;
  options.parameter_tolerance = 1e-12;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  {
    ceres::Problem problem;
    for (const CvResidual& t : terms) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<CvResidual, 2, 4>(new CvResidual(t)),
                               loss(), cv);
    }
    ceres::Solve(options, &problem, &summary);
  }
  if (model == MotionModel::kConstantVelocity) return Eigen::Vector2d(cv[2], cv[3]);
  double ctrv[5] = {cv[0], cv[1], std::atan2(cv[3], cv[2]), std::hypot(cv[2], cv[3]), 0.0};
  ceres::Problem problem;
  for (const CvResidual& t : terms) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<CtrvResidual, 2, 5>(
                                 new CtrvResidual{t.tau, t.zx, t.zy, t.W}),
                             loss(), ctrv);
  }
  ceres::Solve(options, &problem, &summary);
  return ctrv[3] * Eigen::Vector2d(std::cos(ctrv[2]), std::sin(ctrv[2]));
}

namespace {

std::vector<Estimate> One(const Eigen::Vector2d& velocity) { return {Estimate{velocity}}; }

// kalman_rts's smoothed velocity at the target frame with its covariance.
std::vector<Estimate> KalmanRtsEstimate(const EstimatorConfig& config, const Track& noisy,
                                        int target) {
  std::vector<Eigen::Matrix4d> P;
  const size_t t = TargetIndex(noisy, target);
  Estimate e;
  e.velocity = KalmanRtsStates(config, noisy, nullptr, &P)[t].tail<2>();
  e.covariance = P[t].bottomRightCorner<2, 2>();
  return {e};
}

}  // namespace

BEVEL_REGISTER_ESTIMATORS(
    fd, 10, false,
    {{"fd", "No training; the last two noisy box centres (offline: the target's neighbours)",
      "#ff7f0e"}},
    [](const EstimatorInput& in) { return One(FiniteDifference(in.noisy, in.target)); })
BEVEL_REGISTER_ESTIMATORS(
    kalman_rts, 20, false,
    {{"kalman_rts", "Constant-velocity Kalman filter + RTS smoother over the T frames", "#1f77b4"}},
    [](const EstimatorInput& in) { return KalmanRtsEstimate(in.estimators, in.noisy, in.target); })
BEVEL_REGISTER_ESTIMATORS(kalman_rts_tuned, 30, false,
                          {{"kalman_rts_tuned", "kalman_rts with its process noise tuned on val",
                            "#aec7e8"}},
                          [](const EstimatorInput& in) {
                            EstimatorConfig tuned = in.estimators;
                            tuned.set_sigma_a_mps2(in.estimators.tuned_sigma_a_mps2());
                            return KalmanRtsEstimate(tuned, in.noisy, in.target);
                          })
BEVEL_REGISTER_ESTIMATORS(
    ceres_cv, 40, false,
    {{"ceres_cv", "Robust constant-velocity trajectory fit (Ceres)", "#9467bd"}},
    [](const EstimatorInput& in) {
      return One(
          CeresTrajectoryFit(in.estimators, in.noisy, MotionModel::kConstantVelocity, in.target));
    })
BEVEL_REGISTER_ESTIMATORS(
    ceres_ctrv, 50, false,
    {{"ceres_ctrv", "Robust constant-turn-rate trajectory fit (Ceres)", "#8c564b"}},
    [](const EstimatorInput& in) {
      return One(
          CeresTrajectoryFit(in.estimators, in.noisy, MotionModel::kConstantTurnRate, in.target));
    })

}  // namespace bevel::estimation
