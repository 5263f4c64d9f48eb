// Every method scored window by window on a tracker's output, where the refiner is used: the
// windows are cut from a tracking file on one split's scenes (every tracked car matched to an
// annotation, with T consecutive keyframes of its own track), the input is the tracker's boxes
// as they are, and the label is the matched annotation's velocity. Scored: the classical
// methods, the tracker's own velocity ("tracker") and each model given. Annotations label and
// select what is scored; no method's input reads them.
//
// Two selections are scored: every such box ("all"), and the paper's filter applied at scoring
// (the label's speed within the window config's speed bounds, the tracked box within its
// distance bound; the camera visibility test is not applied).
//
//   BEVEL_ASSIGN_OR_RETURN(TrackerScoring s, ScoreOnTrackerOutput(nusc, config, tracking,
//                                                                 "test", {{"m", "ckpt.pt"}}));
#ifndef BEVEL_EXPERIMENTS_TRACKER_SCORING_H_
#define BEVEL_EXPERIMENTS_TRACKER_SCORING_H_

#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "estimation/estimation.pb.h"
#include "estimation/evaluation.h"
#include "estimation/tracker_windows.h"
#include "estimation/window_tracks.h"
#include "experiments/experiment.pb.h"

namespace bevel::experiments {

inline constexpr char kTrackerMethod[] = "tracker";  // the tracker's own velocity

// Scored both ways: every window, and those that pass the paper's filter.
struct ScoredBothWays {
  std::vector<estimation::WindowResult> results;   // every window, index-aligned with them
  std::vector<estimation::WindowResult> filtered;  // the paper's filter
  std::vector<std::string> methods;                // report order
  std::vector<std::string> classical;              // the rivals among them
  estimation::Report all_report, filtered_report;  // the latter empty when `filtered` is
};
struct TrackerScoring : ScoredBothWays {
  estimation::TrackerWindows windows;
};

// Both selections and both reports again from `out`'s results, methods and classical rivals:
// after methods were added to the results.
void EvaluateBothWays(const ExperimentConfig& config, ScoredBothWays* out);

// report.md and report.json of a scoring both ways: the paper's filter in `dir` (when any
// window passes it), every window in `dir`/all; `about` opens both.
absl::Status WriteScoredBothWays(const ScoredBothWays& scoring, const ExperimentConfig& config,
                                 const std::string& title, const std::string& dir,
                                 const std::string& about);

// The windows ScoreOnTrackerOutput scores: every tracked box of the config's class on `split`
// matched to an annotation, with T consecutive keyframes of its own track. FailedPrecondition
// when there are none.
absl::StatusOr<estimation::TrackerWindows> ScoringTrackerWindows(const nuscenes::NuScenes& nusc,
                                                                 const ExperimentConfig& config,
                                                                 const nuscenes::Results& tracking,
                                                                 const std::string& split);

// A tracking file on the same boxes (a refined or fused one) scored as a method: its velocity
// (and velocity_covariance, where it has one) of each window's final box, the box of the same
// tracking id in the same sample. `classical`: a rival (no model made it).
struct TrackingFileMethod {
  std::string name;
  const nuscenes::Results* results = nullptr;
  bool classical = false;
};

// `models`: (method name, checkpoint) pairs, each model given the windows as they are (a
// DETECTOR-prior model reads the tracker's velocity; an FD-prior one its boxes). `files`: more
// methods, after the models.
absl::StatusOr<TrackerScoring> ScoreOnTrackerOutput(
    const nuscenes::NuScenes& nusc, const ExperimentConfig& config,
    const nuscenes::Results& tracking, const std::string& split,
    const std::vector<std::pair<std::string, std::string>>& models,
    const std::vector<TrackingFileMethod>& files = {});

// `file`'s velocity at each window's final box (TrackingFileMethod: the box of `tracking_name`
// with the window's tracking id), in the window's final ego frame, added as `name` to results
// (index-aligned with windows.tracks). An error names the first window whose box the file lacks.
absl::Status AddTrackingFileEstimates(const nuscenes::NuScenes& nusc,
                                      const estimation::TrackerWindows& windows,
                                      const std::string& tracking_name, const std::string& name,
                                      const nuscenes::Results& file,
                                      const std::string& reference_channel,
                                      std::vector<estimation::WindowResult>* results);

// The paper-protocol windows (noise draws of annotations, config.noise) of `split` built again
// without the paper's filter: parked and unseen cars too. Kept: T consecutive keyframes with a
// label velocity, and the distance bound (the BEV grid). Scored: the classical methods and each
// model, every window ("all") and the paper's filter at scoring, as above.
struct UnfilteredScoring : ScoredBothWays {
  std::string summary;  // the windows built, as WindowSummaryText gives it
};
absl::StatusOr<UnfilteredScoring> ScoreUnfilteredWindows(
    const nuscenes::NuScenes& nusc, const ExperimentConfig& config, const std::string& split,
    const std::vector<std::pair<std::string, std::string>>& models);

// `windows` with the speed and visibility filters off and `split` alone built.
nuscenes::WindowConfig UnfilteredWindowConfig(const nuscenes::WindowConfig& windows,
                                              const std::string& split);

// Whether a scored window passes the paper's filter (see above).
bool PassesPaperFilter(const nuscenes::WindowConfig& windows,
                       const estimation::WindowResult& result);

// Noise draws of annotations given a tracker's velocity, for a DETECTOR-prior model: at each
// frame, kalman_rts on the frames up to it (what a tracker's filter knows then); none at the
// first frame. Everything else is copied.
std::vector<estimation::WindowTracks> WithFilterVelocities(
    const std::vector<estimation::WindowTracks>& windows,
    const estimation::EstimatorConfig& estimators);

// Each (name, checkpoint) model's estimates on noise draws of annotations (`windows`, the
// baselines' rows of `results`), added under its name to `results` and `methods`: a
// DETECTOR-prior model is given WithFilterVelocities' windows, any other the windows as they
// are. Each checkpoint is read once.
absl::Status AddModelsOnNoiseWindows(const nuscenes::NuScenes& nusc, const ExperimentConfig& config,
                                     const std::vector<estimation::WindowTracks>& windows,
                                     const std::vector<std::pair<std::string, std::string>>& models,
                                     std::vector<estimation::WindowResult>* results,
                                     std::vector<std::string>* methods);

// The 2 x 2 noise table: each model (rows) on each kind of test windows (columns), its mean
// error and its paired difference to that column's best classical method, with both
// intervals and the relative change.
struct NoiseColumn {
  std::string label;
  const estimation::Report* report = nullptr;
};
struct NoiseRow {
  std::string label;
  std::string method;
};
std::string NoiseTableMarkdown(const std::vector<NoiseRow>& rows,
                               const std::vector<NoiseColumn>& columns);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_TRACKER_SCORING_H_
