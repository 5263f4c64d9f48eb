#include "experiments/figures.h"

#include <algorithm>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/plot.h"
#include "estimation/estimator_registry.h"

namespace bevel::experiments {
namespace {

// One colour per method across every figure: the registered estimator's, or the model's.
std::string ColorOf(const std::string& method) {
  if (method == "ground truth") return "#000000";
  // residual_model_seed<s> too.
  if (method.rfind("residual_model", 0) == 0) return "#d62728";
  const estimation::EstimatorMethod* m = estimation::FindEstimator(method);
  return m == nullptr ? "" : m->color;
}

// When a window's velocity holds: its target frame's time (the last frame's, causal).
int64_t TargetUs(const estimation::WindowResult& r) {
  return r.truth[estimation::TargetIndex(r.truth, r.target_frame)].timestamp_us;
}

}  // namespace

absl::Status PlotLossCurves(const learning::CheckpointMeta& meta, const std::string& path) {
  Figure fig(900, 520, 1, 1);
  Panel& p = fig.panel(0);
  p.title = "Huber loss on the normalized target, per epoch";
  p.x_label = "epoch";
  p.y_label = "loss";
  Series train{"train (fresh noise each epoch)", {}, {}, "#1f77b4", false, true};
  Series val{"validation (evaluation noise)", {}, {}, "#d62728", false, true};
  for (const auto& r : meta.history()) {
    train.x.push_back(r.epoch());
    train.y.push_back(r.train_loss());
    val.x.push_back(r.epoch());
    val.y.push_back(r.val_loss());
  }
  p.series = {train, val};
  p.y_min = 0;
  return fig.WritePng(path);
}

absl::Status PlotVelocityCurves(const std::vector<estimation::WindowResult>& results,
                                const std::vector<std::string>& methods, const std::string& dir,
                                int max_instances) {
  std::map<std::string, std::vector<const estimation::WindowResult*>> by_instance;
  for (const auto& r : results) by_instance[r.instance_token].push_back(&r);
  std::vector<std::pair<std::string, std::vector<const estimation::WindowResult*>>> instances(
      by_instance.begin(), by_instance.end());
  // Longest tracks first; ties by token, so the choice is reproducible.
  std::stable_sort(instances.begin(), instances.end(),
                   [](const auto& a, const auto& b) { return a.second.size() > b.second.size(); });
  if (static_cast<int>(instances.size()) > max_instances) instances.resize(max_instances);
  std::vector<std::string> shown;
  for (const char* m : {"fd", "kalman_rts"}) {
    if (std::find(methods.begin(), methods.end(), m) != methods.end()) shown.push_back(m);
  }
  // The first model (residual_model, or residual_model_seed<s> in the benchmark).
  for (const std::string& m : methods) {
    if (m.rfind("residual_model", 0) == 0) {
      shown.push_back(m);
      break;
    }
  }
  const int rows = std::max<int>(1, instances.size());
  Figure fig(1500, 330 * rows, 3, rows);
  fig.title = "Velocity at each window's target frame (its ego frame): ground truth and estimates";
  for (int i = 0; i < static_cast<int>(instances.size()); ++i) {
    auto& windows = instances[i].second;
    std::sort(windows.begin(), windows.end(),
              [](const auto* a, const auto* b) { return TargetUs(*a) < TargetUs(*b); });
    const int64_t t0 = TargetUs(*windows.front());
    const char* component_names[] = {"vx", "vy", "speed"};
    for (int c = 0; c < 3; ++c) {
      Panel& p = fig.panel(i * 3 + c);
      p.title =
          absl::StrCat("instance ", instances[i].first.substr(0, 8), ": ", component_names[c]);
      p.x_label = "time since first window (s)";
      p.y_label = "m/s";
      auto value = [c](const Eigen::Vector2d& v) { return c < 2 ? v[c] : v.norm(); };
      Series truth{"ground truth", {}, {}, ColorOf("ground truth"), false, true};
      std::vector<Series> estimates;
      for (const std::string& m : shown)
        estimates.push_back({m, {}, {}, ColorOf(m), m == "fd", true});
      for (const auto* r : windows) {
        const double t = 1e-6 * (TargetUs(*r) - t0);
        truth.x.push_back(t);
        truth.y.push_back(value(r->label));
        for (size_t k = 0; k < shown.size(); ++k) {
          estimates[k].x.push_back(t);
          estimates[k].y.push_back(value(r->estimates.at(shown[k])));
        }
      }
      p.series.push_back(truth);
      for (auto& s : estimates) p.series.push_back(s);
    }
  }
  return fig.WritePng(absl::StrCat(dir, "/velocity_curves.png"));
}

absl::Status PlotErrorDistribution(const std::vector<estimation::WindowResult>& results,
                                   const std::vector<std::string>& methods,
                                   const std::string& path) {
  Figure fig(900, 560, 1, 1);
  Panel& p = fig.panel(0);
  p.title = absl::StrCat("Vector error ||v_hat - v_gt||, ", results.size(), " windows");
  p.x_label = "error (m/s)";
  p.y_label = "fraction of windows with a smaller error";
  double p95_max = 0;
  for (const std::string& m : methods) {
    std::vector<double> e;
    for (const auto& r : results) e.push_back((r.estimates.at(m) - r.label).norm());
    std::sort(e.begin(), e.end());
    double mean = 0;
    for (double v : e) mean += v;
    mean /= std::max<size_t>(1, e.size());
    Series s{absl::StrFormat("%s (mean %.3f)", m, mean), {}, {}, ColorOf(m), false, false};
    for (size_t i = 0; i < e.size(); ++i) {
      s.x.push_back(e[i]);
      s.y.push_back(static_cast<double>(i + 1) / e.size());
    }
    if (!e.empty()) p95_max = std::max(p95_max, e[static_cast<size_t>(0.95 * (e.size() - 1))]);
    p.series.push_back(s);
  }
  p.x_min = 0;
  p.x_max = std::max(1.0, 1.2 * p95_max);
  p.y_min = 0;
  p.y_max = 1;
  return fig.WritePng(path);
}

absl::Status PlotPairedDifferences(const estimation::Report& report, const std::string& path) {
  const int rows = static_cast<int>(report.paired.size());
  Figure fig(1000, 160 + 45 * std::max(rows, 1), 1, 1);
  Panel& p = fig.panel(0);
  p.title = absl::StrFormat(
      "Mean error difference to %s, m/s, with %.0f %% bootstrap intervals over instances "
      "(left of 0: better)",
      report.reference, 100 * report.bootstrap.confidence);
  p.x_label = absl::StrCat("mean(method error - ", report.reference, " error), m/s");
  p.y_label = "row";
  double lo = 0, hi = 0;
  for (int i = 0; i < rows; ++i) {
    const estimation::PairedDifference& d = report.paired[i];
    const double y = rows - i;
    const std::string color = ColorOf(d.method);
    p.series.push_back({absl::StrFormat("%d: %s %+.3f [%+.3f, %+.3f]", rows - i, d.method,
                                        d.mean_mps, d.ci.lo, d.ci.hi),
                        {d.ci.lo, d.mean_mps, d.ci.hi},
                        {y, y, y},
                        color,
                        false,
                        true});
    lo = std::min(lo, d.ci.lo);
    hi = std::max(hi, d.ci.hi);
  }
  p.series.push_back({"no difference", {0, 0}, {0.5, rows + 0.5}, "#000000", true, false});
  const double pad = 0.1 * std::max(hi - lo, 0.1);
  p.x_min = lo - pad;
  p.x_max = hi + 8 * pad;  // room on the right for the legend
  p.y_min = 0;
  p.y_max = rows + 1;
  return fig.WritePng(path);
}

absl::Status PlotReliability(const std::vector<estimation::CalibrationReport>& reports,
                             const std::string& focus, const std::string& path) {
  Figure fig(1300, 560, 2, 1);
  fig.title = "Reliability: the share of errors inside each predicted ellipse";
  for (int i = 0; i < 2; ++i) {
    Panel& p = fig.panel(i);
    p.x_label = "nominal coverage of the ellipse";
    p.y_label = "observed share inside";
    p.x_min = p.y_min = 0;
    p.x_max = p.y_max = 1;
    p.series.push_back({"calibrated", {0, 1}, {0, 1}, "#000000", true, false});
  }
  fig.panel(0).title = "every window, by method";
  for (const estimation::CalibrationReport& r : reports) {
    fig.panel(0).series.push_back(
        {absl::StrFormat("%s (n %d, error/std %.2f)", r.method, r.all.windows, r.all.z_rms),
         r.nominal, r.observed, ColorOf(r.method), false, true});
  }
  if (!reports.empty()) {
    const estimation::CalibrationReport* shown = &reports.back();
    for (const estimation::CalibrationReport& r : reports) {
      if (r.method == focus) shown = &r;
    }
    Panel& p = fig.panel(1);
    p.title = absl::StrCat(shown->method, ": by true speed, at the 50, 68, 90 and 95 % ellipses");
    const std::vector<double> levels(estimation::kCoverageLevels.begin(),
                                     estimation::kCoverageLevels.end());
    for (const estimation::CalibrationBin& b : shown->by_speed) {
      if (b.windows == 0) continue;
      p.series.push_back({absl::StrFormat("%s, n %d: 68 %% %.1f, 95 %% %.1f", b.label, b.windows,
                                          100 * b.coverage[1], 100 * b.coverage[3]),
                          levels, std::vector<double>(b.coverage.begin(), b.coverage.end()), "",
                          false, true});
    }
  }
  return fig.WritePng(path);
}

}  // namespace bevel::experiments
