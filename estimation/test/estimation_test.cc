#include <cmath>
#include <random>

#include "Eigen/Dense"
#include "base/status_matchers.h"
#include "estimation/box_noise.h"
#include "estimation/estimator_registry.h"
#include "estimation/estimators.h"
#include "estimation/evaluation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

NoiseConfig Noise(const std::string& overrides = "") {
  NoiseConfig c;
  (void)overrides;
  EXPECT_OK(ResolveNoiseConfig(&c));
  return c;
}

EstimatorConfig Estimators() {
  EstimatorConfig c;
  EXPECT_OK(ResolveEstimatorConfig(&c));
  return c;
}

// A track at 2 Hz from a function of time; the ego stands at `ego` in every frame.
template <typename F>
Track MakeTrack(F position, int frames = 4, Eigen::Vector2d ego = {0, 0}) {
  Track t;
  for (int k = 0; k < frames; ++k) {
    const double s = 0.5 * k;
    const Eigen::Vector2d p = position(s);
    TrackFrame f;
    f.timestamp_us = 1'000'000 + 500'000 * k;
    f.ego_xy = ego;
    f.box = {p.x(), p.y(), 0.8, 4.6, 1.95, 1.73, 0.0};
    t.push_back(f);
  }
  return t;
}

double MeanAbs(const std::vector<double>& v, double centre = 0) {
  double s = 0;
  for (double x : v) s += std::abs(x - centre);
  return s / v.size();
}

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

TEST(BoxNoiseTest, LateralHeightAndDepthMatchTheSpec) {
  const NoiseConfig c = Noise();
  BoxNoise noise(c);
  NoiseRng rng(3);
  const BoxState box{20, 0, 0.8, 4.6, 1.95, 1.73, 0.3};
  constexpr int N = 200000;
  std::vector<double> depth_log, lateral, height;
  for (int i = 0; i < N; ++i) {
    const BoxState b = noise.Perturb(box, {0, 0}, rng);
    depth_log.push_back(std::log1p((b.x - 20) / 20));
    lateral.push_back(b.y);
    height.push_back(b.z - 0.8);
    ASSERT_GE(b.yaw, -M_PI);
    ASSERT_LT(b.yaw, M_PI);
  }
  const double s = 0.5, d = 20;
  // Lateral: Laplace(0, 0.006 s d); E|x| = b.
  EXPECT_NEAR(Median(lateral), 0.0, 0.002);
  EXPECT_NEAR(MeanAbs(lateral), 0.006 * s * d, 0.02 * 0.006 * s * d);
  // Height: Laplace(0.08 s, s (0.20 + 0.006 d)): median at the location, E|x - loc| = scale.
  EXPECT_NEAR(Median(height), 0.08 * s, 0.005);
  EXPECT_NEAR(MeanAbs(height, 0.08 * s), s * (0.20 + 0.006 * d), 0.02 * s * (0.20 + 0.006 * d));
  // Depth: log(1 + depth / d) ~ N(0, 0.07 s) but for the 1.5 % of outliers; the robust spread
  // (1.4826 MAD) ignores them.
  std::vector<double> dev;
  for (double v : depth_log) dev.push_back(std::abs(v));
  EXPECT_NEAR(1.4826 * Median(dev), 0.07 * s, 0.03 * 0.07 * s);
}

TEST(BoxNoiseTest, DepthOutlierWeightAndScale) {
  NoiseConfig c = Noise();
  c.set_depth_log_std(0);  // only outliers move the depth
  BoxNoise noise(c);
  NoiseRng rng(4);
  constexpr int N = 400000;
  int moved = 0;
  double sum_abs = 0;
  for (int i = 0; i < N; ++i) {
    const double depth = noise.Perturb({30, 0, 0.8, 4.6, 1.95, 1.73, 0}, {0, 0}, rng).x - 30;
    if (depth != 0) {
      ++moved;
      sum_abs += std::abs(depth);
    }
  }
  const double p = 0.015, sigma = std::sqrt(p * (1 - p) / N);
  EXPECT_NEAR(static_cast<double>(moved) / N, p, 4 * sigma);
  EXPECT_NEAR(sum_abs / moved, 0.5 * (0.50 + 0.020 * 30), 0.05 * 0.5 * (0.50 + 0.020 * 30));
}

TEST(BoxNoiseTest, SizeShrinksWithOneSharedFactor) {
  NoiseConfig c = Noise();
  c.set_length_laplace_m(0);
  c.set_width_laplace_m(0);
  c.set_height_laplace_m(0);
  BoxNoise noise(c);
  NoiseRng rng(5);
  const BoxState box{10, 0, 0.8, 5.6, 2.15, 1.53, 0};
  std::vector<double> log_factor;
  for (int i = 0; i < 100000; ++i) {
    const BoxState b = noise.Perturb(box, {0, 0}, rng);
    const double fl = b.l / (5.6 + 0.1 * (4.60 - 5.6));
    const double fw = b.w / (2.15 + 0.1 * (1.95 - 2.15));
    const double fh = b.h / (1.53 + 0.1 * (1.73 - 1.53));
    ASSERT_NEAR(fl, fw, 1e-12);
    ASSERT_NEAR(fl, fh, 1e-12);
    log_factor.push_back(std::log(fl));
  }
  double sq = 0;
  for (double v : log_factor) sq += v * v;
  EXPECT_NEAR(std::sqrt(sq / log_factor.size()), 0.06 * 0.5, 0.01 * 0.03);
  // Floors.
  c = Noise();
  c.set_size_log_std(0);
  BoxNoise tiny(c);
  for (int i = 0; i < 1000; ++i) {
    const BoxState b = tiny.Perturb({10, 0, 0.8, 0.1, 0.1, 0.1, 0}, {0, 0}, rng);
    EXPECT_GE(b.l, 0.5);
    EXPECT_GE(b.w, 0.3);
    EXPECT_GE(b.h, 0.3);
  }
}

TEST(BoxNoiseTest, YawMixtureWeightsAndWrap) {
  NoiseConfig c = Noise();
  c.set_p_flip(0.05);  // large weights, so that sampling error is small
  BoxNoise noise(c);
  NoiseRng rng(6);
  constexpr int N = 400000;
  int flipped = 0, sideways = 0;
  for (int i = 0; i < N; ++i) {
    const BoxState b = noise.Perturb({10, 0, 0.8, 4.6, 1.95, 1.73, 3.0}, {0, 0}, rng);
    ASSERT_GE(b.yaw, -M_PI);
    ASSERT_LT(b.yaw, M_PI);
    const double dy = std::abs(geometry::WrapToPi(b.yaw - 3.0));
    flipped += dy > M_PI - 0.4;
    sideways += std::abs(dy - M_PI / 2) < 0.4;
  }
  // Flip: 0.05 (1 - e^-5) plus the uniform part's 0.005 * 0.8 / (2 pi).
  const double p_flip = 0.05 * (1 - std::exp(-5.0)) + 0.005 * 0.8 / (2 * M_PI);
  const double p_side = 0.02 * (1 - std::exp(-5.0)) + 0.005 * 1.6 / (2 * M_PI);
  EXPECT_NEAR(static_cast<double>(flipped) / N, p_flip, 4 * std::sqrt(p_flip / N));
  EXPECT_NEAR(static_cast<double>(sideways) / N, p_side, 4 * std::sqrt(p_side / N));
}

TEST(BoxNoiseTest, DeterministicPerWindowAndCorrelatedMode) {
  const Track truth = MakeTrack([](double t) { return Eigen::Vector2d(10 + 5 * t, 2); }, 6);
  // A target standing straight ahead: its y error is the lateral error alone.
  const Track ahead = MakeTrack([](double) { return Eigen::Vector2d(15, 0); }, 6);
  BoxNoise noise(Noise());
  const Track a = noise.Apply(truth, 17), b = noise.Apply(truth, 17), c = noise.Apply(truth, 18);
  EXPECT_EQ(a[3].box.x, b[3].box.x);
  EXPECT_NE(a[3].box.x, c[3].box.x);
  // Correlated: consecutive lateral errors correlate at about rho.
  NoiseConfig cc = Noise();
  cc.set_temporal_correlation(0.8);
  BoxNoise correlated(cc);
  double sxy = 0, sxx = 0;
  for (int w = 0; w < 20000; ++w) {
    const Track n = correlated.Apply(ahead, w);
    for (size_t k = 1; k < n.size(); ++k) {
      const double e0 = n[k - 1].box.y, e1 = n[k].box.y;
      sxy += e0 * e1;
      sxx += e0 * e0;
    }
  }
  EXPECT_NEAR(sxy / sxx, 0.8, 0.03);
}

TEST(BoxNoiseTest, OcclusionGrowsTheErrorsOfTargetsWithFewPoints) {
  // The same draws (same window), one frame with no lidar point and one with plenty: the
  // lateral error (a target straight ahead: its y) grows by 1 + gain, and not at all from
  // occlusion_points on; unknown counts (-1) are not grown.
  Track ahead = MakeTrack([](double) { return Eigen::Vector2d(15, 0); }, 6);
  NoiseConfig c = Noise();
  c.set_occlusion_gain(1.5);
  c.set_occlusion_points(60);
  const BoxNoise plain(Noise()), grown(c);
  for (int w = 0; w < 50; ++w) {
    for (TrackFrame& f : ahead) f.num_lidar_pts = 0;
    const Track hidden = grown.Apply(ahead, w);
    const Track base = plain.Apply(ahead, w);
    for (size_t k = 0; k < ahead.size(); ++k) {
      EXPECT_NEAR(hidden[k].box.y, 2.5 * base[k].box.y, 1e-9 + 1e-9 * std::abs(base[k].box.y));
    }
    for (TrackFrame& f : ahead) f.num_lidar_pts = 120;
    const Track seen = grown.Apply(ahead, w);
    for (TrackFrame& f : ahead) f.num_lidar_pts = -1;
    const Track unknown = grown.Apply(ahead, w);
    for (size_t k = 0; k < ahead.size(); ++k) {
      EXPECT_EQ(seen[k].box.y, base[k].box.y);
      EXPECT_EQ(unknown[k].box.y, base[k].box.y);
    }
  }
}

TEST(EstimatorsTest, FiniteDifferenceIsExactOnConstantVelocity) {
  const Track t = MakeTrack([](double s) { return Eigen::Vector2d(5 + 7 * s, -3 + 2 * s); });
  const Eigen::Vector2d v = FiniteDifference(t);
  EXPECT_NEAR(v.x(), 7, 1e-12);
  EXPECT_NEAR(v.y(), 2, 1e-12);
}

// Offline windows (issue 32): the estimate at an interior target reads both sides.
TEST(EstimatorsTest, FiniteDifferenceAtATargetIsCentral) {
  // Constant acceleration: a central difference is exact at its centre, a one-sided one at the
  // midpoint of its two frames.
  auto p = [](double s) {
    return Eigen::Vector2d(5 + 7 * s + 1.5 * s * s, -3 + 2 * s - 0.5 * s * s);
  };
  auto v = [](double s) { return Eigen::Vector2d(7 + 3 * s, 2 - s); };
  const Track t = MakeTrack(p, 7);
  EXPECT_NEAR((FiniteDifference(t, 3) - v(1.5)).norm(), 0, 1e-9);
  EXPECT_NEAR((FiniteDifference(t) - v(2.75)).norm(), 0, 1e-9);
  EXPECT_NEAR((FiniteDifference(t, 6) - v(2.75)).norm(), 0, 1e-9);
  EXPECT_NEAR((FiniteDifference(t, 0) - v(0.25)).norm(), 0, 1e-9);
}

TEST(EstimatorsTest, CeresFitsAtAnInteriorTarget) {
  const EstimatorConfig c = Estimators();
  const Track cv = MakeTrack([](double s) { return Eigen::Vector2d(-8 + 9 * s, 15 - 4 * s); }, 7);
  EXPECT_NEAR(
      (CeresTrajectoryFit(c, cv, MotionModel::kConstantVelocity, 3) - Eigen::Vector2d(9, -4))
          .norm(),
      0, 1e-6);
  const double w = 10.0 / 30.0;  // a circle of radius 30 m at 10 m/s
  const Track turn = MakeTrack(
      [w](double s) { return Eigen::Vector2d(30 * std::sin(w * s), 30 - 30 * std::cos(w * s)); }, 7,
      {-5, 0});
  for (int target : {0, 3, 6}) {
    const double s = 0.5 * target;
    const Eigen::Vector2d v = CeresTrajectoryFit(c, turn, MotionModel::kConstantTurnRate, target);
    EXPECT_NEAR((v - 10 * Eigen::Vector2d(std::cos(w * s), std::sin(w * s))).norm(), 0, 1e-5)
        << target;
  }
}

TEST(EstimatorsTest, KalmanRtsAtTheCentreBeatsTheFilterAtTheEnd) {
  // The registry's kalman_rts at a target is the smoothed state there with its smoothed
  // covariance; at the centre of seven frames it is tighter than at the end of the four up to
  // it (the same boxes, cut at the target, as the method runs online), and on drawn noise its
  // error is smaller.
  const EstimatorConfig c = Estimators();
  const LidarEstimatorConfig lidar;
  const std::vector<TargetPoints> no_points;
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0, 0.4);
  double offline_error = 0, online_error = 0;
  const int draws = 400;
  for (int d = 0; d < draws; ++d) {
    Track t = MakeTrack([](double s) { return Eigen::Vector2d(20 + 8 * s, 5 - 1 * s); }, 7);
    for (TrackFrame& f : t) {
      f.box.x += n(rng);
      f.box.y += n(rng);
    }
    const Track causal(t.begin(), t.begin() + 4);
    const auto offline = EstimateByName("kalman_rts", {c, lidar, t, no_points, 3});
    const auto online = EstimateByName("kalman_rts", {c, lidar, causal, no_points});
    ASSERT_TRUE(offline.ok() && online.ok());
    if (d == 0) {
      std::vector<Eigen::Matrix4d> P;
      const auto states = KalmanRtsStates(c, t, nullptr, &P);
      EXPECT_EQ(offline->velocity, states[3].tail<2>());
      const Eigen::Matrix2d P_v = P[3].bottomRightCorner<2, 2>();
      EXPECT_EQ(offline->covariance, P_v);
      EXPECT_LT(offline->covariance.trace(), 0.8 * online->covariance.trace());
    }
    offline_error += (offline->velocity - Eigen::Vector2d(8, -1)).norm() / draws;
    online_error += (online->velocity - Eigen::Vector2d(8, -1)).norm() / draws;
  }
  EXPECT_LT(offline_error, 0.8 * online_error) << offline_error << " vs " << online_error;
}

TEST(EstimatorsTest, KalmanRtsEqualsTheBatchPosterior) {
  // The smoothed states are the posterior means of a linear-Gaussian model, which the normal
  // equations of the stacked problem give directly.
  const EstimatorConfig c = Estimators();
  Track t =
      MakeTrack([](double s) { return Eigen::Vector2d(12 + 6 * s + 0.3 * std::sin(5 * s), 4 + s); },
                5, {1, -2});
  t[3].timestamp_us += 20'000;  // uneven spacing
  std::vector<Eigen::Matrix4d> smoothed_P;
  const std::vector<Eigen::Vector4d> smoothed = KalmanRtsStates(c, t, nullptr, &smoothed_P);
  // Prior: x_0 ~ N((z_0, 0), diag(R_xx, R_yy, 100, 100)), x_k = F x_(k-1) + w_k; the filter
  // starts from z_0, so z_1 .. z_(n-1) are the observations. Condition the joint Gaussian.
  const int n = static_cast<int>(t.size()), N = 4 * n, M = 2 * (n - 1);
  Eigen::VectorXd mu(N);
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(N, N);
  std::vector<Eigen::Matrix4d> F(n, Eigen::Matrix4d::Identity());
  {
    const Eigen::Vector2d z0(t[0].box.x, t[0].box.y);
    const Eigen::Matrix2d R0 = MeasurementCovariance(c, z0, t[0].ego_xy);
    mu.segment<4>(0) << z0, 0, 0;
    S.block<4, 4>(0, 0) = Eigen::Vector4d(R0(0, 0), R0(1, 1), 100, 100).asDiagonal();
  }
  for (int k = 1; k < n; ++k) {
    const double dt = SecondsBetween(t[k - 1], t[k]);
    F[k](0, 2) = F[k](1, 3) = dt;
    Eigen::Matrix4d Q = Eigen::Matrix4d::Zero();
    const double q = 0.25;  // sigma_a^2
    for (int a = 0; a < 2; ++a) {
      Q(a, a) = q * std::pow(dt, 4) / 4;
      Q(a, a + 2) = Q(a + 2, a) = q * std::pow(dt, 3) / 2;
      Q(a + 2, a + 2) = q * dt * dt;
    }
    mu.segment<4>(4 * k) = F[k] * mu.segment<4>(4 * (k - 1));
    for (int j = 0; j < k; ++j) {
      S.block<4, 4>(4 * k, 4 * j) = F[k] * S.block<4, 4>(4 * (k - 1), 4 * j);
      S.block<4, 4>(4 * j, 4 * k) = S.block<4, 4>(4 * k, 4 * j).transpose();
    }
    S.block<4, 4>(4 * k, 4 * k) =
        F[k] * S.block<4, 4>(4 * (k - 1), 4 * (k - 1)) * F[k].transpose() + Q;
  }
  Eigen::MatrixXd Hs = Eigen::MatrixXd::Zero(M, N), Rs = Eigen::MatrixXd::Zero(M, M);
  Eigen::VectorXd z(M);
  for (int k = 1; k < n; ++k) {
    const Eigen::Vector2d zk(t[k].box.x, t[k].box.y);
    Hs(2 * (k - 1), 4 * k) = Hs(2 * (k - 1) + 1, 4 * k + 1) = 1;
    Rs.block<2, 2>(2 * (k - 1), 2 * (k - 1)) = MeasurementCovariance(c, zk, t[k].ego_xy);
    z.segment<2>(2 * (k - 1)) = zk;
  }
  const Eigen::VectorXd x =
      mu + S * Hs.transpose() * (Hs * S * Hs.transpose() + Rs).ldlt().solve(z - Hs * mu);
  const Eigen::MatrixXd gain = S * Hs.transpose() * (Hs * S * Hs.transpose() + Rs).inverse();
  const Eigen::MatrixXd posterior = S - gain * Hs * S;  // the smoothed covariances, block-diagonal
  ASSERT_EQ(smoothed_P.size(), static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) {
    for (int i = 0; i < 4; ++i) EXPECT_NEAR(smoothed[k][i], x[4 * k + i], 1e-8) << k << " " << i;
    EXPECT_LT((smoothed_P[k] - posterior.block<4, 4>(4 * k, 4 * k)).norm(), 1e-8) << k;
  }
}

TEST(EstimatorsTest, CeresRecoversNoiseFreeConstantVelocityAndTurnRate) {
  const EstimatorConfig c = Estimators();
  const Track cv =
      MakeTrack([](double s) { return Eigen::Vector2d(-8 + 9 * s, 15 - 4 * s); }, 4, {2, 1});
  const Eigen::Vector2d v_cv = CeresTrajectoryFit(c, cv, MotionModel::kConstantVelocity);
  EXPECT_NEAR(v_cv.x(), 9, 1e-6);
  EXPECT_NEAR(v_cv.y(), -4, 1e-6);
  // A circle of radius 30 m at 10 m/s: yaw rate 1/3 rad/s.
  const double w = 10.0 / 30.0;
  auto circle = [w](double s) {
    return Eigen::Vector2d(30 * std::sin(w * s), 30 - 30 * std::cos(w * s));
  };
  const Track turn = MakeTrack(circle, 4, {-5, 0});
  const Eigen::Vector2d v = CeresTrajectoryFit(c, turn, MotionModel::kConstantTurnRate);
  const double tf = 1.5;
  EXPECT_NEAR(v.x(), 10 * std::cos(w * tf), 1e-5);
  EXPECT_NEAR(v.y(), 10 * std::sin(w * tf), 1e-5);
  // The constant-velocity fit cannot follow the turn.
  EXPECT_GT((CeresTrajectoryFit(c, turn, MotionModel::kConstantVelocity) - v).norm(), 0.1);
  const LidarEstimatorConfig lidar;
  const std::vector<TargetPoints> no_points;
  const EstimatorInput input{c, lidar, turn, no_points};
  const auto ctrv = EstimateByName("ceres_ctrv", input);
  ASSERT_TRUE(ctrv.ok()) << ctrv.status();
  EXPECT_NEAR((ctrv->velocity - v).norm(), 0, 1e-9);
  // kalman_rts_tuned: Kalman + RTS with tuned_sigma_a_mps2; kalman_rts keeps sigma_a_mps2.
  EstimatorConfig tuned = c;
  tuned.set_tuned_sigma_a_mps2(3.0);
  const auto tuned_estimate = EstimateByName("kalman_rts_tuned", {tuned, lidar, turn, no_points});
  ASSERT_TRUE(tuned_estimate.ok()) << tuned_estimate.status();
  EstimatorConfig three = c;
  three.set_sigma_a_mps2(3.0);
  EXPECT_EQ(tuned_estimate->velocity, KalmanRtsStates(three, turn).back().tail<2>());
  const auto untuned = EstimateByName("kalman_rts", {tuned, lidar, turn, no_points});
  ASSERT_TRUE(untuned.ok()) << untuned.status();
  EXPECT_EQ(untuned->velocity, KalmanRtsStates(c, turn).back().tail<2>());
  EXPECT_GT((tuned_estimate->velocity - untuned->velocity).norm(), 1e-3);
}

TEST(EvaluationTest, StatsMatchNumpyPercentiles) {
  const ErrorStats s = Stats({4, 1, 3, 2});
  EXPECT_EQ(s.windows, 4);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_DOUBLE_EQ(s.p90, 3.7);  // numpy.percentile([1,2,3,4], 90)
  EXPECT_DOUBLE_EQ(s.p95, 3.85);
  EXPECT_TRUE(std::isnan(Stats({}).mean));
}

TEST(EvaluationTest, ReportsAndCsv) {
  std::vector<WindowResult> results(2);
  for (int i = 0; i < 2; ++i) {
    results[i].window_id = i;
    results[i].truth = MakeTrack([i](double s) { return Eigen::Vector2d(5 + 20 * i + 3 * s, 0); });
    results[i].noisy = results[i].truth;
    results[i].label = {3, 0};
    results[i].estimates["fd"] = {3 + 1.0 + i, 0};
    results[i].estimates["kalman_rts"] = {3, 0.5};
    results[i].sample_tokens = {"a", "b", "c", "d"};
  }
  results[1].instance_token = "other";
  const Report report = Evaluate(results, {"fd", "kalman_rts"});
  const auto& reports = report.methods;
  ASSERT_EQ(reports.size(), 2u);
  EXPECT_DOUBLE_EQ(reports[0].all.mean, 1.5);
  EXPECT_DOUBLE_EQ(reports[1].all.mean, 0.5);
  EXPECT_EQ(reports[0].instances, 2);
  EXPECT_EQ(reports[0].by_distance[0].stats.windows, 1);  // 9.5 m away
  EXPECT_EQ(reports[0].by_distance[2].stats.windows, 1);  // 29.5 m away
  EXPECT_EQ(report.reference, "kalman_rts");
  const Json json = ReportJson(report);
  EXPECT_EQ(json["methods"][0]["name"], "fd");
  EXPECT_EQ(json["methods"][0]["windows"], 2);
  EXPECT_EQ(json["methods"][0]["mean_mps"], 1.5);
  EXPECT_EQ(json["reference"], "kalman_rts");
  // An empty bin (10-20 m) is null on purpose; the report still dumps.
  EXPECT_EQ(json["methods"][0]["by_distance"][1]["windows"], 0);
  EXPECT_TRUE(json["methods"][0]["by_distance"][1]["mean_mps"].is_null());
  EXPECT_TRUE(DumpJson(json).ok());
  const std::string md = ReportMarkdown(report, "t", "x: 1\n");
  EXPECT_THAT(md, ::testing::HasSubstr(
                      "| kalman_rts | 2 | 2 | 2 | 0.500 [0.500, 0.500] m/s | [0.500, 0.500] |"));
  EXPECT_THAT(md, ::testing::HasSubstr("-66.7 %"));
  const std::string csv = WindowsCsv(results, {"fd", "kalman_rts"});
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 1 + 8);
  EXPECT_THAT(csv,
              ::testing::HasSubstr(",label_vx,label_vy,fd_vx,fd_vy,kalman_rts_vx,kalman_rts_vy\n"));
  EXPECT_THAT(csv, ::testing::HasSubstr(",3,0,4,0,3,0.5\n"));
}

}  // namespace
}  // namespace bevel::estimation
