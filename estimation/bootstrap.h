// Confidence intervals from a percentile bootstrap over instances (tracks), not windows:
// consecutive windows of one track share 3 of their 4 frames, so their errors are not
// independent, and resampling windows would give intervals that are too narrow.
//
//   InstanceBootstrap boot(instance_of_window, {.resamples = 2000, .seed = 1});
//   BootstrapIntervals ci = boot.Intervals(errors);        // mean, median, P90
//   Interval d = boot.MeanInterval(paired_differences);    // same draws for every call
#ifndef BEVEL_ESTIMATION_BOOTSTRAP_H_
#define BEVEL_ESTIMATION_BOOTSTRAP_H_

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace bevel::estimation {

struct Interval {
  double lo = std::nan(""), hi = std::nan("");
  bool Contains(double v) const { return lo <= v && v <= hi; }
  // -1 when the whole interval lies below 0, +1 above, 0 when it contains 0 or is NaN.
  int SideOfZero() const { return hi < 0 ? -1 : lo > 0 ? 1 : 0; }
};

struct BootstrapConfig {
  int resamples = 2000;
  double confidence = 0.95;
  uint64_t seed = 1;
};

struct BootstrapIntervals {
  Interval mean, median, p90;
};

// The q-th percentile (0..100) of sorted values, interpolated linearly between order statistics
// as numpy.percentile does. NaN when empty.
double Percentile(const std::vector<double>& sorted, double q);

class InstanceBootstrap {
 public:
  // group_of[i] names the instance of value i; values passed later are index-aligned with it.
  InstanceBootstrap(const std::vector<std::string>& group_of, const BootstrapConfig& config);

  int64_t instances() const { return static_cast<int64_t>(members_.size()); }
  int64_t values() const { return values_; }
  const BootstrapConfig& config() const { return config_; }

  // Each resample draws instances() instances with replacement and takes every value of each
  // drawn instance. Resample b's draws depend only on (seed, b, instances()), so every call,
  // for every method, uses the same draws: intervals of different methods are paired.
  // NaN intervals when there are no values.
  BootstrapIntervals Intervals(const std::vector<double>& values) const;
  Interval MeanInterval(const std::vector<double>& values) const;

 private:
  // Visits the drawn instance indices of resample b.
  template <typename Fn>
  void Draw(int b, Fn&& fn) const;
  Interval FromResamples(std::vector<double> stats) const;

  BootstrapConfig config_;
  std::vector<std::vector<int32_t>> members_;  // value indices per instance
  int64_t values_ = 0;
};

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_BOOTSTRAP_H_
