#include "estimation/standing.h"

#include <cmath>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "estimation/calibration.h"

namespace bevel::estimation {
namespace {

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? std::nan("") : s / static_cast<double>(v.size());
}

Json IntervalJson(const Interval& i) {
  return Json::array({FiniteOrNull(i.lo), FiniteOrNull(i.hi)});
}

}  // namespace

bool IsStandingAttribute(const std::string& attribute) {
  return attribute == "vehicle.parked" || attribute == "vehicle.stopped" ||
         attribute == "pedestrian.standing" || attribute == "pedestrian.sitting_lying_down" ||
         attribute == "cycle.without_rider";
}

bool IsStanding(const WindowResult& r, const StandingOptions& options) {
  return IsStandingAttribute(r.attribute) && r.speed_mps() < options.max_true_speed_mps;
}

StandingReport ScoreStanding(const std::vector<WindowResult>& results,
                             const std::vector<std::string>& methods,
                             const StandingOptions& options) {
  StandingReport out;
  out.options = options;
  std::vector<const WindowResult*> standing;
  std::vector<std::string> instance_of;
  for (const WindowResult& r : results) {
    if (!IsStanding(r, options)) continue;
    standing.push_back(&r);
    instance_of.push_back(r.instance_token);
  }
  const InstanceBootstrap boot(instance_of, options.bootstrap);
  out.windows = static_cast<int64_t>(standing.size());
  out.instances = boot.instances();
  for (const std::string& method : methods) {
    std::vector<double> moving, fast, speed_error, error;
    for (const WindowResult* r : standing) {
      const Eigen::Vector2d& v = r->estimates.at(method);
      moving.push_back(v.norm() > options.moving_mps);
      fast.push_back(v.norm() > options.fast_mps);
      speed_error.push_back(std::abs(v.norm() - r->speed_mps()));
      error.push_back((v - r->label).norm());
    }
    StandingRow row;
    row.method = method;
    row.moving_rate = Mean(moving);
    row.fast_rate = Mean(fast);
    row.speed_error_mps = Mean(speed_error);
    row.mean_error_mps = Mean(error);
    row.moving_ci = boot.MeanInterval(moving);
    row.fast_ci = boot.MeanInterval(fast);
    row.speed_error_ci = boot.MeanInterval(speed_error);
    out.rows.push_back(row);
  }
  return out;
}

int64_t AddStandingTest(const std::string& from, const std::string& to, double p, double dof,
                        std::vector<WindowResult>* results) {
  int64_t zeroed = 0;
  const double radius2 = EllipseRadius2(p, dof);
  for (WindowResult& r : *results) {
    const auto estimate = r.estimates.find(from);
    if (estimate == r.estimates.end()) continue;
    Eigen::Vector2d v = estimate->second;
    const auto cov = r.covariances.find(from);
    if (cov != r.covariances.end()) {
      r.covariances[to] = cov->second;
      if (SquaredMahalanobis(v, cov->second) <= radius2) {
        v.setZero();
        ++zeroed;
      }
    }
    r.estimates[to] = v;
  }
  return zeroed;
}

std::string StandingMarkdown(const StandingReport& report) {
  const StandingOptions& o = report.options;
  std::string out = absl::StrFormat(
      "Standing targets: %d windows of %d instances whose annotation is parked, stopped, "
      "standing, sitting or without rider, true speed below %g m/s (the annotation selects "
      "what is scored, never an input). 95 %% intervals over instances.\n\n"
      "| method | reported moving (> %g m/s) | > %g m/s | speed error, m/s | vector error, m/s "
      "|\n|---|---:|---:|---:|---:|\n",
      report.windows, report.instances, o.max_true_speed_mps, o.moving_mps, o.fast_mps);
  for (const StandingRow& r : report.rows) {
    absl::StrAppend(&out,
                    absl::StrFormat("| %s | %.1f %% [%.1f, %.1f] | %.1f %% [%.1f, %.1f] | %.3f "
                                    "[%.3f, %.3f] | %.3f |\n",
                                    r.method, 100 * r.moving_rate, 100 * r.moving_ci.lo,
                                    100 * r.moving_ci.hi, 100 * r.fast_rate, 100 * r.fast_ci.lo,
                                    100 * r.fast_ci.hi, r.speed_error_mps, r.speed_error_ci.lo,
                                    r.speed_error_ci.hi, r.mean_error_mps));
  }
  return out;
}

Json StandingJson(const StandingReport& report) {
  Json rows = Json::array();
  for (const StandingRow& r : report.rows) {
    rows.push_back({{"method", r.method},
                    {"moving_rate", FiniteOrNull(r.moving_rate)},
                    {"moving_rate_ci", IntervalJson(r.moving_ci)},
                    {"fast_rate", FiniteOrNull(r.fast_rate)},
                    {"fast_rate_ci", IntervalJson(r.fast_ci)},
                    {"speed_error_mps", FiniteOrNull(r.speed_error_mps)},
                    {"speed_error_ci_mps", IntervalJson(r.speed_error_ci)},
                    {"mean_error_mps", FiniteOrNull(r.mean_error_mps)}});
  }
  return {{"max_true_speed_mps", report.options.max_true_speed_mps},
          {"moving_mps", report.options.moving_mps},
          {"fast_mps", report.options.fast_mps},
          {"windows", report.windows},
          {"instances", report.instances},
          {"methods", rows}};
}

}  // namespace bevel::estimation
