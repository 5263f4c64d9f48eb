// Vector-error evaluation shared by the baselines and the model (SPEC.md section 10): mean,
// median, P90, P95 of ||v_hat - v_gt|| per method, broken down by target distance and speed,
// with 95 % intervals from a bootstrap over instances and every method's paired difference to
// the best classical method; the paper's table-2 layout in Markdown, the same numbers as JSON,
// and windows.csv for recomputing everything independently.
#ifndef BEVEL_ESTIMATION_EVALUATION_H_
#define BEVEL_ESTIMATION_EVALUATION_H_

#include <map>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "base/json.h"
#include "estimation/bootstrap.h"
#include "estimation/track.h"

namespace bevel::estimation {

// A method's name with this suffix is its estimate on an offline window (one with frames after
// its target) cut at the target: the same method as it runs online, on the same boxes.
inline constexpr char kOnlineSuffix[] = "_online";

// One evaluated window: its truth and noisy tracks, the label and every method's estimate.
struct WindowResult {
  int64_t window_id = 0;
  std::string instance_token;
  // Tracks in one scene share the ego, the traffic and the keyframes: the second bootstrap
  // resamples scenes. Empty: each instance its own scene.
  std::string scene_name;
  std::vector<std::string> sample_tokens;
  Track truth, noisy;
  Eigen::Vector2d label = Eigen::Vector2d::Zero();  // target ego frame, m/s
  // The index in truth and noisy of the frame the velocity is at; -1: the last (causal).
  int target_frame = -1;
  std::map<std::string, Eigen::Vector2d> estimates;
  // The point-based estimators' LidarFlag bits, per method (absent: a plain fit).
  std::map<std::string, uint32_t> flags;
  // Per method that gives one (estimation/calibration.h): its velocity's covariance, target ego
  // frame, (m/s)^2.
  std::map<std::string, Eigen::Matrix2d> covariances;
  // The target frame's annotation, to score by state, never an input: its attribute ("" when
  // none) and its nuScenes visibility level (1..4: 0-40 % .. 80-100 % visible; 0 unknown).
  std::string attribute;
  int visibility_level = 0;
  double distance_m() const;  // target's planar distance from the target frame's ego origin
  double speed_mps() const { return label.norm(); }
};

struct ErrorStats {
  int64_t windows = 0;
  double mean = 0, median = 0, p90 = 0, p95 = 0;  // m/s; NaN with no windows
};
// Percentiles interpolate linearly between order statistics, as numpy.percentile does.
ErrorStats Stats(std::vector<double> errors);

struct Breakdown {
  std::string label;  // e.g. "10-20 m"
  ErrorStats stats;
};
struct MethodReport {
  std::string name;
  ErrorStats all;
  int64_t instances = 0;  // distinct instances among the windows
  int64_t scenes = 0;     // distinct scenes among the windows
  // 95 % (BootstrapConfig.confidence) intervals, resampling instances.
  BootstrapIntervals ci;
  // The mean's interval from the same bootstrap over scenes (every window of a drawn scene).
  Interval scene_mean_ci;
  std::vector<Breakdown> by_distance, by_speed;
};

// mean(error of `method` - error of `reference`) over the same windows: negative means
// `method` is better; `ci` from the same bootstrap over instances, `scene_ci` over scenes.
struct PairedDifference {
  std::string method, reference;
  double mean_mps = 0;
  Interval ci;
  Interval scene_ci;
  int64_t scenes = 0;
  // "better" or "worse" when the instance interval excludes 0, else "not distinguishable".
  std::string Verdict() const;
  // Whether the scene interval excludes 0 on the verdict's side too (false when not
  // distinguishable).
  bool HoldsOverScenes() const;
};

struct Report {
  std::vector<MethodReport> methods;
  // The classical method with the lowest mean error, and every other method against it.
  std::string reference;
  std::vector<PairedDifference> paired;
  BootstrapConfig bootstrap;
};

struct EvaluateOptions {
  // The methods the paired differences are measured against (the best of them by mean);
  // empty: every method.
  std::vector<std::string> classical;
  BootstrapConfig bootstrap;
};

// `methods` in report order; every result must hold an estimate for each.
Report Evaluate(const std::vector<WindowResult>& results, const std::vector<std::string>& methods,
                const EvaluateOptions& options = {});

// "better than <reference> (the interval excludes 0, over scenes too)" and the like.
std::string PairedVerdictText(const PairedDifference& d);
// For tables: "better", "better, not over scenes", "worse", ..., "not distinguishable".
std::string ShortVerdict(const PairedDifference& d);

// The paper's table 2 (method, windows, instances, mean, median, P90 with their intervals, P95,
// change vs fd), the paired differences and the breakdowns, with the config that produced
// them appended.
std::string ReportMarkdown(const Report& report, const std::string& title,
                           const std::string& config_text);
// {"bootstrap": {...}, "methods": [{"name", "windows", "mean_mps", "median_mps", "p90_mps",
//   "p95_mps", "instances", "scenes", "mean_ci_mps", "mean_scene_ci_mps", "median_ci_mps",
//   "p90_ci_mps", "by_distance": [...], "by_speed": [...]}], "reference": ...,
//   "paired_differences": [{"method", "reference", "mean_mps", "ci_mps", "scenes",
//   "scene_ci_mps", "holds_over_scenes", "verdict"}]}; callers add their own top-level members.
// An empty bin's statistics are null; any other non-finite number makes DumpJson fail.
Json ReportJson(const Report& report);

// One row per (window, frame): ids, the frame's ego origin, truth and noisy boxes; labels and
// estimates on the target frame's row only (the final frame's, causal). Columns
// <method>_vx,<method>_vy in `methods` order.
std::string WindowsCsv(const std::vector<WindowResult>& results,
                       const std::vector<std::string>& methods);

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_EVALUATION_H_
