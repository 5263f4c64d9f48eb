#include "estimation/detector_matching.h"

#include <map>

#include "absl/strings/str_cat.h"
#include "base/geometry/box.h"
#include "datasets/nuscenes/labels.h"

namespace bevel::estimation {

int NearestMatch(const std::vector<nuscenes::ResultBox>& boxes,
                 const Eigen::Vector2d& center_global, const MatchConfig& config) {
  int best = -1;
  double best_d = config.threshold_m;
  for (size_t i = 0; i < boxes.size(); ++i) {
    const nuscenes::ResultBox& b = boxes[i];
    if (b.name != config.detection_class || b.score < config.min_score) continue;
    const double d =
        std::hypot(b.translation[0] - center_global.x(), b.translation[1] - center_global.y());
    if (d <= best_d && (best < 0 || d < best_d)) {
      best = static_cast<int>(i);
      best_d = d;
    }
  }
  return best;
}

absl::StatusOr<std::vector<DetectorWindow>> MatchWindows(const nuscenes::NuScenes& nusc,
                                                         const std::vector<WindowTracks>& windows,
                                                         const nuscenes::Results& results,
                                                         const MatchConfig& config,
                                                         const std::string& reference_channel,
                                                         MatchSummary* summary) {
  static const std::vector<nuscenes::ResultBox> kNoBoxes;
  // Per annotation, the match (or -1), computed once.
  std::map<std::string, int> match_of;
  auto match = [&](const nuscenes::WindowFrame& f) -> absl::StatusOr<int> {
    auto it = match_of.find(f.annotation_token());
    if (it != match_of.end()) return it->second;
    auto token = nuscenes::Token::Parse(f.annotation_token());
    if (!token.ok()) return token.status();
    const int32_t a = nusc.FindSampleAnnotation(*token);
    if (a == nuscenes::kNone) {
      return absl::NotFoundError(
          absl::StrCat("annotation ", f.annotation_token(), " is not in the dataset"));
    }
    const auto& ann = nusc.sample_annotations()[a];
    auto found = results.boxes.find(f.sample_token());
    const auto& boxes = found == results.boxes.end() ? kNoBoxes : found->second;
    const int m = NearestMatch(boxes, {ann.translation[0], ann.translation[1]}, config);
    match_of[f.annotation_token()] = m;
    return m;
  };

  std::vector<DetectorWindow> out;
  *summary = MatchSummary();
  for (size_t i = 0; i < windows.size(); ++i) {
    const nuscenes::Window* w = windows[i].window;
    ++summary->windows;
    DetectorWindow dw;
    dw.window = w;
    dw.resolved = i;
    bool complete = true;
    for (const nuscenes::WindowFrame& f : w->frames()) {
      auto m = match(f);
      if (!m.ok()) return m.status();
      if (*m < 0) complete = false;
      dw.matched.emplace_back(f.sample_token(), *m);
    }
    if (!complete) continue;
    // The run's ground-truth track gives each frame's timestamp and ego origin; the boxes are
    // replaced by the detections, moved by the same final ego pose.
    auto final_token = nuscenes::Token::Parse(w->frames(w->frames_size() - 1).sample_token());
    if (!final_token.ok()) return final_token.status();
    const int32_t final_sd = nusc.SampleDataOf(nusc.FindSample(*final_token), reference_channel);
    const nuscenes::EgoPose& final_ego = nusc.ego_poses()[nusc.sample_data()[final_sd].ego_pose];
    dw.boxes = windows[i].truth;
    for (int k = 0; k < w->frames_size(); ++k) {
      const nuscenes::ResultBox& r = results.boxes.at(dw.matched[k].first)[dw.matched[k].second];
      geometry::Box3d global;
      global.center_m = {r.translation[0], r.translation[1], r.translation[2]};
      global.size_wlh_m = r.size_wlh;
      global.rotation = r.rotation;
      const geometry::Box3d ego = nuscenes::BoxToEgo(global, final_ego);
      dw.boxes[k].box = {ego.center_m.x(),  ego.center_m.y(),  ego.center_m.z(), ego.size_wlh_m[1],
                         ego.size_wlh_m[0], ego.size_wlh_m[2], ego.yaw_rad()};
      if (k + 1 == w->frames_size()) {
        dw.detector_velocity =
            nuscenes::VectorToEgo({r.velocity[0], r.velocity[1], 0.0}, final_ego).head<2>();
      }
    }
    out.push_back(std::move(dw));
  }
  summary->target_frames = static_cast<int64_t>(match_of.size());
  for (const auto& [token, m] : match_of) summary->matched_frames += m >= 0;
  summary->complete_windows = static_cast<int64_t>(out.size());
  return out;
}

}  // namespace bevel::estimation
