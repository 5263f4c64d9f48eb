// Windows from a tracker's output, for training and scoring where the model is used: at every
// keyframe, each tracked box of the class with its own track's boxes at the keyframes before
// (as many consecutive ones as the tracker gives, up to T; offline, also those after), labelled
// by the annotation the target box matches. The boxes, and the tracker's velocities, are the
// window's input as they are.
//
// Annotations enter only to label and to select what is trained on and scored (a box matching
// none, a false positive, gets no window); the input never reads them.
//
//   BEVEL_ASSIGN_OR_RETURN(TrackerWindows w, BuildTrackerWindows(nusc, tracks, scenes, "train",
//                                                                TrackerWindowConfig()));
//   for (const WindowTracks& t : w.tracks) ...  // t.given_input: true
#ifndef BEVEL_ESTIMATION_TRACKER_WINDOWS_H_
#define BEVEL_ESTIMATION_TRACKER_WINDOWS_H_

#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/windows.pb.h"
#include "estimation/window_tracks.h"

namespace bevel::estimation {

struct TrackerWindowConfig {
  std::string tracking_name = "car";
  std::string category = "vehicle.car";  // the annotations that label
  int num_frames = 4;                    // T: a window's most frames
  // Of them, the most after the labelled (target) box, for offline windows (WindowConfig's field
  // of the same name): up to T - 1 - num_future_frames boxes before it and num_future_frames
  // after, as many consecutive ones as the track has, so a window shrinks near a track's ends.
  // 0: causal, the target is the last box.
  int num_future_frames = 0;
  // Its fewest: 2 from the track's second keyframe on; 1 from its first, where the tracker
  // gives a velocity (the DETECTOR prior's one-box window).
  int min_frames = 2;
  // The devkit's matching at its TP threshold: greedy by score, strictly nearer than this.
  double match_threshold_m = 2.0;
  double max_time_diff_s = 1.5;  // of the label's box_velocity
  // A final box whose centre is farther than this along x or y of its ego frame gets no window
  // (the refiner does not refine outside its BEV grid either; half the grid's extent).
  double max_abs_xy_m = 1e9;
  std::string reference_channel = "LIDAR_TOP";
  int32_t first_id = 0;  // the first window's id; the others count up
  // false: every box of the class gets a window, unlabelled (label NaN, no instance or
  // annotation token), and no annotation is read: for inference on a whole file
  // (experiments/offline_refine.h). category, match_threshold_m and max_time_diff_s are unused.
  bool label = true;
};

struct TrackerWindowSummary {
  int64_t boxes = 0;          // of the class, on the scenes
  int64_t matched = 0;        // their final boxes matched to an annotation (unlabelled: all)
  int64_t short_history = 0;  // matched, but fewer than min_frames consecutive keyframes
  int64_t shrunk = 0;         // offline windows with fewer past or future boxes than the most
  int64_t nan_label = 0;      // matched, but the annotation's velocity is undefined
  int64_t out_of_range = 0;   // matched, but outside max_abs_xy_m
  int64_t windows = 0;
};

struct TrackerWindows {
  TrackerWindows() = default;
  // Moved, never copied: a copy's tracks would point into the original's windows.
  TrackerWindows(TrackerWindows&&) = default;
  TrackerWindows& operator=(TrackerWindows&&) = default;
  TrackerWindows(const TrackerWindows&) = delete;
  TrackerWindows& operator=(const TrackerWindows&) = delete;

  std::deque<nuscenes::Window> windows;  // owned here: tracks[i].window points into it
  std::vector<WindowTracks> tracks;      // input = truth = the tracker's boxes; given_input
  std::vector<std::string> track_ids;    // each window's tracking_id
  TrackerWindowSummary summary;
};

// The windows of `tracking` (a tracking results file) on the scenes named, in scene, keyframe
// and tracking-id order, each window's split set to `split`. Errors name the scene or the box.
absl::StatusOr<TrackerWindows> BuildTrackerWindows(const nuscenes::NuScenes& nusc,
                                                   const nuscenes::Results& tracking,
                                                   const std::vector<std::string>& scenes,
                                                   const std::string& split,
                                                   const TrackerWindowConfig& config);

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_TRACKER_WINDOWS_H_
