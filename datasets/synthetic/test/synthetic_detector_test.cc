#include "datasets/synthetic/synthetic_detector.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/results.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "gtest/gtest.h"

namespace bevel::synthetic {
namespace {

// `c` detecting cars and trucks only, both at a car's errors.
SyntheticDetectorConfig CarsAndTrucks(SyntheticDetectorConfig c) {
  c.clear_classes();
  c.add_classes()->set_detection_name("car");
  c.add_classes()->set_detection_name("truck");
  return c;
}

// Only the annotated cars' and trucks' boxes (no false positive, no confusion, no other class:
// every box is found again by its nearest car or truck).
SyntheticDetectorConfig TargetsOnly() {
  SyntheticDetectorConfig c = CarsAndTrucks(SyntheticDetectorConfig());
  c.set_false_positives_per_sample(0);
  c.set_clutter_false_positives_per_sample(0);
  c.set_class_confusion_probability(0);
  c.set_position_std_per_m(0);
  c.set_occlusion_gain(0);
  return c;
}

class DetectorTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string dir = absl::StrCat(std::getenv("TEST_TMPDIR"), "/tiny");
    ASSERT_OK(GenerateDataset(*PresetConfig("tiny", 3), dir).status());
    auto nusc = nuscenes::NuScenes::Load(dir, "v1.0-synthetic-tiny");
    ASSERT_OK(nusc.status());
    nusc_ = nusc->release();
  }
  static nuscenes::NuScenes* nusc_;
};
nuscenes::NuScenes* DetectorTest::nusc_ = nullptr;

// The tracking output, on scenes longer and busier than tiny's, so that instances live long
// enough for their ids' switches to be counted (over 200 consecutive detections).
class TracksTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string dir = absl::StrCat(std::getenv("TEST_TMPDIR"), "/tracks");
    SyntheticConfig config = *PresetConfig("tiny", 5);
    config.set_keyframes_per_scene(20);
    config.set_min_cars(20);
    config.set_max_cars(24);
    config.mutable_traffic()->set_pedestrians_per_100m(12);  // enough for their statistics
    ASSERT_OK(GenerateDataset(config, dir).status());
    auto nusc = nuscenes::NuScenes::Load(dir, "v1.0-synthetic-tiny");
    ASSERT_OK(nusc.status());
    nusc_ = nusc->release();
  }
  static nuscenes::NuScenes* nusc_;
};
nuscenes::NuScenes* TracksTest::nusc_ = nullptr;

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
  ASSERT_GT(dv.size(), 100u);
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

TEST_F(DetectorTest, TheLidarGradesVelocityIsCloserThanTheDefaultsAndComesFromItsBoxes) {
  // The grade's velocity against the zero-offset detector of the same grade: what its own boxes'
  // offsets do over its span, fitted over velocity_boxes boxes.
  auto rms_against_exact = [&](const std::string& grade) {
    SyntheticDetectorConfig noisy = TargetsOnly();
    noisy.set_grade(grade);
    SyntheticDetectorConfig exact = noisy;
    exact.set_position_std_m(0);
    exact.set_position_std_per_m(0);
    exact.set_yaw_std_rad(0);
    const nuscenes::Results a = *SyntheticDetections(*nusc_, exact);
    const nuscenes::Results b = *SyntheticDetections(*nusc_, noisy);
    double sum = 0;
    int n = 0;
    for (const std::string& token : a.samples) {
      const auto& ba = a.boxes.at(token);
      const auto& bb = b.boxes.at(token);
      EXPECT_EQ(ba.size(), bb.size());
      for (size_t i = 0; i < std::min(ba.size(), bb.size()); ++i) {
        for (int k = 0; k < 2; ++k) {
          sum += std::pow(bb[i].velocity[k] - ba[i].velocity[k], 2);
          ++n;
        }
      }
    }
    return std::sqrt(sum / std::max(n, 1));
  };
  const double lidar = rms_against_exact("lidar");
  const double plain = rms_against_exact("");
  std::printf("velocity error from the boxes, rms per axis: lidar grade %.3f, default %.3f m/s\n",
              lidar, plain);
  EXPECT_GT(lidar, 0.02);  // its own boxes' offsets move it: not the label
  EXPECT_LT(lidar, 0.5 * plain);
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
  ASSERT_GT(error_score.size(), 50u);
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

// The annotation of the box's class of `sample` whose centre is nearest the box's (kNone if
// none), and the distance to it.
std::pair<int32_t, double> NearestAnnotation(const nuscenes::NuScenes& nusc, int32_t sample,
                                             const nuscenes::ResultBox& box) {
  std::pair<int32_t, double> best = {nuscenes::kNone, std::numeric_limits<double>::infinity()};
  for (int32_t a : nusc.SampleAnnotations(sample)) {
    const auto& ann = nusc.sample_annotations()[a];
    if (nuscenes::DetectionNameOf(nusc.CategoryNameOf(ann)) != box.name) continue;
    const double d = std::hypot(box.translation[0] - ann.translation[0],
                                box.translation[1] - ann.translation[1]);
    if (d < best.second) best = {a, d};
  }
  return best;
}

// Each annotated instance's track ids, one per detection in time order, found through the
// annotation nearest each box (a detector with small, annotation-free offsets: TargetsOnly).
std::map<int32_t, std::vector<std::string>> IdsOfInstances(const nuscenes::NuScenes& nusc,
                                                           const nuscenes::Results& tracks) {
  std::map<int32_t, std::vector<std::string>> out;
  for (const std::string& token : tracks.samples) {
    const int32_t sample = nusc.FindSample(*nuscenes::Token::Parse(token));
    for (const nuscenes::ResultBox& box : tracks.boxes.at(token)) {
      const auto [a, d] = NearestAnnotation(nusc, sample, box);
      EXPECT_NE(a, nuscenes::kNone);
      EXPECT_LT(d, 1.5) << "a box too far from every annotation to say whose it is";
      if (a == nuscenes::kNone) continue;
      out[nusc.sample_annotations()[a].instance].push_back(box.tracking_id);
    }
  }
  return out;
}

void ExpectSameBoxes(const nuscenes::Results& detections, const nuscenes::Results& tracks) {
  EXPECT_FALSE(detections.tracking);
  EXPECT_TRUE(tracks.tracking);
  EXPECT_EQ(tracks.meta_json, detections.meta_json);
  ASSERT_EQ(tracks.samples, detections.samples);
  for (const std::string& token : detections.samples) {
    const auto& d = detections.boxes.at(token);
    const auto& t = tracks.boxes.at(token);
    ASSERT_EQ(t.size(), d.size()) << token;
    for (size_t i = 0; i < d.size(); ++i) {
      SCOPED_TRACE(absl::StrCat(token, " box ", i));
      EXPECT_EQ(t[i].sample_token, d[i].sample_token);
      EXPECT_EQ(t[i].translation, d[i].translation);
      EXPECT_EQ(t[i].size_wlh, d[i].size_wlh);
      EXPECT_EQ(t[i].rotation, d[i].rotation);
      EXPECT_EQ(t[i].velocity, d[i].velocity);
      EXPECT_EQ(t[i].name, d[i].name);
      EXPECT_EQ(t[i].score, d[i].score);
      EXPECT_EQ(t[i].attribute_name, "");
      EXPECT_FALSE(d[i].attribute_name.empty());
      EXPECT_FALSE(t[i].tracking_id.empty());
      EXPECT_TRUE(d[i].tracking_id.empty());
    }
  }
}

TEST_F(TracksTest, TracksAreTheDetectionsBoxes) {
  // The switches draw from a stream of their own: whatever their probability, the boxes are
  // SyntheticDetections' (a shared stream would move every draw after the first switch).
  for (const SyntheticDetectorConfig& base : {SyntheticDetectorConfig(), TargetsOnly()}) {
    ASSERT_OK_AND_ASSIGN(const nuscenes::Results detections, SyntheticDetections(*nusc_, base));
    ASSERT_GT(detections.num_boxes(), 200u);
    for (double p : {0.0, 0.02, 0.5, 1.0}) {
      SCOPED_TRACE(absl::StrCat("id_switch_probability ", p));
      SyntheticDetectorConfig c = base;
      c.set_id_switch_probability(p);
      ASSERT_OK_AND_ASSIGN(const nuscenes::Results tracks, SyntheticTracks(*nusc_, c));
      ExpectSameBoxes(detections, tracks);
      // And the detections themselves do not see the probability.
      ASSERT_OK_AND_ASSIGN(const nuscenes::Results again, SyntheticDetections(*nusc_, c));
      ASSERT_OK_AND_ASSIGN(const std::string a, nuscenes::ResultsToJson(again));
      ASSERT_OK_AND_ASSIGN(const std::string b, nuscenes::ResultsToJson(detections));
      EXPECT_EQ(a, b);
    }
  }
}

TEST_F(TracksTest, TracksAreAValidTrackingFileThatRoundTrips) {
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results tracks,
                       SyntheticTracks(*nusc_, SyntheticDetectorConfig()));
  std::vector<std::string> warnings;
  EXPECT_THAT(nuscenes::ValidateResults(tracks, nusc_, nullptr, &warnings), ::testing::IsEmpty());
  EXPECT_THAT(warnings, ::testing::IsEmpty());
  for (const auto& [token, boxes] : tracks.boxes) {
    for (const nuscenes::ResultBox& b : boxes) {
      EXPECT_THAT(nuscenes::TrackingClasses(), ::testing::Contains(b.name));
      EXPECT_THAT((std::set<std::string>{"car", "truck", "pedestrian", "bus", "motorcycle",
                                         "bicycle", "trailer"}),
                  ::testing::Contains(b.name));
    }
  }
  const std::string path = absl::StrCat(std::getenv("TEST_TMPDIR"), "/tracks.json");
  ASSERT_OK(nuscenes::WriteResults(path, tracks));
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results read, nuscenes::ReadResults(path, &warnings));
  EXPECT_THAT(warnings, ::testing::IsEmpty());
  EXPECT_TRUE(read.tracking);
  EXPECT_EQ(read.meta_json, tracks.meta_json);
  ASSERT_EQ(read.samples, tracks.samples);
  for (const std::string& token : tracks.samples) {
    const auto& w = tracks.boxes.at(token);
    const auto& r = read.boxes.at(token);
    ASSERT_EQ(r.size(), w.size()) << token;
    for (size_t i = 0; i < w.size(); ++i) {
      SCOPED_TRACE(absl::StrCat(token, " box ", i));
      EXPECT_EQ(r[i].sample_token, w[i].sample_token);
      EXPECT_EQ(r[i].translation, w[i].translation);
      EXPECT_EQ(r[i].size_wlh, w[i].size_wlh);
      EXPECT_EQ(r[i].rotation, w[i].rotation);
      EXPECT_EQ(r[i].velocity, w[i].velocity);
      EXPECT_EQ(r[i].name, w[i].name);
      EXPECT_EQ(r[i].score, w[i].score);
      EXPECT_EQ(r[i].attribute_name, w[i].attribute_name);
      EXPECT_EQ(r[i].tracking_id, w[i].tracking_id);
    }
  }
  EXPECT_THAT(nuscenes::ValidateResults(read, nusc_), ::testing::IsEmpty());
}

TEST_F(TracksTest, WithoutSwitchesEachInstanceKeepsOneIdForLife) {
  SyntheticDetectorConfig c = TargetsOnly();
  c.set_id_switch_probability(0);
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results tracks, SyntheticTracks(*nusc_, c));
  const auto ids = IdsOfInstances(*nusc_, tracks);
  std::map<std::string, std::set<int32_t>> instances_of_id;
  int long_lived = 0;
  for (const auto& [instance, list] : ids) {
    EXPECT_EQ(std::set<std::string>(list.begin(), list.end()).size(), 1u)
        << "instance " << instance << " changed id";
    long_lived += list.size() >= 4;
    for (const std::string& id : list) instances_of_id[id].insert(instance);
  }
  EXPECT_GT(ids.size(), 15u);
  EXPECT_GT(long_lived, 12);
  // Different instances, different ids.
  EXPECT_EQ(instances_of_id.size(), ids.size());
  for (const auto& [id, instances] : instances_of_id) {
    EXPECT_EQ(instances.size(), 1u) << "id " << id << " is shared";
  }
}

TEST_F(TracksTest, SwitchRateIsTheSwitchProbability) {
  for (double p : {0.0, 0.1, 0.5, 1.0}) {
    SCOPED_TRACE(absl::StrCat("id_switch_probability ", p));
    SyntheticDetectorConfig c = TargetsOnly();
    c.set_id_switch_probability(p);
    ASSERT_OK_AND_ASSIGN(const nuscenes::Results tracks, SyntheticTracks(*nusc_, c));
    // Consecutive detections of one instance, and how many of them changed id.
    int transitions = 0, switches = 0;
    std::map<std::string, int32_t> instance_of_id;
    for (const auto& [instance, list] : IdsOfInstances(*nusc_, tracks)) {
      for (size_t k = 0; k < list.size(); ++k) {
        // An id belongs to one instance, and an instance that left an id never returns to it:
        // a switch is always to a fresh id.
        const bool new_id = k == 0 || list[k] != list[k - 1];
        if (new_id) {
          EXPECT_TRUE(instance_of_id.emplace(list[k], instance).second)
              << "id " << list[k] << " used again";
        }
        if (k > 0) {
          ++transitions;
          switches += new_id;
        }
      }
    }
    ASSERT_GT(transitions, 150);
    // Within 4 standard deviations of the binomial (exact at 0 and 1).
    const double bound = 4 * std::sqrt(p * (1 - p) / transitions);
    EXPECT_NEAR(static_cast<double>(switches) / transitions, p, bound)
        << switches << " switches in " << transitions << " transitions";
    std::printf("id_switch_probability %.2f: %d switches in %d transitions\n", p, switches,
                transitions);
  }
}

TEST_F(TracksTest, EveryFalsePositiveHasAnIdOfItsOwn) {
  // Every target missed: what is left is false positives, on clutter and near the ego.
  SyntheticDetectorConfig only_false = SyntheticDetectorConfig();
  only_false.set_miss_probability(1);
  only_false.set_id_switch_probability(0);
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results tracks, SyntheticTracks(*nusc_, only_false));
  std::set<std::string> ids;
  for (const auto& [token, boxes] : tracks.boxes) {
    for (const nuscenes::ResultBox& b : boxes) ids.insert(b.tracking_id);
  }
  EXPECT_GT(tracks.num_boxes(), 80u);  // about 3.5 a keyframe over 40
  EXPECT_EQ(ids.size(), tracks.num_boxes());
  // With targets and false positives together: no id twice in a keyframe, none in two scenes.
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results mixed,
                       SyntheticTracks(*nusc_, SyntheticDetectorConfig()));
  std::map<std::string, std::set<int32_t>> scenes_of_id;
  for (const std::string& token : mixed.samples) {
    const int32_t sample = nusc_->FindSample(*nuscenes::Token::Parse(token));
    std::set<std::string> here;
    for (const nuscenes::ResultBox& b : mixed.boxes.at(token)) {
      EXPECT_TRUE(here.insert(b.tracking_id).second) << "id " << b.tracking_id << " twice";
      scenes_of_id[b.tracking_id].insert(nusc_->samples()[sample].scene);
    }
  }
  for (const auto& [id, scenes] : scenes_of_id) EXPECT_EQ(scenes.size(), 1u) << "id " << id;
}

TEST_F(TracksTest, TracksAreDeterministicFromTheSeed) {
  SyntheticDetectorConfig c;
  c.set_id_switch_probability(0.3);
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results a, SyntheticTracks(*nusc_, c));
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results b, SyntheticTracks(*nusc_, c));
  EXPECT_EQ(*nuscenes::ResultsToJson(a), *nuscenes::ResultsToJson(b));
  c.set_seed(c.seed() + 1);
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results other, SyntheticTracks(*nusc_, c));
  EXPECT_NE(*nuscenes::ResultsToJson(a), *nuscenes::ResultsToJson(other));
}

// Every field of two boxes, tracking id included.
void ExpectSameBox(const nuscenes::ResultBox& a, const nuscenes::ResultBox& b) {
  EXPECT_EQ(a.translation, b.translation);
  EXPECT_EQ(a.size_wlh, b.size_wlh);
  EXPECT_EQ(a.rotation, b.rotation);
  EXPECT_EQ(a.velocity, b.velocity);
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.score, b.score);
  EXPECT_EQ(a.attribute_name, b.attribute_name);
  EXPECT_EQ(a.tracking_id, b.tracking_id);
}

TEST_F(TracksTest, AddingAClassLeavesTheOtherBoxesAndIdsAsTheyWere) {
  // The pedestrians, buses, cycles, trailers, construction vehicles, barriers and cones draw
  // from streams of their own and come last in each keyframe: without them, every car, truck
  // and false-positive box (and its track id) is the same.
  for (const std::string grade : {"", "lidar", "camera"}) {
    SCOPED_TRACE(absl::StrCat("grade '", grade, "'"));
    SyntheticDetectorConfig all;
    all.set_grade(grade);
    for (const bool tracking : {false, true}) {
      auto run = [&](const SyntheticDetectorConfig& c) {
        return tracking ? SyntheticTracks(*nusc_, c) : SyntheticDetections(*nusc_, c);
      };
      ASSERT_OK_AND_ASSIGN(const nuscenes::Results with, run(all));
      ASSERT_OK_AND_ASSIGN(const nuscenes::Results without, run(CarsAndTrucks(all)));
      ASSERT_EQ(with.samples, without.samples);
      std::map<std::string, int> added;
      for (const std::string& token : with.samples) {
        const auto& w = with.boxes.at(token);
        const auto& o = without.boxes.at(token);
        ASSERT_GE(w.size(), o.size());
        for (size_t i = 0; i < o.size(); ++i) ExpectSameBox(w[i], o[i]);
        for (size_t i = o.size(); i < w.size(); ++i) ++added[w[i].name];
      }
      EXPECT_GT(added["pedestrian"], 40);
      EXPECT_GT(added["bus"] + added["motorcycle"] + added["bicycle"], 10);
      // Nothing else, but a bus, a trailer or a construction vehicle taken for a truck; the
      // devkit tracks no construction vehicle, barrier or cone.
      std::set<std::string> others{"pedestrian", "bus",   "motorcycle",
                                   "bicycle",    "truck", "trailer"};
      if (!tracking) others.insert({"construction_vehicle", "barrier", "traffic_cone"});
      for (const auto& [name, n] : added) EXPECT_THAT(others, ::testing::Contains(name));
    }
  }
}

// Per detected class: the annotations with enough points to count as unoccluded and alone, their
// normalized centre errors against the nearest box of their class (in units of the std the
// config gives them), and how many of them no box found.
struct ClassErrorStats {
  int seen = 0, missed = 0;
  std::vector<double> abs_z;  // |error| / std, per axis
  double miss_rate() const { return static_cast<double>(missed) / std::max(seen, 1); }
  // The median |z|: 0.6745 for a unit normal, robust to a neighbour's box taken for its own.
  double median_abs_z() {
    std::sort(abs_z.begin(), abs_z.end());
    return abs_z.empty() ? 0 : abs_z[abs_z.size() / 2];
  }
};

ClassErrorStats MeasureClass(const nuscenes::NuScenes& nusc, const nuscenes::Results& r,
                             const SyntheticDetectorConfig& c, const DetectedClass& cls) {
  ClassErrorStats out;
  for (const std::string& token : r.samples) {
    const int32_t sample = nusc.FindSample(*nuscenes::Token::Parse(token));
    const auto& ego =
        nusc.ego_poses()[nusc.sample_data()[nusc.SampleDataOf(sample, "LIDAR_TOP")].ego_pose];
    for (int32_t a : nusc.SampleAnnotations(sample)) {
      const auto& ann = nusc.sample_annotations()[a];
      if (nuscenes::DetectionNameOf(nusc.CategoryNameOf(ann)) != cls.detection_name()) continue;
      if (ann.num_lidar_pts * cls.points_scale() < c.occlusion_points()) continue;
      // Alone: no other target of its class within 1.5 m whose box could be taken for its own.
      bool crowded = false;
      for (int32_t o : nusc.SampleAnnotations(sample)) {
        const auto& other = nusc.sample_annotations()[o];
        crowded |= o != a && nusc.CategoryNameOf(other) == nusc.CategoryNameOf(ann) &&
                   std::hypot(other.translation[0] - ann.translation[0],
                              other.translation[1] - ann.translation[1]) < 1.5;
      }
      if (crowded) continue;
      ++out.seen;
      const double range = std::hypot(ann.translation[0] - ego.translation[0],
                                      ann.translation[1] - ego.translation[1]);
      const double std =
          (c.position_std_m() + c.position_std_per_m() * range) * cls.position_std_scale();
      // Within 4 std (a box of its own is farther once in 3,000): a neighbour's box is not
      // taken for its own.
      double best = 4 * std;
      const nuscenes::ResultBox* found = nullptr;
      for (const nuscenes::ResultBox& b : r.boxes.at(token)) {
        const double d = std::hypot(b.translation[0] - ann.translation[0],
                                    b.translation[1] - ann.translation[1]);
        if (b.name == cls.detection_name() && d < best) {
          best = d;
          found = &b;
        }
      }
      if (found == nullptr) {
        ++out.missed;
        continue;
      }
      for (int k = 0; k < 2; ++k) {
        out.abs_z.push_back(std::abs(found->translation[k] - ann.translation[k]) / std);
      }
    }
  }
  return out;
}

TEST_F(TracksTest, EachClassHasTheErrorsItsScalesGive) {
  // Offsets of a unit-variance process times each class's std, and the miss probability times
  // its miss_scale, for the annotations the detector sees as unoccluded.
  SyntheticDetectorConfig c = TargetsOnly();
  c.clear_classes();  // the default ones, the pedestrian among them
  c.set_grade("lidar");
  c.set_position_std_per_m(0.003);
  c.set_miss_probability(0.2);
  c.set_correlation(0);       // independent offsets from one keyframe to the next
  c.set_occlusion_points(6);  // most targets unoccluded, the statistics on many
  ASSERT_OK(ResolveDetectorConfig(&c));
  ASSERT_OK_AND_ASSIGN(const nuscenes::Results r, SyntheticDetections(*nusc_, c));
  EXPECT_THAT(nuscenes::ValidateResults(r, nusc_), ::testing::IsEmpty());
  for (const DetectedClass& cls : c.classes()) {
    SCOPED_TRACE(cls.detection_name());
    ClassErrorStats stats = MeasureClass(*nusc_, r, c, cls);
    const double median = stats.median_abs_z();
    std::printf("%s: %d unoccluded, miss rate %.3f (expected %.3f), median |z| %.3f (0.674)\n",
                cls.detection_name().c_str(), stats.seen, stats.miss_rate(),
                c.miss_probability() * cls.miss_scale(), median);
    // The tiny world has too few trucks, buses and cycles for the statistics.
    if (cls.detection_name() != "car" && cls.detection_name() != "pedestrian") continue;
    ASSERT_GT(stats.seen, 150);
    const double p = c.miss_probability() * cls.miss_scale();
    EXPECT_NEAR(stats.miss_rate(), p, 4 * std::sqrt(p * (1 - p) / stats.seen));
    // Within 4 standard errors of the sample median (1 / (2 f(m) sqrt(n)), f(m) = 0.636 for
    // the half-normal at its median).
    const double se = 1 / (2 * 0.636 * std::sqrt(static_cast<double>(stats.abs_z.size())));
    EXPECT_NEAR(median, 0.6745, 4 * se);
  }
  // The pedestrian's own: a larger error against its size, a worse heading, its attributes.
  ASSERT_OK_AND_ASSIGN(const SyntheticDetectorConfig lidar, DetectorGradePreset("lidar"));
  const DetectedClass* pedestrian = nullptr;
  for (const DetectedClass& cls : lidar.classes()) {
    if (cls.detection_name() == "pedestrian") pedestrian = &cls;
  }
  ASSERT_NE(pedestrian, nullptr);
  EXPECT_GT(pedestrian->position_std_scale() / 0.73, 1.0 / 4.6);  // per metre of length
  EXPECT_GT(pedestrian->yaw_std_scale(), 1);
  EXPECT_GT(pedestrian->miss_scale(), 1);
  std::set<std::string> attributes;
  for (const auto& [token, boxes] : r.boxes) {
    for (const nuscenes::ResultBox& b : boxes) {
      if (b.name != "pedestrian") continue;
      attributes.insert(b.attribute_name);
      const double speed = std::hypot(b.velocity[0], b.velocity[1]);
      EXPECT_EQ(b.attribute_name, speed > 0.5 ? "pedestrian.moving" : "pedestrian.standing");
    }
  }
  EXPECT_EQ(attributes, (std::set<std::string>{"pedestrian.moving", "pedestrian.standing"}));
}

TEST_F(TracksTest, ConfigOutOfRangeNamesTheField) {
  EXPECT_OK(ValidateDetectorConfig(SyntheticDetectorConfig()));
  EXPECT_EQ(SyntheticDetectorConfig().id_switch_probability(), 0.02);
  for (double bad : {-0.1, 1.5, std::nan("")}) {
    SyntheticDetectorConfig c;
    c.set_id_switch_probability(bad);
    const auto field = ::testing::HasSubstr("SyntheticDetectorConfig.id_switch_probability");
    EXPECT_THAT(ValidateDetectorConfig(c),
                bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument, field));
    EXPECT_THAT(SyntheticTracks(*nusc_, c),
                bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument, field));
    EXPECT_THAT(SyntheticDetections(*nusc_, c),
                bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument, field));
  }
  // The detector's other numbers too.
  SyntheticDetectorConfig c;
  c.set_miss_probability(2);
  EXPECT_THAT(ValidateDetectorConfig(c),
              bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument,
                                       ::testing::HasSubstr("miss_probability")));
  c = SyntheticDetectorConfig();
  c.set_velocity_span_s(0);
  EXPECT_THAT(ValidateDetectorConfig(c),
              bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument,
                                       ::testing::HasSubstr("velocity_span_s")));
}

}  // namespace
}  // namespace bevel::synthetic

namespace bevel::synthetic {
namespace {

TEST(DetectorGradeTest, GradePresetsTheFieldsTheConfigLeavesUnset) {
  SyntheticDetectorConfig c;
  c.set_grade("lidar");
  c.set_miss_probability(0.5);
  ASSERT_OK(ResolveDetectorConfig(&c));
  EXPECT_EQ(c.miss_probability(), 0.5);  // set: it wins
  ASSERT_OK_AND_ASSIGN(const SyntheticDetectorConfig lidar, DetectorGradePreset("lidar"));
  EXPECT_EQ(c.position_std_m(), lidar.position_std_m());
  EXPECT_EQ(c.velocity_boxes(), lidar.velocity_boxes());
  EXPECT_GT(lidar.velocity_boxes(), 2);
  EXPECT_TRUE(c.has_correlation());  // every field set once resolved
  // Idempotent.
  SyntheticDetectorConfig again = c;
  ASSERT_OK(ResolveDetectorConfig(&again));
  EXPECT_EQ(again.SerializeAsString(), c.SerializeAsString());
  // The camera grade is the worse one.
  ASSERT_OK_AND_ASSIGN(const SyntheticDetectorConfig camera, DetectorGradePreset("camera"));
  EXPECT_GT(camera.position_std_m(), lidar.position_std_m());
  EXPECT_GT(camera.miss_probability(), lidar.miss_probability());
  // No grade: the fields as given, defaults filled.
  SyntheticDetectorConfig plain;
  ASSERT_OK(ResolveDetectorConfig(&plain));
  EXPECT_EQ(plain.position_std_m(), SyntheticDetectorConfig().position_std_m());
  SyntheticDetectorConfig bad;
  bad.set_grade("radar");
  EXPECT_THAT(ResolveDetectorConfig(&bad),
              bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument,
                                       ::testing::HasSubstr("SyntheticDetectorConfig.grade")));
  // The classes: the defaults when none is listed, each entry checked.
  std::vector<std::string> names;
  for (const DetectedClass& cls : plain.classes()) names.push_back(cls.detection_name());
  // Every devkit detection class, cars and trucks first (they keep the seed's stream).
  EXPECT_THAT(names,
              ::testing::ElementsAre("car", "truck", "pedestrian", "bus", "motorcycle", "bicycle",
                                     "trailer", "construction_vehicle", "barrier", "traffic_cone"));
  EXPECT_EQ(c.classes_size(), plain.classes_size());
  SyntheticDetectorConfig cars_only;
  cars_only.add_classes()->set_detection_name("car");
  ASSERT_OK(ResolveDetectorConfig(&cars_only));
  EXPECT_EQ(cars_only.classes_size(), 1);
  EXPECT_TRUE(cars_only.classes(0).has_miss_scale());
  for (const auto& [name, scale, field] :
       {std::tuple{"horse", 1.0, "classes[1].detection_name"},
        std::tuple{"car", 1.0, "classes[1].detection_name: 'car' is listed twice"},
        std::tuple{"bus", -1.0, "classes[1].miss_scale"},
        std::tuple{"bus", std::nan(""), "classes[1].miss_scale"}}) {
    bad = SyntheticDetectorConfig();
    bad.add_classes()->set_detection_name("car");
    DetectedClass* k = bad.add_classes();
    k->set_detection_name(name);
    k->set_miss_scale(scale);
    EXPECT_THAT(
        ResolveDetectorConfig(&bad),
        bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr(field)));
  }
  bad = SyntheticDetectorConfig();
  bad.set_velocity_boxes(1);
  EXPECT_THAT(ResolveDetectorConfig(&bad),
              bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument,
                                       ::testing::HasSubstr("velocity_boxes")));
}

}  // namespace
}  // namespace bevel::synthetic
