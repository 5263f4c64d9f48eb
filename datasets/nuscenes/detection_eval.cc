#include "datasets/nuscenes/detection_eval.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "base/file.h"
#include "base/geometry/box.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/splits.h"
#include "datasets/nuscenes/windows.pb.h"

namespace bevel::nuscenes {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr int kNumRecalls = 101;  // DetectionMetricData.nelem

// numpy's pairwise summation (umath loops, pairwise_sum), from the identity 0 as numpy's add
// reduction starts: the order of the additions decides the last bits.
double PairwiseSum(const double* a, int64_t n) {
  if (n < 8) {
    double res = 0.;
    for (int64_t i = 0; i < n; ++i) res += a[i];
    return res;
  }
  if (n <= 128) {
    double r[8];
    for (int j = 0; j < 8; ++j) r[j] = a[j];
    int64_t i = 8;
    for (; i < n - (n % 8); i += 8) {
      for (int j = 0; j < 8; ++j) r[j] += a[i + j];
    }
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; i < n; ++i) res += a[i];
    return res;
  }
  int64_t n2 = n / 2;
  n2 -= n2 % 8;
  return PairwiseSum(a, n2) + PairwiseSum(a + n2, n - n2);
}

double NumpyMean(const double* a, int64_t n) { return (0. + PairwiseSum(a, n)) / n; }

// np.nanmean: NaN ignored; NaN when all are.
double NanMean(const std::vector<double>& values) {
  std::vector<double> zeroed(values.size());
  int64_t count = 0;
  for (size_t i = 0; i < values.size(); ++i) {
    zeroed[i] = std::isnan(values[i]) ? 0.0 : values[i];
    count += std::isnan(values[i]) ? 0 : 1;
  }
  if (count == 0) return kNan;
  return (0. + PairwiseSum(zeroed.data(), static_cast<int64_t>(zeroed.size()))) / count;
}

// numpy.interp for a non-decreasing xp (repeated values allowed): the last xp[j] <= x decides.
double Interp(double x, const std::vector<double>& xp, const std::vector<double>& fp, double left,
              double right) {
  const size_t n = xp.size();
  if (n == 1) return x < xp[0] ? left : (x > xp[0] ? right : fp[0]);
  if (x > xp[n - 1]) return right;
  if (x < xp[0]) return left;
  const size_t j = static_cast<size_t>(std::upper_bound(xp.begin(), xp.end(), x) - xp.begin()) - 1;
  if (j == n - 1 || xp[j] == x) return fp[j];
  const double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
  double y = slope * (x - xp[j]) + fp[j];
  if (std::isnan(y)) {
    y = slope * (x - xp[j + 1]) + fp[j + 1];
    if (std::isnan(y) && fp[j] == fp[j + 1]) y = fp[j];
  }
  return y;
}

// The devkit's cummean: the running mean ignoring NaN (0 before the first number); all ones
// when every value is NaN.
std::vector<double> CumMean(const std::vector<double>& x) {
  std::vector<double> out(x.size(), 1.0);
  if (std::all_of(x.begin(), x.end(), [](double v) { return std::isnan(v); })) return out;
  double sum = 0;
  int64_t count = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    if (!std::isnan(x[i])) {
      sum += x[i];
      ++count;
    }
    out[i] = count != 0 ? sum / static_cast<double>(count) : 0.0;
  }
  return out;
}

// Python's float %, whose result takes the divisor's sign.
double PyMod(double a, double b) {
  double m = std::fmod(a, b);
  if (m != 0) {
    if ((b < 0) != (m < 0)) m += b;
  } else {
    m = std::copysign(0.0, b);
  }
  return m;
}

// quaternion_yaw: the box's x axis in the ground plane, from the normalized quaternion.
double QuaternionYaw(const QuaternionWxyz& q_in) {
  const double norm =
      std::sqrt(q_in[0] * q_in[0] + q_in[1] * q_in[1] + q_in[2] * q_in[2] + q_in[3] * q_in[3]);
  const double w = q_in[0] / norm, x = q_in[1] / norm, y = q_in[2] / norm, z = q_in[3] / norm;
  return std::atan2(2 * (x * y + w * z), w * w + x * x - y * y - z * z);
}

double YawDiff(const QuaternionWxyz& gt, const QuaternionWxyz& pred, double period) {
  double diff = PyMod(QuaternionYaw(gt) - QuaternionYaw(pred) + period / 2, period) - period / 2;
  if (diff > M_PI) diff -= 2 * M_PI;
  return std::abs(diff);
}

// One box as the evaluation sees it: a DetectionBox.
struct EvalBox {
  int class_index = -1;
  std::array<double, 3> translation{};
  std::array<double, 3> size{};
  QuaternionWxyz rotation{};
  std::array<double, 2> velocity{};
  double score = -1;
  std::string attribute;
  int32_t annotation = -1;  // ground truth
  int box_index = -1;       // prediction: its index in the results file's list
};

struct SampleBoxes {
  std::string token;
  std::vector<EvalBox> gt;
  std::vector<EvalBox> pred;
  std::vector<geometry::Box3d> racks;  // the sample's bicycle racks, which filter both sides
};

// points_in_box for one point, as the devkit computes it from the box's corners (inclusive).
bool PointInBox(const geometry::Box3d& box, const std::array<double, 3>& point) {
  const Eigen::Matrix<double, 3, 8> c = geometry::BoxCorners(box);
  const Eigen::Vector3d p1 = c.col(0);
  const Eigen::Vector3d v = Eigen::Vector3d(point[0], point[1], point[2]) - p1;
  for (int corner : {4, 1, 3}) {
    const Eigen::Vector3d axis = c.col(corner) - p1;
    const double d = axis.dot(v);
    if (d < 0 || d > axis.dot(axis)) return false;
  }
  return true;
}

// filter_eval_boxes: range, points (ground truth only) and bicycle racks.
void FilterBoxes(const std::vector<double>& range_m, const std::vector<int>& num_pts,
                 const std::array<double, 3>& ego_m, const std::vector<geometry::Box3d>& racks,
                 const std::vector<std::string>& class_names, std::vector<EvalBox>* boxes) {
  std::vector<EvalBox> kept;
  for (size_t i = 0; i < boxes->size(); ++i) {
    const EvalBox& b = (*boxes)[i];
    const double ex = b.translation[0] - ego_m[0], ey = b.translation[1] - ego_m[1];
    if (!(std::sqrt(ex * ex + ey * ey) < range_m[b.class_index])) continue;
    if (!num_pts.empty() && num_pts[i] == 0) continue;
    const std::string& name = class_names[b.class_index];
    if (name == "bicycle" || name == "motorcycle") {
      if (std::any_of(racks.begin(), racks.end(),
                      [&](const geometry::Box3d& r) { return PointInBox(r, b.translation); })) {
        continue;
      }
    }
    kept.push_back(b);
  }
  *boxes = std::move(kept);
}

struct ClassIndex {
  std::vector<std::string> names;
  std::vector<double> range_m;
  absl::flat_hash_map<std::string, int> index;
};

// load_gt + add_center_dist + filter_eval_boxes for one sample's annotations.
absl::Status LoadGroundTruth(const NuScenes& nusc, int32_t sample, const ClassIndex& classes,
                             const std::array<double, 3>& ego_m, SampleBoxes* out) {
  std::vector<int> num_pts;
  std::vector<geometry::Box3d>& racks = out->racks;
  for (int32_t a : nusc.SampleAnnotations(sample)) {
    const SampleAnnotation& ann = nusc.sample_annotations()[a];
    const std::string& category = nusc.CategoryNameOf(ann);
    if (category == "static_object.bicycle_rack") racks.push_back(GlobalBox(ann));
    auto it = classes.index.find(DetectionNameOf(category));
    if (it == classes.index.end()) continue;
    if (ann.attributes.size() > 1) {
      return absl::InvalidArgumentError(
          absl::StrCat(nusc.dataroot(), "/", nusc.version(), "/sample_annotation.json: record ",
                       ann.token.ToString(), ": field attribute_tokens: ", ann.attributes.size(),
                       " attributes; the devkit's evaluation allows at most one"));
    }
    EvalBox b;
    b.class_index = it->second;
    b.translation = {ann.translation[0], ann.translation[1], ann.translation[2]};
    b.size = {ann.size_wlh[0], ann.size_wlh[1], ann.size_wlh[2]};
    b.rotation = ann.rotation;
    const Eigen::Vector3d v = BoxVelocity(nusc, a);
    b.velocity = {v.x(), v.y()};
    b.attribute = nusc.AttributeNameOf(ann);
    b.annotation = a;
    out->gt.push_back(b);
    num_pts.push_back(ann.num_lidar_pts + ann.num_radar_pts);
  }
  FilterBoxes(classes.range_m, num_pts, ego_m, racks, classes.names, &out->gt);
  return absl::OkStatus();
}

struct Curve {
  std::vector<double> precision, confidence;
  std::array<std::vector<double>, kNumTpMetrics> errors;
  int MaxRecallIndex() const {
    for (int i = kNumRecalls - 1; i >= 0; --i) {
      if (confidence[i] != 0) return i;
    }
    return 0;
  }
};

Curve NoPredictions() {
  Curve c;
  c.precision.assign(kNumRecalls, 0.0);
  c.confidence.assign(kNumRecalls, 0.0);
  for (auto& e : c.errors) e.assign(kNumRecalls, 1.0);
  return c;
}

double RecallAt(int k) { return k == kNumRecalls - 1 ? 1.0 : k * (1.0 / (kNumRecalls - 1)); }

struct Prediction {
  int sample = 0;
  const EvalBox* box = nullptr;
};

// The devkit's accumulate() for one class at one threshold. Fills `matches` when given.
Curve Accumulate(const std::vector<SampleBoxes>& samples, int class_index,
                 const std::string& class_name, double dist_th,
                 std::vector<DetectionMatch>* matches) {
  int64_t npos = 0;
  std::vector<Prediction> preds;
  for (size_t s = 0; s < samples.size(); ++s) {
    for (const EvalBox& g : samples[s].gt) npos += g.class_index == class_index;
    for (const EvalBox& p : samples[s].pred) {
      if (p.class_index == class_index) preds.push_back({static_cast<int>(s), &p});
    }
  }
  if (npos == 0) return NoPredictions();
  // sorted((score, index))[::-1]: descending score, ties by descending index.
  std::vector<int> order(preds.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    if (preds[a].box->score != preds[b].box->score)
      return preds[a].box->score > preds[b].box->score;
    return a > b;
  });
  std::vector<std::vector<char>> taken(samples.size());
  for (size_t s = 0; s < samples.size(); ++s) taken[s].assign(samples[s].gt.size(), 0);
  std::vector<double> tp, fp, conf, match_conf;
  std::array<std::vector<double>, kNumTpMetrics> errs;
  const double period = class_name == "barrier" ? M_PI : 2 * M_PI;
  for (int ind : order) {
    const Prediction& pr = preds[ind];
    const EvalBox& p = *pr.box;
    const std::vector<EvalBox>& gts = samples[pr.sample].gt;
    double min_dist = std::numeric_limits<double>::infinity();
    int match = -1;
    for (size_t g = 0; g < gts.size(); ++g) {
      if (gts[g].class_index != class_index || taken[pr.sample][g]) continue;
      const double dx = gts[g].translation[0] - p.translation[0];
      const double dy = gts[g].translation[1] - p.translation[1];
      const double d = std::sqrt(dx * dx + dy * dy);
      if (d < min_dist) {
        min_dist = d;
        match = static_cast<int>(g);
      }
    }
    conf.push_back(p.score);
    if (!(min_dist < dist_th)) {
      tp.push_back(0);
      fp.push_back(1);
      continue;
    }
    taken[pr.sample][match] = 1;
    tp.push_back(1);
    fp.push_back(0);
    const EvalBox& g = gts[match];
    const double dvx = p.velocity[0] - g.velocity[0], dvy = p.velocity[1] - g.velocity[1];
    const double vel_err = std::sqrt(dvx * dvx + dvy * dvy);
    double inter = 1, vol_gt = 1, vol_pred = 1;
    for (int k = 0; k < 3; ++k) {
      inter *= std::min(g.size[k], p.size[k]);
      vol_gt *= g.size[k];
      vol_pred *= p.size[k];
    }
    errs[0].push_back(min_dist);
    errs[1].push_back(1 - inter / (vol_gt + vol_pred - inter));
    errs[2].push_back(YawDiff(g.rotation, p.rotation, period));
    errs[3].push_back(vel_err);
    errs[4].push_back(g.attribute.empty() ? kNan : 1 - double(g.attribute == p.attribute));
    match_conf.push_back(p.score);
    if (matches != nullptr) {
      matches->push_back(
          {samples[pr.sample].token, p.box_index, g.annotation, p.score, min_dist, vel_err});
    }
  }
  if (match_conf.empty()) return NoPredictions();
  std::vector<double> prec(tp.size()), rec(tp.size());
  double tp_sum = 0, fp_sum = 0;
  for (size_t i = 0; i < tp.size(); ++i) {
    tp_sum += tp[i];
    fp_sum += fp[i];
    prec[i] = tp_sum / (fp_sum + tp_sum);
    rec[i] = tp_sum / static_cast<double>(npos);
  }
  Curve c;
  for (int k = 0; k < kNumRecalls; ++k) {
    c.precision.push_back(Interp(RecallAt(k), rec, prec, prec.front(), 0.0));
    c.confidence.push_back(Interp(RecallAt(k), rec, conf, conf.front(), 0.0));
  }
  // Interpolated by confidence over the reversed (ascending) arrays.
  const std::vector<double> conf_ascending(match_conf.rbegin(), match_conf.rend());
  for (int m = 0; m < kNumTpMetrics; ++m) {
    const std::vector<double> mean = CumMean(errs[m]);
    const std::vector<double> mean_ascending(mean.rbegin(), mean.rend());
    c.errors[m].resize(kNumRecalls);
    for (int k = 0; k < kNumRecalls; ++k) {
      c.errors[m][k] = Interp(c.confidence[k], conf_ascending, mean_ascending,
                              mean_ascending.front(), mean_ascending.back());
    }
  }
  return c;
}

// Python's round(): halves to even (std::nearbyint in the default rounding mode).
int PyRound(double v) { return static_cast<int>(std::nearbyint(v)); }

double CalcAp(const Curve& c, double min_recall, double min_precision) {
  const int first = PyRound(100 * min_recall) + 1;
  std::vector<double> prec;
  for (int k = first; k < kNumRecalls; ++k)
    prec.push_back(std::max(0.0, c.precision[k] - min_precision));
  if (prec.empty()) return kNan;
  return NumpyMean(prec.data(), static_cast<int64_t>(prec.size())) / (1.0 - min_precision);
}

double CalcTp(const Curve& c, double min_recall, int metric) {
  const int first = PyRound(100 * min_recall) + 1;
  const int last = c.MaxRecallIndex();
  if (last < first) return 1.0;
  return NumpyMean(c.errors[metric].data() + first, last - first + 1);
}

// The devkit computes no AOE, AVE or AAE for traffic cones and no AVE or AAE for barriers.
bool HasTpMetric(const std::string& class_name, int metric) {
  const std::string m = kTpMetricNames[metric];
  if (class_name == "traffic_cone") return m != "attr_err" && m != "vel_err" && m != "orient_err";
  if (class_name == "barrier") return m != "attr_err" && m != "vel_err";
  return true;
}

// The samples of the scenes, in sample table order (as load_gt takes them).
absl::StatusOr<std::vector<int32_t>> SplitSamples(const NuScenes& nusc,
                                                  const std::vector<std::string>& scene_names) {
  // As load_gt: a split's scenes that the dataroot lacks are skipped (v1.0-mini holds 10 of
  // trainval's 850), but a split none of whose scenes is there is an error.
  absl::flat_hash_set<int32_t> scenes;
  for (const std::string& name : scene_names) {
    const int32_t scene = nusc.FindSceneByName(name);
    if (scene != kNone) scenes.insert(scene);
  }
  if (scenes.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("none of the split's ", scene_names.size(), " scenes (",
                     scene_names.empty() ? "" : scene_names.front(), ", ...) is in ",
                     nusc.dataroot(), "/", nusc.version()));
  }
  std::vector<int32_t> out;
  for (size_t s = 0; s < nusc.samples().size(); ++s) {
    if (scenes.contains(nusc.samples()[s].scene)) out.push_back(static_cast<int32_t>(s));
  }
  return out;
}

// The devkit asserts that the results hold exactly the split's samples.
absl::Status CheckSameSamples(const NuScenes& nusc, const Results& results,
                              const std::vector<int32_t>& samples) {
  absl::flat_hash_set<std::string> expected;
  for (int32_t s : samples) expected.insert(nusc.samples()[s].token.ToString());
  std::vector<std::string> extra;
  absl::flat_hash_set<std::string> present;
  for (const std::string& token : results.samples) {
    present.insert(token);
    if (!expected.contains(token)) extra.push_back(token);
  }
  std::vector<std::string> missing;
  for (int32_t s : samples) {
    const std::string token = nusc.samples()[s].token.ToString();
    if (!present.contains(token)) missing.push_back(token);
  }
  if (missing.empty() && extra.empty()) return absl::OkStatus();
  std::string text = absl::StrCat(results.source.empty() ? "the results" : results.source,
                                  ": the samples differ from the split's ", samples.size(),
                                  " (the devkit requires the same set):");
  if (!missing.empty()) {
    absl::StrAppend(&text, " ", missing.size(), " missing (first ", missing[0], ")");
  }
  if (!extra.empty()) {
    absl::StrAppend(&text, " ", extra.size(), " not in the split (first ", extra[0], ")");
  }
  return absl::InvalidArgumentError(text);
}

std::array<double, 3> EgoTranslation(const NuScenes& nusc, int32_t sample) {
  const int32_t lidar = nusc.SampleDataOf(sample, "LIDAR_TOP");
  if (lidar == kNone) return {kNan, kNan, kNan};
  const Vec3& t = nusc.ego_poses()[nusc.sample_data()[lidar].ego_pose].translation;
  return {t[0], t[1], t[2]};
}

void LoadPredictions(const std::vector<ResultBox>& boxes, const ClassIndex& classes,
                     const std::array<double, 3>& ego_m, SampleBoxes* out) {
  std::vector<int> num_pts;  // -1 where the file gives none, as the devkit reads it
  for (size_t i = 0; i < boxes.size(); ++i) {
    const ResultBox& r = boxes[i];
    auto it = classes.index.find(r.name);
    if (it == classes.index.end()) continue;
    EvalBox b;
    b.class_index = it->second;
    b.translation = r.translation;
    b.size = r.size_wlh;
    b.rotation = r.rotation;
    b.velocity = r.velocity;
    b.score = r.score;
    b.attribute = r.attribute_name;  // a tracking box's only where the file carries one
    b.box_index = static_cast<int>(i);
    out->pred.push_back(b);
    num_pts.push_back(r.num_pts);
  }
  FilterBoxes(classes.range_m, num_pts, ego_m, out->racks, classes.names, &out->pred);
}

void Summarize(const DetectionEvalConfig& config, DetectionMetrics* m) {
  std::vector<double> class_aps;
  for (const ClassDetectionMetrics& c : m->classes) class_aps.push_back(c.mean_ap);
  m->mean_ap = NumpyMean(class_aps.data(), static_cast<int64_t>(class_aps.size()));
  double score_sum = 0.;
  for (int t = 0; t < kNumTpMetrics; ++t) {
    std::vector<double> errors;
    for (const ClassDetectionMetrics& c : m->classes) errors.push_back(c.tp_errors[t]);
    m->tp_errors[t] = NanMean(errors);
    const double score = 1.0 - m->tp_errors[t];
    m->tp_scores[t] = score > 0.0 ? score : 0.0;  // Python's max(0.0, score): NaN gives 0
    score_sum += m->tp_scores[t];
  }
  m->nd_score =
      (config.mean_ap_weight * m->mean_ap + score_sum) / (config.mean_ap_weight + kNumTpMetrics);
}

std::string Fmt(double v) { return std::isnan(v) ? "nan" : absl::StrFormat("%.3f", v); }

// Python's repr of a float, as json.dump writes the dictionary keys 0.5, 1.0, ...
std::string PyFloat(double v) {
  for (int precision = 1; precision <= 17; ++precision) {
    std::string s = absl::StrFormat("%.*g", precision, v);
    if (std::strtod(s.c_str(), nullptr) == v) {
      if (s.find_first_of(".en") == std::string::npos) s += ".0";
      return s;
    }
  }
  return absl::StrFormat("%.17g", v);
}

Json Number(double v) {
  if (std::isfinite(v) && v == std::floor(v) && std::abs(v) < 1e15) return Json(int64_t(v));
  return Json(v);
}

}  // namespace

absl::StatusOr<DetectionEvalConfig> DetectionEvalConfigNamed(absl::string_view name) {
  if (name != "detection_cvpr_2019") {
    return absl::InvalidArgumentError(absl::StrCat("unknown eval config '", name,
                                                   "'; the devkit's detection config is "
                                                   "detection_cvpr_2019"));
  }
  DetectionEvalConfig c;
  c.name = std::string(name);
  c.class_range_m = {{"car", 50},
                     {"truck", 50},
                     {"bus", 50},
                     {"trailer", 50},
                     {"construction_vehicle", 50},
                     {"pedestrian", 40},
                     {"motorcycle", 40},
                     {"bicycle", 40},
                     {"traffic_cone", 30},
                     {"barrier", 30}};
  c.dist_ths_m = {0.5, 1.0, 2.0, 4.0};
  return c;
}

const ClassDetectionMetrics* DetectionMetrics::Find(absl::string_view class_name) const {
  for (const ClassDetectionMetrics& c : classes) {
    if (c.name == class_name) return &c;
  }
  return nullptr;
}

absl::StatusOr<std::vector<std::string>> EvalSplitScenes(const NuScenes& nusc,
                                                         const std::string& split) {
  const std::string path = absl::StrCat(nusc.dataroot(), "/", nusc.version(), "/splits.textproto");
  std::vector<std::string> own;
  if (FileExists(path)) {
    SceneSplit file;
    BEVEL_RETURN_IF_ERROR(LoadTextProto(path, &file));
    for (const SplitScenes& s : file.splits()) {
      if (s.name() == split) return std::vector<std::string>(s.scenes().begin(), s.scenes().end());
      own.push_back(s.name());
    }
  }
  absl::StatusOr<std::vector<std::string>> official = OfficialSplit(split);
  if (official.ok()) {
    // load_gt's check: an official split belongs to one version.
    const std::string suffix = split == "test"                    ? "test"
                               : absl::StartsWith(split, "mini_") ? "mini"
                                                                  : "trainval";
    if (!absl::EndsWith(nusc.version(), suffix)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "split '", split, "' is not compatible with version ", nusc.version(),
          " (the devkit requires a version ending in '", suffix, "')",
          own.empty() ? absl::StrCat("; ", path, " would give the dataroot's own splits")
                      : absl::StrCat("; ", path, " has ", absl::StrJoin(own, ", "))));
    }
    return official;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown split '", split,
      "': ", own.empty() ? "" : absl::StrCat(path, " has ", absl::StrJoin(own, ", "), "; "),
      "the official splits are train, val, test, mini_train and mini_val"));
}

absl::StatusOr<std::vector<std::string>> SampleTokensOfScenes(
    const NuScenes& nusc, const std::vector<std::string>& scene_names) {
  BEVEL_ASSIGN_OR_RETURN(const std::vector<int32_t> samples, SplitSamples(nusc, scene_names));
  std::vector<std::string> out;
  for (int32_t s : samples) out.push_back(nusc.samples()[s].token.ToString());
  return out;
}

absl::StatusOr<Results> ResultsOfScenes(const NuScenes& nusc, const Results& results,
                                        const std::vector<std::string>& scene_names) {
  BEVEL_ASSIGN_OR_RETURN(const std::vector<int32_t> samples, SplitSamples(nusc, scene_names));
  absl::flat_hash_set<std::string> keep;
  for (int32_t s : samples) keep.insert(nusc.samples()[s].token.ToString());
  Results out;
  out.tracking = results.tracking;
  out.meta_json = results.meta_json;
  out.source = results.source;
  for (const std::string& token : results.samples) {
    if (!keep.contains(token)) continue;
    out.samples.push_back(token);
    out.boxes[token] = results.boxes.at(token);
  }
  return out;
}

absl::StatusOr<DetectionMetrics> EvaluateDetections(const NuScenes& nusc, const Results& results,
                                                    const std::vector<std::string>& scene_names,
                                                    const DetectionEvalConfig& config) {
  const auto start = std::chrono::steady_clock::now();
  if (!nusc.annotations_loaded()) {
    return absl::FailedPreconditionError(
        absl::StrCat(nusc.dataroot(), "/", nusc.version(),
                     " was loaded without annotations: the evaluation needs them"));
  }
  ClassIndex classes;
  for (const auto& [name, range] : config.class_range_m) {
    classes.index[name] = static_cast<int>(classes.names.size());
    classes.names.push_back(name);
    classes.range_m.push_back(range);
  }
  BEVEL_ASSIGN_OR_RETURN(const std::vector<int32_t> samples, SplitSamples(nusc, scene_names));
  BEVEL_RETURN_IF_ERROR(CheckSameSamples(nusc, results, samples));
  std::vector<SampleBoxes> boxes(samples.size());
  absl::flat_hash_map<std::string, int> local;
  for (size_t i = 0; i < samples.size(); ++i) {
    const int32_t s = samples[i];
    boxes[i].token = nusc.samples()[s].token.ToString();
    local[boxes[i].token] = static_cast<int>(i);
    const std::array<double, 3> ego = EgoTranslation(nusc, s);
    if (std::isnan(ego[0])) {
      return absl::InvalidArgumentError(
          absl::StrCat("sample.json: record ", boxes[i].token,
                       ": no LIDAR_TOP sample_data, "
                       "from whose ego pose the evaluation measures the range"));
    }
    BEVEL_RETURN_IF_ERROR(LoadGroundTruth(nusc, s, classes, ego, &boxes[i]));
  }
  // Predictions in the file's sample order: the order the devkit's ties follow.
  std::vector<SampleBoxes> ordered;
  for (const std::string& token : results.samples) {
    const int i = local.at(token);
    SampleBoxes sb = std::move(boxes[i]);
    LoadPredictions(results.boxes.at(token), classes, EgoTranslation(nusc, samples[i]), &sb);
    ordered.push_back(std::move(sb));
  }
  DetectionMetrics m;
  m.tracking_input = results.tracking;
  m.num_samples = static_cast<int>(ordered.size());
  for (size_t ci = 0; ci < classes.names.size(); ++ci) {
    ClassDetectionMetrics c;
    c.name = classes.names[ci];
    for (const SampleBoxes& sb : ordered) {
      for (const EvalBox& b : sb.gt) c.num_gt += b.class_index == static_cast<int>(ci);
      for (const EvalBox& b : sb.pred) c.num_predictions += b.class_index == static_cast<int>(ci);
    }
    Curve tp_curve;
    for (double th : config.dist_ths_m) {
      std::vector<DetectionMatch> matches;
      const bool tp_threshold = th == config.dist_th_tp_m;
      Curve curve =
          Accumulate(ordered, static_cast<int>(ci), c.name, th, tp_threshold ? &matches : nullptr);
      c.ap.push_back(CalcAp(curve, config.min_recall, config.min_precision));
      c.precision_curves.push_back(curve.precision);
      if (tp_threshold) {
        tp_curve = std::move(curve);
        c.matches = std::move(matches);
      }
    }
    if (tp_curve.precision.empty()) {
      tp_curve = Accumulate(ordered, static_cast<int>(ci), c.name, config.dist_th_tp_m, &c.matches);
    }
    c.mean_ap = NumpyMean(c.ap.data(), static_cast<int64_t>(c.ap.size()));
    c.tp_error_curves = tp_curve.errors;
    c.max_recall_index = tp_curve.MaxRecallIndex();
    for (int t = 0; t < kNumTpMetrics; ++t) {
      c.tp_errors[t] = HasTpMetric(c.name, t) ? CalcTp(tp_curve, config.min_recall, t) : kNan;
    }
    m.classes.push_back(std::move(c));
  }
  Summarize(config, &m);
  m.eval_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return m;
}

absl::StatusOr<std::string> MetricsSummaryJson(const DetectionMetrics& metrics,
                                               const DetectionEvalConfig& config,
                                               const std::string& meta_json) {
  Json label_aps = Json::object(), mean_dist_aps = Json::object(), label_tp = Json::object();
  for (const ClassDetectionMetrics& c : metrics.classes) {
    Json aps = Json::object();
    for (size_t i = 0; i < config.dist_ths_m.size(); ++i) {
      aps[PyFloat(config.dist_ths_m[i])] = FiniteOrNull(c.ap[i]);
    }
    label_aps[c.name] = aps;
    mean_dist_aps[c.name] = FiniteOrNull(c.mean_ap);
    Json tp = Json::object();
    for (int t = 0; t < kNumTpMetrics; ++t) tp[kTpMetricNames[t]] = FiniteOrNull(c.tp_errors[t]);
    label_tp[c.name] = tp;
  }
  Json tp_errors = Json::object(), tp_scores = Json::object();
  for (int t = 0; t < kNumTpMetrics; ++t) {
    tp_errors[kTpMetricNames[t]] = FiniteOrNull(metrics.tp_errors[t]);
    tp_scores[kTpMetricNames[t]] = FiniteOrNull(metrics.tp_scores[t]);
  }
  Json class_range = Json::object();
  for (const auto& [name, range] : config.class_range_m) class_range[name] = Number(range);
  Json dist_ths = Json::array();
  for (double th : config.dist_ths_m) dist_ths.push_back(th);
  const Json cfg = {{"class_range", class_range},
                    {"dist_fcn", config.dist_fcn},
                    {"dist_ths", dist_ths},
                    {"dist_th_tp", config.dist_th_tp_m},
                    {"min_recall", config.min_recall},
                    {"min_precision", config.min_precision},
                    {"max_boxes_per_sample", config.max_boxes_per_sample},
                    {"mean_ap_weight", Number(config.mean_ap_weight)}};
  Json meta = Json::parse(meta_json.empty() ? "{}" : meta_json, nullptr, false);
  if (meta.is_discarded() || !meta.is_object()) {
    return absl::InvalidArgumentError("the results' meta is not a JSON object");
  }
  const Json summary = {{"label_aps", label_aps},
                        {"mean_dist_aps", mean_dist_aps},
                        {"mean_ap", FiniteOrNull(metrics.mean_ap)},
                        {"label_tp_errors", label_tp},
                        {"tp_errors", tp_errors},
                        {"tp_scores", tp_scores},
                        {"nd_score", FiniteOrNull(metrics.nd_score)},
                        {"eval_time", metrics.eval_time_s},
                        {"cfg", cfg},
                        {"meta", meta}};
  return DumpJson(summary, 2);
}

absl::Status WriteMetricsSummary(const std::string& path, const DetectionMetrics& metrics,
                                 const DetectionEvalConfig& config, const std::string& meta_json) {
  BEVEL_ASSIGN_OR_RETURN(const std::string text, MetricsSummaryJson(metrics, config, meta_json));
  return WriteFileAtomically(path, text);
}

std::string MetricsMarkdown(const DetectionMetrics& metrics, const DetectionEvalConfig& config) {
  std::string out = "| class | GT | predictions |";
  std::string rule = "|---|---|---|";
  for (double th : config.dist_ths_m) {
    absl::StrAppend(&out, " AP@", PyFloat(th), " |");
    rule += "---|";
  }
  out += " AP |";
  rule += "---|";
  for (const char* name : kTpMetricShortNames) {
    absl::StrAppend(&out, " ", name, " |");
    rule += "---|";
  }
  absl::StrAppend(&out, "\n", rule, "\n");
  for (const ClassDetectionMetrics& c : metrics.classes) {
    absl::StrAppend(&out, "| ", c.name, " | ", c.num_gt, " | ", c.num_predictions, " |");
    for (double ap : c.ap) absl::StrAppend(&out, " ", Fmt(ap), " |");
    absl::StrAppend(&out, " ", Fmt(c.mean_ap), " |");
    for (double e : c.tp_errors) absl::StrAppend(&out, " ", Fmt(e), " |");
    out += "\n";
  }
  absl::StrAppend(&out, "\nmAP ", Fmt(metrics.mean_ap));
  for (int t = 0; t < kNumTpMetrics; ++t) {
    absl::StrAppend(&out, ", m", kTpMetricShortNames[t], " ", Fmt(metrics.tp_errors[t]));
  }
  absl::StrAppend(&out, ", NDS ", Fmt(metrics.nd_score), " (", metrics.num_samples, " samples)\n");
  if (metrics.tracking_input) {
    out +=
        "\nA tracking file: scored as its boxes would be as detections, with the attribute a "
        "box carries (the devkit's TrackingBox has none; bevel's offline split writes one), so "
        "AAE is 1 wherever a box has none and the annotation has one, and NDS is lower by that.\n";
  }
  out +=
      "\nUnits: AP in [0, 1]; ATE m, ASE 1 - IoU, AOE rad, AVE m/s, AAE 1 - accuracy. A class "
      "without annotations in the split has AP 0 and errors 1, as in the devkit, and so pulls "
      "the means down.\n";
  return out;
}

}  // namespace bevel::nuscenes
