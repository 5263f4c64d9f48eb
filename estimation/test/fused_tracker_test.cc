#include "estimation/fused_tracker.h"

#include <random>

#include "estimation/estimators.h"
#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

EstimatorConfig Config() {
  EstimatorConfig c;
  EXPECT_TRUE(ResolveEstimatorConfig(&c).ok());
  return c;
}

// Centres of a target at constant velocity (4, -1) m/s, every 0.5 s.
std::vector<FusedMeasurement> Centres(int n, double centre_std_m, std::mt19937_64* rng) {
  std::normal_distribution<double> normal;
  std::vector<FusedMeasurement> out(n);
  for (int k = 0; k < n; ++k) {
    out[k].timestamp_us = 500'000LL * k;
    out[k].centre_xy = Eigen::Vector2d(10, 3) + 0.5 * k * Eigen::Vector2d(4, -1) +
                       centre_std_m * Eigen::Vector2d(normal(*rng), normal(*rng));
    out[k].centre_covariance = centre_std_m * centre_std_m * Eigen::Matrix2d::Identity();
  }
  return out;
}

TEST(FusedTrackerTest, WithoutVelocitiesItIsKalmanRtsAtTheLastFrame) {
  std::mt19937_64 rng(5);
  const std::vector<FusedMeasurement> centres = Centres(6, 0.3, &rng);
  FusedTracker tracker(Config());
  Eigen::Vector4d x;
  Track track;
  std::vector<Eigen::Matrix2d> R;
  for (const FusedMeasurement& m : centres) {
    x = tracker.Update(m);
    TrackFrame f;
    f.timestamp_us = m.timestamp_us;
    f.box.x = m.centre_xy.x();
    f.box.y = m.centre_xy.y();
    track.push_back(f);
    R.push_back(m.centre_covariance);
  }
  std::vector<Eigen::Matrix4d> P;
  // The smoother's last state is the forward filter's.
  const Eigen::Vector4d rts = KalmanRtsStates(Config(), track, &R, &P).back();
  EXPECT_LT((x - rts).norm(), 1e-9);
  EXPECT_LT((tracker.covariance() - P.back()).norm(), 1e-9);
}

TEST(FusedTrackerTest, AnExactVelocityIsTaken) {
  std::mt19937_64 rng(6);
  std::vector<FusedMeasurement> centres = Centres(3, 0.3, &rng);
  centres.back().velocity_mps = Eigen::Vector2d(2.5, 0.5);
  centres.back().velocity_covariance = 1e-12 * Eigen::Matrix2d::Identity();
  FusedTracker tracker(Config());
  Eigen::Vector4d x;
  for (const FusedMeasurement& m : centres) x = tracker.Update(m);
  EXPECT_LT((x.tail<2>() - Eigen::Vector2d(2.5, 0.5)).norm(), 1e-5);
  EXPECT_LT((tracker.covariance().bottomRightCorner<2, 2>()).norm(), 1e-10);
}

TEST(FusedTrackerTest, FusingBeatsEitherAlone) {
  // Velocity measurements with their true covariance at every frame from the third on: the
  // fused velocity's error is below both the centres-only filter's and the measurements'. The
  // filter's process noise is small, as the target's acceleration is 0: a filter that expects
  // more discounts its centres and over-weights the measurements.
  EstimatorConfig config = Config();
  config.set_sigma_a_mps2(0.1);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  const double velocity_std = 0.4;
  double fused = 0, centres_only = 0, measured = 0;
  const int trials = 2000;
  for (int t = 0; t < trials; ++t) {
    std::vector<FusedMeasurement> ms = Centres(8, 0.4, &rng);
    FusedTracker with(config), without(config);
    Eigen::Vector2d last_measured;
    for (size_t k = 0; k < ms.size(); ++k) {
      without.Update(ms[k]);
      if (k >= 2) {
        last_measured =
            Eigen::Vector2d(4, -1) + velocity_std * Eigen::Vector2d(normal(rng), normal(rng));
        ms[k].velocity_mps = last_measured;
        ms[k].velocity_covariance = velocity_std * velocity_std * Eigen::Matrix2d::Identity();
      }
      with.Update(ms[k]);
    }
    fused += (with.state().tail<2>() - Eigen::Vector2d(4, -1)).norm();
    centres_only += (without.state().tail<2>() - Eigen::Vector2d(4, -1)).norm();
    measured += (last_measured - Eigen::Vector2d(4, -1)).norm();
  }
  EXPECT_LT(fused, 0.9 * centres_only);
  EXPECT_LT(fused, 0.9 * measured);
}

}  // namespace
}  // namespace bevel::estimation
