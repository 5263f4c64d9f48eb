// nuScenes detection and tracking results files (the submission format, SPEC.md section 2):
// {"meta": {...}, "results": {sample_token: [box, ...]}}, every box in the global frame with
// size (w, l, h) and rotation (w, x, y, z). Reading validates the whole file and reports every
// problem with its sample token and box index, not only the first.
//
//   auto results = ReadResults("detections.json");
//   std::vector<std::string> problems = ValidateResults(*results, &nusc);
#ifndef BEVEL_DATASETS_NUSCENES_RESULTS_H_
#define BEVEL_DATASETS_NUSCENES_RESULTS_H_

#include <array>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"

namespace bevel::nuscenes {

inline constexpr int kMaxBoxesPerSample = 500;

struct ResultBox {
  std::string sample_token;
  std::array<double, 3> translation{};  // global, m
  std::array<double, 3> size_wlh{};     // m
  std::array<double, 4> rotation{};     // w, x, y, z; global
  std::array<double, 2> velocity{};     // global vx, vy, m/s
  std::string name;                     // detection_name or tracking_name
  double score = 0;                     // detection_score or tracking_score
  std::string attribute_name;
  std::string tracking_id;  // tracking files only
};

struct Results {
  bool tracking = false;
  std::string meta_json;  // the "meta" object's JSON text; written back with its keys in order
  // Sample tokens in file order, and their boxes.
  std::vector<std::string> samples;
  std::map<std::string, std::vector<ResultBox>> boxes;
  size_t num_boxes() const;
};

// The ten nuScenes detection classes (tracking uses the seven moving ones).
const std::vector<std::string>& DetectionClasses();

// Structural errors (malformed JSON, a missing or mistyped field, a wrong array length, a
// non-finite number) fail the read with a Status that names the file, the sample and the box.
absl::StatusOr<Results> ReadResults(const std::string& path);

// Semantic problems, each a line naming where: unknown class names, more than 500 boxes in a
// sample, a box whose sample_token differs from its key, and, given a dataset, samples that
// are not in it and samples of it that are missing from the file (with `expected_samples`,
// only those are required).
std::vector<std::string> ValidateResults(
    const Results& results, const NuScenes* nusc,
    const std::vector<std::string>* expected_samples = nullptr);

// The file back as compact JSON, every number exact: ReadResults of it gives `results` back.
// A non-finite number is an error naming its sample token, box index and field; so is a
// meta_json that is not a JSON object.
absl::StatusOr<std::string> ResultsToJson(const Results& results);

// ResultsToJson written atomically to `path`; errors name the path.
absl::Status WriteResults(const std::string& path, const Results& results);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_RESULTS_H_
