// Known answers for the detection metrics: perfect boxes, a known shift, a known velocity,
// yaw or size error, the AP of a known precision-recall curve worked by hand, the devkit's tie
// breaking, its filters (range, points, bicycle racks), its NaN classes and NDS.
#include "datasets/nuscenes/detection_eval.h"

#include <cmath>
#include <cstdlib>
#include <functional>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "base/test_dir.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/test/perfect_results.h"
#include "datasets/nuscenes/test/small_dataset.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace bevel::nuscenes {
namespace {

using ::testing::HasSubstr;
using testing::kVersion;
using testing::SmallDataset;

class DetectionEvalTest : public ::testing::Test {
 protected:
  // Writes and loads data_ after `add` put its objects in.
  void Load() {
    ASSERT_OK_AND_ASSIGN(nusc_, NuScenes::Load(data_.Write(TestDir()), kVersion));
    ASSERT_OK_AND_ASSIGN(config_, DetectionEvalConfigNamed("detection_cvpr_2019"));
  }
  // Every annotation of a detection class as a prediction (testing::PerfectResults).
  Results Perfect(const std::function<bool(int32_t, ResultBox*)>& edit = nullptr) const {
    return testing::PerfectResults(*nusc_, edit);
  }
  DetectionMetrics Eval(const Results& r) const {
    absl::StatusOr<DetectionMetrics> m = EvaluateDetections(*nusc_, r, {"scene-0061"}, config_);
    EXPECT_OK(m.status());
    return m.ok() ? *m : DetectionMetrics{};
  }
  const ClassDetectionMetrics& Car(const DetectionMetrics& m) const { return *m.Find("car"); }

  SmallDataset data_{6, 0, 5.0};
  std::unique_ptr<NuScenes> nusc_;
  DetectionEvalConfig config_;
};

TEST_F(DetectionEvalTest, PerfectBoxesHaveApOneAndNoError) {
  data_.AddCar({110, 201, 0.8}, {8, 1});
  data_.AddCar({95, 190, 0.8}, {-3, 2});
  Load();
  const DetectionMetrics m = Eval(Perfect());
  const ClassDetectionMetrics& car = Car(m);
  EXPECT_EQ(car.num_gt, 12);
  EXPECT_EQ(car.num_predictions, 12);
  for (double ap : car.ap) EXPECT_NEAR(ap, 1.0, 1e-12);
  for (double e : car.tp_errors) EXPECT_NEAR(e, 0.0, 1e-9);
  // The nine classes without annotations: AP 0, errors 1 (NaN where the devkit has none).
  const ClassDetectionMetrics& bus = *m.Find("bus");
  EXPECT_EQ(bus.mean_ap, 0.0);
  EXPECT_EQ(bus.tp_errors[0], 1.0);
  EXPECT_TRUE(std::isnan(m.Find("traffic_cone")->tp_errors[kVelErr]));
  EXPECT_TRUE(std::isnan(m.Find("barrier")->tp_errors[kVelErr]));
  EXPECT_FALSE(std::isnan(m.Find("barrier")->tp_errors[2]));
  EXPECT_NEAR(m.mean_ap, 0.1, 1e-12);
  // mAVE over the eight classes with an AVE: car 0, seven 1.
  EXPECT_NEAR(m.tp_errors[kVelErr], 7.0 / 8.0, 1e-12);
  EXPECT_NEAR(m.tp_errors[0], 9.0 / 10.0, 1e-12);
  double score_sum = 0;
  for (int t = 0; t < kNumTpMetrics; ++t) score_sum += std::max(0.0, 1 - m.tp_errors[t]);
  EXPECT_NEAR(m.nd_score, (5 * 0.1 + score_sum) / 10, 1e-12);
  EXPECT_EQ(car.matches.size(), 12u);
}

TEST_F(DetectionEvalTest, ShiftOfOneMetreGivesAteOneAndStrictThresholds) {
  data_.AddCar({110, 201, 0.8}, {8, 1});
  Load();
  const DetectionMetrics m = Eval(Perfect([](int32_t, ResultBox* b) {
    b->translation[0] += 1.0;
    return true;
  }));
  const ClassDetectionMetrics& car = Car(m);
  // Matched only when the distance is strictly below the threshold: not at 0.5 m nor at 1 m.
  EXPECT_EQ(car.ap[0], 0.0);
  EXPECT_EQ(car.ap[1], 0.0);
  EXPECT_NEAR(car.ap[2], 1.0, 1e-12);
  EXPECT_NEAR(car.ap[3], 1.0, 1e-12);
  EXPECT_NEAR(car.tp_errors[0], 1.0, 1e-12);
  EXPECT_NEAR(car.tp_errors[kVelErr], 0.0, 1e-9);
}

TEST_F(DetectionEvalTest, VelocityYawSizeAndAttributeErrors) {
  data_.AddCar({110, 201, 0.8}, {8, 1});
  Load();
  const DetectionMetrics m = Eval(Perfect([](int32_t, ResultBox* b) {
    b->velocity[0] += 0.3;
    b->velocity[1] -= 0.4;
    const double yaw =
        std::atan2(2 * (b->rotation[0] * b->rotation[3]), 1 - 2 * b->rotation[3] * b->rotation[3]);
    b->rotation = geometry::QuaternionFromYaw(yaw + 0.2);
    b->size_wlh[1] *= 2;  // IoU 1/2
    b->attribute_name = "vehicle.parked";
    return true;
  }));
  const ClassDetectionMetrics& car = Car(m);
  EXPECT_NEAR(car.tp_errors[0], 0.0, 1e-9);
  EXPECT_NEAR(car.tp_errors[1], 0.5, 1e-12);
  EXPECT_NEAR(car.tp_errors[2], 0.2, 1e-9);
  EXPECT_NEAR(car.tp_errors[kVelErr], 0.5, 1e-9);
  EXPECT_NEAR(car.tp_errors[4], 1.0, 1e-12);
  for (const DetectionMatch& match : car.matches) EXPECT_NEAR(match.vel_err_mps, 0.5, 1e-9);
}

TEST_F(DetectionEvalTest, BarrierYawHasPeriodPiAndConesHaveNoOrientation) {
  data_.AddCar({110, 201, 0.3}, {0, 0}, {}, "movable_object.barrier");
  data_.AddCar({112, 199, 0.3}, {0, 0}, {}, "movable_object.trafficcone");
  Load();
  const DetectionMetrics m = Eval(Perfect([](int32_t, ResultBox* b) {
    b->rotation = geometry::QuaternionFromYaw(M_PI + (b->name == "traffic_cone" ? 0.5 : 0.0));
    return true;
  }));
  EXPECT_NEAR(m.Find("barrier")->tp_errors[2], 0.0, 1e-9);
  EXPECT_NEAR(m.Find("barrier")->mean_ap, 1.0, 1e-12);
  EXPECT_TRUE(std::isnan(m.Find("traffic_cone")->tp_errors[2]));
  EXPECT_NEAR(m.Find("traffic_cone")->tp_errors[0], 0.0, 1e-9);
}

// One annotation per sample; the precision-recall curve worked by hand.
TEST_F(DetectionEvalTest, HigherScoredFalsePositiveHalvesPrecision) {
  data_.AddCar({110, 201, 0.8}, {0, 0}, {0});
  Load();
  // Sample 0: the true box at score 0.5 and a false one 10 m away at 0.8.
  Results r = Perfect([](int32_t, ResultBox* b) {
    b->score = 0.5;
    return true;
  });
  ResultBox fp = r.boxes[r.samples[0]][0];
  fp.translation[0] += 10;
  fp.score = 0.8;
  r.boxes[r.samples[0]].push_back(fp);
  const DetectionMetrics m = Eval(r);
  const ClassDetectionMetrics& car = Car(m);
  // Recall [0, 1], precision [0, 0.5]: precision 0.5 r, AP = mean over r = 0.11..1 of
  // max(0, 0.5 r - 0.1) / 0.9 = (0.005 * (21 + ... + 100) - 0.1 * 80) / 90 / 0.9 = 0.2.
  for (double ap : car.ap) EXPECT_NEAR(ap, 0.2, 1e-12);
  EXPECT_NEAR(car.tp_errors[0], 0.0, 1e-9);
}

TEST_F(DetectionEvalTest, TiesGoToTheLaterBoxInFileOrder) {
  data_.AddCar({110, 201, 0.8}, {0, 0}, {0});
  Load();
  for (bool shifted_last : {true, false}) {
    Results r = Perfect();
    std::vector<ResultBox>& boxes = r.boxes[r.samples[0]];
    ResultBox shifted = boxes[0];
    shifted.translation[1] += 1.5;
    if (shifted_last) {
      boxes.push_back(shifted);
    } else {
      boxes.insert(boxes.begin(), shifted);
    }
    const DetectionMetrics m = Eval(r);
    const ClassDetectionMetrics& car = Car(m);
    // Both score 0.9: the later one matches first and takes the annotation.
    EXPECT_NEAR(car.tp_errors[0], shifted_last ? 1.5 : 0.0, 1e-9) << shifted_last;
  }
}

TEST_F(DetectionEvalTest, RecallBelowMinimumGivesErrorsOne) {
  for (int i = 0; i < 10; ++i) data_.AddCar({105.0 + 3 * i, 195, 0.8}, {0, 0}, {0});
  Load();
  bool first = true;
  const DetectionMetrics m = Eval(Perfect([&](int32_t, ResultBox*) {
    const bool keep = first;
    first = false;
    return keep;
  }));
  const ClassDetectionMetrics& car = Car(m);
  // Recall reaches 0.1 only: no operating point above min_recall.
  for (double ap : car.ap) EXPECT_EQ(ap, 0.0);
  for (double e : car.tp_errors) EXPECT_EQ(e, 1.0);
}

TEST_F(DetectionEvalTest, RangePointsAndBicycleRackFilters) {
  data_.AddCar({149.0, 200, 0.8}, {0, 0}, {0});  // 49 m from the ego at (100, 200)
  data_.AddCar({151.0, 200, 0.8}, {0, 0}, {0});  // beyond 50 m: not scored
  // An annotation without points is not scored either.
  const int32_t hidden = data_.builder.AddInstance("vehicle.car");
  geometry::Box3d box;
  box.center_m = {120, 210, 0.8};
  box.size_wlh_m = {1.9, 4.5, 1.6};
  data_.builder.AddAnnotation(hidden, data_.samples[0], box, 1, {"vehicle.parked"}, 0);
  // A bicycle in a rack is not scored; one outside it is.
  const int32_t rack = data_.builder.AddInstance("static_object.bicycle_rack");
  box.center_m = {110, 190, 0.5};
  box.size_wlh_m = {2, 6, 1.2};
  data_.builder.AddAnnotation(rack, data_.samples[0], box, 4, {}, 30);
  data_.AddCar({110, 190.5, 0.5}, {0, 0}, {0}, "vehicle.bicycle");
  data_.AddCar({110, 180, 0.5}, {0, 0}, {0}, "vehicle.bicycle");
  Load();
  const DetectionMetrics m = Eval(Perfect());
  EXPECT_EQ(Car(m).num_gt, 1);
  EXPECT_EQ(Car(m).num_predictions, 2);  // the hidden one is predicted, and a false positive
  EXPECT_EQ(m.Find("bicycle")->num_gt, 1);
  EXPECT_EQ(m.Find("bicycle")->num_predictions, 1);
  EXPECT_NEAR(m.Find("bicycle")->mean_ap, 1.0, 1e-12);
}

TEST_F(DetectionEvalTest, TrackingFileHasAttributeErrorOne) {
  data_.AddCar({110, 201, 0.8}, {8, 1});
  Load();
  Results r = Perfect([](int32_t a, ResultBox* b) {
    b->attribute_name.clear();
    b->tracking_id = absl::StrCat(a);
    return true;
  });
  r.tracking = true;
  const DetectionMetrics m = Eval(r);
  EXPECT_TRUE(m.tracking_input);
  EXPECT_NEAR(Car(m).tp_errors[4], 1.0, 1e-12);
  EXPECT_NEAR(Car(m).tp_errors[kVelErr], 0.0, 1e-9);
  EXPECT_THAT(MetricsMarkdown(m, config_), HasSubstr("tracking file"));
}

TEST_F(DetectionEvalTest, SamplesMustMatchTheSplit) {
  data_.AddCar({110, 201, 0.8}, {8, 1});
  Load();
  Results r = Perfect();
  const std::string dropped = r.samples.back();
  r.samples.pop_back();
  r.boxes.erase(dropped);
  absl::StatusOr<DetectionMetrics> m = EvaluateDetections(*nusc_, r, {"scene-0061"}, config_);
  EXPECT_THAT(m.status().message(), HasSubstr("1 missing (first " + dropped));
  EXPECT_THAT(EvaluateDetections(*nusc_, r, {"scene-9999"}, config_).status().message(),
              HasSubstr("scene-9999"));
  EXPECT_THAT(DetectionEvalConfigNamed("detection_2077").status().message(),
              HasSubstr("detection_cvpr_2019"));
}

TEST_F(DetectionEvalTest, SummaryJsonHasTheDevkitsLayout) {
  data_.AddCar({110, 201, 0.8}, {8, 1});
  Load();
  const DetectionMetrics m = Eval(Perfect());
  ASSERT_OK_AND_ASSIGN(const std::string text, MetricsSummaryJson(m, config_, testing::kLidarMeta));
  const nlohmann::json j = nlohmann::json::parse(text);
  for (const char* key : {"label_aps", "mean_dist_aps", "mean_ap", "label_tp_errors", "tp_errors",
                          "tp_scores", "nd_score", "eval_time", "cfg", "meta"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_NEAR(j["label_aps"]["car"]["2.0"].get<double>(), 1.0, 1e-12);
  EXPECT_TRUE(j["label_aps"]["car"].contains("0.5"));
  EXPECT_TRUE(j["label_tp_errors"]["traffic_cone"]["vel_err"].is_null());
  EXPECT_EQ(j["cfg"]["class_range"]["pedestrian"].get<int>(), 40);
  EXPECT_EQ(j["cfg"]["dist_ths"].size(), 4u);
  EXPECT_TRUE(j["meta"]["use_lidar"].get<bool>());
  EXPECT_NEAR(j["nd_score"].get<double>(), m.nd_score, 1e-15);
}

TEST_F(DetectionEvalTest, TheDatarootsSplitFileWinsOverTheOfficialSplit) {
  data_.AddCar({110, 201, 0.8}, {8, 1});
  Load();
  // The official mini_val needs a mini version, as the devkit asserts.
  EXPECT_THAT(EvalSplitScenes(*nusc_, "mini_val").status().message(),
              HasSubstr("not compatible with version v1.0-handmade"));
  ASSERT_OK(WriteFileAtomically(absl::StrCat(TestDir(), "/", kVersion, "/splits.textproto"),
                                "splits { name: 'mini_val' scenes: 'scene-0061' }\n"));
  ASSERT_OK_AND_ASSIGN(std::vector<std::string> own, EvalSplitScenes(*nusc_, "mini_val"));
  EXPECT_EQ(own, std::vector<std::string>{"scene-0061"});
  EXPECT_THAT(EvalSplitScenes(*nusc_, "holdout").status().message(), HasSubstr("mini_val"));
}

}  // namespace
}  // namespace bevel::nuscenes

namespace bevel::nuscenes {
namespace {

TEST_F(DetectionEvalTest, PredictionsWithZeroPointsAreDroppedAsTheDevkitDoes) {
  data_.AddCar({110, 201, 0.8}, {8, 1});
  Load();
  // num_pts 0 drops a prediction (filter_eval_boxes); a given positive count keeps it.
  const DetectionMetrics m = Eval(Perfect([](int32_t a, ResultBox* b) {
    b->num_pts = a % 2 == 0 ? 0 : 12;
    return true;
  }));
  int zero = 0;
  for (size_t a = 0; a < nusc_->sample_annotations().size(); ++a) zero += a % 2 == 0;
  EXPECT_EQ(Car(m).num_gt, 6);
  EXPECT_EQ(Car(m).num_predictions, 6 - zero);
  // The field survives a write and a read.
  Results r = Perfect([](int32_t, ResultBox* b) {
    b->num_pts = 0;
    return true;
  });
  const std::string path = absl::StrCat(TestDir(), "/num_pts.json");
  ASSERT_OK(WriteResults(path, r));
  ASSERT_OK_AND_ASSIGN(const Results back, ReadResults(path));
  EXPECT_EQ(back.boxes.at(back.samples[0])[0].num_pts, 0);
  const DetectionMetrics none = Eval(back);
  EXPECT_EQ(Car(none).num_predictions, 0);
}

}  // namespace
}  // namespace bevel::nuscenes
