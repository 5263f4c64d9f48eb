// The point-based estimators against targets moved and turned by known amounts, and their
// degenerate cases (no points, one side seen, a wall beside the target); lidar_fused's one
// size per track, its gate and its heading variant.
#include "estimation/lidar_estimators.h"

#include <cmath>
#include <random>

#include "base/textproto.h"
#include "estimation/estimator_registry.h"
#include "estimation/estimators.h"
#include "estimation/lidar_fusion.h"
#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

constexpr double kDeg = M_PI / 180;
constexpr double kL = 4.5, kW = 1.9;

// The registered point-based estimators: lidar_refit_kalman, lidar_icp, lidar_sweep_flow,
// lidar_fused, lidar_fused_heading.
std::vector<std::string> PointBasedNames() {
  std::vector<std::string> names;
  for (const EstimatorFamily* f : RegisteredEstimators(/*with_points=*/true)) {
    for (const EstimatorMethod& m : f->methods) {
      if (f->needs_points) names.push_back(m.name);
    }
  }
  return names;
}

Estimate ByName(const std::string& name, const LidarEstimatorConfig& lidar,
                const EstimatorConfig& estimators, const Track& noisy,
                const std::vector<TargetPoints>& points, int target = -1) {
  auto e = EstimateByName(name, {estimators, lidar, noisy, points, target});
  EXPECT_TRUE(e.ok()) << e.status();
  return e.ok() ? *e : Estimate{Eigen::Vector2d::Constant(std::nan(""))};
}

LidarEstimatorConfig Config() {
  LidarEstimatorConfig c;
  EXPECT_TRUE(ResolveLidarEstimatorConfig(&c).ok());
  return c;
}
EstimatorConfig Estimators() {
  EstimatorConfig c;
  EXPECT_TRUE(ResolveEstimatorConfig(&c).ok());
  return c;
}

// A car of kL x kW at (x, y, yaw), seen from `sensor`: points every `step` m along the sides
// that face the sensor, at three heights, at body-fixed positions (so that the same points
// move rigidly with the car), plus flat ground around it.
void AddCar(double x, double y, double yaw, const Eigen::Vector2d& sensor, double lag,
            TargetPoints* out, double step = 0.02, bool ground = true) {
  const Eigen::Vector2d c(x, y), u(std::cos(yaw), std::sin(yaw)), v(-std::sin(yaw), std::cos(yaw));
  struct Side {
    Eigen::Vector2d a, b, normal;
  };
  const Side sides[4] = {{c - kL / 2 * u - kW / 2 * v, c + kL / 2 * u - kW / 2 * v, -v},
                         {c + kL / 2 * u - kW / 2 * v, c + kL / 2 * u + kW / 2 * v, u},
                         {c + kL / 2 * u + kW / 2 * v, c - kL / 2 * u + kW / 2 * v, v},
                         {c - kL / 2 * u + kW / 2 * v, c - kL / 2 * u - kW / 2 * v, -u}};
  for (const Side& s : sides) {
    if ((sensor - 0.5 * (s.a + s.b)).dot(s.normal) <= 0) continue;
    const double len = (s.b - s.a).norm();
    for (double t = 0; t <= len + 1e-9; t += step) {
      const Eigen::Vector2d p = s.a + (s.b - s.a) * (t / len);
      for (double z : {0.6, 1.0, 1.4}) {
        out->xyz.emplace_back(p.x(), p.y(), z);
        out->time_lag_s.push_back(lag);
      }
    }
  }
  if (!ground) return;
  for (double gx = -5; gx <= 5; gx += 0.4) {
    for (double gy = -4; gy <= 4; gy += 0.4) {
      const Eigen::Vector2d p = c + Eigen::Vector2d(gx, gy);
      const Eigen::Vector2d local((p - c).dot(u), (p - c).dot(v));
      if (std::abs(local.x()) < kL / 2 && std::abs(local.y()) < kW / 2) continue;
      out->xyz.emplace_back(p.x(), p.y(), 0.0);
      out->time_lag_s.push_back(lag);
    }
  }
}

TrackFrame Frame(int64_t t_us, double x, double y, double yaw, double l = kL, double w = kW) {
  TrackFrame f;
  f.timestamp_us = t_us;
  f.ego_xy = Eigen::Vector2d::Zero();
  f.box = {x, y, 0.9, l, w, 1.6, yaw};
  return f;
}

TEST(LidarEstimatorsTest, IcpRecoversAKnownMotion) {
  const Eigen::Vector2d sensor = Eigen::Vector2d::Zero();
  const double theta = 2.5 * kDeg;
  const Eigen::Vector2d centre(12, 6), move(0.73, -0.41);
  TargetPoints a, b;
  AddCar(centre.x(), centre.y(), 0.3, sensor, 0, &a, 0.05, false);
  AddCar(centre.x() + move.x(), centre.y() + move.y(), 0.3 + theta, sensor, 0, &b, 0.05, false);
  std::vector<Eigen::Vector2d> src, dst;
  for (const auto& p : a.xyz) src.push_back(p.head<2>());
  for (const auto& p : b.xyz) dst.push_back(p.head<2>());
  // Initial guess from "noisy boxes": off by half a metre and a degree.
  PlanarMotion init;
  init.theta = theta + 1 * kDeg;
  init.t = Eigen::Vector2d(0.4, 0.1) + centre + move -
           Eigen::Rotation2Dd(init.theta).toRotationMatrix() * centre;
  const PlanarMotion m = RegisterIcp(Config(), src, dst, init);
  ASSERT_TRUE(m.ok);
  EXPECT_NEAR(m.theta, theta, 0.2 * kDeg);
  // The car's centre goes where it went.
  EXPECT_LT((m.Apply(centre) - (centre + move)).norm(), 0.02);
}

TEST(LidarEstimatorsTest, RectangleFitRecoversCentreAndYaw) {
  const Eigen::Vector2d sensor = Eigen::Vector2d::Zero();
  TargetPoints pts;
  AddCar(14, 7, 0.4, sensor, 0, &pts);
  // The noisy box: 0.9 m off, 4 degrees off; its size is the prior.
  const TrackFrame noisy = Frame(0, 14.7, 6.4, 0.4 + 4 * kDeg);
  const auto cluster = TargetCluster(Config(), noisy, pts, -1, 0.025);
  ASSERT_GT(cluster.size(), 100u);
  for (const auto& p : cluster) ASSERT_GT(std::abs(p.x()) + std::abs(p.y()), 0);  // no ground
  const BoxFit fit = FitRectangle(Config(), Estimators(), noisy, cluster);
  EXPECT_EQ(fit.flags, kLidarOk);
  EXPECT_LT((fit.centre - Eigen::Vector2d(14, 7)).norm(), 0.02);
  EXPECT_LT(std::abs(std::remainder(fit.yaw - 0.4, 2 * M_PI)), 0.2 * kDeg);
  EXPECT_TRUE(fit.covariance.allFinite());
}

// A car at constant velocity past a parked sensor, four keyframes 0.5 s apart; noisy boxes
// off by up to a metre with a wrong size prior.
struct Scenario {
  Track noisy;
  std::vector<TargetPoints> points;
  Eigen::Vector2d velocity{7.0, 1.2};
};
Scenario MovingCar(bool sweeps) {
  Scenario s;
  std::mt19937 rng(2);
  std::normal_distribution<double> n(0, 0.6);
  const double yaw = std::atan2(s.velocity.y(), s.velocity.x());
  for (int k = 0; k < 4; ++k) {
    const double t = 0.5 * (k - 3);
    const Eigen::Vector2d c = Eigen::Vector2d(20, 9) + s.velocity * t;
    s.noisy.push_back(Frame(1'000'000 + 500'000 * k, c.x() + n(rng), c.y() + n(rng),
                            yaw + 0.05 * n(rng), 4.8, 2.0));
    TargetPoints p;
    for (int sweep = 0; sweep < (sweeps ? 10 : 1); ++sweep) {
      const double lag = 0.05 * sweep;
      const Eigen::Vector2d cs = c - s.velocity * lag;
      AddCar(cs.x(), cs.y(), yaw, Eigen::Vector2d::Zero(), lag, &p, 0.05, sweep == 0);
    }
    s.points.push_back(p);
  }
  return s;
}

TEST(LidarEstimatorsTest, VelocitiesOfACarAtConstantVelocity) {
  const Scenario s = MovingCar(true);
  const auto c = Config();
  const auto e = Estimators();
  const double box_only = (KalmanRtsStates(e, s.noisy).back().tail<2>() - s.velocity).norm();
  for (const std::string& name : PointBasedNames()) {
    const Estimate est = ByName(name, c, e, s.noisy, s.points);
    EXPECT_EQ(est.flags, kLidarOk) << name << ": " << FlagNames(est.flags);
    EXPECT_LT((est.velocity - s.velocity).norm(), 0.1) << name;
    EXPECT_LT((est.velocity - s.velocity).norm(), box_only) << name;
  }
}

// An offline window (issue 32): a car braking at 2 m/s^2 through seven keyframes, the target the
// middle one. Its velocity there is 3 m/s above the last frame's, so an estimate made at the
// wrong frame is far off; each point-based estimator, reading the frames on both sides, is near
// the target's.
TEST(LidarEstimatorsTest, OfflineTargetsAreEstimatedFromBothSides) {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0, 0.4);
  const Eigen::Vector2d v0(10.0, 1.0), a(-2.0, 0.0);  // velocity at the target, acceleration
  const int frames = 7, target = 3;
  Track noisy;
  std::vector<TargetPoints> points;
  for (int k = 0; k < frames; ++k) {
    const double t = 0.5 * (k - target);
    const Eigen::Vector2d c = Eigen::Vector2d(15, 8) + v0 * t + 0.5 * a * t * t;
    const Eigen::Vector2d v = v0 + a * t;
    const double yaw = std::atan2(v.y(), v.x());
    noisy.push_back(Frame(1'000'000 + 500'000 * k, c.x() + n(rng), c.y() + n(rng), yaw, 4.8, 2.0));
    TargetPoints p;
    for (int sweep = 0; sweep < (k == target ? 10 : 1); ++sweep) {
      const double lag = 0.05 * sweep;
      const Eigen::Vector2d cs = c - v * lag;
      AddCar(cs.x(), cs.y(), yaw, Eigen::Vector2d::Zero(), lag, &p, 0.05, sweep == 0);
    }
    points.push_back(p);
  }
  const Eigen::Vector2d v_last = v0 + a * 0.5 * (frames - 1 - target);
  ASSERT_GT((v_last - v0).norm(), 2.9);
  for (const std::string& name : PointBasedNames()) {
    const Estimate est = ByName(name, Config(), Estimators(), noisy, points, target);
    const Eigen::Vector2d truth =
        name == "lidar_fused_heading" ? v0.dot(v0.normalized()) * v0.normalized() : v0;
    EXPECT_LT((est.velocity - truth).norm(), 0.3) << name << ": " << est.velocity.transpose();
  }
}

TEST(LidarEstimatorsTest, TooFewPointsFallBackWithAFlag) {
  const Scenario s = MovingCar(false);
  const auto e = Estimators();
  const Eigen::Vector2d kalman = KalmanRtsStates(e, s.noisy).back().tail<2>();
  for (int count : {0, 1, 3}) {
    std::vector<TargetPoints> few(4);
    for (int k = 0; k < 4; ++k) {
      for (int i = 0; i < count; ++i) {
        few[k].xyz.emplace_back(s.noisy[k].box.x + 0.3 * i, s.noisy[k].box.y, 1.0);
        few[k].time_lag_s.push_back(0.05 * i);
      }
    }
    for (const std::string& name : PointBasedNames()) {
      const Estimate est = ByName(name, Config(), e, s.noisy, few);
      EXPECT_TRUE(est.velocity.allFinite()) << name << " " << count;
      EXPECT_TRUE(est.flags & kFallback) << name << " " << count << ": " << FlagNames(est.flags);
      EXPECT_TRUE(est.flags & kTooFewPoints) << name << " " << count;
      // The heading variant: along the noisy heading, the only one it has.
      const double yaw = s.noisy.back().box.yaw;
      const Eigen::Vector2d u(std::cos(yaw), std::sin(yaw));
      const Eigen::Vector2d expected =
          name == "lidar_fused_heading" ? Eigen::Vector2d(kalman.dot(u) * u) : kalman;
      EXPECT_LT((est.velocity - expected).norm(), 1e-9) << name << " " << count;
    }
  }
}

TEST(LidarEstimatorsTest, OneSideSeenIsFlaggedAndStillRight) {
  // The sensor straight beside the car's long side: only that side is seen.
  TargetPoints pts;
  AddCar(0, 10, 0, Eigen::Vector2d::Zero(), 0, &pts);
  const TrackFrame noisy = Frame(0, 0.5, 10.6, 2 * kDeg);
  const BoxFit fit =
      FitRectangle(Config(), Estimators(), noisy, TargetCluster(Config(), noisy, pts, -1, 0.025));
  EXPECT_TRUE(fit.flags & kOneSide) << FlagNames(fit.flags);
  EXPECT_TRUE(fit.centre.allFinite());
  // The far side comes from the prior width, the ends are seen.
  EXPECT_LT((fit.centre - Eigen::Vector2d(0, 10)).norm(), 0.05);
}

TEST(LidarEstimatorsTest, WallBesideTheTarget) {
  const Eigen::Vector2d sensor = Eigen::Vector2d::Zero();
  auto with_wall = [&](double gap) {
    TargetPoints pts;
    AddCar(12, 6, 0, sensor, 0, &pts);
    // A wall along the car's far side, `gap` beyond it, 20 m long.
    for (double x = 2; x <= 22; x += 0.05) {
      for (double z : {0.5, 1.5, 2.5}) {
        pts.xyz.emplace_back(x, 6 + kW / 2 + gap, z);
        pts.time_lag_s.push_back(0);
      }
    }
    return pts;
  };
  const TrackFrame noisy = Frame(0, 12.4, 5.5, 0.02);
  // A metre away: another object; the fit is the car's.
  const TargetPoints apart = with_wall(1.0);
  const BoxFit fit =
      FitRectangle(Config(), Estimators(), noisy, TargetCluster(Config(), noisy, apart, -1, 0.025));
  EXPECT_EQ(fit.flags, kLidarOk) << FlagNames(fit.flags);
  EXPECT_LT((fit.centre - Eigen::Vector2d(12, 6)).norm(), 0.05);
  // Touching: one cluster longer than a car; the noisy box is used, flagged.
  const TargetPoints touching = with_wall(0.1);
  const BoxFit merged = FitRectangle(Config(), Estimators(), noisy,
                                     TargetCluster(Config(), noisy, touching, -1, 0.025));
  EXPECT_TRUE(merged.flags & kOversized) << FlagNames(merged.flags);
  EXPECT_EQ(merged.centre, Eigen::Vector2d(12.4, 5.5));
  // Whole windows next to the touching wall: finite, flagged.
  Scenario s = MovingCar(false);
  for (auto& p : s.points) {
    for (double x = 0; x <= 40; x += 0.05) {
      p.xyz.emplace_back(x, 0.2 * x + 6.5, 1.0);
      p.time_lag_s.push_back(0);
    }
  }
  for (const std::string& name : PointBasedNames()) {
    const Estimate est = ByName(name, Config(), Estimators(), s.noisy, s.points);
    EXPECT_TRUE(est.velocity.allFinite()) << name;
  }
}

TEST(LidarFusionTest, OneSizePerTrackFromThePoints) {
  // Noisy sizes that differ per frame, their median 0.35 m short of the car, and widths 0.1 m
  // too wide: the track's size is what the points show (the back and the right side, whole),
  // and every frame's centre is refitted with it.
  Scenario s = MovingCar(true);
  const double lengths[4] = {4.0, 4.3, 4.0, 4.9};
  for (int k = 0; k < 4; ++k) s.noisy[k].box.l = lengths[k];
  const FusedParts parts = ComputeFusedParts(Config(), Estimators(), s.noisy, s.points);
  EXPECT_NEAR(parts.length_m, kL, 0.06);
  EXPECT_NEAR(parts.width_m, kW, 0.06);
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d truth = Eigen::Vector2d(20, 9) + s.velocity * 0.5 * (k - 3);
    EXPECT_LT((parts.fits[k].centre - truth).norm(), 0.06) << k;
    ASSERT_TRUE(parts.flows[k].ok) << k << ": " << FlagNames(parts.flows[k].flags);
    EXPECT_LT((parts.flows[k].velocity - s.velocity).norm(), 0.15) << k;
  }
}

TEST(LidarFusionTest, AFlowThatDisagreesIsGatedOut) {
  // One keyframe's earliest sweep displaced by 1.2 m: its flow is off by about 2.7 m/s.
  Scenario s = MovingCar(true);
  TargetPoints& p = s.points[2];
  for (size_t i = 0; i < p.xyz.size(); ++i) {
    if (p.time_lag_s[i] > 0.4) p.xyz[i].x() += 1.2;
  }
  const FusedParts parts = ComputeFusedParts(Config(), Estimators(), s.noisy, s.points);
  ASSERT_TRUE(parts.flows[2].ok);
  ASSERT_GT((parts.flows[2].velocity - s.velocity).norm(), 1.5);
  LidarEstimatorConfig gated = Config();
  LidarEstimatorConfig open = Config();
  open.set_fused_gate_sigma(1e6);
  const double gated_error = (FuseParts(gated, parts, false).velocity - s.velocity).norm();
  const double open_error = (FuseParts(open, parts, false).velocity - s.velocity).norm();
  EXPECT_LT(gated_error, 0.1);
  EXPECT_GT(open_error, 2 * gated_error);
  // With every flow gated out it is Kalman + RTS on the refitted centres (up to the process
  // noise split at the flows' times, where the filter predicts without a measurement).
  LidarEstimatorConfig shut = Config();
  shut.set_fused_gate_sigma(1e-9);
  const Estimate centres = FuseParts(shut, parts, false);
  EXPECT_TRUE(centres.flags & kRegistrationFailed);
  Track refit = s.noisy;
  std::vector<Eigen::Matrix2d> R;
  for (int k = 0; k < 4; ++k) {
    refit[k].box.x = parts.fits[k].centre.x();
    refit[k].box.y = parts.fits[k].centre.y();
    R.push_back(parts.fits[k].covariance);
  }
  EstimatorConfig e = Estimators();
  e.set_sigma_a_mps2(shut.fused_sigma_a_mps2());
  EXPECT_LT((centres.velocity - KalmanRtsStates(e, refit, &R).back().tail<2>()).norm(), 1e-4);
}

TEST(LidarFusionTest, TheHeadingVariantMovesAlongTheRefittedHeading) {
  const Scenario s = MovingCar(true);
  const FusedParts parts = ComputeFusedParts(Config(), Estimators(), s.noisy, s.points);
  const Estimate free = FuseParts(Config(), parts, false);
  const Estimate along = FuseParts(Config(), parts, true);
  const double yaw = parts.fits.back().yaw;
  const Eigen::Vector2d u(std::cos(yaw), std::sin(yaw));
  EXPECT_LT(std::abs(along.velocity.x() * u.y() - along.velocity.y() * u.x()), 1e-9);
  EXPECT_NEAR(along.velocity.dot(u), free.velocity.dot(u), 1e-9);
  EXPECT_LT((along.velocity - s.velocity).norm(), 0.1);
}

TEST(LidarEstimatorsTest, ConfigErrorsNameTheField) {
  LidarEstimatorConfig c;
  c.set_flow_sweeps(6);
  EXPECT_NE(ResolveLidarEstimatorConfig(&c).message().find("flow_sweeps"), std::string::npos);
  c = LidarEstimatorConfig();
  c.set_margin_m(-1);
  EXPECT_NE(ResolveLidarEstimatorConfig(&c).message().find("margin_m"), std::string::npos);
  c = LidarEstimatorConfig();
  c.set_min_points(1);
  EXPECT_NE(ResolveLidarEstimatorConfig(&c).message().find("min_points"), std::string::npos);
  c = LidarEstimatorConfig();
  c.set_fused_gate_sigma(0);
  EXPECT_NE(ResolveLidarEstimatorConfig(&c).message().find("fused_gate_sigma"), std::string::npos);
}

}  // namespace
}  // namespace bevel::estimation
