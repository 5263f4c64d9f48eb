// The registry of classical estimators: the report order, every registered method equal to the
// function it names, and registration mistakes refused at start-up.
#include "estimation/estimator_registry.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "estimation/estimators.h"
#include "estimation/lidar_estimators.h"
#include "estimation/lidar_fusion.h"
#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

EstimatorConfig Estimators() {
  EstimatorConfig c;
  EXPECT_TRUE(ResolveEstimatorConfig(&c).ok());
  c.set_tuned_sigma_a_mps2(2.5);  // differs from sigma_a_mps2, so the two Kalmans differ
  return c;
}
LidarEstimatorConfig Lidar() {
  LidarEstimatorConfig c;
  EXPECT_TRUE(ResolveLidarEstimatorConfig(&c).ok());
  return c;
}

// A 4.5 x 1.9 m car driving (6, 0) m/s along its heading, boxes jittered by a few cm, and the
// outline of the car's two near sides as its points at every keyframe (the sensor at the origin).
struct Window {
  Track noisy;
  std::vector<TargetPoints> points;
};
Window MovingCar() {
  Window w;
  for (int k = 0; k < 4; ++k) {
    const double t = 0.5 * k;
    const Eigen::Vector2d c(10 + 6 * t, 4);
    TrackFrame f;
    f.timestamp_us = static_cast<int64_t>(std::llround(t * 1e6));
    f.ego_xy = Eigen::Vector2d::Zero();
    f.box = {c.x() + 0.05 * std::sin(k), c.y() - 0.04 * std::cos(k), 0.9, 4.5, 1.9, 1.6, 0.0};
    w.noisy.push_back(f);
    TargetPoints p;
    for (int sweep = 0; sweep < 3; ++sweep) {
      const double lag = 0.05 * sweep;
      const Eigen::Vector2d cs = c - lag * Eigen::Vector2d(6, 0);
      for (double s = -2.25; s <= 2.25; s += 0.05) {  // the near long side, y = cy - 0.95
        for (double z : {0.5, 1.0}) {
          p.xyz.emplace_back(cs.x() + s, cs.y() - 0.95, z);
          p.time_lag_s.push_back(lag);
        }
      }
      for (double s = -0.95; s <= 0.95; s += 0.05) {  // the near short side, x = cx - 2.25
        p.xyz.emplace_back(cs.x() - 2.25, cs.y() + s, 0.8);
        p.time_lag_s.push_back(lag);
      }
    }
    w.points.push_back(std::move(p));
  }
  return w;
}

// `names` holds `expected` in that order (other registered estimators may sit between).
bool InOrder(const std::vector<std::string>& names, const std::vector<std::string>& expected) {
  size_t next = 0;
  for (const std::string& n : names) {
    if (next < expected.size() && n == expected[next]) ++next;
  }
  return next == expected.size();
}

TEST(EstimatorRegistryTest, ReportOrderBoxOnlyThenPointBased) {
  const std::vector<std::string> box_only = EstimatorNames(/*with_points=*/false);
  const std::vector<std::string> all = EstimatorNames(/*with_points=*/true);
  EXPECT_TRUE(
      InOrder(box_only, {"fd", "kalman_rts", "kalman_rts_tuned", "ceres_cv", "ceres_ctrv"}));
  EXPECT_TRUE(InOrder(
      all, {"fd", "kalman_rts", "kalman_rts_tuned", "ceres_cv", "ceres_ctrv", "lidar_refit_kalman",
            "lidar_icp", "lidar_sweep_flow", "lidar_fused", "lidar_fused_heading"}));
  EXPECT_FALSE(InOrder({"kalman_rts", "fd"}, {"fd", "kalman_rts"}));  // the check can fail
  // Without points: exactly the families that need none, in the same order.
  std::vector<std::string> expected_box_only;
  for (const EstimatorFamily* f : RegisteredEstimators(true)) {
    for (const EstimatorMethod& m : f->methods) {
      if (!f->needs_points) expected_box_only.push_back(m.name);
    }
  }
  EXPECT_EQ(box_only, expected_box_only);
  EXPECT_EQ(std::find(box_only.begin(), box_only.end(), "lidar_fused"), box_only.end());
  // Every method has its note and a colour of its own.
  std::set<std::string> colors;
  for (const std::string& name : EstimatorNames(true)) {
    const EstimatorMethod* m = FindEstimator(name);
    ASSERT_NE(m, nullptr) << name;
    EXPECT_FALSE(m->description.empty()) << name;
    EXPECT_EQ(m->color.size(), 7u) << name;
    EXPECT_TRUE(colors.insert(m->color).second) << name << " shares " << m->color;
  }
  EXPECT_EQ(FindEstimator("residual_model"), nullptr);
}

TEST(EstimatorRegistryTest, EveryMethodIsTheFunctionItNames) {
  const Window w = MovingCar();
  const EstimatorConfig e = Estimators();
  const LidarEstimatorConfig l = Lidar();
  const EstimatorInput input{e, l, w.noisy, w.points};
  EstimatorConfig tuned = e;
  tuned.set_sigma_a_mps2(e.tuned_sigma_a_mps2());
  const FusedParts parts = ComputeFusedParts(l, e, w.noisy, w.points);
  const std::map<std::string, Estimate> direct = {
      {"fd", {FiniteDifference(w.noisy)}},
      {"kalman_rts", {KalmanRtsStates(e, w.noisy).back().tail<2>()}},
      {"kalman_rts_tuned", {KalmanRtsStates(tuned, w.noisy).back().tail<2>()}},
      {"ceres_cv", {CeresTrajectoryFit(e, w.noisy, MotionModel::kConstantVelocity)}},
      {"ceres_ctrv", {CeresTrajectoryFit(e, w.noisy, MotionModel::kConstantTurnRate)}},
      {"lidar_refit_kalman", RefitKalmanEstimate(l, e, w.noisy, w.points)},
      {"lidar_icp", RegistrationEstimate(l, e, w.noisy, w.points)},
      {"lidar_sweep_flow", SweepFlowEstimate(l, e, w.noisy, w.points)},
      {"lidar_fused", FuseParts(l, parts, false)},
      {"lidar_fused_heading", FuseParts(l, parts, true)}};
  const auto all = EstimateAll(input, /*with_points=*/true);
  ASSERT_EQ(all.size(), EstimatorNames(true).size());
  int checked = 0;
  for (const auto& [name, estimate] : all) {
    const auto expected = direct.find(name);
    if (expected == direct.end()) continue;  // registered elsewhere, with its own tests
    ++checked;
    EXPECT_EQ(estimate.velocity, expected->second.velocity) << name;
    EXPECT_EQ(estimate.flags, expected->second.flags) << name;
    const auto one = EstimateByName(name, input);
    ASSERT_TRUE(one.ok()) << one.status();
    EXPECT_EQ(one->velocity, expected->second.velocity) << name;
    // The last frame named as the target is the causal estimate, to the bit.
    const int last = static_cast<int>(w.noisy.size()) - 1;
    const auto at_last = EstimateByName(name, {e, l, w.noisy, w.points, last});
    ASSERT_TRUE(at_last.ok()) << at_last.status();
    EXPECT_EQ(at_last->velocity, expected->second.velocity) << name;
    EXPECT_EQ(at_last->flags, expected->second.flags) << name;
  }
  EXPECT_EQ(checked, static_cast<int>(direct.size()));
  // The two Kalmans differ here, so the tuned one is not the untuned one by mistake.
  EXPECT_GT((direct.at("kalman_rts").velocity - direct.at("kalman_rts_tuned").velocity).norm(),
            1e-6);
  // The scenario is one the estimators can solve: every one within 0.5 m/s of the truth.
  for (const auto& [name, estimate] : all) {
    EXPECT_LT((estimate.velocity - Eigen::Vector2d(6, 0)).norm(), 0.5) << name;
  }
  // Without points only the box-only ones run, and they need none.
  const std::vector<TargetPoints> none;
  const auto box_only = EstimateAll({e, l, w.noisy, none}, /*with_points=*/false);
  ASSERT_EQ(box_only.size(), EstimatorNames(false).size());
  for (const auto& [name, estimate] : box_only) {
    const auto expected = direct.find(name);
    if (expected != direct.end()) {
      EXPECT_EQ(estimate.velocity, expected->second.velocity) << name;
    }
  }
}

TEST(EstimatorRegistryTest, UnknownNameListsTheRegisteredOnes) {
  const Window w = MovingCar();
  const EstimatorConfig e = Estimators();
  const LidarEstimatorConfig l = Lidar();
  const auto missing = EstimateByName("kalman_rst", {e, l, w.noisy, w.points});
  ASSERT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("'kalman_rst'"), std::string::npos);
  EXPECT_NE(missing.status().message().find("kalman_rts_tuned"), std::string::npos);
}

std::vector<Estimate> Zero(const EstimatorInput&) { return {Estimate{}}; }

TEST(EstimatorRegistryDeathTest, RegistrationMistakesStopTheProgram) {
  EXPECT_DEATH(RegisterEstimators({900, false, {{"fd", "again", "#000001"}}, Zero}),
               "method 'fd' registered twice");
  EXPECT_DEATH(RegisterEstimators({10, false, {{"fd_too", "rank taken", "#000001"}}, Zero}),
               "rank 10 of 'fd_too' already held by 'fd'");
  EXPECT_DEATH(RegisterEstimators({901, false, {{"Bad Name", "x", "#000001"}}, Zero}),
               "bad method name 'Bad Name'");
  EXPECT_DEATH(
      {
        RegisterEstimators(
            {902, false, {{"two_of_one", "x", "#000001"}, {"b", "y", "#000002"}}, Zero});
        const std::vector<TargetPoints> none;
        const EstimatorConfig e;
        const LidarEstimatorConfig l;
        const Track track = MovingCar().noisy;
        EstimateAll({e, l, track, none}, false);
      },
      "'two_of_one' returned 1 estimates for 2 methods");
}

}  // namespace
}  // namespace bevel::estimation
