#include "datasets/nuscenes/labels.h"

#include <limits>

namespace bevel::nuscenes {

using geometry::Box3d;

Eigen::Vector3d BoxVelocity(const NuScenes& nusc, int32_t annotation, double max_time_diff_s) {
  const auto& anns = nusc.sample_annotations();
  const SampleAnnotation& current = anns[annotation];
  const bool has_prev = current.prev != kNone;
  const bool has_next = current.next != kNone;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (!has_prev && !has_next) return Eigen::Vector3d(nan, nan, nan);
  const SampleAnnotation& first = has_prev ? anns[current.prev] : current;
  const SampleAnnotation& last = has_next ? anns[current.next] : current;
  const Eigen::Vector3d pos_diff(last.translation[0] - first.translation[0],
                                 last.translation[1] - first.translation[1],
                                 last.translation[2] - first.translation[2]);
  const double time_last = 1e-6 * static_cast<double>(nusc.samples()[last.sample].timestamp_us);
  const double time_first = 1e-6 * static_cast<double>(nusc.samples()[first.sample].timestamp_us);
  const double time_diff = time_last - time_first;
  if (has_prev && has_next) max_time_diff_s *= 2;
  if (time_diff > max_time_diff_s) return Eigen::Vector3d(nan, nan, nan);
  return pos_diff / time_diff;
}

Box3d GlobalBox(const SampleAnnotation& annotation) {
  Box3d box;
  box.center_m = Eigen::Vector3d(annotation.translation[0], annotation.translation[1],
                                 annotation.translation[2]);
  box.size_wlh_m = annotation.size_wlh;
  box.rotation = annotation.rotation;
  return box;
}

namespace {

// Box.translate(-t) then Box.rotate(q.inverse).
Box3d MoveInto(const Box3d& box, const Vec3& translation, const QuaternionWxyz& rotation) {
  const Eigen::Quaterniond q_inverse = geometry::ToEigenQuaternion(rotation).conjugate();
  Box3d out = box;
  const Eigen::Vector3d shifted =
      box.center_m - Eigen::Vector3d(translation[0], translation[1], translation[2]);
  out.center_m = q_inverse.toRotationMatrix() * shifted;
  out.rotation = geometry::ToQuaternionWxyz(q_inverse * geometry::ToEigenQuaternion(box.rotation));
  return out;
}

}  // namespace

Box3d BoxToEgo(const Box3d& box_global, const EgoPose& ego_pose) {
  return MoveInto(box_global, ego_pose.translation, ego_pose.rotation);
}

Box3d BoxToSensor(const Box3d& box_ego, const CalibratedSensor& sensor) {
  return MoveInto(box_ego, sensor.translation, sensor.rotation);
}

Eigen::Vector3d VectorToEgo(const Eigen::Vector3d& v_global, const EgoPose& ego_pose) {
  return geometry::ToEigenQuaternion(ego_pose.rotation).conjugate().toRotationMatrix() * v_global;
}

bool BoxInImageAny(const Box3d& box_camera, const Eigen::Matrix3d& intrinsic, int32_t width,
                   int32_t height) {
  const Eigen::Matrix<double, 3, 8> corners = geometry::BoxCorners(box_camera);
  bool any_visible = false;
  for (int i = 0; i < 8; ++i) {
    const double depth = corners(2, i);
    if (!(depth > 0.1)) return false;  // in_front must hold for every corner
    const Eigen::Vector3d projected = intrinsic * corners.col(i);
    // view_points(normalize=True) divides by the projected third row.
    const double u = projected.x() / projected.z();
    const double v = projected.y() / projected.z();
    if (u > 0 && u < width && v > 0 && v < height && depth > 1.0) any_visible = true;
  }
  return any_visible;
}

bool VisibleInCamera(const NuScenes& nusc, int32_t annotation, absl::string_view channel) {
  const SampleAnnotation& ann = nusc.sample_annotations()[annotation];
  const int32_t sd_index = nusc.SampleDataOf(ann.sample, channel);
  if (sd_index == kNone) return false;
  const SampleData& sd = nusc.sample_data()[sd_index];
  const CalibratedSensor& cs = nusc.calibrated_sensors()[sd.calibrated_sensor];
  if (!cs.has_camera_intrinsic) return false;
  const Box3d in_camera = BoxToSensor(BoxToEgo(GlobalBox(ann), nusc.ego_poses()[sd.ego_pose]), cs);
  return BoxInImageAny(in_camera, cs.camera_intrinsic, sd.width, sd.height);
}

}  // namespace bevel::nuscenes
