// The nuScenes detection metrics (the devkit's nuscenes/eval/detection DetectionEval): AP per
// class at centre distances 0.5, 1, 2 and 4 m, the five true-positive errors (ATE, ASE, AOE,
// AVE, AAE) at 2 m, mAP, mATE..mAAE and NDS, with the devkit's semantics throughout:
//  - ground truth: the annotations of the split's samples whose category maps to a detection
//    class, velocity box_velocity's (x, y), at most one attribute;
//  - both sides filtered by the class's range (centre distance from the LIDAR_TOP ego pose, in
//    x and y, strictly below), annotations with no lidar and no radar point removed (and
//    predictions whose optional num_pts is 0), bicycles and motorcycles inside a bicycle rack
//    removed;
//  - greedy matching by descending score (ties: the later box in file order first), each to
//    the nearest untaken annotation of its class in its sample (ties: the first annotation),
//    a match when the 2D centre distance is strictly below the threshold;
//  - precision and confidence interpolated at 101 recalls (numpy.interp, 0 beyond the maximum
//    recall), TP errors as cumulative means (NaN ignored) interpolated by confidence;
//  - AP over recalls above 0.1 and precision above 0.1; a TP error is the mean from recall 0.11
//    to the maximum recall achieved, 1 when that is below 0.11; NaN for traffic_cone's AOE,
//    AVE and AAE and barrier's AVE and AAE; a class without annotations has AP 0 and errors 1;
//  - means over classes ignore NaN; NDS = (5 mAP + sum of max(0, 1 - mTP)) / 10.
// Sums and means follow numpy's (pairwise) order and indices Python's round(), so the numbers
// match the devkit's to rounding (the yaw comes from the quaternion, not its rotation matrix).
// Not here: the devkit's train_detect and train_track splits, its metrics_details.json and
// plots.
//
//   BEVEL_ASSIGN_OR_RETURN(auto config, DetectionEvalConfigNamed("detection_cvpr_2019"));
//   BEVEL_ASSIGN_OR_RETURN(auto scenes, EvalSplitScenes(nusc, "val"));
//   BEVEL_ASSIGN_OR_RETURN(DetectionMetrics m, EvaluateDetections(nusc, results, scenes, config));
//   std::cout << MetricsMarkdown(m);
//
// A tracking results file is scored as the devkit would score the same boxes as detections:
// tracking_name as detection_name, tracking_score as detection_score and the attribute_name a
// box carries (the devkit's TrackingBox has none: empty, unless bevel's offline split wrote
// one), so its AAE is 1 wherever a box has none and the annotation has one
// (DetectionMetrics::tracking_input).
#ifndef BEVEL_DATASETS_NUSCENES_DETECTION_EVAL_H_
#define BEVEL_DATASETS_NUSCENES_DETECTION_EVAL_H_

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"

namespace bevel::nuscenes {

// The devkit's DetectionConfig (nuscenes/eval/detection/configs/*.json).
struct DetectionEvalConfig {
  std::string name;
  // Detection class -> range (m), in the config's order, which is the order of every
  // per-class output.
  std::vector<std::pair<std::string, double>> class_range_m;
  std::string dist_fcn = "center_distance";  // the only one the devkit's configs use
  std::vector<double> dist_ths_m;
  double dist_th_tp_m = 2.0;
  double min_recall = 0.1;
  double min_precision = 0.1;
  int max_boxes_per_sample = 500;
  double mean_ap_weight = 5;
};

// "detection_cvpr_2019" (the devkit's only detection config). Other names are an error that
// lists the known ones.
absl::StatusOr<DetectionEvalConfig> DetectionEvalConfigNamed(absl::string_view name);

// The devkit's TP_METRICS, in its order, and their short names in the tables.
inline constexpr int kNumTpMetrics = 5;
inline constexpr std::array<const char*, kNumTpMetrics> kTpMetricNames = {
    "trans_err", "scale_err", "orient_err", "vel_err", "attr_err"};
inline constexpr std::array<const char*, kNumTpMetrics> kTpMetricShortNames = {"ATE", "ASE", "AOE",
                                                                               "AVE", "AAE"};
inline constexpr int kVelErr = 3;

// One match at the TP threshold: a prediction (its sample, its index in the results file's
// list for that sample) and the annotation it took, with the errors the devkit records.
struct DetectionMatch {
  std::string sample_token;
  int box_index = 0;
  int32_t annotation = -1;  // index into nusc.sample_annotations()
  double score = 0;
  double trans_err_m = 0;
  double vel_err_mps = 0;  // NaN where the label's or the prediction's velocity is NaN
};

struct ClassDetectionMetrics {
  std::string name;
  int num_gt = 0;           // annotations after filtering
  int num_predictions = 0;  // predictions after filtering
  std::vector<double> ap;   // per DetectionEvalConfig::dist_ths_m
  double mean_ap = 0;
  std::array<double, kNumTpMetrics> tp_errors{};  // NaN where the devkit computes none
  // The true positives at dist_th_tp_m, in matching order.
  std::vector<DetectionMatch> matches;
  // The devkit's DetectionMetricData, for plots: precision at recall 0, 0.01, ..., 1 per
  // threshold, and each TP error at those recalls at dist_th_tp_m, meaningful from recall
  // min_recall + 0.01 to recall max_recall_index / 100.
  std::vector<std::vector<double>> precision_curves;
  std::array<std::vector<double>, kNumTpMetrics> tp_error_curves;
  int max_recall_index = 0;
};

struct DetectionMetrics {
  std::vector<ClassDetectionMetrics> classes;  // in the config's class order
  double mean_ap = 0;
  std::array<double, kNumTpMetrics> tp_errors{};  // mATE, mASE, mAOE, mAVE, mAAE
  std::array<double, kNumTpMetrics> tp_scores{};  // max(0, 1 - error)
  double nd_score = 0;
  double eval_time_s = 0;
  bool tracking_input = false;
  int num_samples = 0;
  const ClassDetectionMetrics* Find(absl::string_view class_name) const;
};

// Scene names of a split: the dataroot's own split file (<dataroot>/<version>/splits.textproto,
// a bevel.nuscenes.SceneSplit) when it names the split, else the official split of that name
// (train, val, test, mini_train, mini_val), which the version must match as the devkit's
// load_gt asserts (train and val: *trainval, mini_*: *mini, test: *test). Errors name the
// split file or list the splits known.
absl::StatusOr<std::vector<std::string>> EvalSplitScenes(const NuScenes& nusc,
                                                         const std::string& split);

// The sample tokens of the scenes, in sample table order. Scenes the dataroot lacks are skipped,
// as the devkit's load_gt skips them; none of them there is an error.
absl::StatusOr<std::vector<std::string>> SampleTokensOfScenes(
    const NuScenes& nusc, const std::vector<std::string>& scene_names);

// `results` with only the samples of `scene_names` (in the file's order), for a file that covers
// more than the split (the devkit refuses one). Samples of those scenes the file lacks stay
// missing. Scenes are found as SampleTokensOfScenes finds them.
absl::StatusOr<Results> ResultsOfScenes(const NuScenes& nusc, const Results& results,
                                        const std::vector<std::string>& scene_names);

// The metrics of `results` over the samples of `scene_names` (found as SampleTokensOfScenes
// finds them; `nusc` must hold annotations). As the devkit asserts, the results must hold exactly
// the samples of those scenes: otherwise the error counts the missing and the extra ones and
// names the first of each. The results must be valid (ValidateResults); a box of a class
// outside the config is ignored. An annotation with more than one attribute is an error
// naming it, as in the devkit.
absl::StatusOr<DetectionMetrics> EvaluateDetections(const NuScenes& nusc, const Results& results,
                                                    const std::vector<std::string>& scene_names,
                                                    const DetectionEvalConfig& config);

// The devkit's metrics_summary.json (DetectionMetrics.serialize() plus "meta"): label_aps,
// mean_dist_aps, mean_ap, label_tp_errors, tp_errors, tp_scores, nd_score, eval_time, cfg and
// meta (the results file's), pretty-printed. A NaN (the devkit's NaN) is written as null, so
// that the file is strict JSON; Python's json.load reads it as None.
absl::StatusOr<std::string> MetricsSummaryJson(const DetectionMetrics& metrics,
                                               const DetectionEvalConfig& config,
                                               const std::string& meta_json);

// MetricsSummaryJson written atomically to `path`; errors name it.
absl::Status WriteMetricsSummary(const std::string& path, const DetectionMetrics& metrics,
                                 const DetectionEvalConfig& config, const std::string& meta_json);

// A Markdown table per class (AP at each threshold, mAP and the five errors, with the counts),
// then the summary (mAP, the five means, NDS), with "nan" where the devkit has NaN. For a
// tracking file, a line beside NDS says that its AAE is 1 by construction.
std::string MetricsMarkdown(const DetectionMetrics& metrics, const DetectionEvalConfig& config);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_DETECTION_EVAL_H_
