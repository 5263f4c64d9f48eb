#include "estimation/calibration.h"

#include <cmath>
#include <limits>

#include "Eigen/Cholesky"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace bevel::estimation {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

struct Scored {
  double d2, log_det;  // of the error under the covariance, and the covariance's
  double speed_mps;
  int visibility_level;
};

// Every window of `method` with a usable covariance.
std::vector<Scored> ScoredWindows(const std::vector<WindowResult>& results,
                                  const std::string& method) {
  std::vector<Scored> out;
  for (const WindowResult& r : results) {
    const auto cov = r.covariances.find(method);
    const auto estimate = r.estimates.find(method);
    if (cov == r.covariances.end() || estimate == r.estimates.end()) continue;
    const double d2 = SquaredMahalanobis(estimate->second - r.label, cov->second);
    if (!std::isfinite(d2)) continue;
    out.push_back({d2, std::log(cov->second.determinant()), r.speed_mps(), r.visibility_level});
  }
  return out;
}

// The negative log-likelihood of an error of squared Mahalanobis distance d2 under a covariance
// of log determinant log_det: the Gaussian's (dof 0) or the Student t's of that covariance.
double NllOf(double d2, double log_det, double dof) {
  if (dof <= 0) return 0.5 * d2 + 0.5 * log_det + std::log(2 * M_PI);
  // The t's scale matrix S = cov (dof - 2) / dof: e^T S^-1 e = d2 dof / (dof - 2).
  const double ratio = dof / (dof - 2);
  return -(std::lgamma((dof + 2) / 2) - std::lgamma(dof / 2) - std::log(dof * M_PI)) +
         0.5 * (log_det - 2 * std::log(ratio)) + (dof + 2) / 2 * std::log1p(d2 * ratio / dof);
}

// The Gaussian temperature's maximum-likelihood value, mean(d2) / 2; NaN without windows.
double TemperatureOf(const std::vector<Scored>& scored) {
  if (scored.empty()) return kNan;
  double sum = 0;
  for (const Scored& s : scored) sum += s.d2;
  return sum / static_cast<double>(scored.size()) / 2;
}

// The mean negative log-likelihood of the windows' errors under s2 times their covariances.
double MeanNll(const std::vector<Scored>& scored, double s2, double dof) {
  double sum = 0;
  const double log_s2 = std::log(s2);
  for (const Scored& s : scored) sum += NllOf(s.d2 / s2, s.log_det + 2 * log_s2, dof);
  return sum / static_cast<double>(scored.size());
}

CalibrationBin BinOf(const std::string& label, const std::vector<const Scored*>& windows,
                     double dof) {
  CalibrationBin bin;
  bin.label = label;
  bin.windows = static_cast<int64_t>(windows.size());
  if (windows.empty()) {
    bin.coverage.fill(kNan);
    bin.nll = bin.z_rms = kNan;
    return bin;
  }
  double d2_sum = 0, nll_sum = 0;
  std::array<int64_t, kCoverageLevels.size()> inside{};
  for (const Scored* s : windows) {
    d2_sum += s->d2;
    nll_sum += NllOf(s->d2, s->log_det, dof);
    for (size_t k = 0; k < kCoverageLevels.size(); ++k) {
      inside[k] += s->d2 <= EllipseRadius2(kCoverageLevels[k], dof);
    }
  }
  const double n = static_cast<double>(windows.size());
  for (size_t k = 0; k < kCoverageLevels.size(); ++k) bin.coverage[k] = inside[k] / n;
  bin.nll = nll_sum / n;
  bin.z_rms = std::sqrt(d2_sum / n / 2);
  return bin;
}

Json BinJson(const CalibrationBin& b) {
  Json coverage = Json::object();
  for (size_t k = 0; k < kCoverageLevels.size(); ++k) {
    coverage[absl::StrFormat("%.2f", kCoverageLevels[k])] = FiniteOrNull(b.coverage[k]);
  }
  return {{"label", b.label},
          {"windows", b.windows},
          {"coverage", coverage},
          {"nll", FiniteOrNull(b.nll)},
          {"z_rms", FiniteOrNull(b.z_rms)}};
}

std::string BinRow(const std::string& method, const CalibrationBin& b) {
  std::string row = absl::StrCat("| ", method, " | ", b.label, " | ", b.windows, " |");
  for (double c : b.coverage) absl::StrAppend(&row, absl::StrFormat(" %.1f |", 100 * c));
  absl::StrAppend(&row, absl::StrFormat(" %.3f | %.3f |\n", b.nll, b.z_rms));
  return row;
}

}  // namespace

double SquaredMahalanobis(const Eigen::Vector2d& error, const Eigen::Matrix2d& cov) {
  if (!cov.allFinite() || std::abs(cov(0, 1) - cov(1, 0)) > 1e-9 * cov.norm()) return kNan;
  const Eigen::LLT<Eigen::Matrix2d> llt(cov);
  if (llt.info() != Eigen::Success || !(cov.determinant() > 0)) return kNan;
  return error.dot(llt.solve(error));
}

double EllipseRadius2(double p, double dof) {
  if (dof <= 0) return -2.0 * std::log1p(-p);
  return (dof - 2) * (std::pow(1 - p, -2 / dof) - 1);
}

double NegativeLogLikelihood(const Eigen::Vector2d& e, const Eigen::Matrix2d& cov, double dof) {
  return NllOf(SquaredMahalanobis(e, cov), std::log(cov.determinant()), dof);
}

CalibrationReport Calibrate(const std::vector<WindowResult>& results, const std::string& method,
                            const std::vector<double>& speed_edges_mps, double dof) {
  CalibrationReport out;
  out.method = method;
  out.dof = dof;
  const std::vector<Scored> scored = ScoredWindows(results, method);
  std::vector<const Scored*> all;
  for (const Scored& s : scored) all.push_back(&s);
  out.all = BinOf("all", all, dof);
  for (size_t k = 0; k < speed_edges_mps.size(); ++k) {
    const double lo = speed_edges_mps[k];
    const bool last = k + 1 == speed_edges_mps.size();
    const double hi = last ? std::numeric_limits<double>::infinity() : speed_edges_mps[k + 1];
    std::vector<const Scored*> bin;
    for (const Scored& s : scored) {
      if (s.speed_mps >= lo && s.speed_mps < hi) bin.push_back(&s);
    }
    out.by_speed.push_back(BinOf(
        last ? absl::StrFormat(">= %g m/s", lo) : absl::StrFormat("%g-%g m/s", lo, hi), bin, dof));
  }
  // nuScenes' visibility levels: the share of the object visible in the cameras.
  const char* kLevels[] = {"unknown", "0-40 %", "40-60 %", "60-80 %", "80-100 %"};
  for (int level = 0; level <= 4; ++level) {
    std::vector<const Scored*> bin;
    for (const Scored& s : scored) {
      if (s.visibility_level == level) bin.push_back(&s);
    }
    if (bin.empty()) continue;
    out.by_visibility.push_back(BinOf(absl::StrCat("visible ", kLevels[level]), bin, dof));
  }
  for (int k = 1; k <= 19; ++k) {
    const double p = 0.05 * k;
    int64_t inside = 0;
    for (const Scored& s : scored) inside += s.d2 <= EllipseRadius2(p, dof);
    out.nominal.push_back(p);
    out.observed.push_back(scored.empty() ? kNan : inside / static_cast<double>(scored.size()));
  }
  return out;
}

double FitTemperature(const std::vector<WindowResult>& results, const std::string& method) {
  return TemperatureOf(ScoredWindows(results, method));
}

PredictiveFit FitPredictive(const std::vector<WindowResult>& results, const std::string& method) {
  PredictiveFit best{kNan, 0, std::numeric_limits<double>::infinity()};
  const std::vector<Scored> scored = ScoredWindows(results, method);
  if (scored.empty()) return best;
  const double gaussian_s2 = TemperatureOf(scored);  // closed form
  for (const double dof : kDofGrid) {
    double s2 = gaussian_s2;
    if (dof > 0) {
      // The t's: golden-section search of the log temperature, the NLL being unimodal in it.
      double lo = std::log(s2) - 3, hi = std::log(s2) + 3;
      const double g = (std::sqrt(5.0) - 1) / 2;
      for (int it = 0; it < 60; ++it) {
        const double a = hi - g * (hi - lo), b = lo + g * (hi - lo);
        if (MeanNll(scored, std::exp(a), dof) < MeanNll(scored, std::exp(b), dof)) {
          hi = b;
        } else {
          lo = a;
        }
      }
      s2 = std::exp(0.5 * (lo + hi));
    }
    const double nll = MeanNll(scored, s2, dof);
    if (nll < best.nll) best = {s2, dof, nll};
  }
  return best;
}

void AddScaledMethod(const std::string& from, const std::string& to, double s2,
                     std::vector<WindowResult>* results) {
  for (WindowResult& r : *results) {
    const auto estimate = r.estimates.find(from);
    if (estimate == r.estimates.end()) continue;
    r.estimates[to] = estimate->second;
    const auto cov = r.covariances.find(from);
    if (cov != r.covariances.end()) r.covariances[to] = s2 * cov->second;
  }
}

std::string CalibrationCsv(const std::vector<WindowResult>& results,
                           const std::vector<std::string>& methods) {
  std::string out =
      "window_id,instance_token,speed_mps,method,error_x,error_y,cov_xx,cov_xy,cov_yy,d2\n";
  for (const WindowResult& r : results) {
    for (const std::string& m : methods) {
      const auto cov = r.covariances.find(m);
      const auto estimate = r.estimates.find(m);
      if (cov == r.covariances.end() || estimate == r.estimates.end()) continue;
      const Eigen::Vector2d e = estimate->second - r.label;
      const Eigen::Matrix2d& c = cov->second;
      absl::StrAppend(
          &out, absl::StrFormat("%d,%s,%.9g,%s,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n", r.window_id,
                                r.instance_token, r.speed_mps(), m, e.x(), e.y(), c(0, 0), c(0, 1),
                                c(1, 1), SquaredMahalanobis(e, c)));
    }
  }
  return out;
}

std::string CalibrationMarkdown(const std::vector<CalibrationReport>& reports) {
  std::string header = "| method | windows by | n |";
  std::string rule = "|---|---|---:|";
  for (double p : kCoverageLevels) {
    absl::StrAppend(&header, absl::StrFormat(" %.0f %% ellipse |", 100 * p));
    absl::StrAppend(&rule, "---:|");
  }
  absl::StrAppend(&header, " NLL | error / std |\n");
  absl::StrAppend(&rule, "---:|---:|\n");
  std::string out = absl::StrCat(header, rule);
  for (const CalibrationReport& r : reports) {
    const std::string name =
        r.dof > 0 ? absl::StrFormat("%s (Student t, %g dof)", r.method, r.dof) : r.method;
    absl::StrAppend(&out, BinRow(name, r.all));
    for (const CalibrationBin& b : r.by_speed) absl::StrAppend(&out, BinRow(name, b));
    for (const CalibrationBin& b : r.by_visibility) absl::StrAppend(&out, BinRow(name, b));
  }
  return out;
}

Json CalibrationJson(const std::vector<CalibrationReport>& reports) {
  Json out = Json::array();
  for (const CalibrationReport& r : reports) {
    Json by_speed = Json::array(), by_visibility = Json::array(), reliability = Json::array();
    for (const CalibrationBin& b : r.by_speed) by_speed.push_back(BinJson(b));
    for (const CalibrationBin& b : r.by_visibility) by_visibility.push_back(BinJson(b));
    for (size_t k = 0; k < r.nominal.size(); ++k) {
      reliability.push_back({{"nominal", r.nominal[k]}, {"observed", FiniteOrNull(r.observed[k])}});
    }
    out.push_back({{"method", r.method},
                   {"dof", r.dof},
                   {"all", BinJson(r.all)},
                   {"by_speed", by_speed},
                   {"by_visibility", by_visibility},
                   {"reliability", reliability}});
  }
  return out;
}

}  // namespace bevel::estimation
