// Whether a method's velocity covariance says how wrong it is: for every scored window with a
// covariance, the squared Mahalanobis distance d^2 of its error. Under a calibrated 2-D Gaussian
// d^2 is chi-squared with 2 degrees of freedom, so the p ellipse (d^2 <= -2 ln(1 - p)) holds a
// share p of the errors, mean(d^2) / 2 is 1, and the negative log-likelihood is the lowest a
// covariance of that sharpness can give. Errors with heavier tails than a Gaussian's (a
// tracker's id switches, say) are a bivariate Student t with `dof` degrees of freedom and the
// same covariance: its p ellipse is d^2 <= EllipseRadius2(p, dof).
//
//   const CalibrationReport c = Calibrate(results, "car_seed1", {0.5, 2, 5, 10});
//   const PredictiveFit fit = FitPredictive(val_results, "car_seed1");  // on val, never test
#ifndef BEVEL_ESTIMATION_CALIBRATION_H_
#define BEVEL_ESTIMATION_CALIBRATION_H_

#include <array>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "base/json.h"
#include "estimation/evaluation.h"

namespace bevel::estimation {

inline constexpr std::array<double, 4> kCoverageLevels = {0.50, 0.68, 0.90, 0.95};

// e^T cov^-1 e; NaN when cov is not symmetric positive definite.
double SquaredMahalanobis(const Eigen::Vector2d& error, const Eigen::Matrix2d& cov);
// The squared Mahalanobis radius (under the covariance) of the p ellipse: the 2-D Gaussian's,
// -2 ln(1 - p), with dof 0; a Student t's of covariance C (scale matrix S = C (dof - 2) / dof,
// the squared radius under S over 2 an F(2, dof)) with dof > 2: (dof - 2) ((1 - p)^(-2 / dof) - 1).
double EllipseRadius2(double p, double dof = 0);

struct CalibrationBin {
  std::string label;
  int64_t windows = 0;
  std::array<double, kCoverageLevels.size()> coverage{};  // the share inside each ellipse
  double nll = 0;    // mean negative log-likelihood of the error, nats (with log 2 pi)
  double z_rms = 0;  // sqrt(mean(d^2) / 2): the error over its predicted std, 1 when calibrated
};

struct CalibrationReport {
  std::string method;
  double dof = 0;  // the predictive distribution's: 0 Gaussian, else a Student t's
  CalibrationBin all;
  std::vector<CalibrationBin> by_speed;  // true speed bins
  // The annotation's visibility level (occlusion); levels with no window are left out.
  std::vector<CalibrationBin> by_visibility;
  // The reliability diagram: nominal levels 0.05, 0.10, ..., 0.95 and the observed share of
  // each level's ellipse.
  std::vector<double> nominal, observed;
};

// `method`'s calibration over the windows that hold its covariance (results[i].covariances),
// speed bins [edges[k], edges[k+1]) m/s with an open last bin, under a predictive Gaussian
// (dof 0) or Student t (dof > 2) of that covariance.
CalibrationReport Calibrate(const std::vector<WindowResult>& results, const std::string& method,
                            const std::vector<double>& speed_edges_mps, double dof = 0);

// The temperature s^2 that minimizes the Gaussian negative log-likelihood of `method`'s errors
// under s^2 * cov: mean(d^2) / 2 (its maximum-likelihood value). NaN without a covariance.
double FitTemperature(const std::vector<WindowResult>& results, const std::string& method);

// The predictive distribution's shape and temperature fitted by maximum likelihood: the dof of
// kDofGrid (0, the Gaussian, among them) and the s^2 of the covariance that give the errors
// the lowest negative log-likelihood. NaN s2 without a covariance.
inline constexpr std::array<double, 11> kDofGrid = {0, 3, 4, 5, 6, 8, 10, 15, 20, 30, 50};
struct PredictiveFit {
  double s2 = 0, dof = 0;
  double nll = 0;  // per window, nats
};
PredictiveFit FitPredictive(const std::vector<WindowResult>& results, const std::string& method);

// The negative log-likelihood of error e under the Gaussian (dof 0) or Student t (dof > 2) of
// covariance `cov`, nats.
double NegativeLogLikelihood(const Eigen::Vector2d& e, const Eigen::Matrix2d& cov, double dof);

// Every window's covariance of `from` times s2, added under `to` with `from`'s estimate.
void AddScaledMethod(const std::string& from, const std::string& to, double s2,
                     std::vector<WindowResult>* results);

// One row per window and method with a covariance: window_id, instance_token, speed_mps,
// method, error_x, error_y (estimate - label, m/s), cov_xx, cov_xy, cov_yy ((m/s)^2) and d2,
// for recomputing every calibration figure independently.
std::string CalibrationCsv(const std::vector<WindowResult>& results,
                           const std::vector<std::string>& methods);

// A table per report: windows, coverage at each level, NLL and z_rms, overall, by speed and by
// visibility.
std::string CalibrationMarkdown(const std::vector<CalibrationReport>& reports);
Json CalibrationJson(const std::vector<CalibrationReport>& reports);

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_CALIBRATION_H_
