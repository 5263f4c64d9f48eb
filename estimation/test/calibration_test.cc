#include "estimation/calibration.h"

#include <cmath>
#include <random>

#include "Eigen/Cholesky"
#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

// n windows whose errors are drawn from N(0, scale^2 * cov_i), cov_i varying per window, and
// reported with cov_i.
std::vector<WindowResult> GaussianWindows(int n, double scale, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.05, 1.5);
  std::vector<WindowResult> out(n);
  for (int i = 0; i < n; ++i) {
    WindowResult& r = out[i];
    r.instance_token = "inst" + std::to_string(i);
    r.label = {3.0 * (i % 5), 1.0};
    const double a = uniform(rng), b = uniform(rng), rho = 0.8 * (uniform(rng) - 0.775) / 0.725;
    Eigen::Matrix2d cov;
    cov << a * a, rho * a * b, rho * a * b, b * b;
    const Eigen::Matrix2d L = cov.llt().matrixL();
    const Eigen::Vector2d e = scale * (L * Eigen::Vector2d(normal(rng), normal(rng)));
    r.estimates["m"] = r.label + e;
    r.covariances["m"] = cov;
    r.estimates["no_cov"] = r.label;
    r.visibility_level = 1 + i % 4;
  }
  return out;
}

TEST(CalibrationTest, SquaredMahalanobisKnownValues) {
  Eigen::Matrix2d cov;
  cov << 4, 0, 0, 1;
  EXPECT_DOUBLE_EQ(SquaredMahalanobis({2, 0}, cov), 1.0);
  EXPECT_DOUBLE_EQ(SquaredMahalanobis({2, 3}, cov), 10.0);
  cov << 2, 1, 1, 2;  // inverse (1/3) [[2, -1], [-1, 2]]
  EXPECT_NEAR(SquaredMahalanobis({1, 1}, cov), 2.0 / 3.0, 1e-12);
  cov << 1, 2, 2, 1;  // indefinite
  EXPECT_TRUE(std::isnan(SquaredMahalanobis({1, 0}, cov)));
  cov << 1, 0, 0, std::nan("");
  EXPECT_TRUE(std::isnan(SquaredMahalanobis({1, 0}, cov)));
  // The 2-D Gaussian's p ellipse: P(chi2_2 <= q) = 1 - exp(-q / 2).
  for (double p : kCoverageLevels) EXPECT_NEAR(1 - std::exp(-EllipseRadius2(p) / 2), p, 1e-12);
  EXPECT_NEAR(EllipseRadius2(0.95), 5.991464547, 1e-8);
}

TEST(CalibrationTest, CalibratedGaussianCoversNominal) {
  const std::vector<WindowResult> results = GaussianWindows(40000, 1.0, 7);
  const CalibrationReport c = Calibrate(results, "m", {0, 5});
  EXPECT_EQ(c.all.windows, 40000);
  for (size_t k = 0; k < kCoverageLevels.size(); ++k) {
    EXPECT_NEAR(c.all.coverage[k], kCoverageLevels[k], 0.01) << kCoverageLevels[k];
  }
  EXPECT_NEAR(c.all.z_rms, 1.0, 0.02);
  ASSERT_EQ(c.by_speed.size(), 2u);
  EXPECT_EQ(c.by_speed[0].windows + c.by_speed[1].windows, 40000);
  EXPECT_EQ(c.by_speed[1].label, ">= 5 m/s");
  ASSERT_EQ(c.by_visibility.size(), 4u);  // no unknown level
  for (const CalibrationBin& b : c.by_visibility) EXPECT_EQ(b.windows, 10000);
  ASSERT_EQ(c.nominal.size(), 19u);
  for (size_t k = 0; k < c.nominal.size(); ++k) EXPECT_NEAR(c.observed[k], c.nominal[k], 0.012);
  // Independently: the mean NLL of the drawn errors under their own covariances.
  double nll = 0;
  for (const WindowResult& r : results) {
    const Eigen::Vector2d e = r.estimates.at("m") - r.label;
    const Eigen::Matrix2d& S = r.covariances.at("m");
    nll += 0.5 * e.dot(S.inverse() * e) + 0.5 * std::log(S.determinant()) + std::log(2 * M_PI);
  }
  EXPECT_NEAR(c.all.nll, nll / results.size(), 1e-9);
  // A method without covariances has nothing to score.
  EXPECT_EQ(Calibrate(results, "no_cov", {0}).all.windows, 0);
  EXPECT_TRUE(std::isnan(FitTemperature(results, "no_cov")));
}

// Errors drawn from a bivariate Student t of 5 dof with the covariances reported: the Gaussian's
// ellipses hold too many at 50 % and too few at 95 %, the t's hold each share, and the fit finds
// the t and its scale.
TEST(CalibrationTest, HeavyTailedErrorsAreAStudentT) {
  std::vector<WindowResult> results = GaussianWindows(20000, 1.0, 11);
  std::mt19937_64 rng(12);
  std::chi_squared_distribution<double> chi2(5);
  for (WindowResult& r : results) {
    // A t of covariance C: a Gaussian of covariance C (dof - 2) / dof over sqrt(chi2 / dof).
    const Eigen::Vector2d g = r.estimates.at("m") - r.label;
    r.estimates["m"] = r.label + g * std::sqrt(3.0 / 5.0) / std::sqrt(chi2(rng) / 5);
  }
  const CalibrationReport gaussian = Calibrate(results, "m", {0});
  EXPECT_GT(gaussian.all.coverage[0], 0.53);
  EXPECT_LT(gaussian.all.coverage[3], 0.94);
  const CalibrationReport t = Calibrate(results, "m", {0}, 5);
  for (size_t k = 0; k < kCoverageLevels.size(); ++k) {
    EXPECT_NEAR(t.all.coverage[k], kCoverageLevels[k], 0.012) << kCoverageLevels[k];
  }
  EXPECT_LT(t.all.nll, gaussian.all.nll);
  // The t's p ellipse: P(d^2 / 2 under the scale matrix <= x) = 1 - (1 + 2 x / dof)^(-dof / 2).
  for (double p : kCoverageLevels) {
    const double x = EllipseRadius2(p, 5) * 5.0 / 3.0 / 2;
    EXPECT_NEAR(1 - std::pow(1 + 2 * x / 5, -2.5), p, 1e-12);
  }
  EXPECT_NEAR(EllipseRadius2(0.9, 1e7), EllipseRadius2(0.9), 1e-5);  // the Gaussian's limit
  const PredictiveFit fit = FitPredictive(results, "m");
  EXPECT_EQ(fit.dof, 5);
  EXPECT_NEAR(fit.s2, 1.0, 0.05);
  // Gaussian errors fit a Gaussian (or a t so wide it is one).
  const PredictiveFit normal = FitPredictive(GaussianWindows(20000, 2.0, 13), "m");
  EXPECT_TRUE(normal.dof == 0 || normal.dof >= 30) << normal.dof;
  EXPECT_NEAR(normal.s2, 4.0, 0.2);
}

TEST(CalibrationTest, TemperatureUndoesAnOverconfidentScale) {
  // Errors twice as large as the covariances say: too few inside every ellipse until the
  // covariances are scaled by the fitted temperature (about 4).
  std::vector<WindowResult> results = GaussianWindows(20000, 2.0, 3);
  const CalibrationReport raw = Calibrate(results, "m", {0});
  EXPECT_LT(raw.all.coverage[1], 0.35);
  EXPECT_NEAR(raw.all.z_rms, 2.0, 0.05);
  const double s2 = FitTemperature(results, "m");
  EXPECT_NEAR(s2, 4.0, 0.15);
  AddScaledMethod("m", "m_calibrated", s2, &results);
  const CalibrationReport fixed = Calibrate(results, "m_calibrated", {0});
  EXPECT_NEAR(fixed.all.z_rms, 1.0, 1e-9);  // by construction of the maximum-likelihood s2
  for (size_t k = 0; k < kCoverageLevels.size(); ++k) {
    EXPECT_NEAR(fixed.all.coverage[k], kCoverageLevels[k], 0.015);
  }
  EXPECT_LT(fixed.all.nll, raw.all.nll);
  EXPECT_EQ(results[5].estimates.at("m_calibrated"), results[5].estimates.at("m"));
  const std::string md = CalibrationMarkdown({raw, fixed});
  EXPECT_NE(md.find("| m_calibrated | all | 20000 |"), std::string::npos) << md;
  const Json json = CalibrationJson({fixed});
  EXPECT_EQ(json[0]["all"]["windows"], 20000);
  EXPECT_EQ(json[0]["reliability"].size(), 19u);
}

}  // namespace
}  // namespace bevel::estimation
