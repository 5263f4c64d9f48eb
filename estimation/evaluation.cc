#include "estimation/evaluation.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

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

std::string Num(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

std::string Csv(double v) {
  if (std::isnan(v)) return "nan";
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

std::string StatsJson(const ErrorStats& s) {
  return absl::StrCat("\"windows\": ", s.windows, ", \"mean_mps\": ", Num(s.mean),
                      ", \"median_mps\": ", Num(s.median), ", \"p90_mps\": ", Num(s.p90),
                      ", \"p95_mps\": ", Num(s.p95));
}

}  // namespace

double WindowResult::distance_m() const {
  return truth.empty() ? 0.0 : std::hypot(truth.back().box.x, truth.back().box.y);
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
  auto pct = [&](double q) {
    const double pos = q / 100.0 * (e.size() - 1);
    const size_t i = static_cast<size_t>(std::floor(pos));
    const double f = pos - i;
    return i + 1 < e.size() ? e[i] + f * (e[i + 1] - e[i]) : e[i];
  };
  s.median = pct(50);
  s.p90 = pct(90);
  s.p95 = pct(95);
  return s;
}

std::vector<MethodReport> Evaluate(const std::vector<WindowResult>& results,
                                   const std::vector<std::string>& methods) {
  std::vector<MethodReport> out;
  for (const std::string& m : methods) {
    MethodReport r;
    r.name = m;
    std::vector<double> all;
    std::vector<std::vector<double>> by_d(std::size(kDistanceBins)), by_s(std::size(kSpeedBins));
    for (const WindowResult& w : results) {
      const auto it = w.estimates.find(m);
      if (it == w.estimates.end()) continue;
      const double err = (it->second - w.label).norm();
      all.push_back(err);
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
    for (size_t b = 0; b < by_d.size(); ++b)
      r.by_distance.push_back({kDistanceBins[b].label, Stats(by_d[b])});
    for (size_t b = 0; b < by_s.size(); ++b)
      r.by_speed.push_back({kSpeedBins[b].label, Stats(by_s[b])});
    out.push_back(r);
  }
  return out;
}

std::string ReportMarkdown(const std::vector<MethodReport>& reports, const std::string& title,
                           const std::string& config_text) {
  static const std::map<std::string, std::string> kNotes = {
      {"fd", "No training; uses the last two noisy box centres"},
      {"kalman_rts", "Constant-velocity Kalman filter + RTS smoother over the T frames"},
      {"ceres_cv", "Robust constant-velocity trajectory fit (Ceres)"},
      {"ceres_ctrv", "Robust constant-turn-rate trajectory fit (Ceres)"},
      {"residual_model", "BEV, crop and box features with a temporal Transformer, on FD"}};
  double fd_mean = kNan;
  for (const MethodReport& r : reports) {
    if (r.name == "fd") fd_mean = r.all.mean;
  }
  std::string md =
      absl::StrCat("# ", title, "\n\nVector error ||v_hat - v_gt|| in m/s on the same ",
                   "windows and the same noisy boxes for every method. Lower is better.\n\n");
  absl::StrAppend(&md,
                  "| Method | Windows | Mean vector error | Median | P90 | P95 | vs FD | Notes |\n",
                  "|---|---|---|---|---|---|---|---|\n");
  for (const MethodReport& r : reports) {
    const auto note = kNotes.find(r.name);
    absl::StrAppendFormat(&md, "| %s | %d | %.3f m/s | %.3f | %.3f | %.3f | %+.1f %% | %s |\n",
                          r.name, r.all.windows, r.all.mean, r.all.median, r.all.p90, r.all.p95,
                          100.0 * (r.all.mean / fd_mean - 1.0),
                          note == kNotes.end() ? "" : note->second);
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
        absl::StrAppendFormat(&md, b.stats.windows ? " %.3f (%d) |" : " - (%d) |",
                              b.stats.windows ? b.stats.mean : 0.0, b.stats.windows);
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

std::string ReportJson(const std::vector<MethodReport>& reports, const std::string& extra) {
  std::string j = "{\n  \"methods\": [";
  for (size_t i = 0; i < reports.size(); ++i) {
    const MethodReport& r = reports[i];
    absl::StrAppend(&j, i ? "," : "", "\n    {\"name\": \"", r.name, "\", ", StatsJson(r.all));
    auto list = [&](const char* key, const std::vector<Breakdown>& bins) {
      absl::StrAppend(&j, ",\n     \"", key, "\": [");
      for (size_t b = 0; b < bins.size(); ++b) {
        absl::StrAppend(&j, b ? ", " : "", "{\"range\": \"", bins[b].label, "\", ",
                        StatsJson(bins[b].stats), "}");
      }
      absl::StrAppend(&j, "]");
    };
    list("by_distance", r.by_distance);
    list("by_speed", r.by_speed);
    absl::StrAppend(&j, "}");
  }
  absl::StrAppend(&j, "\n  ]", extra.empty() ? "" : ",\n  ", extra, "\n}\n");
  return j;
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
      const bool last = k + 1 == w.truth.size();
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
