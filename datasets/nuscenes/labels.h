// Annotation-derived quantities with the devkit's semantics: box velocity (the label), boxes
// moved into ego and sensor frames, and camera visibility (box_in_image at level ANY).
#ifndef BEVEL_DATASETS_NUSCENES_LABELS_H_
#define BEVEL_DATASETS_NUSCENES_LABELS_H_

#include <array>
#include <cstdint>

#include "Eigen/Core"
#include "base/geometry/box.h"
#include "datasets/nuscenes/nuscenes.h"

namespace bevel::nuscenes {

// NuScenes.box_velocity: (translation(last) - translation(first)) / (t_last - t_first) in the
// global frame, m/s, where first = prev if it exists else the annotation, last = next if it
// exists else the annotation. NaN (all three) when neither link exists, or when the time gap
// exceeds max_time_diff_s, doubled when both links exist.
Eigen::Vector3d BoxVelocity(const NuScenes& nusc, int32_t annotation, double max_time_diff_s = 1.5);

// The annotation as a box in the global frame.
geometry::Box3d GlobalBox(const SampleAnnotation& annotation);

// The devkit's box moves: translate by -translation, then rotate by the inverse rotation.
geometry::Box3d BoxToEgo(const geometry::Box3d& box_global, const EgoPose& ego_pose);
geometry::Box3d BoxToSensor(const geometry::Box3d& box_ego, const CalibratedSensor& sensor);
// A global vector (e.g. a velocity) in an ego frame: rotation only.
Eigen::Vector3d VectorToEgo(const Eigen::Vector3d& v_global, const EgoPose& ego_pose);

// box_in_image at BoxVisibility.ANY for a box in the camera's sensor frame: every corner at
// depth > 0.1 m, and at least one corner with 0 < u < width, 0 < v < height and depth > 1 m.
bool BoxInImageAny(const geometry::Box3d& box_camera, const Eigen::Matrix3d& intrinsic,
                   int32_t width, int32_t height);

inline constexpr std::array<const char*, 6> kCameraChannels = {"CAM_FRONT",       "CAM_FRONT_LEFT",
                                                               "CAM_FRONT_RIGHT", "CAM_BACK",
                                                               "CAM_BACK_LEFT",   "CAM_BACK_RIGHT"};

// Whether `annotation` is in the image (ANY) of `channel`'s keyframe sample_data of its own
// sample, as nusc.get_sample_data(cam, selected_anntokens=[ann]) would return it. False when
// the sample has no such camera.
bool VisibleInCamera(const NuScenes& nusc, int32_t annotation, absl::string_view channel);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_LABELS_H_
