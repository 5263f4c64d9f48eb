#include "estimation/window_tracks.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "base/parallel.h"
#include "base/status_macros.h"
#include "estimation/box_noise.h"

namespace bevel::estimation {

absl::StatusOr<std::vector<WindowTracks>> ResolveWindows(
    const nuscenes::NuScenes& nusc, const std::vector<const nuscenes::Window*>& windows,
    const std::string& reference_channel, const NoiseConfig& noise, int threads) {
  std::vector<WindowTracks> out(windows.size());
  std::vector<absl::Status> status(windows.size());
  const BoxNoise box_noise(noise);
  ParallelFor(windows.size(), std::max(1, threads), [&](size_t i) {
    const nuscenes::Window& w = *windows[i];
    absl::StatusOr<Track> truth = GroundTruthTrack(nusc, w, reference_channel);
    if (!truth.ok()) {
      status[i] = Annotate(truth.status(), absl::StrCat("window ", w.id()));
      return;
    }
    WindowTracks& r = out[i];
    r.window = &w;
    r.truth = *std::move(truth);
    r.input = box_noise.Apply(r.truth, w.id());  // ground truth goes no further than this
    r.label = Eigen::Vector2d(w.label_vx_mps(), w.label_vy_mps());
  });
  for (const absl::Status& s : status) BEVEL_RETURN_IF_ERROR(s);
  return out;
}

std::vector<WindowTracks> CutAtTargets(const std::vector<WindowTracks>& windows,
                                       std::deque<nuscenes::Window>* cut) {
  std::vector<WindowTracks> out;
  out.reserve(windows.size());
  for (const WindowTracks& w : windows) {
    const int n = TargetOf(w) + 1;
    nuscenes::Window& window = cut->emplace_back(*w.window);
    window.clear_target_frame();
    window.mutable_frames()->DeleteSubrange(n, window.frames_size() - n);
    WindowTracks c = w;
    c.window = &window;
    c.truth.resize(std::min<size_t>(c.truth.size(), n));
    c.input.resize(std::min<size_t>(c.input.size(), n));
    out.push_back(std::move(c));
  }
  return out;
}

std::vector<WindowTracks> RedrawInputs(const std::vector<WindowTracks>& windows,
                                       const NoiseConfig& noise) {
  const BoxNoise box_noise(noise);
  std::vector<WindowTracks> out = windows;
  for (WindowTracks& w : out) w.input = box_noise.Apply(w.truth, w.window->id());
  return out;
}

}  // namespace bevel::estimation
