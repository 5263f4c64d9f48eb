// Oriented 3D boxes as nuScenes annotates them: centre, size (w, l, h) and rotation, with
// length along the box's +x and width along its +y.
#ifndef BEVEL_BASE_GEOMETRY_BOX_H_
#define BEVEL_BASE_GEOMETRY_BOX_H_

#include <array>

#include "Eigen/Core"
#include "base/geometry/rigid_transform.h"

namespace bevel::geometry {

struct Box3d {
  Eigen::Vector3d center_m = Eigen::Vector3d::Zero();
  // Width, length, height, in nuScenes' order.
  std::array<double, 3> size_wlh_m = {0.0, 0.0, 0.0};
  QuaternionWxyz rotation = {1.0, 0.0, 0.0, 0.0};

  double yaw_rad() const { return YawOf(rotation); }
  // The box moved by `T` (e.g. T_ego_from_global for a global box).
  Box3d Transformed(const RigidTransform& T) const;
  // Pose of the box frame in its parent frame.
  RigidTransform pose() const {
    return RigidTransform::FromNuScenes({center_m.x(), center_m.y(), center_m.z()}, rotation);
  }
};

// The 8 corners as columns, in the devkit's order (Box.corners): the first four face forward
// (+x of the box), the last four backward; within each four, +y/top first, as
//   x = l/2 * [ 1,  1,  1,  1, -1, -1, -1, -1]
//   y = w/2 * [ 1, -1, -1,  1,  1, -1, -1,  1]
//   z = h/2 * [ 1,  1, -1, -1,  1,  1, -1, -1]
Eigen::Matrix<double, 3, 8> BoxCorners(const Box3d& box);

}  // namespace bevel::geometry

#endif  // BEVEL_BASE_GEOMETRY_BOX_H_
