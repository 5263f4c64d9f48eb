// Whole-track refinement, offline (issue 32: auto-labelling, offboard perception): every box of
// every track of a tracking results file refined from its track's boxes before and after it, by
// an offline checkpoint (InputConfig.num_future_frames > 0, windows centred on their target).
// A window shrinks near a track's ends (estimation::BuildTrackerWindows, unlabelled), and the
// model pads the short side. Then, optionally, the static/dynamic split of whole tracks
// (estimation/static_tracks.h): a static track's boxes get velocity 0 and the standing
// attribute, a dynamic one's the moving attribute.
//
// Scene by scene: a scene's keyframes are loaded, refined and freed before the next, so memory
// is bounded by one scene's keyframes, not the log's. It reads no annotation: the dataroot may be
// loaded with nuscenes::LoadOptions::annotations = false.
//
//   OfflineSummary summary;
//   BEVEL_ASSIGN_OR_RETURN(nuscenes::Results refined,
//                          RefineTracksOffline(nusc, tracking, "offline.pt", {}, &summary));
#ifndef BEVEL_EXPERIMENTS_OFFLINE_REFINE_H_
#define BEVEL_EXPERIMENTS_OFFLINE_REFINE_H_

#include <cstdint>
#include <functional>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "base/json.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "estimation/static_tracks.h"

namespace bevel::experiments {

struct OfflineOptions {
  // Tracking classes the model refines; the others pass unchanged. Empty: the classes the
  // checkpoint was trained on.
  std::vector<std::string> tracking_names;
  // Scene names to refine; empty: every scene. The others' boxes pass unchanged.
  std::set<std::string> scenes;
  // For the keyframes and crops (the output does not depend on it), and LibTorch's intra-op
  // threads when set_torch_threads (as the online refiner's Options).
  int threads = 2;
  bool set_torch_threads = false;
  int batch_size = 32;  // windows per model call
  bool static_split = true;
  estimation::StaticTrackConfig static_tracks;
  // Scenes done of those refined (optional).
  std::function<void(size_t done, size_t total)> progress;
};

// What one scene cost: its boxes, its keyframes held at once, its windows, the wall time and the
// process's resident memory after it (while its keyframes were still held). Scenes without a
// box of the refined classes are not listed.
struct SceneCost {
  std::string scene;
  int64_t boxes = 0;  // of the refined classes
  int64_t keyframes = 0, windows = 0;
  double seconds = 0;
  double rss_mb = 0;
};

struct OfflineSummary {
  std::string checkpoint;
  std::vector<std::string> tracking_names;
  int num_frames = 0, num_future_frames = 0;  // the checkpoint's window
  int64_t boxes = 0;                          // in the file
  int64_t other_class = 0;  // not of tracking_names, or in a scene not refined: unchanged
  // The boxes of tracking_names by how their velocity was decided: "refined" (the model's),
  // "short_history" (a track of fewer than min_frames boxes in a row), "out_of_range" (outside
  // the model's BEV grid), "non_finite" (the model gave a non-finite velocity); the last three
  // keep the file's velocity.
  std::map<std::string, int64_t> outcomes;
  // Refined (finite) from a window with fewer boxes before or after the target than the model
  // takes.
  int64_t shrunk = 0;
  // The static/dynamic split, over the tracks of tracking_names (a tracking id within a class
  // and a scene), and the boxes of the static ones (their velocity set to 0).
  std::map<std::string, int64_t> tracks_by_state;
  int64_t static_boxes = 0;
  std::vector<SceneCost> scenes;
  double peak_rss_mb = 0;
  std::string ToText() const;
  Json ToJson() const;
};

// The tracking file with every refined box's velocity (global, m/s) and covariance (where the
// model has the covariance head) replaced, and with the split, every decided track's attribute
// and its static boxes' velocity 0 (their covariance dropped: the model's does not describe
// it). Every other field and box as it was. A non-finite velocity or covariance from the model
// keeps the file's (counted "non_finite"). Fails on a file that is not a tracking file, a
// causal checkpoint (it names the online refiner), a class given twice, a tracking id given
// twice in a sample (naming the file, sample and box), or a model error naming the scene.
absl::StatusOr<nuscenes::Results> RefineTracksOffline(const nuscenes::NuScenes& nusc,
                                                      const nuscenes::Results& tracking,
                                                      const std::string& checkpoint_path,
                                                      const OfflineOptions& options,
                                                      OfflineSummary* summary);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_OFFLINE_REFINE_H_
