#include "experiments/devkit_score.h"

#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "estimation/standing.h"

namespace bevel::experiments {
namespace {

constexpr char kRefined[] = "refined";  // refiner::OutcomeName(Outcome::kRefined)

double RangeOf(const nuscenes::DetectionEvalConfig& config, const std::string& class_name) {
  for (const auto& [name, range] : config.class_range_m) {
    if (name == class_name) return range;
  }
  return 0;
}

// Boxes of the class within its range of the ego (as the devkit filters them), and how many of
// them the refiner refined. No annotation is read.
void CountRefined(const nuscenes::NuScenes& nusc, const nuscenes::Results& results,
                  const std::map<std::string, std::vector<std::string>>& outcomes,
                  const std::string& class_name, double range_m, DevkitComparison* out) {
  for (const std::string& token : results.samples) {
    const int32_t sample = nusc.FindSample(nuscenes::Token::FromStringOrDie(token));
    const int32_t lidar = nusc.SampleDataOf(sample, "LIDAR_TOP");
    if (lidar == nuscenes::kNone) continue;
    const auto& ego = nusc.ego_poses()[nusc.sample_data()[lidar].ego_pose].translation;
    const std::vector<nuscenes::ResultBox>& boxes = results.boxes.at(token);
    auto it = outcomes.find(token);
    for (size_t b = 0; b < boxes.size(); ++b) {
      if (boxes[b].name != class_name) continue;
      const double dx = boxes[b].translation[0] - ego[0], dy = boxes[b].translation[1] - ego[1];
      if (!(std::sqrt(dx * dx + dy * dy) < range_m)) continue;
      ++out->class_boxes;
      if (it != outcomes.end() && b < it->second.size() && it->second[b] == kRefined) {
        ++out->refined_boxes;
      }
    }
  }
}

std::string F3(double v) { return std::isfinite(v) ? absl::StrFormat("%.3f", v) : "nan"; }

// One pair's contribution to its true attribute's row.
struct AttributePairs {
  std::map<std::string, AttributeRow> rows;
  std::map<std::string, std::set<int32_t>> instances;
  void Add(const nuscenes::NuScenes& nusc, int32_t annotation, const std::string& called,
           double before_mps, double after_mps) {
    const nuscenes::SampleAnnotation& ann = nusc.sample_annotations()[annotation];
    const std::string truth = nusc.AttributeNameOf(ann);
    AttributeRow& row = rows[truth];
    row.attribute = truth;
    ++row.pairs;
    instances[truth].insert(ann.instance);
    row.before_mps += before_mps;
    row.after_mps += after_mps;
    if (called.empty()) {
      ++row.called_none;
    } else if (estimation::IsStandingAttribute(called)) {
      ++row.called_standing;
    } else {
      ++row.called_moving;
    }
  }
  std::vector<AttributeRow> Rows() const {
    std::vector<AttributeRow> out;
    for (const auto& [name, row] : rows) {
      out.push_back(row);
      out.back().instances = static_cast<int64_t>(instances.at(name).size());
      out.back().before_mps /= static_cast<double>(row.pairs);
      out.back().after_mps /= static_cast<double>(row.pairs);
    }
    return out;
  }
};

}  // namespace

double DevkitComparison::RefinedShare() const {
  return class_boxes > 0 ? static_cast<double>(refined_boxes) / class_boxes : std::nan("");
}

absl::StatusOr<DevkitComparison> CompareWithDevkit(
    const nuscenes::NuScenes& nusc, const nuscenes::Results& before, const nuscenes::Results& after,
    const std::map<std::string, std::vector<std::string>>* outcomes,
    const std::vector<std::string>& scenes, const std::string& class_name,
    const estimation::BootstrapConfig& bootstrap) {
  BEVEL_ASSIGN_OR_RETURN(const nuscenes::DetectionEvalConfig config,
                         nuscenes::DetectionEvalConfigNamed("detection_cvpr_2019"));
  BEVEL_ASSIGN_OR_RETURN(const nuscenes::Results b,
                         nuscenes::ResultsOfScenes(nusc, before, scenes));
  BEVEL_ASSIGN_OR_RETURN(const nuscenes::Results a, nuscenes::ResultsOfScenes(nusc, after, scenes));
  DevkitComparison out;
  out.class_name = class_name;
  BEVEL_ASSIGN_OR_RETURN(out.before, nuscenes::EvaluateDetections(nusc, b, scenes, config));
  BEVEL_ASSIGN_OR_RETURN(out.after, nuscenes::EvaluateDetections(nusc, a, scenes, config));
  if (outcomes != nullptr)
    CountRefined(nusc, b, *outcomes, class_name, RangeOf(config, class_name), &out);
  const nuscenes::ClassDetectionMetrics* cb = out.before.Find(class_name);
  const nuscenes::ClassDetectionMetrics* ca = out.after.Find(class_name);
  if (cb == nullptr || ca == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat("no detection class '", class_name, "'"));
  }
  // The same boxes and scores on both sides give the same matches, in the same order.
  if (cb->matches.size() != ca->matches.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the two files match differently (", cb->matches.size(), " and ",
                     ca->matches.size(), " true positives): they do not hold the same boxes"));
  }
  std::vector<double> difference;
  std::vector<std::string> instance_of, scene_of;
  AttributePairs by_attribute;
  for (size_t i = 0; i < cb->matches.size(); ++i) {
    const nuscenes::DetectionMatch& mb = cb->matches[i];
    const nuscenes::DetectionMatch& ma = ca->matches[i];
    if (mb.sample_token != ma.sample_token || mb.box_index != ma.box_index) {
      return absl::InvalidArgumentError(absl::StrCat("the two files match differently at sample ",
                                                     mb.sample_token, " box ", mb.box_index));
    }
    if (!std::isfinite(mb.vel_err_mps) || !std::isfinite(ma.vel_err_mps)) continue;
    difference.push_back(ma.vel_err_mps - mb.vel_err_mps);
    by_attribute.Add(nusc, mb.annotation, a.boxes.at(ma.sample_token)[ma.box_index].attribute_name,
                     mb.vel_err_mps, ma.vel_err_mps);
    instance_of.push_back(
        nusc.instances()[nusc.sample_annotations()[mb.annotation].instance].token.ToString());
    scene_of.push_back(
        nusc.samples()[nusc.sample_annotations()[mb.annotation].sample].scene_token.ToString());
  }
  out.pairs = static_cast<int64_t>(difference.size());
  out.by_attribute = by_attribute.Rows();
  if (difference.empty()) return out;
  const estimation::InstanceBootstrap boot(instance_of, bootstrap);
  out.instances = boot.instances();
  double sum = 0;
  for (double d : difference) sum += d;
  out.mean_difference_mps = sum / static_cast<double>(difference.size());
  out.difference_ci = boot.MeanInterval(difference);
  const estimation::InstanceBootstrap scene_boot(scene_of, bootstrap);
  out.scenes = scene_boot.instances();
  out.scene_ci = scene_boot.MeanInterval(difference);
  return out;
}

Json DevkitComparison::ToJson() const {
  auto side = [&](const nuscenes::DetectionMetrics& m) {
    const nuscenes::ClassDetectionMetrics* c = m.Find(class_name);
    return Json{{"ap_2m", FiniteOrNull(c->ap.size() > 2 ? c->ap[2] : std::nan(""))},
                {"ate_m", FiniteOrNull(c->tp_errors[0])},
                {"ave_mps", FiniteOrNull(c->tp_errors[nuscenes::kVelErr])},
                {"mave_mps", FiniteOrNull(m.tp_errors[nuscenes::kVelErr])},
                {"nds", FiniteOrNull(m.nd_score)},
                {"map", FiniteOrNull(m.mean_ap)}};
  };
  Json attributes = Json::array();
  for (const AttributeRow& a : by_attribute) {
    attributes.push_back({{"attribute", a.attribute},
                          {"pairs", a.pairs},
                          {"instances", a.instances},
                          {"before_mps", FiniteOrNull(a.before_mps)},
                          {"after_mps", FiniteOrNull(a.after_mps)},
                          {"called_standing", a.called_standing},
                          {"called_moving", a.called_moving},
                          {"called_none", a.called_none}});
  }
  return {{"label", label},
          {"class", class_name},
          {"by_attribute", attributes},
          {"before", side(before)},
          {"after", side(after)},
          {"class_boxes_in_range", class_boxes},
          {"refined_boxes", refined_boxes},
          {"refined_share", FiniteOrNull(RefinedShare())},
          {"pairs", pairs},
          {"instances", instances},
          {"scenes", scenes},
          {"mean_difference_mps", FiniteOrNull(mean_difference_mps)},
          {"difference_ci", {FiniteOrNull(difference_ci.lo), FiniteOrNull(difference_ci.hi)}},
          {"difference_scene_ci", {FiniteOrNull(scene_ci.lo), FiniteOrNull(scene_ci.hi)}}};
}

std::string DevkitComparisonMarkdown(const std::vector<DevkitComparison>& rows) {
  std::string out =
      "| file | AP@2m | AVE before (m/s) | AVE after (m/s) | after / before | mAVE before / after "
      "| "
      "NDS before / after | refined share | paired AVE difference, 95 % CI (pairs, instances) "
      "| over scenes (scenes) |\n"
      "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const DevkitComparison& r : rows) {
    const nuscenes::ClassDetectionMetrics* b = r.before.Find(r.class_name);
    const nuscenes::ClassDetectionMetrics* a = r.after.Find(r.class_name);
    if (b == nullptr || a == nullptr) continue;
    const double ave_b = b->tp_errors[nuscenes::kVelErr], ave_a = a->tp_errors[nuscenes::kVelErr];
    absl::StrAppend(
        &out, "| ", r.label, " | ", F3(b->ap.size() > 2 ? b->ap[2] : std::nan("")), " | ",
        F3(ave_b), " | ", F3(ave_a), " | ", F3(ave_a / ave_b), " | ",
        F3(r.before.tp_errors[nuscenes::kVelErr]), " / ", F3(r.after.tp_errors[nuscenes::kVelErr]),
        " | ", F3(r.before.nd_score), " / ", F3(r.after.nd_score), " | ",
        r.class_boxes == 0 ? std::string("-")
                           : absl::StrFormat("%.1f %% (%d of %d)", 100 * r.RefinedShare(),
                                             r.refined_boxes, r.class_boxes),
        " | ", F3(r.mean_difference_mps), " [", F3(r.difference_ci.lo), ", ",
        F3(r.difference_ci.hi), "] (", r.pairs, ", ", r.instances, ") | [", F3(r.scene_ci.lo), ", ",
        F3(r.scene_ci.hi), "] (", r.scenes, ") |\n");
  }
  absl::StrAppend(&out,
                  "\nThe devkit's detection metrics (`bazel run //tools:nuscenes_eval`) of the "
                  "class named in each row; mAVE over the devkit's ten classes (a class absent "
                  "from the data counts 1). No annotation is read before scoring: the replay "
                  "chose what to refine from the tracker's boxes alone. The paired difference is "
                  "the mean, over the true positives matched at 2 m, of the refined velocity "
                  "error minus the tracker's, with a 95 % bootstrap interval over instances and "
                  "one over scenes (whose tracks share the ego, the traffic and the keyframes); "
                  "below 0 is better.\n");
  return out;
}

std::string AttributeTableMarkdown(const std::vector<DevkitComparison>& rows) {
  std::string out =
      "| file | true attribute | pairs (instances) | velocity error before (m/s) | after (m/s) | "
      "called standing | called moving | no attribute |\n|---|---|---|---|---|---|---|---|\n";
  for (const DevkitComparison& r : rows) {
    for (const AttributeRow& a : r.by_attribute) {
      const double n = static_cast<double>(a.pairs);
      absl::StrAppend(&out, "| ", r.label, " | ", a.attribute.empty() ? "(none)" : a.attribute,
                      " | ", a.pairs, " (", a.instances, ") | ", F3(a.before_mps), " | ",
                      F3(a.after_mps), " | ",
                      absl::StrFormat("%.1f %% | %.1f %% | %.1f %%", 100 * a.called_standing / n,
                                      100 * a.called_moving / n, 100 * a.called_none / n),
                      " |\n");
    }
  }
  absl::StrAppend(&out,
                  "\nThe same pairs as the table above, by the matched annotation's attribute "
                  "(the truth selects what is scored here, never what is refined), and how the "
                  "after file's own attribute calls them: standing (vehicle.parked, "
                  "vehicle.stopped, pedestrian.standing, pedestrian.sitting_lying_down, "
                  "cycle.without_rider), moving (any other), or none.\n");
  return out;
}

absl::Status WriteComparisonReport(const std::string& dir, const std::string& markdown,
                                   const std::vector<DevkitComparison>& rows,
                                   const std::string& config_text) {
  Json json = Json::array();
  for (const DevkitComparison& row : rows) json.push_back(row.ToJson());
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(dir + "/report.md", markdown));
  BEVEL_RETURN_IF_ERROR(WriteJsonAtomically(dir + "/report.json", json));
  return WriteFileAtomically(dir + "/config.txt", config_text);
}

}  // namespace bevel::experiments
