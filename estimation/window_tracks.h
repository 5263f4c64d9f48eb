// A run's windows resolved once: each window's ground-truth track and the input track every
// method sees, built in one place and handed, unchanged, to the baselines, to the model
// (learning::Predictor::PredictTracks) and to detector transfer. That "every method saw the
// same boxes" then holds by construction, not because several code paths agree.
//
//   BEVEL_ASSIGN_OR_RETURN(auto windows, ResolveWindows(nusc, WindowsOf(index, split),
//                                                       "LIDAR_TOP", noise_config, threads));
//   for (const WindowTracks& w : windows) Estimate(w.input);
#ifndef BEVEL_ESTIMATION_WINDOW_TRACKS_H_
#define BEVEL_ESTIMATION_WINDOW_TRACKS_H_

#include <deque>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/nuscenes/windows.pb.h"
#include "estimation/estimation.pb.h"
#include "estimation/track.h"

namespace bevel::estimation {

struct WindowTracks {
  const nuscenes::Window* window = nullptr;  // owned by the run's WindowIndex
  Track truth;  // scoring and the noise model only: never a method's input
  Track input;  // the noise model's draw for this window's id
  Eigen::Vector2d label = Eigen::Vector2d::Zero();  // target ego frame, m/s
  // The input is a tracker's boxes (estimation/tracker_windows.h), not a noise draw: a model
  // trains on them as they are, and `truth` is only a copy of them.
  bool given_input = false;
};

// The index of the window's target frame in its tracks (nuscenes::TargetFrameOf).
inline int TargetOf(const WindowTracks& w) { return nuscenes::TargetFrameOf(*w.window); }

// Offline windows cut at their targets: each window's frames up to its target, as a causal
// window of the same id (no target_frame), with its truth and input tracks cut the same way, so
// that an online method sees the very boxes the offline one saw up to the target. The cut
// Window protos are appended to `cut`, which must outlive the result (a deque keeps them put).
std::vector<WindowTracks> CutAtTargets(const std::vector<WindowTracks>& windows,
                                       std::deque<nuscenes::Window>* cut);

// The truth and input tracks of `windows`, in their order, on `threads` threads. `noise`
// resolved. Errors name the window.
absl::StatusOr<std::vector<WindowTracks>> ResolveWindows(
    const nuscenes::NuScenes& nusc, const std::vector<const nuscenes::Window*>& windows,
    const std::string& reference_channel, const NoiseConfig& noise, int threads);

// The same windows with their input tracks drawn again under another noise config: the truth
// tracks are copied, not built again.
std::vector<WindowTracks> RedrawInputs(const std::vector<WindowTracks>& windows,
                                       const NoiseConfig& noise);

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_WINDOW_TRACKS_H_
