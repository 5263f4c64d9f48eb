// The paper grade's tracking file and the devkit comparison of a file with its refined copy,
// on the synthetic tiny dataset.
#include <cmath>
#include <cstdlib>
#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/results.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "experiments/devkit_score.h"
#include "experiments/grade_replay.h"
#include "experiments/paper_grade.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::experiments {
namespace {

class GradesTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string dir = absl::StrCat(std::getenv("TEST_TMPDIR"), "/tiny");
    ASSERT_OK(synthetic::GenerateDataset(*synthetic::PresetConfig("tiny", 3), dir).status());
    auto nusc = nuscenes::NuScenes::Load(dir, "v1.0-synthetic-tiny");
    ASSERT_OK(nusc.status());
    nusc_ = nusc->release();
  }
  static std::vector<std::string> AllScenes() {
    std::vector<std::string> names;
    for (const auto& s : nusc_->scenes()) names.push_back(s.name);
    return names;
  }
  static nuscenes::NuScenes* nusc_;
};
nuscenes::NuScenes* GradesTest::nusc_ = nullptr;

TEST_F(GradesTest, PaperGradeIsEveryCarWithItsOwnFiniteDifference) {
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results r,
                       PaperGradeTracks(*nusc_, estimation::NoiseConfig(), 5));
  EXPECT_TRUE(r.tracking);
  EXPECT_THAT(nuscenes::ValidateResults(r, nusc_), ::testing::IsEmpty());
  int64_t cars = 0;
  for (const auto& a : nusc_->sample_annotations())
    cars += nusc_->CategoryNameOf(a) == "vehicle.car";
  EXPECT_EQ(static_cast<int64_t>(r.num_boxes()), cars);
  // Each track's velocity is its own last two boxes' difference over their time; 0 first.
  std::map<std::string, std::pair<double, std::array<double, 3>>> last;
  std::set<double> scores;
  int checked = 0;
  for (const std::string& token : r.samples) {
    const int32_t s = nusc_->FindSample(nuscenes::Token::FromStringOrDie(token));
    const double t = 1e-6 * static_cast<double>(nusc_->samples()[s].timestamp_us);
    for (const nuscenes::ResultBox& b : r.boxes.at(token)) {
      scores.insert(b.score);
      auto it = last.find(b.tracking_id);
      if (it == last.end()) {
        EXPECT_EQ(b.velocity[0], 0.0);
        EXPECT_EQ(b.velocity[1], 0.0);
      } else {
        const double dt = t - it->second.first;
        EXPECT_NEAR(b.velocity[0], (b.translation[0] - it->second.second[0]) / dt, 1e-9);
        EXPECT_NEAR(b.velocity[1], (b.translation[1] - it->second.second[1]) / dt, 1e-9);
        ++checked;
      }
      last[b.tracking_id] = {t, b.translation};
    }
  }
  EXPECT_GT(checked, 50);
  EXPECT_GT(scores.size(), r.num_boxes() / 2);  // distinct scores: the devkit's TP errors need them
  // Deterministic from the seed; another seed draws other boxes.
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results again,
                       PaperGradeTracks(*nusc_, estimation::NoiseConfig(), 5));
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results other,
                       PaperGradeTracks(*nusc_, estimation::NoiseConfig(), 6));
  EXPECT_EQ(*nuscenes::ResultsToJson(again), *nuscenes::ResultsToJson(r));
  EXPECT_NE(*nuscenes::ResultsToJson(other), *nuscenes::ResultsToJson(r));
}

TEST_F(GradesTest, ComparisonPairsTheSameMatchesAndCountsTheRefinedShare) {
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results before,
                       GradeTracks(*nusc_, "paper", synthetic::SyntheticDetectorConfig()));
  // "After": every box given its instance's label velocity (a test may read the truth), and
  // every other box marked refined.
  nuscenes::Results after = before;
  std::map<std::string, std::vector<std::string>> outcomes;
  int64_t marked = 0, boxes = 0;
  for (const std::string& token : after.samples) {
    const int32_t s = nusc_->FindSample(nuscenes::Token::FromStringOrDie(token));
    std::vector<nuscenes::ResultBox>& list = after.boxes[token];
    for (size_t b = 0; b < list.size(); ++b) {
      for (int32_t a : nusc_->SampleAnnotations(s)) {
        const auto& ann = nusc_->sample_annotations()[a];
        if (nusc_->instances()[ann.instance].token.ToString() != list[b].tracking_id) continue;
        const Eigen::Vector3d v = nuscenes::BoxVelocity(*nusc_, a);
        if (v.allFinite()) list[b].velocity = {v.x(), v.y()};
      }
      outcomes[token].push_back(b % 2 == 0 ? "refined" : "short_history");
    }
  }
  const std::vector<std::string> scenes = AllScenes();
  ASSERT_OK_AND_ASSIGN(const DevkitComparison c,
                       CompareWithDevkit(*nusc_, before, after, &outcomes, scenes, "car", {}));
  const nuscenes::ClassDetectionMetrics* cb = c.before.Find("car");
  const nuscenes::ClassDetectionMetrics* ca = c.after.Find("car");
  EXPECT_EQ(cb->matches.size(), ca->matches.size());
  EXPECT_NEAR(ca->tp_errors[nuscenes::kVelErr], 0.0, 1e-9);
  EXPECT_GT(cb->tp_errors[nuscenes::kVelErr], 0.3);
  EXPECT_EQ(cb->ap, ca->ap);  // velocities do not move matches
  EXPECT_GT(c.pairs, 40);
  EXPECT_LT(c.difference_ci.hi, 0.0);
  for (const std::string& token : before.samples) {
    const int32_t s = nusc_->FindSample(nuscenes::Token::FromStringOrDie(token));
    const auto& ego =
        nusc_->ego_poses()[nusc_->sample_data()[nusc_->SampleDataOf(s, "LIDAR_TOP")].ego_pose];
    const auto& list = before.boxes.at(token);
    for (size_t b = 0; b < list.size(); ++b) {
      if (std::hypot(list[b].translation[0] - ego.translation[0],
                     list[b].translation[1] - ego.translation[1]) >= 50) {
        continue;
      }
      ++boxes;
      marked += b % 2 == 0;
    }
  }
  EXPECT_EQ(c.class_boxes, boxes);
  EXPECT_EQ(c.refined_boxes, marked);
  EXPECT_THAT(DevkitComparisonMarkdown({c}), ::testing::HasSubstr("% ("));
  // By true attribute: the pairs counted from the matches themselves, their before errors'
  // means, and the after file's attribute (parked on every car of the first box of a sample,
  // none on the others) called standing there and none elsewhere.
  nuscenes::Results called = after;
  for (auto& [token, list] : called.boxes) {
    for (size_t b = 0; b < list.size(); ++b) {
      if (list[b].name == "car") list[b].attribute_name = b == 0 ? "vehicle.parked" : "";
    }
  }
  ASSERT_OK_AND_ASSIGN(const DevkitComparison by,
                       CompareWithDevkit(*nusc_, before, called, nullptr, scenes, "car", {}));
  std::map<std::string, std::pair<int64_t, double>> expected;  // attribute -> (pairs, error sum)
  std::map<std::string, int64_t> first_box;
  for (const nuscenes::DetectionMatch& m : cb->matches) {
    if (!std::isfinite(m.vel_err_mps)) continue;
    const auto& ann = nusc_->sample_annotations()[m.annotation];
    const std::string truth =
        ann.attributes.empty() ? "" : nusc_->attributes()[ann.attributes[0]].name;
    ++expected[truth].first;
    expected[truth].second += m.vel_err_mps;
    first_box[truth] += m.box_index == 0;
  }
  ASSERT_EQ(by.by_attribute.size(), expected.size());
  int64_t pairs = 0;
  for (const AttributeRow& row : by.by_attribute) {
    ASSERT_TRUE(expected.count(row.attribute)) << row.attribute;
    EXPECT_EQ(row.pairs, expected[row.attribute].first);
    EXPECT_NEAR(row.before_mps, expected[row.attribute].second / row.pairs, 1e-9);
    EXPECT_NEAR(row.after_mps, 0.0, 1e-9);
    EXPECT_EQ(row.called_standing, first_box[row.attribute]);
    EXPECT_EQ(row.called_moving, 0);
    EXPECT_EQ(row.called_none, row.pairs - row.called_standing);
    pairs += row.pairs;
  }
  EXPECT_EQ(pairs, by.pairs);
  EXPECT_THAT(AttributeTableMarkdown({by}), ::testing::HasSubstr("vehicle."));
  // Files that do not hold the same boxes are refused.
  nuscenes::Results fewer = after;
  for (auto& [token, list] : fewer.boxes) {
    if (!list.empty()) {
      list.erase(list.begin());
      break;
    }
  }
  EXPECT_THAT(CompareWithDevkit(*nusc_, before, fewer, nullptr, scenes, "car", {}).status(),
              bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument,
                                       ::testing::HasSubstr("match differently")));
}

TEST_F(GradesTest, BlendWithTrackerMixesOnlyRefinedBoxes) {
  GradeRun run;
  ASSERT_OK_AND_ASSIGN(run.tracks,
                       GradeTracks(*nusc_, "paper", synthetic::SyntheticDetectorConfig()));
  run.refined = run.tracks;
  for (const std::string& token : run.refined.samples) {
    std::vector<nuscenes::ResultBox>& list = run.refined.boxes[token];
    for (size_t b = 0; b < list.size(); ++b) {
      list[b].velocity = {list[b].velocity[0] + 2.0, list[b].velocity[1] - 4.0};
      run.outcomes[token].push_back(b % 2 == 0 ? "refined" : "short_history");
    }
  }
  const nuscenes::Results half = BlendWithTracker(run, 0.25);
  const nuscenes::Results model = BlendWithTracker(run, 0.0);
  const nuscenes::Results own = BlendWithTracker(run, 1.0);
  int checked = 0;
  for (const std::string& token : run.tracks.samples) {
    const auto& t = run.tracks.boxes.at(token);
    for (size_t b = 0; b < t.size(); ++b) {
      const auto& r = run.refined.boxes.at(token)[b];
      EXPECT_EQ(model.boxes.at(token)[b].velocity, r.velocity);
      if (b % 2 == 0) {
        EXPECT_NEAR(half.boxes.at(token)[b].velocity[0], t[b].velocity[0] + 1.5, 1e-9);
        EXPECT_NEAR(half.boxes.at(token)[b].velocity[1], t[b].velocity[1] - 3.0, 1e-9);
        EXPECT_NEAR(own.boxes.at(token)[b].velocity[0], t[b].velocity[0], 1e-9);
        ++checked;
      } else {
        EXPECT_EQ(half.boxes.at(token)[b].velocity, r.velocity);  // not refined: as it was
      }
    }
  }
  EXPECT_GT(checked, 20);
  // Tuned on these scenes, the weight leans to the tracker (the "model" is off by (2, -4) m/s).
  ASSERT_OK_AND_ASSIGN(const double w, TuneTrackerWeight(*nusc_, run, AllScenes()));
  EXPECT_GE(w, 0.5);
  EXPECT_LE(w, 1.0);
}

}  // namespace
}  // namespace bevel::experiments
