#include "datasets/nuscenes/labels.h"

#include <cmath>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "base/status_matchers.h"
#include "base/test_dir.h"
#include "datasets/nuscenes/test/small_dataset.h"
#include "gtest/gtest.h"

namespace bevel::nuscenes {
namespace {

using testing::kVersion;
using testing::SmallDataset;

class BoxVelocityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    full_ = data_.AddCar({110, 201, 0.8}, {8, 1});
    single_ = data_.AddCar({120, 190, 0.8}, {3, 0}, {2});
    start_gap_ = data_.AddCar({90, 210, 0.8}, {4, -2}, {0, 4});       // 2.0 s apart
    edge_gap_ = data_.AddCar({90, 215, 0.8}, {4, -2}, {0, 3, 4});     // 1.5 s, then 0.5 s
    centred_gap_ = data_.AddCar({95, 220, 0.8}, {-6, 0}, {0, 4, 7});  // 2.0 s, then 1.5 s
    wide_gap_ = data_.AddCar({95, 225, 0.8}, {-6, 0}, {0, 1, 8});     // 0.5 s, then 3.5 s
    ASSERT_OK_AND_ASSIGN(nusc_, NuScenes::Load(data_.Write(TestDir()), kVersion));
  }
  Eigen::Vector3d V(int32_t instance, int k) {
    return BoxVelocity(*nusc_, nusc_->InstanceAnnotations(instance)[k]);
  }

  SmallDataset data_{9, 0, 5.0};
  int32_t full_, single_, start_gap_, edge_gap_, centred_gap_, wide_gap_;
  std::unique_ptr<NuScenes> nusc_;
};

TEST_F(BoxVelocityTest, ConstantVelocityTrackEverywhere) {
  for (int k = 0; k < 9; ++k) {
    const Eigen::Vector3d v = V(full_, k);  // first: self and next; last: prev and self
    EXPECT_NEAR(v.x(), 8.0, 1e-9) << k;
    EXPECT_NEAR(v.y(), 1.0, 1e-9) << k;
    EXPECT_NEAR(v.z(), 0.0, 1e-12) << k;
  }
}

TEST_F(BoxVelocityTest, NoNeighboursIsNan) { EXPECT_TRUE(V(single_, 0).array().isNaN().all()); }

TEST_F(BoxVelocityTest, OneSidedGapOver1p5sIsNan) {
  EXPECT_TRUE(V(start_gap_, 0).array().isNaN().all());  // track start, next 2 s later
  EXPECT_TRUE(V(start_gap_, 1).array().isNaN().all());  // track end, prev 2 s earlier
  // Exactly 1.5 s is allowed (the devkit tests time_diff > max_time_diff).
  EXPECT_NEAR(V(edge_gap_, 0).x(), 4.0, 1e-9);
}

TEST_F(BoxVelocityTest, CentredGapIsAllowedUpTo3s) {
  // Middle annotation: prev 2.0 s before, next 1.5 s after: 3.5 s > 3.0 s.
  EXPECT_TRUE(V(centred_gap_, 1).array().isNaN().all());
  // Middle of edge_gap_: 1.5 s + 0.5 s = 2 s <= 3 s, a central difference over both.
  EXPECT_NEAR(V(edge_gap_, 1).x(), 4.0, 1e-9);
  EXPECT_NEAR(V(edge_gap_, 1).y(), -2.0, 1e-9);
  // wide_gap_'s middle: 0.5 s + 3.5 s = 4 s > 3 s.
  EXPECT_TRUE(V(wide_gap_, 1).array().isNaN().all());
  // Its first annotation looks 0.5 s ahead only.
  EXPECT_NEAR(V(wide_gap_, 0).x(), -6.0, 1e-9);
  // The last: prev 3.5 s before: NaN.
  EXPECT_TRUE(V(wide_gap_, 2).array().isNaN().all());
}

TEST(BoxFramesTest, BoxToEgoTranslatesThenRotates) {
  EgoPose ego;
  ego.translation = {10, 20, 0.5};
  ego.rotation = geometry::QuaternionFromYaw(M_PI / 2);  // ego heads along global +y
  geometry::Box3d box;
  box.center_m = Eigen::Vector3d(10, 30, 1.5);  // 10 m ahead of the ego
  box.size_wlh_m = {2, 4, 1.5};
  box.rotation = geometry::QuaternionFromYaw(M_PI / 2);  // same heading as the ego
  const geometry::Box3d in_ego = BoxToEgo(box, ego);
  EXPECT_NEAR(in_ego.center_m.x(), 10.0, 1e-12);
  EXPECT_NEAR(in_ego.center_m.y(), 0.0, 1e-12);
  EXPECT_NEAR(in_ego.center_m.z(), 1.0, 1e-12);
  EXPECT_NEAR(in_ego.yaw_rad(), 0.0, 1e-12);
  const Eigen::Vector3d v = VectorToEgo(Eigen::Vector3d(0, 5, 0), ego);
  EXPECT_NEAR(v.x(), 5.0, 1e-12);
  EXPECT_NEAR(v.y(), 0.0, 1e-12);
  CalibratedSensor lidar;
  lidar.translation = {1, 0, 2};
  lidar.rotation = geometry::QuaternionFromYaw(-M_PI / 2);
  const geometry::Box3d in_sensor = BoxToSensor(in_ego, lidar);
  EXPECT_NEAR(in_sensor.center_m.x(), 0.0, 1e-12);  // ego +x is the sensor's +y
  EXPECT_NEAR(in_sensor.center_m.y(), 9.0, 1e-12);
  EXPECT_NEAR(in_sensor.center_m.z(), -1.0, 1e-12);
  EXPECT_NEAR(in_sensor.yaw_rad(), M_PI / 2, 1e-12);
}

class BoxInImageTest : public ::testing::Test {
 protected:
  geometry::Box3d BoxAtDepth(double x, double y, double depth) {
    geometry::Box3d box;  // camera frame: z forward
    box.center_m = Eigen::Vector3d(x, y, depth);
    box.size_wlh_m = {1.0, 1.0, 1.0};
    return box;
  }
  Eigen::Matrix3d K_ = (Eigen::Matrix3d() << 500, 0, 400, 0, 500, 300, 0, 0, 1).finished();
};

TEST_F(BoxInImageTest, InFrontAndInsideIsVisible) {
  EXPECT_TRUE(BoxInImageAny(BoxAtDepth(0, 0, 10), K_, 800, 600));
}

// In the camera frame with no rotation a box's depth extent is its height.
TEST_F(BoxInImageTest, AnyCornerAtOrBefore0p1mHidesTheBox) {
  EXPECT_FALSE(BoxInImageAny(BoxAtDepth(0, 0, 0.55), K_, 800, 600));  // depths 0.05 .. 1.05
  EXPECT_FALSE(BoxInImageAny(BoxAtDepth(0, 0, 0.6), K_, 800, 600));   // 0.1 is not > 0.1
  EXPECT_FALSE(BoxInImageAny(BoxAtDepth(0, 0, -10), K_, 800, 600));
}

TEST_F(BoxInImageTest, OnlyCornersBeyond1mCount) {
  EXPECT_TRUE(BoxInImageAny(BoxAtDepth(0, 0, 0.7), K_, 800, 600));  // depths 0.2 .. 1.2
  geometry::Box3d shallow = BoxAtDepth(0, 0, 0.55);
  shallow.size_wlh_m = {1.0, 1.0, 0.8};  // depths 0.15 .. 0.95: in front, none beyond 1 m
  EXPECT_FALSE(BoxInImageAny(shallow, K_, 800, 600));
}

TEST_F(BoxInImageTest, OutsideTheImageIsNotVisibleAndEdgesAreStrict) {
  EXPECT_FALSE(BoxInImageAny(BoxAtDepth(100, 0, 10), K_, 800, 600));
  // A box whose right corners project to exactly u = 0: not > 0.
  // u = 400 + 500 * x / z = 0 at x / z = -0.8. Corners at x = c + 0.5, z = 10 +- 0.5.
  geometry::Box3d box = BoxAtDepth(-0.8 * 10.5 - 0.5, 0, 10);
  EXPECT_FALSE(BoxInImageAny(box, K_, 800, 600));
  box.center_m.x() += 1e-6;
  EXPECT_TRUE(BoxInImageAny(box, K_, 800, 600));
}

TEST(VisibleInCameraTest, CarsAheadAndBehindSeenByTheRightCameras) {
  SmallDataset data(2, 0, 5.0);
  const int32_t ahead = data.AddCar({115, 200, 0.8}, {5, 0});
  const int32_t behind = data.AddCar({85, 200, 0.8}, {5, 0});
  const int32_t overhead = data.AddCar({100, 200, 30}, {5, 0});
  ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(data.Write(TestDir()), kVersion));
  auto visible = [&](int32_t instance, const char* camera) {
    return VisibleInCamera(*nusc, nusc->InstanceAnnotations(instance)[0], camera);
  };
  EXPECT_TRUE(visible(ahead, "CAM_FRONT"));
  EXPECT_FALSE(visible(ahead, "CAM_BACK"));
  EXPECT_TRUE(visible(behind, "CAM_BACK"));
  EXPECT_FALSE(visible(behind, "CAM_FRONT"));
  for (const char* camera : kCameraChannels) EXPECT_FALSE(visible(overhead, camera)) << camera;
  EXPECT_FALSE(visible(ahead, "CAM_NOT_THERE"));
}

}  // namespace
}  // namespace bevel::nuscenes
