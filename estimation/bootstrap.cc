#include "estimation/bootstrap.h"

#include <algorithm>
#include <map>
#include <random>
#include "base/splitmix.h"

namespace bevel::estimation {
namespace {

// The q-th percentile of unsorted `v` (reordered), as Percentile() of the sorted values.
double SelectPercentile(std::vector<double>* v, double q) {
  if (v->empty()) return std::nan("");
  const double pos = q / 100.0 * static_cast<double>(v->size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  const double f = pos - static_cast<double>(i);
  std::nth_element(v->begin(), v->begin() + i, v->end());
  const double lo = (*v)[i];
  if (i + 1 >= v->size() || f == 0) return lo;
  const double hi = *std::min_element(v->begin() + i + 1, v->end());
  return lo + f * (hi - lo);
}

}  // namespace

double Percentile(const std::vector<double>& e, double q) {
  if (e.empty()) return std::nan("");
  const double pos = q / 100.0 * static_cast<double>(e.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  const double f = pos - static_cast<double>(i);
  return i + 1 < e.size() ? e[i] + f * (e[i + 1] - e[i]) : e[i];
}

InstanceBootstrap::InstanceBootstrap(const std::vector<std::string>& group_of,
                                     const BootstrapConfig& config)
    : config_(config), values_(static_cast<int64_t>(group_of.size())) {
  // Instances in token order, so that the draws do not depend on the order of the windows.
  std::map<std::string, std::vector<int32_t>> by_group;
  for (size_t i = 0; i < group_of.size(); ++i) {
    by_group[group_of[i]].push_back(static_cast<int32_t>(i));
  }
  for (auto& [group, members] : by_group) members_.push_back(std::move(members));
}

template <typename Fn>
void InstanceBootstrap::Draw(int b, Fn&& fn) const {
  std::mt19937_64 rng(SplitMix64(config_.seed ^ SplitMix64(static_cast<uint64_t>(b))));
  const uint64_t n = members_.size();
  for (uint64_t k = 0; k < n; ++k) {
    // Multiply-shift instead of std::uniform_int_distribution, whose algorithm the standard
    // leaves open: the draws are the same with every standard library.
    fn(static_cast<size_t>((static_cast<unsigned __int128>(rng()) * n) >> 64));
  }
}

Interval InstanceBootstrap::FromResamples(std::vector<double> stats) const {
  std::sort(stats.begin(), stats.end());
  const double tail = 50.0 * (1.0 - config_.confidence);
  return {Percentile(stats, tail), Percentile(stats, 100.0 - tail)};
}

BootstrapIntervals InstanceBootstrap::Intervals(const std::vector<double>& values) const {
  BootstrapIntervals out;
  if (values.empty() || members_.empty()) return out;
  out.mean = MeanInterval(values);
  std::vector<double> medians, p90s, pooled;
  medians.reserve(config_.resamples);
  p90s.reserve(config_.resamples);
  for (int b = 0; b < config_.resamples; ++b) {
    pooled.clear();
    Draw(b, [&](size_t g) {
      for (int32_t i : members_[g]) pooled.push_back(values[i]);
    });
    p90s.push_back(SelectPercentile(&pooled, 90));
    medians.push_back(SelectPercentile(&pooled, 50));
  }
  out.median = FromResamples(std::move(medians));
  out.p90 = FromResamples(std::move(p90s));
  return out;
}

Interval InstanceBootstrap::MeanInterval(const std::vector<double>& values) const {
  if (values.empty() || members_.empty()) return {};
  // Per-instance sums and counts: a resample's mean needs no pass over the windows.
  std::vector<double> sums(members_.size(), 0.0);
  std::vector<double> counts(members_.size(), 0.0);
  for (size_t g = 0; g < members_.size(); ++g) {
    for (int32_t i : members_[g]) sums[g] += values[i];
    counts[g] = static_cast<double>(members_[g].size());
  }
  std::vector<double> means;
  means.reserve(config_.resamples);
  for (int b = 0; b < config_.resamples; ++b) {
    double sum = 0, count = 0;
    Draw(b, [&](size_t g) {
      sum += sums[g];
      count += counts[g];
    });
    means.push_back(sum / count);
  }
  return FromResamples(std::move(means));
}

}  // namespace bevel::estimation
