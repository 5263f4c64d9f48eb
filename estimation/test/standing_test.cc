#include "estimation/standing.h"

#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

WindowResult Window(const std::string& instance, const std::string& attribute,
                    Eigen::Vector2d label, Eigen::Vector2d a, Eigen::Vector2d b) {
  WindowResult r;
  r.instance_token = instance;
  r.attribute = attribute;
  r.label = label;
  r.estimates["a"] = a;
  r.estimates["b"] = b;
  return r;
}

TEST(StandingTest, RatesOverStandingWindowsOnly) {
  std::vector<WindowResult> results = {
      // Standing: parked and slow, estimates 0.6 (moving) and 0.1.
      Window("p1", "vehicle.parked", {0.05, 0}, {0.6, 0}, {0.1, 0}),
      // Standing: stopped, estimates 1.2 (fast) and 0.
      Window("p2", "vehicle.stopped", {0, 0.1}, {0, 1.2}, {0, 0}),
      // Standing: a standing pedestrian, estimates 0.3 and 0.
      Window("p3", "pedestrian.standing", {0, 0}, {0.3, 0}, {0, 0}),
      // Not standing: parked by its attribute but annotated at 0.5 m/s.
      Window("p4", "vehicle.parked", {0.5, 0}, {5, 0}, {5, 0}),
      // Not standing: moving.
      Window("p5", "vehicle.moving", {0.1, 0}, {5, 0}, {5, 0}),
      // Not standing: no attribute.
      Window("p6", "", {0, 0}, {5, 0}, {5, 0}),
  };
  const StandingReport s = ScoreStanding(results, {"a", "b"}, StandingOptions());
  EXPECT_EQ(s.windows, 3);
  EXPECT_EQ(s.instances, 3);
  ASSERT_EQ(s.rows.size(), 2u);
  EXPECT_DOUBLE_EQ(s.rows[0].moving_rate, 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(s.rows[0].fast_rate, 1.0 / 3.0);
  EXPECT_NEAR(s.rows[0].speed_error_mps, (0.55 + 1.1 + 0.3) / 3, 1e-12);
  EXPECT_NEAR(s.rows[0].mean_error_mps, (0.55 + std::hypot(0, 1.1) + 0.3) / 3, 1e-12);
  EXPECT_DOUBLE_EQ(s.rows[1].moving_rate, 0.0);
  EXPECT_NEAR(s.rows[1].speed_error_mps, (0.05 + 0.1 + 0) / 3, 1e-12);
  // The interval holds the rate; a constant has a point interval.
  EXPECT_TRUE(s.rows[0].moving_ci.Contains(s.rows[0].moving_rate));
  EXPECT_DOUBLE_EQ(s.rows[1].moving_ci.lo, 0.0);
  EXPECT_DOUBLE_EQ(s.rows[1].moving_ci.hi, 0.0);
  const std::string md = StandingMarkdown(s);
  EXPECT_NE(md.find("| a | 66.7 %"), std::string::npos) << md;
  EXPECT_EQ(StandingJson(s)["methods"][1]["moving_rate"], 0.0);
  // A stricter speed bound keeps fewer.
  StandingOptions strict;
  strict.max_true_speed_mps = 0.08;
  EXPECT_EQ(ScoreStanding(results, {"a"}, strict).windows, 2);
}

TEST(StandingTest, TheStandingTestZeroesVelocitiesConsistentWithStanding) {
  std::vector<WindowResult> results(3);
  results[0].estimates["m"] = {0.3, 0};  // 1.5 sigma from 0: inside the 68 % ellipse
  results[0].covariances["m"] = 0.04 * Eigen::Matrix2d::Identity();
  results[1].estimates["m"] = {1.0, 0};  // 5 sigma: kept
  results[1].covariances["m"] = 0.04 * Eigen::Matrix2d::Identity();
  results[2].estimates["m"] = {0.01, 0};  // no covariance: kept as it is
  EXPECT_EQ(AddStandingTest("m", "m_test", 0.68, 0, &results), 1);
  EXPECT_EQ(results[0].estimates.at("m_test"), Eigen::Vector2d::Zero());
  EXPECT_EQ(results[1].estimates.at("m_test"), Eigen::Vector2d(1.0, 0));
  EXPECT_EQ(results[2].estimates.at("m_test"), Eigen::Vector2d(0.01, 0));
  EXPECT_EQ(results[0].covariances.at("m_test"), results[0].covariances.at("m"));
  EXPECT_EQ(results[0].estimates.at("m"), Eigen::Vector2d(0.3, 0));  // the source unchanged
  // 1.5 sigma is outside the 50 % ellipse (radius 1.18 sigma).
  EXPECT_EQ(AddStandingTest("m", "m_50", 0.5, 0, &results), 0);
}

TEST(StandingTest, Attributes) {
  for (const char* a : {"vehicle.parked", "vehicle.stopped", "pedestrian.standing",
                        "pedestrian.sitting_lying_down", "cycle.without_rider"}) {
    EXPECT_TRUE(IsStandingAttribute(a)) << a;
  }
  for (const char* a : {"vehicle.moving", "pedestrian.moving", "cycle.with_rider", ""}) {
    EXPECT_FALSE(IsStandingAttribute(a)) << a;
  }
}

}  // namespace
}  // namespace bevel::estimation
