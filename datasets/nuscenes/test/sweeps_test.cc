#include "datasets/nuscenes/sweeps.h"

#include <cmath>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "base/test_dir.h"
#include "datasets/nuscenes/test/small_dataset.h"
#include "gtest/gtest.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;
using testing::kVersion;
using testing::SmallDataset;

// The lidar's calibration in SmallDataset: yaw -90 degrees, so the ego's +x is the sensor's +y.
Eigen::Vector3d SensorFromEgoVector(const Eigen::Vector3d& v_ego) {
  return Eigen::Vector3d(-v_ego.y(), v_ego.x(), v_ego.z());
}

TEST(SweepsTest, SceneStartGivesFewerSweepsWithDevkitTransformsAndLags) {
  SmallDataset data(6, 1, 5.0);
  const std::string dir = data.Write(TestDir());
  ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(dir, kVersion));
  // Keyframe 2: K2, S, K1, S, K0, then the scene starts: 5 sweeps of the 10 asked for.
  ASSERT_OK_AND_ASSIGN(PointCloud cloud, AccumulateSweeps(*nusc, data.samples[2]));
  ASSERT_EQ(cloud.size(), 5u * 2u);  // each sweep keeps 2 of its 3 points
  ASSERT_EQ(cloud.time_lag_s.size(), cloud.size());
  const int64_t ref_us = testing::kStartUs + 2 * testing::kKeyframeStepUs;
  for (int j = 0; j < 5; ++j) {
    // Sweeps come newest first; lidar_sample_data index 4 - j, tagged in intensity.
    const int32_t sd = data.lidar_sample_data[4 - j];
    const int64_t sweep_us = nusc->sample_data()[sd].timestamp_us;
    EXPECT_EQ(cloud.time_lag_s[2 * j], static_cast<float>(1e-6 * static_cast<double>(ref_us) -
                                                          1e-6 * static_cast<double>(sweep_us)));
    EXPECT_NEAR(cloud.time_lag_s[2 * j], 0.25 * j, 1e-6);
    EXPECT_EQ(cloud.intensity(2 * j), static_cast<float>(4 - j));
    EXPECT_EQ(cloud.intensity(2 * j + 1), 200.f);
    // The ego moved 5 m/s * lag along +x since the sweep; the point's sensor frame moved too.
    const Eigen::Vector3d shift = SensorFromEgoVector(Eigen::Vector3d(-5.0 * 0.25 * j, 0, 0));
    EXPECT_NEAR(cloud.x(2 * j), 10.0 + shift.x(), 2e-5);
    EXPECT_NEAR(cloud.y(2 * j), 0.0 + shift.y(), 2e-5);
    EXPECT_NEAR(cloud.z(2 * j), -1.0 + shift.z(), 2e-5);
    EXPECT_NEAR(cloud.x(2 * j + 1), -3.0 + shift.x(), 2e-5);
    EXPECT_NEAR(cloud.y(2 * j + 1), 4.0 + shift.y(), 2e-5);
  }
}

TEST(SweepsTest, EgoFrameOutputIsTheSensorOutputMovedByTheCalibration) {
  SmallDataset data(4, 2, 7.0, "scene-0061", 0.6);
  const std::string dir = data.Write(TestDir());
  ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(dir, kVersion));
  SweepOptions options;
  options.nsweeps = 5;
  ASSERT_OK_AND_ASSIGN(PointCloud sensor, AccumulateSweeps(*nusc, data.samples[3], options));
  options.frame = SweepFrame::kReferenceEgo;
  ASSERT_OK_AND_ASSIGN(PointCloud ego, AccumulateSweeps(*nusc, data.samples[3], options));
  ASSERT_EQ(sensor.size(), 10u);
  ASSERT_EQ(ego.size(), sensor.size());
  const int32_t ref = nusc->SampleDataOf(data.samples[3], "LIDAR_TOP");
  const geometry::RigidTransform T_ego_from_sensor = EgoFromSensor(*nusc, nusc->sample_data()[ref]);
  for (size_t i = 0; i < ego.size(); ++i) {
    const Eigen::Vector3d expected =
        T_ego_from_sensor * Eigen::Vector3d(sensor.x(i), sensor.y(i), sensor.z(i));
    EXPECT_NEAR(ego.x(i), expected.x(), 1e-5);
    EXPECT_NEAR(ego.y(i), expected.y(), 1e-5);
    EXPECT_NEAR(ego.z(i), expected.z(), 1e-5);
    EXPECT_EQ(ego.time_lag_s[i], sensor.time_lag_s[i]);
  }
  // Each sweep's point (10, 0, -1) is fixed to the sensor of its own time, so after ego-motion
  // compensation the copies trail behind along the ego's path by the distance it drove.
  const Eigen::Vector3d newest(ego.x(0), ego.y(0), ego.z(0));
  const Eigen::Vector3d oldest(ego.x(8), ego.y(8), ego.z(8));
  EXPECT_NEAR((newest - oldest).norm(), 7.0 * 4 * (0.5 / 3), 1e-4);
}

TEST(SweepsTest, RemoveCloseIsASquareWithStrictEdges) {
  SmallDataset data(2, 0, 0.0);
  data.lidar_points[0] = {
      1.0f,    0.5f,   0, 1, 0,  // |x| == 1: kept
      -0.999f, 0.999f, 0, 2, 0,  // inside the square: dropped
      0.5f,    -1.0f,  0, 3, 0,  // |y| == 1: kept
      0.99f,   5.0f,   0, 4, 0,  // in the x band only: kept
      0.0f,    0.0f,   9, 5, 0,  // at the sensor, any height: dropped
      1.01f,   1.01f,  0, 6, 0,  // just outside both: kept
  };
  const std::string dir = data.Write(TestDir());
  ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(dir, kVersion));
  SweepOptions options;
  options.nsweeps = 1;
  ASSERT_OK_AND_ASSIGN(PointCloud cloud, AccumulateSweeps(*nusc, data.samples[0], options));
  std::vector<float> kept;
  for (size_t i = 0; i < cloud.size(); ++i) kept.push_back(cloud.intensity(i));
  EXPECT_EQ(kept, (std::vector<float>{1, 3, 4, 6}));
  // One sweep in its own frame: unchanged coordinates.
  EXPECT_EQ(cloud.x(0), 1.0f);
  EXPECT_EQ(cloud.y(0), 0.5f);
  EXPECT_EQ(cloud.time_lag_s[0], 0.0f);
}

TEST(SweepsTest, BrokenPointFilesNameTheFile) {
  SmallDataset data(3, 1, 5.0);
  const std::string dir = data.Write(TestDir());
  const std::string sweep_file =
      absl::StrCat(dir, "/", data.builder.tables().sample_data[data.lidar_sample_data[1]].filename);
  ASSERT_OK(WriteFileAtomically(sweep_file, std::string(47, '\0')));
  ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(dir, kVersion));
  EXPECT_THAT(AccumulateSweeps(*nusc, data.samples[1]),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr(sweep_file)));
  ASSERT_EQ(std::remove(sweep_file.c_str()), 0);
  EXPECT_THAT(AccumulateSweeps(*nusc, data.samples[1]),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr(sweep_file)));
  // Keyframe 0 does not reach that sweep.
  EXPECT_OK(AccumulateSweeps(*nusc, data.samples[0]).status());
  SweepOptions none;
  none.nsweeps = 0;
  EXPECT_THAT(AccumulateSweeps(*nusc, data.samples[0], none),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("nsweeps")));
}

}  // namespace
}  // namespace bevel::nuscenes
