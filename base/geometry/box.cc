#include "base/geometry/box.h"

namespace bevel::geometry {

Box3d Box3d::Transformed(const RigidTransform& T) const {
  Box3d moved = *this;
  moved.center_m = T * center_m;
  const Eigen::Quaterniond rotated =
      Eigen::Quaterniond(T.rotation()).normalized() * ToEigenQuaternion(rotation);
  moved.rotation = ToQuaternionWxyz(rotated.normalized());
  return moved;
}

Eigen::Matrix<double, 3, 8> BoxCorners(const Box3d& box) {
  const double half_w = 0.5 * box.size_wlh_m[0];
  const double half_l = 0.5 * box.size_wlh_m[1];
  const double half_h = 0.5 * box.size_wlh_m[2];
  Eigen::Matrix<double, 3, 8> corners;
  corners.row(0) << 1, 1, 1, 1, -1, -1, -1, -1;
  corners.row(1) << 1, -1, -1, 1, 1, -1, -1, 1;
  corners.row(2) << 1, 1, -1, -1, 1, 1, -1, -1;
  corners.row(0) *= half_l;
  corners.row(1) *= half_w;
  corners.row(2) *= half_h;
  const Eigen::Matrix3d rotation = ToEigenQuaternion(box.rotation).toRotationMatrix();
  return (rotation * corners).colwise() + box.center_m;
}

}  // namespace bevel::geometry
