// nuScenes detection and tracking results files (the submission format, SPEC.md section 2):
// {"meta": {...}, "results": {sample_token: [box, ...]}}, every box in the global frame with
// size (w, l, h) and rotation (w, x, y, z). Reading checks what the official devkit's loader
// checks (nuscenes/eval/common/loaders.py load_prediction and the DetectionBox / TrackingBox it
// builds), and a little more; every error and warning names the file, the sample token, the box
// index and the field.
//
//   std::vector<std::string> warnings;
//   auto results = ReadResults("detections.json", &warnings);         // structural errors
//   std::vector<std::string> problems = ValidateResults(*results, &nusc, nullptr, &warnings);
#ifndef BEVEL_DATASETS_NUSCENES_RESULTS_H_
#define BEVEL_DATASETS_NUSCENES_RESULTS_H_

#include <array>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "datasets/nuscenes/nuscenes.h"

namespace bevel::nuscenes {

// The devkit's max_boxes_per_sample (load_prediction asserts it).
inline constexpr int kMaxBoxesPerSample = 500;
// How far a rotation's norm may be from 1.
inline constexpr double kUnitQuaternionTolerance = 1e-3;
// Warnings of one kind listed with their place; the rest are counted in one more line.
inline constexpr int kMaxWarningsOfAKind = 20;

struct ResultBox {
  std::string sample_token;
  std::array<double, 3> translation{};  // global, m
  std::array<double, 3> size_wlh{};     // m
  std::array<double, 4> rotation{};     // w, x, y, z; global
  std::array<double, 2> velocity{};     // global vx, vy, m/s; a quiet NaN where the file has NaN
  std::string name;                     // detection_name or tracking_name
  double score = 0;                     // detection_score or tracking_score
  std::string attribute_name;
  std::string tracking_id;  // tracking files only
  // The optional num_pts a box may carry (DetectionBox and TrackingBox read it); -1 when absent.
  // The devkit's evaluation drops boxes with 0, predictions included.
  int num_pts = -1;
  // bevel's extra field "velocity_covariance": the velocity's covariance, global, (m/s)^2, as
  // [xx, xy, yy] (refine_tracks writes it where the model gives one). The devkit ignores it;
  // the reader checks that it is positive definite.
  std::optional<std::array<double, 3>> velocity_covariance;
};

struct Results {
  bool tracking = false;
  std::string meta_json;  // the "meta" object's JSON text; written back with its keys in order
  // Sample tokens in file order, and their boxes.
  std::vector<std::string> samples;
  std::map<std::string, std::vector<ResultBox>> boxes;
  // The file ReadResults read, which ValidateResults' problems name; empty for results made in
  // memory. Not written.
  std::string source;
  size_t num_boxes() const;
};

// The devkit's ten detection classes (nuscenes/eval/detection/constants.py DETECTION_NAMES).
const std::vector<std::string>& DetectionClasses();
// The devkit's seven tracking classes (nuscenes/eval/tracking/constants.py TRACKING_NAMES).
const std::vector<std::string>& TrackingClasses();
// The devkit's eight attribute names (nuscenes/eval/detection/constants.py ATTRIBUTE_NAMES);
// DetectionBox takes one of these or "" for any class.
const std::vector<std::string>& AttributeNames();
// The attributes the devkit's detection README lists for a detection class: none for barrier
// and traffic_cone (and for a name that is no class).
const std::vector<std::string>& AttributesOfClass(const std::string& detection_name);

// The devkit's category_to_detection_name: the detection class of a nuScenes category
// (human.pedestrian.adult: "pedestrian"), "" for a category that is no detection class.
std::string DetectionNameOf(absl::string_view category);

// Reads a results file. Structural errors fail the read with an InvalidArgument Status that
// names the file, the sample, the box and the field: malformed JSON (located: a number out of
// range of a double, Infinity, a stray character), a missing or mistyped field, a wrong array
// length. A box is a tracking box when the file's first box has a tracking_name; tracking boxes
// need tracking_id, tracking_name and tracking_score, detection boxes detection_name,
// detection_score and attribute_name.
//
// What the devkit reads though it is not JSON or not the format is accepted, and each
// occurrence is a line in `warnings` (when given) naming where:
//  - a bare NaN as a velocity component (the devkit's files write NaN for "no velocity"): read
//    as a quiet NaN. A NaN anywhere else is an error, as in the devkit.
//  - an integer tracking_id: read as its decimal text.
// Integers beyond 64 bits (Python reads them; simdjson does not) are read as doubles.
absl::StatusOr<Results> ReadResults(const std::string& path,
                                    std::vector<std::string>* warnings = nullptr);

// Semantic problems, each a line naming the file (Results::source) and where: a class name that
// is not one of the devkit's (detection_name or tracking_name), an attribute_name that is not
// one of the devkit's nor "", a size not > 0, a rotation that is not a unit quaternion, a score
// outside [0, 1], a box whose sample_token differs from its key, more than 500 boxes in a
// sample, a meta without the five booleans use_camera, use_lidar, use_radar, use_map and
// use_external; and, given a dataset, samples that are not in it and samples of it that are
// missing from the file (with `expected_samples`, only those are required).
//
// `warnings` (when given) gets what the devkit accepts but scores badly: an attribute that the
// devkit's README does not list for the box's class, or "" for a class that has attributes.
std::vector<std::string> ValidateResults(const Results& results, const NuScenes* nusc,
                                         const std::vector<std::string>* expected_samples = nullptr,
                                         std::vector<std::string>* warnings = nullptr);

// A tool's input file: ReadResults, then ValidateResults against `nusc`, the warnings and the
// problems each on stderr ("warning: ...", "error: ..."); any problem is an InvalidArgument
// naming the file and their count.
absl::StatusOr<Results> ReadCheckedResults(const std::string& path, const NuScenes& nusc);

// The file back as compact JSON, every number exact: ReadResults of it gives `results` back.
// A NaN velocity component is written as a bare NaN, as the devkit's json module writes it (a
// tracker's box with no velocity passes through); any other non-finite number is an error
// naming its sample token, box index and field; so is a meta_json that is not a JSON object.
absl::StatusOr<std::string> ResultsToJson(const Results& results);

// ResultsToJson written atomically to `path`; errors name the path.
absl::Status WriteResults(const std::string& path, const Results& results);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_RESULTS_H_
