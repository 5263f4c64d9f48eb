#include "datasets/synthetic/generator.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <set>
#include <thread>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "base/textproto.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/point_cloud.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/splits.h"
#include "datasets/nuscenes/test/perfect_results.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/presets.h"
#include "datasets/synthetic/world.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::synthetic {
namespace {

namespace fs = std::filesystem;
using ::bevel::testing::StatusIs;

std::string TmpDir(const std::string& name) {
  return absl::StrCat(std::getenv("TEST_TMPDIR"), "/", name);
}

SyntheticConfig Tiny(int threads = 2) {
  SyntheticConfig config = *PresetConfig("tiny", 7);
  config.set_num_threads(threads);
  return config;
}

// The tiny preset with more vehicles and pedestrians, the bench's class mix and more buses, so
// that its two scenes hold every class near the ego.
SyntheticConfig EveryClass() {
  SyntheticConfig config = Tiny();
  config.set_min_cars(24);
  config.set_max_cars(30);
  config.mutable_traffic()->set_pedestrians_per_100m(6);
  *config.mutable_classes() = PresetConfig("bench", 7)->classes();
  config.set_truck_fraction(0.2);
  config.mutable_classes()->set_bus_fraction(0.3);
  config.mutable_classes()->set_construction_fraction(0.1);
  config.mutable_classes()->set_trailer_fraction(1);
  config.mutable_classes()->set_parked_trailer_fraction(0.1);
  config.mutable_classes()->set_work_zone_fraction(1);
  config.mutable_classes()->set_sitting_fraction(0.5);
  return config;
}

// Every file under `root`, relative path -> contents.
std::map<std::string, std::string> Files(const std::string& root) {
  std::map<std::string, std::string> out;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (!entry.is_regular_file()) continue;
    out[fs::relative(entry.path(), root).string()] = *ReadFileToString(entry.path().string());
  }
  return out;
}

// The simulated truth of an annotated agent.
geometry::Box3d TruthAt(const std::vector<World>& worlds, const AgentRef& agent, double t_s) {
  const World& w = worlds[agent.scene];
  return agent.kind == AgentKind::kVehicle ? w.vehicles[agent.index].BoxAt(t_s)
                                           : w.pedestrians[agent.index].BoxAt(t_s);
}
Eigen::Vector2d TrueVelocityAt(const std::vector<World>& worlds, const AgentRef& agent,
                               double t_s) {
  const World& w = worlds[agent.scene];
  return agent.kind == AgentKind::kVehicle ? w.vehicles[agent.index].VelocityAt(t_s)
                                           : w.pedestrians[agent.index].VelocityAt(t_s);
}

// A dataset of a config, generated once for the test suite.
template <SyntheticConfig (*kConfig)(), const char* kName>
class DatasetTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(TmpDir(kName));
    auto report = GenerateDataset(kConfig(), *dir_);
    ASSERT_OK(report.status());
    report_ = new GenerationReport(*std::move(report));
    auto nusc = nuscenes::NuScenes::Load(*dir_, "v1.0-synthetic-tiny");
    ASSERT_OK(nusc.status());
    nusc_ = nusc->release();
  }
  static inline std::string* dir_ = nullptr;
  static inline GenerationReport* report_ = nullptr;
  static inline nuscenes::NuScenes* nusc_ = nullptr;
};
SyntheticConfig TinyOnTwoThreads() { return Tiny(); }
constexpr char kTiny[] = "tiny", kEveryClass[] = "every_class";
using TinyDatasetTest = DatasetTest<TinyOnTwoThreads, kTiny>;
using EveryClassDatasetTest = DatasetTest<EveryClass, kEveryClass>;

TEST_F(TinyDatasetTest, TheReaderLoadsEveryTableAndPointFile) {
  const nuscenes::NuScenes& n = *nusc_;
  ASSERT_EQ(n.scenes().size(), 2u);
  EXPECT_EQ(n.scenes()[0].name, "synthetic-tiny-0001");
  EXPECT_EQ(n.samples().size(), 16u);
  EXPECT_EQ(static_cast<int64_t>(n.sample_annotations().size()), report_->annotations);
  EXPECT_GT(report_->annotations, 40);
  EXPECT_EQ(n.maps().size(), 1u);
  // One sample_data and one ego_pose per sweep; 7 intervals of 10 sweeps plus the first, and
  // the six cameras at keyframes.
  int lidar = 0;
  for (const nuscenes::SampleData& sd : n.sample_data()) {
    if (n.SensorOf(sd).channel != "LIDAR_TOP") continue;
    ++lidar;
    ASSERT_OK_AND_ASSIGN(nuscenes::PointCloud cloud, nuscenes::ReadPcdBin(n.PathOf(sd)));
    EXPECT_GT(cloud.size(), 20000u);
    EXPECT_LT(cloud.size(), 45000u);
  }
  // About 7 intervals of 10 sweeps plus the first per scene; keyframe jitter and lost sweeps
  // move the count a little.
  EXPECT_GE(lidar, 2 * 66);
  EXPECT_LE(lidar, 2 * 76);
  EXPECT_EQ(n.sample_data().size(), lidar + 2u * 6 * 8);
  EXPECT_EQ(n.ego_poses().size(), n.sample_data().size());
  // Scene names and the version cannot be taken for real nuScenes.
  EXPECT_EQ(nuscenes::OfficialSplitOf(n.scenes()[0].name), "");
}

TEST_F(TinyDatasetTest, BoxVelocityMatchesTheSimulatedTruth) {
  // The devkit's label is a chord: the displacement between the neighbouring annotations over
  // their time difference, which is the mean velocity over [t1, t2]. It differs from the true
  // velocity at t by at most a_max * max(t - t1, t2 - t), a_max being the largest acceleration
  // (speed changes and turning) on [t1, t2]. That bound is the tolerance; the chord itself must
  // match the simulated positions to rounding.
  const nuscenes::NuScenes& n = *nusc_;
  const SyntheticConfig config = Tiny();
  std::vector<World> worlds;
  for (int s = 0; s < config.num_scenes(); ++s) worlds.push_back(MakeWorld(config, s));
  int checked = 0, nan = 0;
  std::vector<double> errors;
  int pedestrians_checked = 0;
  for (size_t i = 0; i < n.instances().size(); ++i) {
    const AgentRef& agent = report_->instance_agent[i];
    const int64_t t0_us = n.samples()[n.SceneSamples(agent.scene)[0]].timestamp_us;
    auto time_of = [&](int32_t a) {
      return 1e-6 * static_cast<double>(n.samples()[n.sample_annotations()[a].sample].timestamp_us -
                                        t0_us);
    };
    for (int32_t a : n.InstanceAnnotations(static_cast<int32_t>(i))) {
      const nuscenes::SampleAnnotation& ann = n.sample_annotations()[a];
      const Eigen::Vector3d label = nuscenes::BoxVelocity(n, a);
      const int32_t first = ann.prev != nuscenes::kNone ? ann.prev : a;
      const int32_t last = ann.next != nuscenes::kNone ? ann.next : a;
      const double t = time_of(a), t1 = time_of(first), t2 = time_of(last);
      if (!label.allFinite()) {
        ++nan;
        // Only where the devkit says so: no neighbour, or a gap too long.
        EXPECT_TRUE(first == last || t2 - t1 > (first != a && last != a ? 3.0 : 1.5));
        continue;
      }
      // Labels carry an annotator's jitter: the chord of the labels is the true chord plus
      // the difference of two jitters over the time between.
      const Eigen::Vector3d true_chord =
          (TruthAt(worlds, agent, t2).center_m - TruthAt(worlds, agent, t1).center_m) / (t2 - t1);
      const LabelConfig& jitter = config.labels();
      const double tol_xy = 5 * std::sqrt(2.0) * jitter.center_jitter_m() / (t2 - t1) + 1e-6;
      const double tol_z = 5 * std::sqrt(2.0) * jitter.height_jitter_m() / (t2 - t1) + 1e-6;
      EXPECT_NEAR(label.x(), true_chord.x(), tol_xy);
      EXPECT_NEAR(label.y(), true_chord.y(), tol_xy);
      EXPECT_NEAR(label.z(), true_chord.z(), tol_z);
      double a_max = 0;
      for (double s = t1; s < t2; s += 0.01) {
        a_max = std::max(
            a_max,
            (TrueVelocityAt(worlds, agent, s + 0.01) - TrueVelocityAt(worlds, agent, s)).norm() /
                0.01);
      }
      const double err = (label.head<2>() - TrueVelocityAt(worlds, agent, t)).norm();
      EXPECT_LE(err, a_max * std::max(t - t1, t2 - t) + tol_xy * std::sqrt(2.0) + 0.01)
          << n.CategoryNameOf(ann) << " at t=" << t;
      errors.push_back(err);
      ++checked;
      pedestrians_checked += agent.kind == AgentKind::kPedestrian;
    }
  }
  EXPECT_GT(checked, 40);
  EXPECT_GT(pedestrians_checked, 5);
  std::sort(errors.begin(), errors.end());
  std::printf("box_velocity vs true velocity: %d labels, median %.3f m/s, max %.3f m/s; %d NaN\n",
              checked, errors[errors.size() / 2], errors.back(), nan);
}

double Std(const std::vector<double>& x) {
  double mean = 0, m2 = 0;
  for (double v : x) mean += v / x.size();
  for (double v : x) m2 += (v - mean) * (v - mean) / (x.size() - 1);
  return std::sqrt(m2);
}

TEST_F(TinyDatasetTest, LabelJitterHasTheConfiguredSpread) {
  // Each annotation is the simulated box plus an annotator's error: centre offsets and yaw
  // differences have the configured standard deviations (about 200 draws each: the estimate is
  // within 20 % with room to spare).
  const nuscenes::NuScenes& n = *nusc_;
  const SyntheticConfig config = Tiny();
  std::vector<World> worlds;
  for (int s = 0; s < config.num_scenes(); ++s) worlds.push_back(MakeWorld(config, s));
  std::vector<double> dxy, dz, dyaw_deg;
  for (size_t i = 0; i < n.instances().size(); ++i) {
    const AgentRef& agent = report_->instance_agent[i];
    const int64_t t0_us = n.samples()[n.SceneSamples(agent.scene)[0]].timestamp_us;
    for (int32_t a : n.InstanceAnnotations(static_cast<int32_t>(i))) {
      const nuscenes::SampleAnnotation& ann = n.sample_annotations()[a];
      const double t = 1e-6 * static_cast<double>(n.samples()[ann.sample].timestamp_us - t0_us);
      const geometry::Box3d truth = TruthAt(worlds, agent, t);
      dxy.push_back(ann.translation[0] - truth.center_m.x());
      dxy.push_back(ann.translation[1] - truth.center_m.y());
      dz.push_back(ann.translation[2] - truth.center_m.z());
      dyaw_deg.push_back(geometry::WrapToPi(geometry::YawOf(ann.rotation) - truth.yaw_rad()) * 180 /
                         M_PI);
    }
  }
  ASSERT_GT(dxy.size(), 150u);
  const LabelConfig& c = config.labels();
  EXPECT_NEAR(Std(dxy), c.center_jitter_m(), 0.2 * c.center_jitter_m());
  // z also moves with the instance's height jitter (half the height's relative change).
  EXPECT_GT(Std(dz), 0.8 * c.height_jitter_m());
  EXPECT_LT(Std(dz), 1.2 * std::hypot(c.height_jitter_m(), 0.5 * 1.7 * c.size_jitter()));
  EXPECT_NEAR(Std(dyaw_deg), c.yaw_jitter_deg(), 0.2 * c.yaw_jitter_deg());
  std::printf("label jitter: centre %.3f m, height %.3f m, yaw %.2f deg (%zu annotations)\n",
              Std(dxy), Std(dz), Std(dyaw_deg), dz.size());
}

TEST_F(TinyDatasetTest, TimestampsHaveTheConfiguredJitter) {
  // LIDAR_TOP sweeps come every 50 ms with the configured jitter (a lost sweep leaves a 100 ms
  // gap); keyframe intervals vary around 0.5 s, and so does the number of sweeps between them.
  const nuscenes::NuScenes& n = *nusc_;
  const SyntheticConfig tiny = Tiny();
  const TimingConfig& c = tiny.timing();
  std::vector<double> period_error_us, keyframe_gap_s;
  std::set<int> sweeps_between;
  for (int32_t scene = 0; scene < static_cast<int32_t>(n.scenes().size()); ++scene) {
    std::vector<std::pair<int64_t, bool>> lidar;  // timestamp, keyframe
    for (int32_t sample : n.SceneSamples(scene)) {
      for (size_t i = 0; i < n.sample_data().size(); ++i) {
        const nuscenes::SampleData& sd = n.sample_data()[i];
        if (sd.sample == sample && n.SensorOf(sd).channel == "LIDAR_TOP") {
          lidar.push_back({sd.timestamp_us, sd.is_key_frame});
        }
      }
    }
    std::sort(lidar.begin(), lidar.end());
    int64_t last_key = -1;
    int since_key = 0;
    for (size_t i = 0; i < lidar.size(); ++i) {
      if (i > 0) {
        const int64_t dt = lidar[i].first - lidar[i - 1].first;
        ASSERT_GT(dt, 25'000);
        ASSERT_LT(dt, 160'000);
        if (dt < 75'000) period_error_us.push_back(static_cast<double>(dt - 50'000));
      }
      if (lidar[i].second) {
        if (last_key >= 0) {
          keyframe_gap_s.push_back(1e-6 * static_cast<double>(lidar[i].first - last_key));
          sweeps_between.insert(since_key);
        }
        last_key = lidar[i].first;
        since_key = 0;
      } else {
        ++since_key;
      }
    }
  }
  ASSERT_GT(period_error_us.size(), 100u);
  EXPECT_NEAR(Std(period_error_us), c.sweep_period_jitter_us(), 0.2 * c.sweep_period_jitter_us());
  ASSERT_EQ(keyframe_gap_s.size(), 14u);
  double mean_gap = 0;
  for (double g : keyframe_gap_s) mean_gap += g / keyframe_gap_s.size();
  EXPECT_NEAR(mean_gap, 0.5, 0.03);
  EXPECT_GT(Std(keyframe_gap_s), 0.3 * c.keyframe_jitter_s());
  EXPECT_LT(Std(keyframe_gap_s), 3.0 * c.keyframe_jitter_s() + 0.01);
  EXPECT_GT(sweeps_between.size(), 1u) << "the number of sweeps between keyframes never varies";
}

TEST_F(TinyDatasetTest, NumLidarPointsCountsPointsInTheBox) {
  // num_lidar_pts is the devkit's count: keyframe points inside the annotation box, here
  // recounted independently through the reader's box transforms (float rounding may move a
  // point on a face across it).
  const nuscenes::NuScenes& n = *nusc_;
  int compared = 0;
  for (int32_t sample : {n.SceneSamples(0)[3], n.SceneSamples(1)[6]}) {
    const int32_t sd = n.SampleDataOf(sample, "LIDAR_TOP");
    const nuscenes::SampleData& lidar = n.sample_data()[sd];
    ASSERT_OK_AND_ASSIGN(nuscenes::PointCloud cloud, nuscenes::ReadPcdBin(n.PathOf(lidar)));
    for (int32_t a : n.SampleAnnotations(sample)) {
      const nuscenes::SampleAnnotation& ann = n.sample_annotations()[a];
      const geometry::Box3d box = nuscenes::BoxToSensor(
          nuscenes::BoxToEgo(nuscenes::GlobalBox(ann), n.ego_poses()[lidar.ego_pose]),
          n.calibrated_sensors()[lidar.calibrated_sensor]);
      const geometry::RigidTransform T_box_from_sensor = box.pose().inverse();
      int inside = 0;
      for (size_t i = 0; i < cloud.size(); ++i) {
        const Eigen::Vector3d q =
            T_box_from_sensor * Eigen::Vector3d(cloud.x(i), cloud.y(i), cloud.z(i));
        inside += std::abs(q.x()) <= 0.5 * box.size_wlh_m[1] &&
                  std::abs(q.y()) <= 0.5 * box.size_wlh_m[0] &&
                  std::abs(q.z()) <= 0.5 * box.size_wlh_m[2];
      }
      EXPECT_GE(ann.num_lidar_pts, 1);
      EXPECT_NEAR(inside, ann.num_lidar_pts, 2) << ann.token.ToString();
      ++compared;
    }
  }
  EXPECT_GT(compared, 5);
}

TEST_F(TinyDatasetTest, WindowsInTrainAndVal) {
  nuscenes::WindowConfig config;
  config.set_split_file("splits.textproto");
  ASSERT_OK(nuscenes::ResolveWindowConfig(&config));
  ASSERT_OK_AND_ASSIGN(nuscenes::WindowIndex index, nuscenes::BuildWindows(*nusc_, config));
  ASSERT_EQ(index.summary().splits_size(), 2);
  EXPECT_GT(index.summary().splits(0).windows(), 0) << nuscenes::WindowSummaryText(index);
  EXPECT_GT(index.summary().splits(1).windows(), 0) << nuscenes::WindowSummaryText(index);
}

TEST_F(EveryClassDatasetTest, EveryAgentIsAnnotatedWithItsCategoryAndAttribute) {
  // Every instance's category is its agent's; every annotation has exactly one attribute, the
  // one nuScenes allows its class: a vehicle's says how it moves, a cycle's whether it is
  // ridden, a pedestrian's whether it walks, stands or sits; a barrier's or a cone's none.
  const nuscenes::NuScenes& n = *nusc_;
  const SyntheticConfig config = EveryClass();
  std::vector<World> worlds;
  for (int s = 0; s < config.num_scenes(); ++s) worlds.push_back(MakeWorld(config, s));
  ASSERT_EQ(report_->instance_agent.size(), n.instances().size());
  std::map<std::string, int> annotations_of;
  for (size_t i = 0; i < n.instances().size(); ++i) {
    const AgentRef& agent = report_->instance_agent[i];
    const int64_t t0_us = n.samples()[n.SceneSamples(agent.scene)[0]].timestamp_us;
    for (int32_t a : n.InstanceAnnotations(static_cast<int32_t>(i))) {
      const nuscenes::SampleAnnotation& ann = n.sample_annotations()[a];
      const std::string& category = n.CategoryNameOf(ann);
      ++annotations_of[category];
      const std::vector<std::string>& allowed =
          nuscenes::AttributesOfClass(nuscenes::DetectionNameOf(category));
      ASSERT_EQ(ann.attributes.size(), allowed.empty() ? 0u : 1u) << category;
      if (allowed.empty()) {
        const Vehicle& v = worlds[agent.scene].vehicles[agent.index];
        EXPECT_TRUE(v.movable_object() && category == CategoryOf(v.kind)) << category;
        continue;
      }
      const std::string& attribute = n.attributes()[ann.attributes[0]].name;
      EXPECT_THAT(nuscenes::AttributesOfClass(nuscenes::DetectionNameOf(category)),
                  ::testing::Contains(attribute))
          << category;
      const double t = 1e-6 * static_cast<double>(n.samples()[ann.sample].timestamp_us - t0_us);
      if (agent.kind == AgentKind::kVehicle) {
        const Vehicle& v = worlds[agent.scene].vehicles[agent.index];
        EXPECT_EQ(category, CategoryOf(v.kind));
        const double speed = v.VelocityAt(t).norm();
        if (v.two_wheeler()) {
          EXPECT_EQ(attribute, v.parked() ? "cycle.without_rider" : "cycle.with_rider");
        } else if (attribute == "vehicle.moving") {
          EXPECT_GT(speed, 0.5);
        } else {
          EXPECT_EQ(attribute, v.parked() ? "vehicle.parked" : "vehicle.stopped");
          EXPECT_LE(speed, 0.5);
        }
        continue;
      }
      EXPECT_EQ(category, "human.pedestrian.adult");
      const Pedestrian& p = worlds[agent.scene].pedestrians[agent.index];
      const double speed = p.VelocityAt(t).norm();
      if (attribute == "pedestrian.standing" || attribute == "pedestrian.sitting_lying_down") {
        EXPECT_EQ(speed, 0.0);
        EXPECT_EQ(p.sitting, attribute == "pedestrian.sitting_lying_down");
      } else {
        EXPECT_EQ(attribute, "pedestrian.moving");
        EXPECT_GT(speed, 0.3);
      }
      EXPECT_GE(ann.num_lidar_pts, 1);
    }
  }
  EXPECT_GT(annotations_of["human.pedestrian.adult"], 10);
  EXPECT_GT(annotations_of["vehicle.car"], 10);
  for (const char* category : {"vehicle.truck", "vehicle.bus.rigid", "vehicle.motorcycle",
                               "vehicle.bicycle", "vehicle.trailer", "vehicle.construction",
                               "movable_object.barrier", "movable_object.trafficcone"}) {
    EXPECT_GT(annotations_of[category], 0) << category;
  }
  // The report's instances per category and split are the tables' (one train and one val scene).
  std::map<std::string, std::array<int64_t, 3>> counted;
  for (size_t i = 0; i < n.instances().size(); ++i) {
    const int split = report_->instance_agent[i].scene == 0 ? 0 : 1;
    ++counted[n.categories()[n.instances()[i].category].name][split];
  }
  EXPECT_EQ(report_->instances_per_category, counted);
}

TEST_F(EveryClassDatasetTest, TheDevkitScoresPerfectBoxesOfEveryClassAsPerfect) {
  // Every annotation of a detection class as a prediction (its box, box_velocity and
  // attribute): the devkit's semantics read each category as its class (the rigid bus as bus),
  // with AP 1, no velocity error and no attribute error; each attribute is one the devkit
  // lists for its class.
  const nuscenes::NuScenes& n = *nusc_;
  const nuscenes::Results r =
      nuscenes::testing::PerfectResults(n, [&](int32_t a, nuscenes::ResultBox* b) {
        const std::vector<std::string>& allowed = nuscenes::AttributesOfClass(b->name);
        EXPECT_EQ(n.sample_annotations()[a].attributes.size(), allowed.empty() ? 0u : 1u);
        if (!allowed.empty()) {
          EXPECT_THAT(allowed, ::testing::Contains(b->attribute_name));
        }
        return true;
      });
  // Every annotation is of a detection class: none was left out.
  ASSERT_EQ(r.num_boxes(), n.sample_annotations().size());
  ASSERT_OK_AND_ASSIGN(const nuscenes::DetectionEvalConfig config,
                       nuscenes::DetectionEvalConfigNamed("detection_cvpr_2019"));
  ASSERT_OK_AND_ASSIGN(
      const nuscenes::DetectionMetrics m,
      nuscenes::EvaluateDetections(n, r, {n.scenes()[0].name, n.scenes()[1].name}, config));
  for (const std::string& name : nuscenes::DetectionClasses()) {
    const nuscenes::ClassDetectionMetrics& c = *m.Find(name);
    EXPECT_GT(c.num_gt, name == "car" || name == "pedestrian" ? 10 : 0) << name;
    EXPECT_EQ(c.num_predictions, c.num_gt) << name;
    EXPECT_NEAR(c.mean_ap, 1.0, 1e-12) << name;
    // The devkit scores no velocity or attribute of a barrier or a cone.
    const bool movable = name == "barrier" || name == "traffic_cone";
    EXPECT_EQ(std::isnan(c.tp_errors[nuscenes::kVelErr]), movable) << name;
    if (movable) continue;
    EXPECT_NEAR(c.tp_errors[nuscenes::kVelErr], 0.0, 1e-9) << name;
    EXPECT_NEAR(c.tp_errors[nuscenes::kNumTpMetrics - 1], 0.0, 1e-12) << name;  // AAE
  }
}

TEST(GeneratorTest, SameSeedGivesByteIdenticalFilesWhateverTheThreads) {
  ASSERT_OK(GenerateDataset(Tiny(1), TmpDir("one_thread")).status());
  ASSERT_OK(GenerateDataset(Tiny(2), TmpDir("two_threads")).status());
  const auto a = Files(TmpDir("one_thread"));
  const auto b = Files(TmpDir("two_threads"));
  ASSERT_GT(a.size(), 150u);
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [path, bytes] : a) {
    ASSERT_TRUE(b.count(path)) << path;
    // synthetic.textproto records the thread count; everything else must be identical.
    if (path.find("synthetic.textproto") != std::string::npos) continue;
    EXPECT_TRUE(bytes == b.at(path)) << path << " differs";
  }
  // Another seed gives another world.
  SyntheticConfig other = Tiny();
  other.set_seed(8);
  ASSERT_OK(GenerateDataset(other, TmpDir("other_seed")).status());
  EXPECT_NE(Files(TmpDir("other_seed")).at("v1.0-synthetic-tiny/sample_annotation.json"),
            a.at("v1.0-synthetic-tiny/sample_annotation.json"));
}

// Issue 29: regenerating with another seed leaves no point file of the old seed, and touches no
// file that is not a point file of this preset.
TEST(GeneratorTest, RegenerationRemovesWhatTheNewTablesDoNotName) {
  const std::string dir = TmpDir("regenerated");
  ASSERT_OK(GenerateDataset(Tiny(2), dir).status());
  const std::string mine = dir + "/sweeps/LIDAR_TOP/mine.pcd.bin";
  const std::string other = dir + "/samples/LIDAR_TOP/synthetic-mini-0001__LIDAR_TOP__1.pcd.bin";
  ASSERT_OK(WriteFileAtomically(mine, "user"));
  ASSERT_OK(WriteFileAtomically(other, "other preset"));
  SyntheticConfig reseeded = Tiny(2);
  reseeded.set_seed(8);
  ASSERT_OK_AND_ASSIGN(const GenerationReport report, GenerateDataset(reseeded, dir));
  EXPECT_GT(report.removed_point_files, 0);
  // Every point file of this preset is one the new tables name; the others stay as they were.
  ASSERT_OK_AND_ASSIGN(auto nusc, nuscenes::NuScenes::Load(dir, "v1.0-synthetic-tiny"));
  std::set<std::string> named;
  for (const auto& sd : nusc->sample_data()) named.insert(std::string(sd.filename));
  size_t point_files = 0;
  for (const auto& [path, bytes] : Files(dir)) {
    if (path.rfind("synthetic-tiny-") == std::string::npos ||
        path.find(".pcd.bin") == std::string::npos) {
      continue;
    }
    ++point_files;
    EXPECT_TRUE(named.count(path)) << path << " is a point file of the old seed";
  }
  EXPECT_GT(point_files, 100u);  // 2 scenes of 8 keyframes, about 9 sweeps apart
  EXPECT_EQ(*ReadFileToString(mine), "user");
  EXPECT_EQ(*ReadFileToString(other), "other preset");
}

TEST(GeneratorTest, AKilledGenerationRerunGivesTheUninterruptedDataroot) {
  const std::string killed = TmpDir("killed"), whole = TmpDir("uninterrupted");
  ASSERT_OK(GenerateDataset(Tiny(2), whole).status());
  // Kill -9 a generation once it has written some sweeps, before its tables.
  const pid_t child = ::fork();
  if (child == 0) {
    ::_exit(GenerateDataset(Tiny(2), killed).ok() ? 0 : 1);
  }
  // A new dataroot is generated in a staging sibling.
  const std::string sweeps = absl::StrCat(killed, ".partial.", child, "/sweeps/LIDAR_TOP");
  for (int i = 0; i < 2000; ++i) {
    std::error_code error;
    if (std::filesystem::exists(sweeps, error) &&
        std::distance(std::filesystem::directory_iterator(sweeps, error),
                      std::filesystem::directory_iterator()) > 20) {
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ::kill(child, SIGKILL);
  int status = 0;
  ::waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the generation finished before it was killed";
  // Killed: no dataroot at all, so nothing looks complete.
  EXPECT_FALSE(FileExists(killed));
  EXPECT_TRUE(FileExists(absl::StrCat(killed, ".partial.", child)));
  // The rerun removes what the dead process left and writes the same dataroot.
  ASSERT_OK(GenerateDataset(Tiny(2), killed).status());
  const auto a = Files(whole), b = Files(killed);
  EXPECT_EQ(a.size(), b.size());
  for (const auto& [path, bytes] : b) {
    ASSERT_TRUE(a.count(path)) << path << " was left behind by the killed generation";
    EXPECT_TRUE(bytes == a.at(path)) << path << " differs";
  }
  EXPECT_FALSE(FileExists(absl::StrCat(killed, ".partial.", child)));
}

TEST(GeneratorTest, MiniPresetHasWindowsInBothSplits) {
  // The mini preset's world and traffic, with a coarser LiDAR so that the test stays quick: the
  // number of returns per vehicle (and so which annotations exist) drops, the windows remain.
  SyntheticConfig config = *PresetConfig("mini");
  config.mutable_lidar()->set_azimuth_steps(460);
  const std::string dir = TmpDir("mini");
  ASSERT_OK_AND_ASSIGN(GenerationReport report, GenerateDataset(config, dir));
  ASSERT_OK_AND_ASSIGN(auto nusc, nuscenes::NuScenes::Load(dir, "v1.0-synthetic-mini"));
  EXPECT_EQ(nusc->scenes().size(), 10u);
  EXPECT_EQ(nusc->samples().size(), 400u);
  nuscenes::WindowConfig wc;
  wc.set_split_file("splits.textproto");
  ASSERT_OK(nuscenes::ResolveWindowConfig(&wc));
  ASSERT_OK_AND_ASSIGN(nuscenes::WindowIndex index, nuscenes::BuildWindows(*nusc, wc));
  std::printf("%s", nuscenes::WindowSummaryText(index).c_str());
  EXPECT_EQ(index.summary().splits(0).scenes(), 8);
  EXPECT_EQ(index.summary().splits(1).scenes(), 2);
  EXPECT_GT(index.summary().splits(0).windows(), 400);
  EXPECT_GT(index.summary().splits(1).windows(), 50);
}

TEST(GeneratorTest, BadConfigsNameTheField) {
  SyntheticConfig config = Tiny();
  config.set_num_scenes(0);
  EXPECT_THAT(GenerateDataset(config, TmpDir("bad")).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("num_scenes")));
  EXPECT_THAT(PresetConfig("huge").status(),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("huge")));
  config = Tiny();
  config.set_min_cars(5);
  config.set_max_cars(2);
  EXPECT_THAT(GenerateDataset(config, TmpDir("bad")).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("min_cars")));
}

}  // namespace
}  // namespace bevel::synthetic
