#include "estimation/track.h"

#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/windows.h"

namespace bevel::estimation {

absl::StatusOr<Track> GroundTruthTrack(const nuscenes::NuScenes& nusc,
                                       const nuscenes::Window& window,
                                       const std::string& reference_channel) {
  if (window.frames_size() == 0) {
    return absl::InvalidArgumentError(absl::StrCat("window ", window.id(), " has no frames"));
  }
  const int target = nuscenes::TargetFrameOf(window);
  if (target < 0 || target >= window.frames_size()) {
    return absl::InvalidArgumentError(absl::StrCat("window ", window.id(), ": target_frame ",
                                                   target, " is outside its ", window.frames_size(),
                                                   " frames"));
  }
  auto ego_of = [&](const nuscenes::WindowFrame& f) -> absl::StatusOr<const nuscenes::EgoPose*> {
    auto token = nuscenes::Token::Parse(f.sample_token());
    if (!token.ok()) return token.status();
    const int32_t sample = nusc.FindSample(*token);
    const int32_t sd =
        sample == nuscenes::kNone ? nuscenes::kNone : nusc.SampleDataOf(sample, reference_channel);
    if (sd == nuscenes::kNone) {
      return absl::NotFoundError(absl::StrCat("window ", window.id(), ": sample ", f.sample_token(),
                                              " has no ", reference_channel));
    }
    return &nusc.ego_poses()[nusc.sample_data()[sd].ego_pose];
  };
  auto target_ego = ego_of(window.frames(target));
  if (!target_ego.ok()) return target_ego.status();
  Track track;
  for (const nuscenes::WindowFrame& f : window.frames()) {
    auto token = nuscenes::Token::Parse(f.annotation_token());
    if (!token.ok()) return token.status();
    const int32_t a = nusc.FindSampleAnnotation(*token);
    if (a == nuscenes::kNone) {
      return absl::NotFoundError(absl::StrCat("window ", window.id(), ": annotation ",
                                              f.annotation_token(), " is not in the dataset"));
    }
    auto ego = ego_of(f);
    if (!ego.ok()) return ego.status();
    const geometry::Box3d box =
        nuscenes::BoxToEgo(nuscenes::GlobalBox(nusc.sample_annotations()[a]), **target_ego);
    TrackFrame frame;
    frame.timestamp_us = f.timestamp_us();
    const Eigen::Vector3d origin((*ego)->translation[0], (*ego)->translation[1],
                                 (*ego)->translation[2]);
    const Eigen::Vector3d target_origin((*target_ego)->translation[0],
                                        (*target_ego)->translation[1],
                                        (*target_ego)->translation[2]);
    frame.ego_xy = nuscenes::VectorToEgo(origin - target_origin, **target_ego).head<2>();
    frame.box = {box.center_m.x(),  box.center_m.y(),  box.center_m.z(), box.size_wlh_m[1],
                 box.size_wlh_m[0], box.size_wlh_m[2], box.yaw_rad()};
    frame.num_lidar_pts = nusc.sample_annotations()[a].num_lidar_pts;
    track.push_back(frame);
  }
  return track;
}

}  // namespace bevel::estimation
