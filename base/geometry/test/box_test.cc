#include "base/geometry/box.h"

#include <cmath>

#include "gtest/gtest.h"

namespace bevel::geometry {
namespace {

TEST(BoxTest, AxisAlignedCornersInDevkitOrder) {
  Box3d box;
  box.center_m = Eigen::Vector3d(10, 20, 1);
  box.size_wlh_m = {2.0, 4.0, 1.5};
  const Eigen::Matrix<double, 3, 8> corners = BoxCorners(box);
  // Corner 0: front, left, top; corner 6: back, right, bottom.
  EXPECT_TRUE(corners.col(0).isApprox(Eigen::Vector3d(12, 21, 1.75)));
  EXPECT_TRUE(corners.col(1).isApprox(Eigen::Vector3d(12, 19, 1.75)));
  EXPECT_TRUE(corners.col(2).isApprox(Eigen::Vector3d(12, 19, 0.25)));
  EXPECT_TRUE(corners.col(6).isApprox(Eigen::Vector3d(8, 19, 0.25)));
  EXPECT_TRUE(corners.rowwise().mean().isApprox(box.center_m));
}

TEST(BoxTest, RotatedBoxLengthFollowsHeading) {
  Box3d box;
  box.size_wlh_m = {1.9, 4.6, 1.7};
  box.rotation = QuaternionFromYaw(M_PI / 6);
  const Eigen::Matrix<double, 3, 8> corners = BoxCorners(box);
  const Eigen::Vector3d front_mid =
      0.25 * (corners.col(0) + corners.col(1) + corners.col(2) + corners.col(3));
  EXPECT_NEAR(front_mid.x(), 2.3 * std::cos(M_PI / 6), 1e-12);
  EXPECT_NEAR(front_mid.y(), 2.3 * std::sin(M_PI / 6), 1e-12);
  // Edge lengths are the size whatever the rotation.
  EXPECT_NEAR((corners.col(0) - corners.col(4)).norm(), 4.6, 1e-12);
  EXPECT_NEAR((corners.col(0) - corners.col(1)).norm(), 1.9, 1e-12);
  EXPECT_NEAR((corners.col(0) - corners.col(3)).norm(), 1.7, 1e-12);
}

TEST(BoxTest, TransformedBoxMovesCornersRigidly) {
  Box3d box;
  box.center_m = Eigen::Vector3d(5, -3, 0.8);
  box.size_wlh_m = {1.9, 4.6, 1.7};
  box.rotation = QuaternionFromYaw(0.7);
  const RigidTransform T_ego_from_global =
      RigidTransform::FromNuScenes({100, 50, 0.5}, QuaternionFromYaw(-1.2));
  const Box3d moved = box.Transformed(T_ego_from_global);
  const Eigen::Matrix<double, 3, 8> expected =
      (T_ego_from_global.rotation() * BoxCorners(box)).colwise() + T_ego_from_global.translation();
  EXPECT_LT((BoxCorners(moved) - expected).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(moved.yaw_rad(), WrapToPi(0.7 - 1.2), 1e-12);
}

}  // namespace
}  // namespace bevel::geometry
