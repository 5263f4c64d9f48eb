// ClassifyTrack on tracks with known motion: parked cars under detector-like centre noise are
// static, moving and leave-and-return ones dynamic, short or non-finite ones undecided; the
// attribute of each state is the devkit's for the class.
#include "estimation/static_tracks.h"

#include <random>

#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

// n centres 0.5 s apart moving at speed_mps along x, with Gaussian noise of sigma_m per axis.
std::vector<Eigen::Vector2d> Track(int n, double speed_mps, double sigma_m, std::mt19937* rng) {
  std::normal_distribution<double> noise(0.0, sigma_m);
  std::vector<Eigen::Vector2d> out;
  for (int k = 0; k < n; ++k) {
    out.emplace_back(100.0 + 0.5 * k * speed_mps + noise(*rng), -20.0 + noise(*rng));
  }
  return out;
}

TEST(StaticTracksTest, ParkedTracksUnderNoiseAreStaticAndMovingOnesDynamic) {
  std::mt19937 rng(5);
  const StaticTrackConfig config;
  int parked_static = 0, moving_dynamic = 0;
  constexpr int kDraws = 400;
  for (int d = 0; d < kDraws; ++d) {
    // Centre noise 0.2 m: the displacement of two 3-box means has sigma 0.16 m per axis, so
    // 1 m is 6 sigma away; the spread's 1.5 m more still.
    parked_static += ClassifyTrack(Track(10, 0.0, 0.2, &rng), config) == MotionState::kStatic;
    // 1 m/s for 4.5 s: 4.5 m between the ends' means.
    moving_dynamic += ClassifyTrack(Track(10, 1.0, 0.2, &rng), config) == MotionState::kDynamic;
  }
  EXPECT_EQ(parked_static, kDraws);
  EXPECT_EQ(moving_dynamic, kDraws);
}

TEST(StaticTracksTest, TheThresholdsAreStrictAndALeaveAndReturnIsDynamic) {
  StaticTrackConfig config;
  config.end_boxes = 1;
  // Ends exactly max_displacement_m apart: not static.
  std::vector<Eigen::Vector2d> track = {{0, 0}, {0.5, 0}, {0.5, 0}, {1.0, 0}};
  EXPECT_EQ(ClassifyTrack(track, config), MotionState::kDynamic);
  track.back().x() = 0.999;
  EXPECT_EQ(ClassifyTrack(track, config), MotionState::kStatic);
  // Out 3 m and back: the ends agree, the spread does not.
  const std::vector<Eigen::Vector2d> out_and_back = {{0, 0}, {1.5, 0}, {3, 0}, {1.5, 0}, {0, 0}};
  EXPECT_EQ(ClassifyTrack(out_and_back, config), MotionState::kDynamic);
  config.max_spread_m = 3.5;  // the median is (1.5, 0): every centre within 1.5 m
  EXPECT_EQ(ClassifyTrack(out_and_back, config), MotionState::kStatic);
}

TEST(StaticTracksTest, ShortOrNonFiniteTracksAreUndecided) {
  const StaticTrackConfig config;
  std::vector<Eigen::Vector2d> track = {{0, 0}, {0, 0}, {0, 0}};
  EXPECT_EQ(ClassifyTrack(track, config), MotionState::kUndecided);
  track.emplace_back(0, 0);
  EXPECT_EQ(ClassifyTrack(track, config), MotionState::kStatic);
  track[2].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(ClassifyTrack(track, config), MotionState::kUndecided);
  EXPECT_EQ(ClassifyTrack({}, config), MotionState::kUndecided);
  // One box has no displacement, whatever min_boxes says.
  StaticTrackConfig any;
  any.min_boxes = 0;
  EXPECT_EQ(ClassifyTrack({{1, 2}}, any), MotionState::kUndecided);
  EXPECT_EQ(ClassifyTrack({{1, 2}, {1, 2}}, any), MotionState::kStatic);
  EXPECT_STREQ(MotionStateName(MotionState::kStatic), "static");
  EXPECT_STREQ(MotionStateName(MotionState::kDynamic), "dynamic");
  EXPECT_STREQ(MotionStateName(MotionState::kUndecided), "undecided");
}

TEST(StaticTracksTest, EachStateHasTheClassesAttribute) {
  EXPECT_EQ(AttributeOfState("car", MotionState::kStatic), "vehicle.parked");
  EXPECT_EQ(AttributeOfState("trailer", MotionState::kDynamic), "vehicle.moving");
  EXPECT_EQ(AttributeOfState("pedestrian", MotionState::kStatic), "pedestrian.standing");
  EXPECT_EQ(AttributeOfState("pedestrian", MotionState::kDynamic), "pedestrian.moving");
  EXPECT_EQ(AttributeOfState("bicycle", MotionState::kStatic), "cycle.without_rider");
  EXPECT_EQ(AttributeOfState("motorcycle", MotionState::kDynamic), "cycle.with_rider");
  EXPECT_EQ(AttributeOfState("barrier", MotionState::kStatic), "");
  EXPECT_EQ(AttributeOfState("car", MotionState::kUndecided), "");
}

}  // namespace
}  // namespace bevel::estimation
