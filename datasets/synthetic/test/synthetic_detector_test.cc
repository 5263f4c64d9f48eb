#include "datasets/synthetic/synthetic_detector.h"

#include <cmath>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "gtest/gtest.h"
#include "tools/base/status_matchers.h"

namespace bevel::synthetic {
namespace {

class DetectorTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string dir = absl::StrCat(std::getenv("TEST_TMPDIR"), "/tiny");
    ASSERT_OK(GenerateDataset(*PresetConfig("tiny", 3), dir).status());
    auto nusc = nuscenes::NuScenes::Load(dir, "v1.0-synthetic-tiny");
    ASSERT_OK(nusc.status());
    nusc_ = nusc->release();
  }
  // Only the annotated targets' boxes (no false positive, no confusion).
  static SyntheticDetectorConfig TargetsOnly() {
    SyntheticDetectorConfig c;
    c.set_false_positives_per_sample(0);
    c.set_clutter_false_positives_per_sample(0);
    c.set_class_confusion_probability(0);
    c.set_position_std_per_m(0);
    c.set_occlusion_gain(0);
    return c;
  }
  static nuscenes::NuScenes* nusc_;
};
nuscenes::NuScenes* DetectorTest::nusc_ = nullptr;

TEST_F(DetectorTest, VelocityComesFromItsOwnBoxesNotFromAParameter) {
  // No field of the config sets the velocity's error.
  const auto* d = SyntheticDetectorConfig::descriptor();
  for (int i = 0; i < d->field_count(); ++i) {
    EXPECT_EQ(d->field(i)->name().find("velocity_noise"), std::string::npos);
    EXPECT_EQ(d->field(i)->name().find("velocity_bias"), std::string::npos);
  }
  // The draws do not depend on the spreads, so a noise-free detector and a noisy one see the
  // same offsets; their velocities differ by what the offsets do over the velocity span:
  // std * sqrt(2 (1 - rho^(span / 0.5 s))) / span per axis (the first frame of a track draws
  // both fresh, which the bound allows for).
  SyntheticDetectorConfig exact = TargetsOnly();
  exact.set_position_std_m(0);
  exact.set_yaw_std_rad(0);
  SyntheticDetectorConfig noisy = TargetsOnly();
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results a, SyntheticDetections(*nusc_, exact));
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results b, SyntheticDetections(*nusc_, noisy));
  std::vector<double> dv;
  for (const std::string& token : a.samples) {
    const auto& ba = a.boxes.at(token);
    const auto& bb = b.boxes.at(token);
    ASSERT_EQ(ba.size(), bb.size());
    for (size_t i = 0; i < ba.size(); ++i) {
      dv.push_back(bb[i].velocity[0] - ba[i].velocity[0]);
      dv.push_back(bb[i].velocity[1] - ba[i].velocity[1]);
    }
  }
  ASSERT_GT(dv.size(), 120u);
  double rms = 0;
  for (double x : dv) rms += x * x / dv.size();
  rms = std::sqrt(rms);
  const double span = noisy.velocity_span_s();
  const double expected = noisy.position_std_m() *
                          std::sqrt(2 * (1 - std::pow(noisy.correlation(), span / 0.5))) / span;
  EXPECT_GT(rms, 0.8 * expected);
  EXPECT_LT(rms, 1.4 * expected);
  std::printf("velocity error from the boxes: %.3f m/s rms per axis (offsets alone: %.3f)\n", rms,
              expected);
}

TEST_F(DetectorTest, ScoresFollowTheBoxesQuality) {
  // Boxes farther from their annotation score lower: the rank correlation is clearly negative.
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results r, SyntheticDetections(*nusc_, TargetsOnly()));
  std::vector<std::pair<double, double>> error_score;
  for (const std::string& token : r.samples) {
    const int32_t sample = nusc_->FindSample(*nuscenes::Token::Parse(token));
    for (const nuscenes::ResultBox& box : r.boxes.at(token)) {
      double best = 1e9;
      for (int32_t a : nusc_->SampleAnnotations(sample)) {
        const auto& ann = nusc_->sample_annotations()[a];
        best = std::min(best, std::hypot(box.translation[0] - ann.translation[0],
                                         box.translation[1] - ann.translation[1]));
      }
      error_score.push_back({best, box.score});
    }
  }
  ASSERT_GT(error_score.size(), 60u);
  // Spearman's rho from ranks.
  const size_t n = error_score.size();
  auto ranks = [&](bool by_error) {
    std::vector<size_t> order(n);
    for (size_t i = 0; i < n; ++i) order[i] = i;
    std::sort(order.begin(), order.end(), [&](size_t i, size_t j) {
      return by_error ? error_score[i].first < error_score[j].first
                      : error_score[i].second < error_score[j].second;
    });
    std::vector<double> rank(n);
    for (size_t k = 0; k < n; ++k) rank[order[k]] = static_cast<double>(k);
    return rank;
  };
  const std::vector<double> re = ranks(true), rs = ranks(false);
  double d2 = 0;
  for (size_t i = 0; i < n; ++i) d2 += (re[i] - rs[i]) * (re[i] - rs[i]);
  const double rho = 1 - 6 * d2 / (static_cast<double>(n) * (static_cast<double>(n) * n - 1));
  EXPECT_LT(rho, -0.3);
}

TEST_F(DetectorTest, FalsePositivesOnClutterAndConfusedClasses) {
  SyntheticDetectorConfig c;
  c.set_false_positives_per_sample(0);
  c.set_clutter_false_positives_per_sample(3);
  c.set_class_confusion_probability(0.2);
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results r, SyntheticDetections(*nusc_, c));
  int far_from_annotations = 0, trucks_named = 0, truck_annotations = 0, near = 0;
  double far_score = 0, near_score = 0;
  for (const std::string& token : r.samples) {
    const int32_t sample = nusc_->FindSample(*nuscenes::Token::Parse(token));
    for (const nuscenes::ResultBox& box : r.boxes.at(token)) {
      double best = 1e9;
      std::string category;
      for (int32_t a : nusc_->SampleAnnotations(sample)) {
        const auto& ann = nusc_->sample_annotations()[a];
        const double d = std::hypot(box.translation[0] - ann.translation[0],
                                    box.translation[1] - ann.translation[1]);
        if (d < best) {
          best = d;
          category = nusc_->CategoryNameOf(ann);
        }
      }
      if (best > 3.0) {
        ++far_from_annotations;
        far_score += box.score;
        continue;
      }
      ++near;
      near_score += box.score;
      trucks_named += box.name == "truck" && category == "vehicle.car";
      truck_annotations += category == "vehicle.car";
    }
  }
  EXPECT_GT(far_from_annotations, 20);  // about 3 per sample, on points no annotation explains
  EXPECT_LT(far_score / far_from_annotations, near_score / near);
  // About a fifth of the cars are called trucks.
  EXPECT_GT(trucks_named, 0.1 * truck_annotations);
  EXPECT_LT(trucks_named, 0.3 * truck_annotations);
}

}  // namespace
}  // namespace bevel::synthetic
