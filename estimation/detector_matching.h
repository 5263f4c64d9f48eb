// Detector transfer, SPEC.md section 11: match a detector's boxes to the ground-truth target
// frames of a window index, and turn fully matched windows into detector tracks.
//
// For every target frame (a window's annotation), among the predictions of its sample with
// the class and score the config asks for, the one with the nearest centre by planar distance
// matches when within the threshold. A window is kept when all its T frames match; its boxes
// (and so its FD prior) then come from the detector.
#ifndef BEVEL_ESTIMATION_DETECTOR_MATCHING_H_
#define BEVEL_ESTIMATION_DETECTOR_MATCHING_H_

#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/windows.pb.h"
#include "estimation/track.h"
#include "estimation/window_tracks.h"

namespace bevel::estimation {

struct MatchConfig {
  std::string detection_class = "car";
  double min_score = 0.3;
  double threshold_m = 2.0;
};

// The prediction of `boxes` nearest to `center_global` (planar), among those of the class
// with score >= min_score, within the threshold; -1 when none.
int NearestMatch(const std::vector<nuscenes::ResultBox>& boxes,
                 const Eigen::Vector2d& center_global, const MatchConfig& config);

struct DetectorWindow {
  const nuscenes::Window* window = nullptr;
  size_t resolved = 0;  // its index in the WindowTracks matched
  Track boxes;          // the matched detections, in the final keyframe's ego frame
  // The detector's own velocity of the final frame's box, rotated into the final ego frame.
  Eigen::Vector2d detector_velocity = Eigen::Vector2d::Zero();
  // Which result box each frame matched: (sample token, index into its list).
  std::vector<std::pair<std::string, int>> matched;
};

struct MatchSummary {
  int64_t target_frames = 0;   // distinct annotations in the windows
  int64_t matched_frames = 0;  // of those, with a match
  int64_t windows = 0;         // windows considered
  int64_t complete_windows = 0;
};

// Matches the run's resolved windows (their truth tracks give the frames' timestamps and ego
// origins); returns the complete ones.
absl::StatusOr<std::vector<DetectorWindow>> MatchWindows(const nuscenes::NuScenes& nusc,
                                                         const std::vector<WindowTracks>& windows,
                                                         const nuscenes::Results& results,
                                                         const MatchConfig& config,
                                                         const std::string& reference_channel,
                                                         MatchSummary* summary);

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_DETECTOR_MATCHING_H_
