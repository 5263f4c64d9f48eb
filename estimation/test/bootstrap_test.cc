// The instance bootstrap against cases with known answers.
#include "estimation/bootstrap.h"

#include <cmath>
#include <random>

#include "absl/strings/str_cat.h"
#include "estimation/evaluation.h"
#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

std::vector<std::string> Groups(int instances, int windows_each) {
  std::vector<std::string> g;
  for (int i = 0; i < instances; ++i) {
    for (int k = 0; k < windows_each; ++k) g.push_back("instance-" + std::to_string(i));
  }
  return g;
}

TEST(BootstrapTest, PercentileMatchesNumpy) {
  EXPECT_DOUBLE_EQ(Percentile({1, 2, 3, 4}, 90), 3.7);  // numpy.percentile([1,2,3,4], 90)
  EXPECT_DOUBLE_EQ(Percentile({1, 2, 3, 4}, 50), 2.5);
  EXPECT_DOUBLE_EQ(Percentile({7}, 2.5), 7);
  EXPECT_TRUE(std::isnan(Percentile({}, 50)));
}

TEST(BootstrapTest, ConstantErrorsGiveAPointInterval) {
  const InstanceBootstrap boot(Groups(20, 3), {});
  const BootstrapIntervals ci = boot.Intervals(std::vector<double>(60, 1.25));
  EXPECT_DOUBLE_EQ(ci.mean.lo, 1.25);
  EXPECT_DOUBLE_EQ(ci.mean.hi, 1.25);
  EXPECT_DOUBLE_EQ(ci.median.lo, 1.25);
  EXPECT_DOUBLE_EQ(ci.p90.hi, 1.25);
  EXPECT_EQ(boot.instances(), 20);
  EXPECT_EQ(boot.values(), 60);
}

// Two instances with errors 0 and 1: a resample's mean is 0, 0.5 or 1 with probabilities
// 1/4, 1/2, 1/4, so the 2.5th and 97.5th percentiles are 0 and 1.
TEST(BootstrapTest, TwoInstancesEnumerated) {
  const InstanceBootstrap boot({"a", "b"}, {.resamples = 4000, .confidence = 0.95, .seed = 5});
  const Interval ci = boot.MeanInterval({0.0, 1.0});
  EXPECT_DOUBLE_EQ(ci.lo, 0.0);
  EXPECT_DOUBLE_EQ(ci.hi, 1.0);
  // With 20 % confidence, the 40th and 60th percentiles are both 0.5 (half of the resamples
  // lie there, a quarter at each end).
  const InstanceBootstrap half({"a", "b"}, {.resamples = 4000, .confidence = 0.2, .seed = 5});
  EXPECT_DOUBLE_EQ(half.MeanInterval({0.0, 1.0}).lo, 0.5);
  EXPECT_DOUBLE_EQ(half.MeanInterval({0.0, 1.0}).hi, 0.5);
}

// n instances with independent normal errors: the interval of the mean is close to the
// normal-theory one, mean +- 1.96 s / sqrt(n), however many (identical) windows each instance
// has. Resampling windows instead would shrink it by sqrt(windows per instance).
TEST(BootstrapTest, MeanIntervalMatchesNormalTheoryAndResamplesInstances) {
  const int n = 400, per = 5;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal(2.0, 0.5);
  std::vector<double> per_instance(n), values;
  for (double& v : per_instance) v = normal(rng);
  for (double v : per_instance) values.insert(values.end(), per, v);
  double mean = 0, var = 0;
  for (double v : per_instance) mean += v / n;
  for (double v : per_instance) var += (v - mean) * (v - mean) / (n - 1);
  const double half_width = 1.96 * std::sqrt(var / n);

  const InstanceBootstrap by_instance(Groups(n, per), {});
  const BootstrapIntervals ci = by_instance.Intervals(values);
  EXPECT_NEAR(0.5 * (ci.mean.lo + ci.mean.hi), mean, 0.15 * half_width);
  EXPECT_NEAR(0.5 * (ci.mean.hi - ci.mean.lo), half_width, 0.1 * half_width);
  EXPECT_EQ(ci.mean.lo, by_instance.MeanInterval(values).lo);
  // The median of a normal sample has a standard error of about 1.2533 s / sqrt(n).
  EXPECT_NEAR(0.5 * (ci.median.hi - ci.median.lo), 1.2533 * half_width, 0.25 * half_width);
  EXPECT_TRUE(ci.p90.Contains(2.0 + 1.2816 * 0.5));

  // Every window its own instance: the interval shrinks by about sqrt(5).
  std::vector<std::string> own(values.size());
  for (size_t i = 0; i < own.size(); ++i) own[i] = std::to_string(i);
  const Interval narrow = InstanceBootstrap(own, {}).MeanInterval(values);
  EXPECT_NEAR((narrow.hi - narrow.lo) / (ci.mean.hi - ci.mean.lo), 1 / std::sqrt(5.0), 0.05);
}

// Coverage: over many independent data sets, the 95 % interval holds the true mean in about
// 95 % of them.
TEST(BootstrapTest, CoverageOfTheTrueMean) {
  std::mt19937_64 rng(11);
  std::exponential_distribution<double> expo(1.0);  // true mean 1, skewed like errors
  int covered = 0;
  const int trials = 300, n = 120;
  for (int t = 0; t < trials; ++t) {
    std::vector<double> v(n);
    for (double& x : v) x = expo(rng);
    BootstrapConfig config;
    config.resamples = 1000;
    config.seed = static_cast<uint64_t>(t);
    const InstanceBootstrap boot(Groups(n, 1), config);
    covered += boot.MeanInterval(v).Contains(1.0);
  }
  EXPECT_GE(covered, 0.90 * trials);
  EXPECT_LE(covered, 0.99 * trials);
}

TEST(BootstrapTest, SameDrawsForEveryCallAndOrderOfWindows) {
  std::vector<double> v = {0.1, 0.4, 2.0, 0.3, 0.9, 1.7};
  const std::vector<std::string> g = {"a", "a", "b", "c", "c", "d"};
  const Interval a = InstanceBootstrap(g, {}).MeanInterval(v);
  const Interval b = InstanceBootstrap(g, {}).MeanInterval(v);
  EXPECT_EQ(a.lo, b.lo);
  EXPECT_EQ(a.hi, b.hi);
  // The windows in another order: the same instances are drawn, the same interval results.
  const std::vector<double> v2 = {1.7, 0.9, 0.3, 2.0, 0.4, 0.1};
  const std::vector<std::string> g2 = {"d", "c", "c", "b", "a", "a"};
  const Interval c = InstanceBootstrap(g2, {}).MeanInterval(v2);
  EXPECT_NEAR(a.lo, c.lo, 1e-12);
  EXPECT_NEAR(a.hi, c.hi, 1e-12);
}

// A method that is exactly 0.3 m/s worse on every window: its paired difference is exactly
// +0.3 with a point interval, though its own mean's interval is wide, and it is "worse".
TEST(BootstrapTest, PairedDifferenceInEvaluate) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0, 3);
  std::vector<WindowResult> results(200);
  for (size_t i = 0; i < results.size(); ++i) {
    WindowResult& r = results[i];
    r.window_id = i;
    r.instance_token = "inst" + std::to_string(i / 4);
    r.label = {10, 0};
    const double e = u(rng);
    r.estimates["a"] = {10 + e, 0};
    r.estimates["b"] = {10 + e + 0.3, 0};
    r.estimates["model"] = {10 + e * (i % 2 ? 1.0 : 0.99), 0};
  }
  EvaluateOptions options;
  options.classical = {"a", "b"};
  const Report report = Evaluate(results, {"a", "b", "model"}, options);
  EXPECT_EQ(report.reference, "a");
  ASSERT_EQ(report.paired.size(), 2u);
  EXPECT_EQ(report.paired[0].method, "b");
  EXPECT_NEAR(report.paired[0].mean_mps, 0.3, 1e-9);
  EXPECT_NEAR(report.paired[0].ci.lo, 0.3, 1e-9);
  EXPECT_NEAR(report.paired[0].ci.hi, 0.3, 1e-9);
  EXPECT_EQ(report.paired[0].Verdict(), "worse");
  EXPECT_EQ(report.methods[0].instances, 50);
  EXPECT_GT(report.methods[0].ci.mean.hi - report.methods[0].ci.mean.lo, 0.2);
  // The model is 1 % better on half of the windows: better, and its interval excludes 0.
  EXPECT_EQ(report.paired[1].Verdict(), "better");
  EXPECT_LT(report.paired[1].ci.hi, 0);
  const std::string md = ReportMarkdown(report, "t", "");
  // No scene names: each instance is its own scene, and both intervals agree.
  EXPECT_EQ(report.paired[0].scenes, 50);
  EXPECT_NE(md.find("| b | +0.300 | [+0.300, +0.300] | [+0.300, +0.300] (50) | worse than a (the "
                    "interval excludes 0, over scenes too) |"),
            std::string::npos)
      << md;
  const Json json = ReportJson(report);
  EXPECT_EQ(json["paired_differences"][1]["method"], "model");
  EXPECT_EQ(json["paired_differences"][1]["verdict"], "better");
  EXPECT_EQ(json["paired_differences"][1]["ci_mps"][1], report.paired[1].ci.hi);
  EXPECT_EQ(json["methods"][0]["instances"], 50);
}

// Scene A of twelve tracks and scene B of four: b is 1 m/s better than a on every window of A
// and 0.5 m/s worse on every window of B. Over the 16 instances the mean difference, -0.625,
// has an interval below 0; over the two scenes a resample is {A, A} (-1), {A, B} (-0.625) or
// {B, B} (+0.5), a quarter of the draws each at the ends, so its 95 % interval is exactly
// [-1, +0.5]: the verdict holds over instances and not over scenes.
TEST(BootstrapTest, SceneIntervalResamplesWholeScenes) {
  std::vector<WindowResult> results;
  for (int scene = 0; scene < 2; ++scene) {
    for (int track = 0; track < (scene == 0 ? 12 : 4); ++track) {
      for (int k = 0; k < 3; ++k) {
        WindowResult r;
        r.window_id = static_cast<int64_t>(results.size());
        r.scene_name = scene == 0 ? "A" : "B";
        r.instance_token = absl::StrCat(r.scene_name, track);
        r.label = {10, 0};
        r.estimates["a"] = {12, 0};
        r.estimates["b"] = {scene == 0 ? 11.0 : 12.5, 0};
        results.push_back(r);
      }
    }
  }
  EvaluateOptions options;
  options.classical = {"a"};
  const Report report = Evaluate(results, {"a", "b"}, options);
  ASSERT_EQ(report.paired.size(), 1u);
  const PairedDifference& d = report.paired[0];
  EXPECT_NEAR(d.mean_mps, -0.625, 1e-12);
  EXPECT_EQ(d.scenes, 2);
  EXPECT_LT(d.ci.hi, 0);
  EXPECT_EQ(d.Verdict(), "better");
  EXPECT_NEAR(d.scene_ci.lo, -1.0, 1e-12);
  EXPECT_NEAR(d.scene_ci.hi, 0.5, 1e-12);
  EXPECT_FALSE(d.HoldsOverScenes());
  EXPECT_EQ(ShortVerdict(d), "better, not over scenes");
  EXPECT_EQ(report.methods[1].scenes, 2);
  EXPECT_EQ(report.methods[1].instances, 16);
  // b's own mean error: 1 in scene A, 2.5 in scene B.
  EXPECT_NEAR(report.methods[1].scene_mean_ci.lo, 1.0, 1e-12);
  EXPECT_NEAR(report.methods[1].scene_mean_ci.hi, 2.5, 1e-12);
  const std::string md = ReportMarkdown(report, "t", "");
  EXPECT_NE(md.find("| b | -0.625 | [-"), std::string::npos) << md;
  EXPECT_NE(md.find("[-1.000, +0.500] (2) | better than a (the interval excludes 0; over scenes "
                    "it contains 0) |"),
            std::string::npos)
      << md;
  const Json json = ReportJson(report);
  EXPECT_EQ(json["paired_differences"][0]["scenes"], 2);
  EXPECT_EQ(json["paired_differences"][0]["holds_over_scenes"], false);
  EXPECT_EQ(json["paired_differences"][0]["scene_ci_mps"][1], d.scene_ci.hi);
  EXPECT_EQ(json["methods"][1]["scenes"], 2);
}

}  // namespace
}  // namespace bevel::estimation
