#include "datasets/synthetic/keyframe_stats.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/point_cloud.h"

namespace bevel::synthetic {
namespace {

constexpr double kSensorHeightM = 1.84;
constexpr int kRings = 32;

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * v.size()));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

}  // namespace

absl::StatusOr<KeyframeStats> ComputeKeyframeStats(const std::string& path) {
  BEVEL_ASSIGN_OR_RETURN(const std::string bytes, ReadFileToString(path));
  constexpr size_t kColumns = nuscenes::kPcdBinColumns;
  if (bytes.size() % (kColumns * sizeof(float)) != 0) {
    return absl::DataLossError(
        absl::StrCat(path, ": ", bytes.size(), " bytes is not a whole number of 20-byte points"));
  }
  std::vector<float> p(bytes.size() / sizeof(float));
  std::copy(bytes.begin(), bytes.end(), reinterpret_cast<char*>(p.data()));
  KeyframeStats s;
  s.points_in_file = static_cast<int64_t>(p.size() / kColumns);
  struct Point {
    double x, y, z, range, intensity;
    int ring;
  };
  std::vector<Point> points;
  for (size_t i = 0; i + kColumns <= p.size(); i += kColumns) {
    for (size_t c = 0; c < kColumns; ++c) {
      if (!std::isfinite(p[i + c])) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": point ", i / kColumns, " column ", c, " is not finite"));
      }
    }
    const double range = std::sqrt(p[i] * p[i] + p[i + 1] * p[i + 1] + p[i + 2] * p[i + 2]);
    if (range <= 1.0) continue;
    points.push_back({p[i], p[i + 1], p[i + 2], range, p[i + 3], static_cast<int>(p[i + 4])});
  }
  s.points = static_cast<int64_t>(points.size());
  if (points.empty()) return s;
  auto cell = [](const Point& q) {
    const int r = static_cast<int>(std::hypot(q.x, q.y) / 2.0);
    const int a = static_cast<int>((std::atan2(q.y, q.x) + M_PI) / (M_PI / 18));
    return std::make_pair(r, a);
  };
  std::map<std::pair<int, int>, double> lowest;
  for (const Point& q : points) {
    auto [it, fresh] = lowest.try_emplace(cell(q), q.z);
    if (!fresh) it->second = std::min(it->second, q.z);
  }
  int64_t ground = 0;
  std::vector<double> ranges, intensities;
  s.points_per_ring.assign(kRings, 0);
  for (const Point& q : points) {
    const double low = lowest.at(cell(q));
    ground += low < -kSensorHeightM + 1.0 && q.z - low < 0.2;
    ranges.push_back(q.range);
    intensities.push_back(q.intensity);
    if (q.ring >= 0 && q.ring < kRings) ++s.points_per_ring[q.ring];
    s.intensity_mean += q.intensity / static_cast<double>(points.size());
  }
  const double n = static_cast<double>(points.size());
  s.ground_fraction = ground / n;
  s.range_p10_m = Quantile(ranges, 0.1);
  s.range_p50_m = Quantile(ranges, 0.5);
  s.range_p90_m = Quantile(ranges, 0.9);
  s.fraction_within_10m =
      std::count_if(ranges.begin(), ranges.end(), [](double r) { return r < 10; }) / n;
  s.fraction_beyond_40m =
      std::count_if(ranges.begin(), ranges.end(), [](double r) { return r > 40; }) / n;
  std::vector<int64_t> rings = s.points_per_ring;
  std::sort(rings.begin(), rings.end());
  s.ring_min = rings.front();
  s.ring_median = rings[rings.size() / 2];
  s.ring_max = rings.back();
  s.intensity_p10 = Quantile(intensities, 0.1);
  s.intensity_p50 = Quantile(intensities, 0.5);
  s.intensity_p90 = Quantile(intensities, 0.9);
  s.intensity_p99 = Quantile(intensities, 0.99);
  return s;
}

KeyframeStats MeanStats(const std::vector<KeyframeStats>& stats) {
  KeyframeStats m;
  m.points_per_ring.assign(kRings, 0);
  if (stats.empty()) return m;
  const double n = static_cast<double>(stats.size());
  double in_file = 0, points = 0, lo = 0, med = 0, hi = 0;
  std::vector<double> rings(kRings, 0.0);
  for (const KeyframeStats& s : stats) {
    in_file += s.points_in_file / n;
    points += s.points / n;
    lo += s.ring_min / n;
    med += s.ring_median / n;
    hi += s.ring_max / n;
    for (int r = 0; r < kRings; ++r) rings[r] += s.points_per_ring[r] / n;
    m.ground_fraction += s.ground_fraction / n;
    m.range_p10_m += s.range_p10_m / n;
    m.range_p50_m += s.range_p50_m / n;
    m.range_p90_m += s.range_p90_m / n;
    m.fraction_within_10m += s.fraction_within_10m / n;
    m.fraction_beyond_40m += s.fraction_beyond_40m / n;
    m.intensity_mean += s.intensity_mean / n;
    m.intensity_p10 += s.intensity_p10 / n;
    m.intensity_p50 += s.intensity_p50 / n;
    m.intensity_p90 += s.intensity_p90 / n;
    m.intensity_p99 += s.intensity_p99 / n;
  }
  m.points_in_file = std::llround(in_file);
  m.points = std::llround(points);
  m.ring_min = std::llround(lo);
  m.ring_median = std::llround(med);
  m.ring_max = std::llround(hi);
  for (int r = 0; r < kRings; ++r) m.points_per_ring[r] = std::llround(rings[r]);
  return m;
}

std::string KeyframeStatsTable(const std::vector<std::pair<std::string, KeyframeStats>>& columns) {
  std::string out = "| statistic |";
  std::string rule = "|---|";
  for (const auto& [name, s] : columns) {
    absl::StrAppend(&out, " ", name, " |");
    rule += "---|";
  }
  out += "\n" + rule + "\n";
  auto row = [&](const std::string& label, auto value) {
    absl::StrAppend(&out, "| ", label, " |");
    for (const auto& [name, s] : columns) absl::StrAppend(&out, " ", value(s), " |");
    out += "\n";
  };
  row("points in the file", [](const KeyframeStats& s) { return absl::StrCat(s.points_in_file); });
  row("points beyond 1 m", [](const KeyframeStats& s) { return absl::StrCat(s.points); });
  row("ground fraction",
      [](const KeyframeStats& s) { return absl::StrFormat("%.3f", s.ground_fraction); });
  row("range p10 / p50 / p90 (m)", [](const KeyframeStats& s) {
    return absl::StrFormat("%.1f / %.1f / %.1f", s.range_p10_m, s.range_p50_m, s.range_p90_m);
  });
  row("within 10 m / beyond 40 m", [](const KeyframeStats& s) {
    return absl::StrFormat("%.3f / %.3f", s.fraction_within_10m, s.fraction_beyond_40m);
  });
  row("points per ring min / median / max", [](const KeyframeStats& s) {
    return absl::StrFormat("%d / %d / %d", s.ring_min, s.ring_median, s.ring_max);
  });
  row("rings 0, 4, 8 (lowest, hidden by the ego)", [](const KeyframeStats& s) {
    return absl::StrFormat("%d, %d, %d", s.points_per_ring[0], s.points_per_ring[4],
                           s.points_per_ring[8]);
  });
  row("rings 24, 28, 31 (upward)", [](const KeyframeStats& s) {
    return absl::StrFormat("%d, %d, %d", s.points_per_ring[24], s.points_per_ring[28],
                           s.points_per_ring[31]);
  });
  row("intensity mean",
      [](const KeyframeStats& s) { return absl::StrFormat("%.1f", s.intensity_mean); });
  row("intensity p10 / p50 / p90 / p99", [](const KeyframeStats& s) {
    return absl::StrFormat("%.0f / %.0f / %.0f / %.0f", s.intensity_p10, s.intensity_p50,
                           s.intensity_p90, s.intensity_p99);
  });
  return out;
}

}  // namespace bevel::synthetic
