#include "estimation/evaluation.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"
#include "base/json.h"
#include "estimation/estimator_registry.h"

namespace bevel::estimation {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

struct Bin {
  double lo, hi;
  const char* label;
};
constexpr Bin kDistanceBins[] = {{0, 10, "0-10 m"},
                                 {10, 20, "10-20 m"},
                                 {20, 30, "20-30 m"},
                                 {30, 40, "30-40 m"},
                                 {40, 50.0001, "40-50 m"}};
constexpr Bin kSpeedBins[] = {{0, 5, "0-5 m/s"},
                              {5, 10, "5-10 m/s"},
                              {10, 15, "10-15 m/s"},
                              {15, 20, "15-20 m/s"},
                              {20, 1e9, "20+ m/s"}};

std::string Csv(double v) {
  if (std::isnan(v)) return "nan";
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

// The statistics of an empty bin are undefined and written as null on purpose; elsewhere a
// non-finite statistic is a bug that DumpJson refuses.
Json StatsJson(const ErrorStats& s, bool may_be_empty) {
  auto num = [&](double v) { return may_be_empty && s.windows == 0 ? FiniteOrNull(v) : Json(v); };
  return {{"windows", s.windows},
          {"mean_mps", num(s.mean)},
          {"median_mps", num(s.median)},
          {"p90_mps", num(s.p90)},
          {"p95_mps", num(s.p95)}};
}

Json IntervalJson(const Interval& i) { return Json::array({i.lo, i.hi}); }

}  // namespace

double WindowResult::distance_m() const {
  if (truth.empty()) return 0.0;
  const TrackFrame& at = truth[TargetIndex(truth, target_frame)];
  return std::hypot(at.box.x, at.box.y);
}

ErrorStats Stats(std::vector<double> e) {
  ErrorStats s;
  s.windows = static_cast<int64_t>(e.size());
  if (e.empty()) {
    s.mean = s.median = s.p90 = s.p95 = kNan;
    return s;
  }
  std::sort(e.begin(), e.end());
  double sum = 0;
  for (double v : e) sum += v;
  s.mean = sum / e.size();
  s.median = Percentile(e, 50);
  s.p90 = Percentile(e, 90);
  s.p95 = Percentile(e, 95);
  return s;
}

std::string PairedDifference::Verdict() const {
  const int side = ci.SideOfZero();
  return side < 0 ? "better" : side > 0 ? "worse" : "not distinguishable";
}

bool PairedDifference::HoldsOverScenes() const {
  return ci.SideOfZero() != 0 && scene_ci.SideOfZero() == ci.SideOfZero();
}

namespace {

// The scene of each window, or its instance where it names none.
std::string SceneOf(const WindowResult& w) {
  return w.scene_name.empty() ? absl::StrCat("instance ", w.instance_token) : w.scene_name;
}

}  // namespace

Report Evaluate(const std::vector<WindowResult>& results, const std::vector<std::string>& methods,
                const EvaluateOptions& options) {
  Report out;
  out.bootstrap = options.bootstrap;
  // Errors per method, index-aligned with the windows that hold the method's estimate.
  std::map<std::string, std::vector<double>> errors;
  std::map<std::string, std::vector<size_t>> rows;
  for (const std::string& m : methods) {
    MethodReport r;
    r.name = m;
    std::vector<double>& all = errors[m];
    std::vector<std::string> instance_of, scene_of;
    std::vector<std::vector<double>> by_d(std::size(kDistanceBins)), by_s(std::size(kSpeedBins));
    for (const WindowResult& w : results) {
      const auto it = w.estimates.find(m);
      if (it == w.estimates.end()) continue;
      const double err = (it->second - w.label).norm();
      all.push_back(err);
      instance_of.push_back(w.instance_token);
      scene_of.push_back(SceneOf(w));
      rows[m].push_back(&w - results.data());
      for (size_t b = 0; b < std::size(kDistanceBins); ++b) {
        if (w.distance_m() >= kDistanceBins[b].lo && w.distance_m() < kDistanceBins[b].hi) {
          by_d[b].push_back(err);
        }
      }
      for (size_t b = 0; b < std::size(kSpeedBins); ++b) {
        if (w.speed_mps() >= kSpeedBins[b].lo && w.speed_mps() < kSpeedBins[b].hi) {
          by_s[b].push_back(err);
        }
      }
    }
    r.all = Stats(all);
    const InstanceBootstrap boot(instance_of, options.bootstrap);
    r.instances = boot.instances();
    r.ci = boot.Intervals(all);
    const InstanceBootstrap scene_boot(scene_of, options.bootstrap);
    r.scenes = scene_boot.instances();
    r.scene_mean_ci = scene_boot.MeanInterval(all);
    for (size_t b = 0; b < by_d.size(); ++b)
      r.by_distance.push_back({kDistanceBins[b].label, Stats(by_d[b])});
    for (size_t b = 0; b < by_s.size(); ++b)
      r.by_speed.push_back({kSpeedBins[b].label, Stats(by_s[b])});
    out.methods.push_back(r);
  }
  // The reference: the classical method with the lowest mean error.
  const MethodReport* best = nullptr;
  for (const MethodReport& r : out.methods) {
    const bool classical = options.classical.empty() ||
                           std::find(options.classical.begin(), options.classical.end(), r.name) !=
                               options.classical.end();
    if (classical && r.all.windows > 0 && (best == nullptr || r.all.mean < best->all.mean)) {
      best = &r;
    }
  }
  if (best == nullptr) return out;
  out.reference = best->name;
  // The reference's error by window, to pair with every other method's.
  std::map<size_t, double> ref_error;
  for (size_t k = 0; k < rows[out.reference].size(); ++k) {
    ref_error[rows[out.reference][k]] = errors[out.reference][k];
  }
  for (const MethodReport& r : out.methods) {
    if (r.name == out.reference) continue;
    std::vector<double> diff;
    std::vector<std::string> instance_of, scene_of;
    for (size_t k = 0; k < rows[r.name].size(); ++k) {
      const auto it = ref_error.find(rows[r.name][k]);
      if (it == ref_error.end()) continue;
      diff.push_back(errors[r.name][k] - it->second);
      instance_of.push_back(results[it->first].instance_token);
      scene_of.push_back(SceneOf(results[it->first]));
    }
    PairedDifference d;
    d.method = r.name;
    d.reference = out.reference;
    d.mean_mps = Stats(diff).mean;
    d.ci = InstanceBootstrap(instance_of, options.bootstrap).MeanInterval(diff);
    const InstanceBootstrap scene_boot(scene_of, options.bootstrap);
    d.scenes = scene_boot.instances();
    d.scene_ci = scene_boot.MeanInterval(diff);
    out.paired.push_back(d);
  }
  return out;
}

std::string ShortVerdict(const PairedDifference& d) {
  const std::string verdict = d.Verdict();
  if (verdict == "not distinguishable" || d.HoldsOverScenes()) return verdict;
  return absl::StrCat(verdict, ", not over scenes");
}

std::string PairedVerdictText(const PairedDifference& d) {
  if (d.Verdict() == "not distinguishable") {
    return "not distinguishable on this data (the interval contains 0)";
  }
  return absl::StrCat(d.Verdict(), " than ", d.reference, " (the interval excludes 0",
                      d.HoldsOverScenes() ? ", over scenes too)" : "; over scenes it contains 0)");
}

namespace {

// The report's note on a method: the registered estimator's description, or the model's.
std::string MethodNote(const std::string& method) {
  if (const EstimatorMethod* m = FindEstimator(method)) return m->description;
  absl::string_view base = method;
  if (absl::ConsumeSuffix(&base, kOnlineSuffix) && !base.empty()) {
    return absl::StrCat(base, " on the window cut at its target, as it runs online");
  }
  if (method.rfind("residual_model", 0) == 0) {
    return "BEV, crop and box features with a temporal Transformer, on its prior";
  }
  return "";
}

}  // namespace

std::string ReportMarkdown(const Report& report, const std::string& title,
                           const std::string& config_text) {
  const std::vector<MethodReport>& reports = report.methods;
  double fd_mean = kNan;
  for (const MethodReport& r : reports) {
    if (r.name == "fd") fd_mean = r.all.mean;
  }
  const int confidence = static_cast<int>(std::lround(100 * report.bootstrap.confidence));
  std::string md = absl::StrFormat(
      "# %s\n\nWindows matched to annotations (the paper's protocol): vector error "
      "||v_hat - v_gt|| in m/s on the same windows and the same noisy boxes for every method. "
      "Lower is better. Brackets: %d %% intervals from a percentile "
      "bootstrap over instances (whole tracks resampled, not windows; %d resamples, seed %d); "
      "the mean's second interval resamples whole scenes, whose tracks share the ego, the "
      "traffic and the keyframes.\n\n",
      title, confidence, report.bootstrap.resamples, report.bootstrap.seed);
  absl::StrAppend(&md,
                  "| Method | Windows | Instances | Scenes | Mean vector error | Mean, over scenes "
                  "| Median | P90 | P95 | vs FD | Notes |\n",
                  "|---|---|---|---|---|---|---|---|---|---|---|\n");
  auto ci = [](double v, const Interval& i) {
    return absl::StrFormat("%.3f [%.3f, %.3f]", v, i.lo, i.hi);
  };
  for (const MethodReport& r : reports) {
    const std::string note = MethodNote(r.name);
    absl::StrAppendFormat(
        &md, "| %s | %d | %d | %d | %s m/s | [%.3f, %.3f] | %s | %s | %.3f | %+.1f %% | %s |\n",
        r.name, r.all.windows, r.instances, r.scenes, ci(r.all.mean, r.ci.mean), r.scene_mean_ci.lo,
        r.scene_mean_ci.hi, ci(r.all.median, r.ci.median), ci(r.all.p90, r.ci.p90), r.all.p95,
        100.0 * (r.all.mean / fd_mean - 1.0), note);
  }
  if (!report.reference.empty()) {
    absl::StrAppendFormat(
        &md,
        "\n## Paired difference to the best classical method (%s)\n\nMean over the same "
        "windows of (method's error - %s's error), m/s; negative is better. A method is "
        "called better or worse only when the %d %% interval over instances excludes 0; the "
        "verdict says whether the interval over scenes does too.\n\n"
        "| Method | Mean difference | %d %% interval, instances | %d %% interval, scenes "
        "| Verdict |\n|---|---|---|---|---|\n",
        report.reference, report.reference, confidence, confidence, confidence);
    for (const PairedDifference& d : report.paired) {
      absl::StrAppendFormat(&md, "| %s | %+.3f | [%+.3f, %+.3f] | [%+.3f, %+.3f] (%d) | %s |\n",
                            d.method, d.mean_mps, d.ci.lo, d.ci.hi, d.scene_ci.lo, d.scene_ci.hi,
                            d.scenes, PairedVerdictText(d));
    }
  }
  auto breakdown = [&](const char* heading, auto member) {
    absl::StrAppend(&md, "\n## Mean error by ", heading, "\n\n| Method |");
    for (const Breakdown& b : (reports.front().*member)) absl::StrAppend(&md, " ", b.label, " |");
    absl::StrAppend(&md, "\n|---|");
    for (size_t i = 0; i < (reports.front().*member).size(); ++i) absl::StrAppend(&md, "---|");
    absl::StrAppend(&md, "\n");
    for (const MethodReport& r : reports) {
      absl::StrAppend(&md, "| ", r.name, " |");
      for (const Breakdown& b : (r.*member)) {
        if (b.stats.windows > 0) {
          absl::StrAppendFormat(&md, " %.3f (%d) |", b.stats.mean, b.stats.windows);
        } else {
          absl::StrAppend(&md, " - (0) |");
        }
      }
      absl::StrAppend(&md, "\n");
    }
  };
  if (!reports.empty()) {
    breakdown("target distance (windows in brackets)", &MethodReport::by_distance);
    breakdown("target speed (windows in brackets)", &MethodReport::by_speed);
  }
  absl::StrAppend(&md, "\n## Config\n\n```\n", config_text, "```\n");
  return md;
}

Json ReportJson(const Report& report) {
  Json methods = Json::array();
  for (const MethodReport& r : report.methods) {
    Json m = {{"name", r.name}};
    m.update(StatsJson(r.all, /*may_be_empty=*/false));
    m["instances"] = r.instances;
    m["scenes"] = r.scenes;
    m["mean_ci_mps"] = IntervalJson(r.ci.mean);
    m["mean_scene_ci_mps"] = IntervalJson(r.scene_mean_ci);
    m["median_ci_mps"] = IntervalJson(r.ci.median);
    m["p90_ci_mps"] = IntervalJson(r.ci.p90);
    auto bins = [](const std::vector<Breakdown>& breakdown) {
      Json out = Json::array();
      for (const Breakdown& b : breakdown) {
        Json bin = {{"range", b.label}};
        bin.update(StatsJson(b.stats, /*may_be_empty=*/true));
        out.push_back(std::move(bin));
      }
      return out;
    };
    m["by_distance"] = bins(r.by_distance);
    m["by_speed"] = bins(r.by_speed);
    methods.push_back(std::move(m));
  }
  Json paired = Json::array();
  for (const PairedDifference& d : report.paired) {
    paired.push_back({{"method", d.method},
                      {"reference", d.reference},
                      {"mean_mps", d.mean_mps},
                      {"ci_mps", IntervalJson(d.ci)},
                      {"scenes", d.scenes},
                      {"scene_ci_mps", IntervalJson(d.scene_ci)},
                      {"holds_over_scenes", d.HoldsOverScenes()},
                      {"verdict", d.Verdict()}});
  }
  return {{"bootstrap",
           {{"over", "instances"},
            {"resamples", report.bootstrap.resamples},
            {"confidence", report.bootstrap.confidence},
            {"seed", report.bootstrap.seed}}},
          {"methods", std::move(methods)},
          {"reference", report.reference.empty() ? Json(nullptr) : Json(report.reference)},
          {"paired_differences", std::move(paired)}};
}

std::string WindowsCsv(const std::vector<WindowResult>& results,
                       const std::vector<std::string>& methods) {
  std::string csv =
      "window_id,frame,instance_token,sample_token,timestamp_us,ego_x,ego_y,"
      "gt_x,gt_y,gt_z,gt_w,gt_l,gt_h,gt_yaw,noisy_x,noisy_y,noisy_z,noisy_w,noisy_l,noisy_h,"
      "noisy_yaw,label_vx,label_vy";
  for (const std::string& m : methods) absl::StrAppend(&csv, ",", m, "_vx,", m, "_vy");
  csv += "\n";
  for (const WindowResult& w : results) {
    for (size_t k = 0; k < w.truth.size(); ++k) {
      const TrackFrame& t = w.truth[k];
      const BoxState& g = t.box;
      const BoxState& n = w.noisy[k].box;
      absl::StrAppend(&csv, w.window_id, ",", k, ",", w.instance_token, ",",
                      k < w.sample_tokens.size() ? w.sample_tokens[k] : "", ",", t.timestamp_us,
                      ",", Csv(t.ego_xy.x()), ",", Csv(t.ego_xy.y()));
      for (double v : {g.x, g.y, g.z, g.w, g.l, g.h, g.yaw, n.x, n.y, n.z, n.w, n.l, n.h, n.yaw}) {
        absl::StrAppend(&csv, ",", Csv(v));
      }
      const bool last = k == TargetIndex(w.truth, w.target_frame);  // the labelled frame
      if (last) {
        absl::StrAppend(&csv, ",", Csv(w.label.x()), ",", Csv(w.label.y()));
      } else {
        csv += ",,";
      }
      for (const std::string& m : methods) {
        const auto it = w.estimates.find(m);
        if (last && it != w.estimates.end()) {
          absl::StrAppend(&csv, ",", Csv(it->second.x()), ",", Csv(it->second.y()));
        } else {
          csv += ",,";
        }
      }
      csv += "\n";
    }
  }
  return csv;
}

}  // namespace bevel::estimation
