// A tracker's file and the refiner's output for it, scored as users score them: the devkit's
// detection metrics (datasets/nuscenes/detection_eval.h) before and after, the share of the
// class's boxes the refiner refined, and a paired bootstrap over instances of the velocity
// errors of the true positives matched at 2 m. The refined file holds the tracker's boxes with
// only velocities changed, so both have the same matches; the pairs are those matches.
//
// Which boxes get refined is decided without annotations (the replay reads none); the
// annotations enter here only to score.
//
//   BEVEL_ASSIGN_OR_RETURN(DevkitComparison c,
//       CompareWithDevkit(nusc, tracks, refined, &outcomes, scenes, "car", bootstrap));
//   std::cout << DevkitComparisonMarkdown({c});
#ifndef BEVEL_EXPERIMENTS_DEVKIT_SCORE_H_
#define BEVEL_EXPERIMENTS_DEVKIT_SCORE_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "base/json.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "estimation/bootstrap.h"

namespace bevel::experiments {

// The pairs of one true attribute (the matched annotation's; "" where it has none): their mean
// velocity error before and after, and how the after file's attribute calls them (standing:
// estimation::IsStandingAttribute; moving: any other; none: no attribute), which scores a
// static/dynamic split (experiments/offline_refine.h) by the truth.
struct AttributeRow {
  std::string attribute;
  int64_t pairs = 0, instances = 0;
  double before_mps = 0, after_mps = 0;
  int64_t called_standing = 0, called_moving = 0, called_none = 0;
};

struct DevkitComparison {
  std::string label;       // the row's name, e.g. "camera grade, DETECTOR prior"
  std::string class_name;  // the class compared, e.g. "car"
  nuscenes::DetectionMetrics before, after;
  // Boxes of class_name within its devkit range of the ego, and those the refiner refined.
  int64_t class_boxes = 0, refined_boxes = 0;
  // Matched true positives at the TP threshold with a finite velocity error on both sides.
  int64_t pairs = 0, instances = 0, scenes = 0;
  double mean_difference_mps = 0;          // AVE-like mean of after - before over the pairs
  estimation::Interval difference_ci;      // its 95 % interval, resampling instances
  estimation::Interval scene_ci;           // the same, resampling scenes
  std::vector<AttributeRow> by_attribute;  // the pairs by true attribute, in name order
  double RefinedShare() const;
  Json ToJson() const;
};

// `outcomes` (per sample, per box, refiner::OutcomeName; may be null when nothing says) counts
// the refined share. Both files are restricted to the samples of `scenes` first.
absl::StatusOr<DevkitComparison> CompareWithDevkit(
    const nuscenes::NuScenes& nusc, const nuscenes::Results& before, const nuscenes::Results& after,
    const std::map<std::string, std::vector<std::string>>* outcomes,
    const std::vector<std::string>& scenes, const std::string& class_name,
    const estimation::BootstrapConfig& bootstrap);

// One table: per row the class's AP at 2 m, its AVE before and after (and their ratio), mAVE
// and NDS before and after, the refined share and the paired intervals (instances, scenes).
std::string DevkitComparisonMarkdown(const std::vector<DevkitComparison>& rows);

// Per row and true attribute: the pairs, AVE-like means before and after, and the shares the
// after file calls standing and moving.
std::string AttributeTableMarkdown(const std::vector<DevkitComparison>& rows);

// A comparison's run directory: report.md (`markdown`), report.json (the rows) and config.txt
// (`config_text`, what made them) in `dir`, each written atomically.
absl::Status WriteComparisonReport(const std::string& dir, const std::string& markdown,
                                   const std::vector<DevkitComparison>& rows,
                                   const std::string& config_text);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_DEVKIT_SCORE_H_
