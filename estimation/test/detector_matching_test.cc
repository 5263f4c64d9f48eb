#include "estimation/detector_matching.h"

#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

nuscenes::ResultBox Box(double x, double y, const std::string& name, double score) {
  nuscenes::ResultBox b;
  b.translation = {x, y, 1.0};
  b.name = name;
  b.score = score;
  return b;
}

TEST(NearestMatchTest, NearestWins) {
  const std::vector<nuscenes::ResultBox> boxes = {
      Box(11.5, 0, "car", 0.9), Box(10.4, 0.3, "car", 0.5), Box(9.0, 0, "car", 0.9)};
  MatchConfig config;
  EXPECT_EQ(NearestMatch(boxes, {10, 0}, config), 1);  // 0.5 m beats 1.0 m and 1.5 m
}

TEST(NearestMatchTest, ThresholdEdgesArePlanarAndInclusive) {
  MatchConfig config;
  config.threshold_m = 2.0;
  std::vector<nuscenes::ResultBox> boxes = {Box(12.0, 0, "car", 0.9)};
  boxes[0].translation[2] = 50;                        // height does not count
  EXPECT_EQ(NearestMatch(boxes, {10, 0}, config), 0);  // exactly 2 m
  boxes[0].translation[0] = 12.001;
  EXPECT_EQ(NearestMatch(boxes, {10, 0}, config), -1);
  config.threshold_m = 5.0;
  EXPECT_EQ(NearestMatch(boxes, {10, 0}, config), 0);
}

TEST(NearestMatchTest, ScoreCutOffAndClassFilter) {
  const std::vector<nuscenes::ResultBox> boxes = {
      Box(10.1, 0, "car", 0.29), Box(10.2, 0, "truck", 0.9), Box(11.0, 0, "car", 0.3)};
  MatchConfig config;
  EXPECT_EQ(NearestMatch(boxes, {10, 0}, config), 2);  // 0.29 < 0.3 and the truck skipped
  config.min_score = 0.31;
  EXPECT_EQ(NearestMatch(boxes, {10, 0}, config), -1);
  config.detection_class = "truck";
  EXPECT_EQ(NearestMatch(boxes, {10, 0}, config), 1);
  EXPECT_EQ(NearestMatch({}, {10, 0}, config), -1);
}

}  // namespace
}  // namespace bevel::estimation
