#include "base/geometry/rigid_transform.h"

#include <cmath>
#include <random>
#include <string>

#include "base/file.h"
#include "base/status_matchers.h"
#include "gtest/gtest.h"
#include "simdjson.h"

namespace bevel::geometry {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

constexpr char kFixture[] = "external/shared/fixtures/nuscenes-real/keyframe_ca9a282c.json";

RigidTransform RandomTransform(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  QuaternionWxyz q = {normal(rng), normal(rng), normal(rng), normal(rng)};
  return RigidTransform::FromNuScenes({10 * normal(rng), 10 * normal(rng), normal(rng)}, q);
}

TEST(RigidTransformTest, InverseComposesToIdentity) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 100; ++i) {
    const RigidTransform T_a_from_b = RandomTransform(rng);
    const Eigen::Matrix4d identity = (T_a_from_b * T_a_from_b.inverse()).ToMatrix();
    EXPECT_LT((identity - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    const Eigen::Matrix4d inverse_by_eigen = T_a_from_b.ToMatrix().inverse();
    EXPECT_LT((T_a_from_b.inverse().ToMatrix() - inverse_by_eigen).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(RigidTransformTest, CompositionMatchesMatrixProductAndPointChain) {
  std::mt19937_64 rng(11);
  for (int i = 0; i < 100; ++i) {
    const RigidTransform T_a_from_b = RandomTransform(rng);
    const RigidTransform T_b_from_c = RandomTransform(rng);
    const Eigen::Vector3d p_c(1.5, -2.0, 0.25 * i);
    const Eigen::Matrix4d product = T_a_from_b.ToMatrix() * T_b_from_c.ToMatrix();
    EXPECT_LT(((T_a_from_b * T_b_from_c).ToMatrix() - product).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT(((T_a_from_b * T_b_from_c) * p_c - T_a_from_b * (T_b_from_c * p_c)).norm(), 1e-12);
  }
}

TEST(RigidTransformTest, QuaternionRoundTripKeepsRotation) {
  std::mt19937_64 rng(3);
  for (int i = 0; i < 100; ++i) {
    const RigidTransform T = RandomTransform(rng);
    const RigidTransform back = RigidTransform::FromNuScenes(
        {T.translation().x(), T.translation().y(), T.translation().z()}, T.quaternion());
    EXPECT_LT((back.ToMatrix() - T.ToMatrix()).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(RigidTransformTest, QuaternionIsWxyzAndNormalized) {
  // 90 degrees about +z, given unnormalized: (w, x, y, z) = 2 * (cos 45, 0, 0, sin 45).
  const RigidTransform T =
      RigidTransform::FromNuScenes({1, 2, 3}, {2 * std::sqrt(0.5), 0, 0, 2 * std::sqrt(0.5)});
  const Eigen::Vector3d p = T * Eigen::Vector3d(1, 0, 0);
  EXPECT_NEAR(p.x(), 1.0, 1e-12);
  EXPECT_NEAR(p.y(), 3.0, 1e-12);
  EXPECT_NEAR(p.z(), 3.0, 1e-12);
  EXPECT_NEAR(T.yaw(), M_PI / 2, 1e-12);
}

TEST(YawTest, YawOfQuaternionAndWrap) {
  for (double yaw : {-3.0, -1.0, 0.0, 0.5, 2.0, 3.1}) {
    EXPECT_NEAR(YawOf(QuaternionFromYaw(yaw)), yaw, 1e-12);
  }
  EXPECT_NEAR(WrapToPi(3 * M_PI / 2), -M_PI / 2, 1e-12);
  EXPECT_NEAR(WrapToPi(-3 * M_PI / 2), M_PI / 2, 1e-12);
  EXPECT_NEAR(WrapToPi(7 * M_PI + 0.25), -M_PI + 0.25, 1e-9);
  EXPECT_EQ(WrapToPi(M_PI), -M_PI);  // [-pi, pi): +pi maps to -pi
  EXPECT_EQ(WrapToPi(-M_PI), -M_PI);
  EXPECT_EQ(WrapToPi(0.0), 0.0);
}

TEST(RigidTransformTest, FromMatrixRejectsNonRigid) {
  Eigen::Matrix4d scaled = Eigen::Matrix4d::Identity();
  scaled(0, 0) = 2.0;
  EXPECT_THAT(RigidTransform::FromMatrix(scaled),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("orthonormal")));
  Eigen::Matrix4d mirrored = Eigen::Matrix4d::Identity();
  mirrored(2, 2) = -1.0;
  EXPECT_THAT(RigidTransform::FromMatrix(mirrored),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("reflection")));
  Eigen::Matrix4d projective = Eigen::Matrix4d::Identity();
  projective(3, 0) = 0.5;
  EXPECT_THAT(RigidTransform::FromMatrix(projective),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("last row")));
}

TEST(RigidTransformTest, TransformPointsComputesInDoubleStoresFloat) {
  const RigidTransform T =
      RigidTransform::FromNuScenes({1000.25, -3.5, 0.125}, QuaternionFromYaw(0.3));
  float points[2 * 5] = {1.1f, 2.2f, 3.3f, 40.f, 7.f, -0.5f, 0.25f, 9.75f, 255.f, 31.f};
  T.TransformPoints(points, 2, 5);
  const Eigen::Vector3d p0 = T * Eigen::Vector3d(double{1.1f}, double{2.2f}, double{3.3f});
  EXPECT_EQ(points[0], static_cast<float>(p0.x()));
  EXPECT_EQ(points[1], static_cast<float>(p0.y()));
  EXPECT_EQ(points[2], static_cast<float>(p0.z()));
  EXPECT_EQ(points[3], 40.f);  // other columns untouched
  EXPECT_EQ(points[4], 7.f);
  const Eigen::Vector3d p1 = T * Eigen::Vector3d(-0.5, 0.25, 9.75);
  EXPECT_EQ(points[5], static_cast<float>(p1.x()));
  EXPECT_EQ(points[7], static_cast<float>(p1.z()));
  EXPECT_EQ(points[8], 255.f);
}

// The real keyframe's calibration: lidar2ego and ego2global as 4 x 4 matrices.
class RealKeyframeTest : public ::testing::Test {
 protected:
  static Eigen::Matrix4d ReadMatrix(simdjson::dom::element root, const char* key) {
    Eigen::Matrix4d m;
    int r = 0;
    for (simdjson::dom::element row : root[key].get_array()) {
      int c = 0;
      for (simdjson::dom::element v : row.get_array()) m(r, c++) = v.get_double();
      ++r;
    }
    return m;
  }
  void SetUp() override {
    ASSERT_OK_AND_ASSIGN(std::string text, ReadFileToString(kFixture));
    simdjson::dom::element root = parser_.parse(text);
    lidar2ego_ = ReadMatrix(root, "lidar2ego");
    ego2global_ = ReadMatrix(root, "ego2global");
  }
  simdjson::dom::parser parser_;
  Eigen::Matrix4d lidar2ego_, ego2global_;
};

TEST_F(RealKeyframeTest, CalibratedSensorRecordGivesTheFixtureMatrix) {
  // scene-0061's LIDAR_TOP calibrated_sensor record, as nuScenes v1.0-mini stores it.
  const RigidTransform T_ego_from_lidar = RigidTransform::FromNuScenes(
      {0.943713, 0.0, 1.84023},
      {0.7077955119163518, -0.006492242056004365, 0.010646214713995808, -0.7063073142877817});
  EXPECT_LT((T_ego_from_lidar.ToMatrix() - lidar2ego_).cwiseAbs().maxCoeff(), 1e-6);
  // The lidar is mounted turned by -90 degrees (its +x points to the ego's right), 1.84 m up.
  EXPECT_NEAR(T_ego_from_lidar.yaw(), -1.5687630181395282, 1e-6);
  EXPECT_NEAR(T_ego_from_lidar.translation().z(), 1.84023, 1e-9);
}

TEST_F(RealKeyframeTest, MatricesAreRigidAndChain) {
  ASSERT_OK_AND_ASSIGN(RigidTransform T_ego_from_lidar, RigidTransform::FromMatrix(lidar2ego_));
  ASSERT_OK_AND_ASSIGN(RigidTransform T_global_from_ego, RigidTransform::FromMatrix(ego2global_));
  EXPECT_NEAR(T_global_from_ego.yaw(), -1.923645401827498, 1e-9);
  const RigidTransform T_global_from_lidar = T_global_from_ego * T_ego_from_lidar;
  // Expected values from an independent float64 matrix product of the fixture's matrices.
  EXPECT_NEAR(T_global_from_lidar.translation().x(), 411.0077853467885, 1e-9);
  EXPECT_NEAR(T_global_from_lidar.translation().y(), 1179.9728210024373, 1e-9);
  EXPECT_NEAR(T_global_from_lidar.translation().z(), 1.8295972816270312, 1e-9);
  const Eigen::Vector3d p_global = T_global_from_lidar * Eigen::Vector3d(10, -5, 0.5);
  EXPECT_NEAR(p_global.x(), 403.3376274501485, 1e-9);
  EXPECT_NEAR(p_global.y(), 1188.080388095643, 1e-9);
  EXPECT_NEAR(p_global.z(), 2.6578678115492886, 1e-9);
  // And back again. The fixture's rotations were stored in float32, so they are orthonormal to
  // about 1e-7 and the transpose inverts them to that accuracy at a 1 km lever arm.
  const Eigen::Vector3d p_lidar = T_global_from_lidar.inverse() * p_global;
  EXPECT_LT((p_lidar - Eigen::Vector3d(10, -5, 0.5)).norm(), 1e-6);
}

}  // namespace
}  // namespace bevel::geometry
