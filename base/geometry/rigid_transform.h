// Rigid transforms between the frames of nuScenes: global (world), ego (vehicle body: x forward,
// y left, z up) and sensor. Names say both frames: T_ego_from_sensor maps sensor coordinates to
// ego coordinates, and T_global_from_ego * T_ego_from_sensor = T_global_from_sensor.
//
// nuScenes stores rotations as quaternions in (w, x, y, z) order:
//
//   RigidTransform T_ego_from_sensor = RigidTransform::FromNuScenes(
//       calibrated_sensor.translation, calibrated_sensor.rotation);
//   Eigen::Vector3d p_ego = T_ego_from_sensor * p_sensor;
//
// This library depends on Eigen only, so that every layer (datasets included) can use it.
#ifndef BEVEL_BASE_GEOMETRY_RIGID_TRANSFORM_H_
#define BEVEL_BASE_GEOMETRY_RIGID_TRANSFORM_H_

#include <array>
#include <cstddef>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/status/statusor.h"

namespace bevel::geometry {

// A unit quaternion in nuScenes' (w, x, y, z) order.
using QuaternionWxyz = std::array<double, 4>;

// Eigen's quaternion for `q`, normalized (as the devkit's pyquaternion does before use).
// A zero quaternion gives the identity.
Eigen::Quaterniond ToEigenQuaternion(const QuaternionWxyz& q);
QuaternionWxyz ToQuaternionWxyz(const Eigen::Quaterniond& q);

// The rotation by `yaw_rad` about +z.
QuaternionWxyz QuaternionFromYaw(double yaw_rad);

// Planar yaw of a rotation: the heading of its rotated +x axis, atan2(R10, R00), as the devkit's
// quaternion_yaw computes it. In (-pi, pi].
double YawOf(const Eigen::Matrix3d& rotation);
double YawOf(const QuaternionWxyz& q);

// `angle_rad` wrapped to [-pi, pi).
double WrapToPi(double angle_rad);

class RigidTransform {
 public:
  RigidTransform()
      : rotation_(Eigen::Matrix3d::Identity()), translation_(Eigen::Vector3d::Zero()) {}
  RigidTransform(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation)
      : rotation_(rotation), translation_(translation) {}

  // From a calibrated_sensor or ego_pose record: p_to = R(rotation) * p_from + translation.
  static RigidTransform FromNuScenes(const std::array<double, 3>& translation,
                                     const QuaternionWxyz& rotation);

  // From a 4 x 4 homogeneous matrix. Fails unless the top-left block is a rotation (orthonormal
  // within `tolerance`, determinant +1) and the last row is (0, 0, 0, 1).
  static absl::StatusOr<RigidTransform> FromMatrix(const Eigen::Matrix4d& matrix,
                                                   double tolerance = 1e-5);

  Eigen::Matrix4d ToMatrix() const;
  const Eigen::Matrix3d& rotation() const { return rotation_; }
  const Eigen::Vector3d& translation() const { return translation_; }
  QuaternionWxyz quaternion() const;
  double yaw() const { return YawOf(rotation_); }

  RigidTransform inverse() const;
  RigidTransform operator*(const RigidTransform& other) const;
  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const;

  // Transforms `count` float32 points in place, laid out with `stride` floats per point and x,
  // y, z first. As the devkit does: the transform is applied in double precision and the result
  // stored back as float32.
  void TransformPoints(float* points, std::size_t count, std::size_t stride) const;

 private:
  Eigen::Matrix3d rotation_;
  Eigen::Vector3d translation_;
};

}  // namespace bevel::geometry

#endif  // BEVEL_BASE_GEOMETRY_RIGID_TRANSFORM_H_
