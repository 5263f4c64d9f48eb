#include "base/geometry/rigid_transform.h"

#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace bevel::geometry {

Eigen::Quaterniond ToEigenQuaternion(const QuaternionWxyz& q) {
  Eigen::Quaterniond quaternion(q[0], q[1], q[2], q[3]);
  const double norm = quaternion.norm();
  if (norm == 0.0) return Eigen::Quaterniond::Identity();
  quaternion.coeffs() /= norm;
  return quaternion;
}

QuaternionWxyz ToQuaternionWxyz(const Eigen::Quaterniond& q) {
  return {q.w(), q.x(), q.y(), q.z()};
}

QuaternionWxyz QuaternionFromYaw(double yaw_rad) {
  return {std::cos(0.5 * yaw_rad), 0.0, 0.0, std::sin(0.5 * yaw_rad)};
}

double YawOf(const Eigen::Matrix3d& rotation) { return std::atan2(rotation(1, 0), rotation(0, 0)); }

double YawOf(const QuaternionWxyz& q) { return YawOf(ToEigenQuaternion(q).toRotationMatrix()); }

double WrapToPi(double angle_rad) {
  if (!std::isfinite(angle_rad)) return angle_rad;
  double wrapped = std::fmod(angle_rad + M_PI, 2.0 * M_PI);
  if (wrapped < 0.0) wrapped += 2.0 * M_PI;
  wrapped -= M_PI;
  // fmod can land exactly on +pi after the shift by rounding.
  return wrapped >= M_PI ? -M_PI : wrapped;
}

RigidTransform RigidTransform::FromNuScenes(const std::array<double, 3>& translation,
                                            const QuaternionWxyz& rotation) {
  return RigidTransform(ToEigenQuaternion(rotation).toRotationMatrix(),
                        Eigen::Vector3d(translation[0], translation[1], translation[2]));
}

absl::StatusOr<RigidTransform> RigidTransform::FromMatrix(const Eigen::Matrix4d& matrix,
                                                          double tolerance) {
  if (!matrix.allFinite()) return absl::InvalidArgumentError("transform has non-finite entries");
  const Eigen::RowVector4d last_row = matrix.row(3);
  if ((last_row - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > tolerance) {
    return absl::InvalidArgumentError("transform's last row is not (0, 0, 0, 1)");
  }
  const Eigen::Matrix3d rotation = matrix.topLeftCorner<3, 3>();
  const double orthonormal_error =
      (rotation * rotation.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orthonormal_error > tolerance) {
    return absl::InvalidArgumentError(absl::StrCat(
        "transform's rotation is not orthonormal (max |R R^T - I| = ", orthonormal_error, ")"));
  }
  if (rotation.determinant() < 0.0) {
    return absl::InvalidArgumentError("transform's rotation is a reflection (determinant < 0)");
  }
  return RigidTransform(rotation, matrix.topRightCorner<3, 1>());
}

Eigen::Matrix4d RigidTransform::ToMatrix() const {
  Eigen::Matrix4d matrix = Eigen::Matrix4d::Identity();
  matrix.topLeftCorner<3, 3>() = rotation_;
  matrix.topRightCorner<3, 1>() = translation_;
  return matrix;
}

QuaternionWxyz RigidTransform::quaternion() const {
  return ToQuaternionWxyz(Eigen::Quaterniond(rotation_).normalized());
}

RigidTransform RigidTransform::inverse() const {
  const Eigen::Matrix3d rotation_inverse = rotation_.transpose();
  return RigidTransform(rotation_inverse, -(rotation_inverse * translation_));
}

RigidTransform RigidTransform::operator*(const RigidTransform& other) const {
  return RigidTransform(rotation_ * other.rotation_, rotation_ * other.translation_ + translation_);
}

Eigen::Vector3d RigidTransform::operator*(const Eigen::Vector3d& point) const {
  return rotation_ * point + translation_;
}

void RigidTransform::TransformPoints(float* points, std::size_t count, std::size_t stride) const {
  const Eigen::Matrix3d& r = rotation_;
  const Eigen::Vector3d& t = translation_;
  for (std::size_t i = 0; i < count; ++i) {
    float* p = points + i * stride;
    const double x = p[0], y = p[1], z = p[2];
    p[0] = static_cast<float>(r(0, 0) * x + r(0, 1) * y + r(0, 2) * z + t(0));
    p[1] = static_cast<float>(r(1, 0) * x + r(1, 1) * y + r(1, 2) * z + t(1));
    p[2] = static_cast<float>(r(2, 0) * x + r(2, 1) * y + r(2, 2) * z + t(2));
  }
}

}  // namespace bevel::geometry
