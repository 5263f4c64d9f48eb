// BuildTrackerWindows on the tiny synthetic dataset: a perfect tracker (the annotations as
// tracks) gives the annotations' own tracks and labels; matching is strict at the threshold;
// histories restart where the id changes; bad files are errors naming the box.
#include "estimation/tracker_windows.h"

#include <cmath>
#include <cstdlib>
#include <map>

#include "absl/strings/str_cat.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "estimation/track.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::estimation {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

class TrackerWindowsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string root = absl::StrCat(std::getenv("TEST_TMPDIR"), "/tiny");
    auto config = synthetic::PresetConfig("tiny", 3);
    ASSERT_OK(config.status());
    ASSERT_OK(synthetic::GenerateDataset(*config, root).status());
    auto nusc = nuscenes::NuScenes::Load(root, "v1.0-synthetic-tiny");
    ASSERT_OK(nusc.status());
    nusc_ = nusc->release();
  }
  static void TearDownTestSuite() { delete nusc_; }

  // Every car annotation as a tracked box: its instance as the id, its box_velocity as the
  // tracker's velocity (0 where undefined), scores falling in file order.
  static nuscenes::Results PerfectTracks() {
    nuscenes::Results r;
    r.tracking = true;
    r.source = "perfect.json";
    for (size_t s = 0; s < nusc_->samples().size(); ++s) {
      const std::string token = nusc_->samples()[s].token.ToString();
      r.samples.push_back(token);
      auto& boxes = r.boxes[token];
      for (int32_t a : nusc_->SampleAnnotations(static_cast<int32_t>(s))) {
        const nuscenes::SampleAnnotation& ann = nusc_->sample_annotations()[a];
        if (nusc_->CategoryNameOf(ann) != "vehicle.car") continue;
        nuscenes::ResultBox b;
        b.sample_token = token;
        b.translation = {ann.translation[0], ann.translation[1], ann.translation[2]};
        b.size_wlh = {ann.size_wlh[0], ann.size_wlh[1], ann.size_wlh[2]};
        b.rotation = ann.rotation;
        const Eigen::Vector3d v = nuscenes::BoxVelocity(*nusc_, a);
        b.velocity = {v.allFinite() ? v.x() : 0.0, v.allFinite() ? v.y() : 0.0};
        b.name = "car";
        b.score = 1.0 - 1e-3 * static_cast<double>(boxes.size());
        b.tracking_id = ann.instance_token.ToString();
        boxes.push_back(b);
      }
    }
    return r;
  }

  static std::vector<std::string> AllScenes() {
    std::vector<std::string> out;
    for (const auto& s : nusc_->scenes()) out.push_back(s.name);
    return out;
  }

  static nuscenes::NuScenes* nusc_;
};
nuscenes::NuScenes* TrackerWindowsTest::nusc_ = nullptr;

TEST_F(TrackerWindowsTest, PerfectTrackerGivesTheAnnotationsOwnTracksAndLabels) {
  auto built =
      BuildTrackerWindows(*nusc_, PerfectTracks(), AllScenes(), "all", TrackerWindowConfig());
  ASSERT_OK(built.status());
  const TrackerWindowSummary& s = built->summary;
  ASSERT_GT(s.windows, 50);
  EXPECT_EQ(
      s.matched + 0, s.boxes - [&] {
        int64_t empty = 0;  // annotations with no point: the devkit drops them, so no match
        for (const auto& ann : nusc_->sample_annotations()) {
          empty += nusc_->CategoryNameOf(ann) == "vehicle.car" &&
                   ann.num_lidar_pts + ann.num_radar_pts == 0;
        }
        return empty;
      }());
  EXPECT_EQ(s.windows, s.matched - s.short_history - s.nan_label - s.out_of_range);
  EXPECT_EQ(s.out_of_range, 0);  // no limit set

  // The window index's labels, by final annotation: an independent path (CheckAnnotation).
  nuscenes::WindowConfig wc;
  wc.set_split_file("splits.textproto");
  wc.set_min_speed_mps(0.0);
  ASSERT_OK(nuscenes::ResolveWindowConfig(&wc));
  auto index = nuscenes::BuildWindows(*nusc_, wc);
  ASSERT_OK(index.status());
  std::map<std::string, const nuscenes::Window*> by_final;
  for (const auto& w : index->windows()) {
    by_final[w.frames(w.frames_size() - 1).annotation_token()] = &w;
  }
  int compared_labels = 0, whole = 0;
  for (const WindowTracks& t : built->tracks) {
    const nuscenes::Window& w = *t.window;
    ASSERT_GE(w.frames_size(), 2);
    ASSERT_LE(w.frames_size(), 4);
    EXPECT_TRUE(t.given_input);
    // The frames are consecutive keyframes.
    for (int k = 1; k < w.frames_size(); ++k) {
      auto prev = nuscenes::Token::Parse(w.frames(k).sample_token());
      ASSERT_OK(prev.status());
      const int32_t sample = nusc_->FindSample(*prev);
      EXPECT_EQ(nusc_->samples()[sample].prev_token.ToString(), w.frames(k - 1).sample_token());
    }
    // The input is the annotations' track: GroundTruthTrack of the same frames.
    nuscenes::Window with_annotations = w;
    const int32_t instance = nusc_->FindInstance(*nuscenes::Token::Parse(w.instance_token()));
    for (int32_t a : nusc_->InstanceAnnotations(instance)) {
      const auto& ann = nusc_->sample_annotations()[a];
      for (auto& f : *with_annotations.mutable_frames()) {
        if (f.sample_token() == ann.sample_token.ToString()) {
          f.set_annotation_token(ann.token.ToString());
        }
      }
    }
    auto truth = GroundTruthTrack(*nusc_, with_annotations);
    ASSERT_OK(truth.status());
    ASSERT_EQ(truth->size(), t.input.size());
    for (size_t k = 0; k < truth->size(); ++k) {
      EXPECT_NEAR((*truth)[k].box.x, t.input[k].box.x, 1e-9);
      EXPECT_NEAR((*truth)[k].box.y, t.input[k].box.y, 1e-9);
      EXPECT_NEAR((*truth)[k].box.yaw, t.input[k].box.yaw, 1e-9);
      EXPECT_NEAR(((*truth)[k].ego_xy - t.input[k].ego_xy).norm(), 0.0, 1e-9);
    }
    // The perfect tracker's velocity is the label, in the same final ego frame.
    EXPECT_NEAR((t.input.back().velocity_mps - t.label).norm(), 0.0, 1e-9);
    auto it = by_final.find(w.frames(w.frames_size() - 1).annotation_token());
    if (it != by_final.end()) {
      EXPECT_NEAR(it->second->label_vx_mps(), t.label.x(), 1e-9);
      EXPECT_NEAR(it->second->label_vy_mps(), t.label.y(), 1e-9);
      ++compared_labels;
    }
    whole += w.frames_size() == 4;
  }
  EXPECT_GT(compared_labels, 20);
  EXPECT_GT(whole, 20);
  EXPECT_LT(whole, s.windows);  // tracks' second and third keyframes give shorter windows
}

// Offline (issue 32): 3 boxes before the target and 3 after where the track has them, fewer
// near its ends; the window is seen from the target's ego frame and labelled by its annotation.
TEST_F(TrackerWindowsTest, OfflineWindowsCentreTheTargetAndShrinkAtTheEnds) {
  TrackerWindowConfig config;
  config.num_frames = 7;
  config.num_future_frames = 3;
  auto built = BuildTrackerWindows(*nusc_, PerfectTracks(), AllScenes(), "all", config);
  ASSERT_OK(built.status());
  auto causal = BuildTrackerWindows(*nusc_, PerfectTracks(), AllScenes(), "all", {});
  ASSERT_OK(causal.status());
  // Every matched box accounted for; a track's first box, which has no box before it, gets an
  // offline window from the boxes after it.
  const TrackerWindowSummary& s = built->summary;
  EXPECT_EQ(s.windows, s.matched - s.short_history - s.nan_label - s.out_of_range);
  EXPECT_EQ(s.matched, causal->summary.matched);
  EXPECT_LT(s.short_history, causal->summary.short_history);
  EXPECT_GT(s.windows, causal->summary.windows);
  EXPECT_GT(built->summary.shrunk, 0);
  EXPECT_LT(built->summary.shrunk, built->summary.windows);
  // The annotation windows of the same shape, by target annotation: an independent label.
  nuscenes::WindowConfig wc;
  wc.set_split_file("splits.textproto");
  wc.set_min_speed_mps(0.0);
  wc.set_num_frames(7);
  wc.set_num_future_frames(3);
  ASSERT_OK(nuscenes::ResolveWindowConfig(&wc));
  auto index = nuscenes::BuildWindows(*nusc_, wc);
  ASSERT_OK(index.status());
  std::map<std::string, const nuscenes::Window*> by_target;
  for (const auto& w : index->windows()) by_target[w.frames(3).annotation_token()] = &w;
  int whole = 0, compared = 0;
  for (const WindowTracks& t : built->tracks) {
    const nuscenes::Window& w = *t.window;
    const int target = nuscenes::TargetFrameOf(w);
    ASSERT_TRUE(w.has_target_frame());
    ASSERT_LE(target, 3);
    ASSERT_LE(w.frames_size() - 1 - target, 3);
    ASSERT_FALSE(w.frames(target).annotation_token().empty());
    // Seen from the target: its ego origin is 0, its velocity the label (a perfect tracker).
    EXPECT_NEAR(t.input[target].ego_xy.norm(), 0.0, 1e-9);
    EXPECT_NEAR((t.input[target].velocity_mps - t.label).norm(), 0.0, 1e-9);
    if (w.frames_size() == 7) {
      ++whole;
      EXPECT_EQ(target, 3);
      auto it = by_target.find(w.frames(3).annotation_token());
      if (it != by_target.end()) {
        ++compared;
        EXPECT_NEAR(it->second->label_vx_mps(), t.label.x(), 1e-9);
        EXPECT_NEAR(it->second->label_vy_mps(), t.label.y(), 1e-9);
        // The same boxes as the annotations' track, in the same target frame.
        auto truth = GroundTruthTrack(*nusc_, *it->second);
        ASSERT_OK(truth.status());
        for (int k = 0; k < 7; ++k) {
          EXPECT_NEAR((*truth)[k].box.x, t.input[k].box.x, 1e-9);
          EXPECT_NEAR((*truth)[k].box.y, t.input[k].box.y, 1e-9);
        }
      }
    }
  }
  EXPECT_GT(whole, 10);
  EXPECT_GT(compared, 5);
  config.num_future_frames = 6;
  EXPECT_THAT(BuildTrackerWindows(*nusc_, PerfectTracks(), AllScenes(), "all", config).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("num_future_frames")));
}

// Unlabelled windows, for inference on a whole file: every box gets one, with no annotation read
// (the dataset loaded without them gives the same windows), and each labelled window's box has
// an unlabelled one with the same frames and input, to the bit.
bool SameFrame(const TrackFrame& a, const TrackFrame& b) {
  return a.timestamp_us == b.timestamp_us && a.ego_xy == b.ego_xy && a.box.x == b.box.x &&
         a.box.y == b.box.y && a.box.z == b.box.z && a.box.l == b.box.l && a.box.w == b.box.w &&
         a.box.h == b.box.h && a.box.yaw == b.box.yaw && a.velocity_mps == b.velocity_mps;
}

TEST_F(TrackerWindowsTest, UnlabelledWindowsCoverEveryBoxAndReadNoAnnotation) {
  nuscenes::Results tracks = PerfectTracks();
  // A false positive far from every annotation: no labelled window, an unlabelled one.
  for (auto& [token, boxes] : tracks.boxes) {
    if (boxes.empty()) continue;
    nuscenes::ResultBox fp = boxes.front();
    fp.translation[0] += 5.0;
    fp.tracking_id = "false-positive";
    boxes.push_back(fp);
  }
  TrackerWindowConfig config;
  config.num_frames = 7;
  config.num_future_frames = 3;
  auto labelled = BuildTrackerWindows(*nusc_, tracks, AllScenes(), "all", config);
  ASSERT_OK(labelled.status());
  config.label = false;
  auto unlabelled = BuildTrackerWindows(*nusc_, tracks, AllScenes(), "all", config);
  ASSERT_OK(unlabelled.status());
  const TrackerWindowSummary& s = unlabelled->summary;
  EXPECT_EQ(s.matched, s.boxes);
  EXPECT_EQ(s.nan_label, 0);
  EXPECT_EQ(s.windows, s.boxes - s.short_history - s.out_of_range);
  EXPECT_GT(s.windows, labelled->summary.windows);
  std::map<std::pair<std::string, std::string>, size_t> by_box;  // (target sample, id)
  int false_positives = 0;
  for (size_t i = 0; i < unlabelled->tracks.size(); ++i) {
    const nuscenes::Window& w = *unlabelled->tracks[i].window;
    EXPECT_TRUE(std::isnan(w.label_vx_mps()) && std::isnan(w.label_vy_mps()));
    EXPECT_TRUE(w.instance_token().empty());
    for (const auto& f : w.frames()) EXPECT_TRUE(f.annotation_token().empty());
    by_box[{w.frames(nuscenes::TargetFrameOf(w)).sample_token(), unlabelled->track_ids[i]}] = i;
    false_positives += unlabelled->track_ids[i] == "false-positive";
  }
  EXPECT_GT(false_positives, 0);
  for (size_t i = 0; i < labelled->tracks.size(); ++i) {
    const nuscenes::Window& w = *labelled->tracks[i].window;
    auto it =
        by_box.find({w.frames(nuscenes::TargetFrameOf(w)).sample_token(), labelled->track_ids[i]});
    ASSERT_NE(it, by_box.end()) << "window " << w.id();
    const WindowTracks& u = unlabelled->tracks[it->second];
    ASSERT_EQ(u.window->frames_size(), w.frames_size());
    EXPECT_EQ(u.window->target_frame(), w.target_frame());
    for (int k = 0; k < w.frames_size(); ++k) {
      EXPECT_EQ(u.window->frames(k).sample_token(), w.frames(k).sample_token());
      EXPECT_TRUE(SameFrame(u.input[k], labelled->tracks[i].input[k])) << "window " << w.id();
    }
  }
  // Without the annotations loaded: the same windows.
  nuscenes::LoadOptions load;
  load.annotations = false;
  auto bare = nuscenes::NuScenes::Load(absl::StrCat(std::getenv("TEST_TMPDIR"), "/tiny"),
                                       "v1.0-synthetic-tiny", load);
  ASSERT_OK(bare.status());
  EXPECT_TRUE((*bare)->sample_annotations().empty());
  auto again = BuildTrackerWindows(**bare, tracks, AllScenes(), "all", config);
  ASSERT_OK(again.status());
  ASSERT_EQ(again->tracks.size(), unlabelled->tracks.size());
  for (size_t i = 0; i < again->tracks.size(); ++i) {
    EXPECT_EQ(again->track_ids[i], unlabelled->track_ids[i]);
    EXPECT_EQ(again->windows[i].SerializeAsString(), unlabelled->windows[i].SerializeAsString());
    for (size_t k = 0; k < again->tracks[i].input.size(); ++k) {
      EXPECT_TRUE(SameFrame(again->tracks[i].input[k], unlabelled->tracks[i].input[k]));
    }
  }
}

TEST_F(TrackerWindowsTest, MatchingIsStrictAtTheThresholdAndFalsePositivesGetNoWindow) {
  nuscenes::Results tracks = PerfectTracks();
  TrackerWindowConfig config;
  auto base = BuildTrackerWindows(*nusc_, tracks, AllScenes(), "all", config);
  ASSERT_OK(base.status());
  // Every box 2 m off along x: no box is strictly within 2 m of its annotation any more
  // (another annotation may still be near, so count matches rather than expect none).
  nuscenes::Results shifted = tracks;
  for (auto& [token, boxes] : shifted.boxes) {
    for (auto& b : boxes) b.translation[0] += 2.0;
  }
  auto at_2 = BuildTrackerWindows(*nusc_, shifted, AllScenes(), "all", config);
  ASSERT_OK(at_2.status());
  EXPECT_LT(at_2->summary.matched, base->summary.matched / 10);
  for (auto& [token, boxes] : shifted.boxes) {
    for (auto& b : boxes) b.translation[0] -= 0.02;  // 1.98 m
  }
  auto at_198 = BuildTrackerWindows(*nusc_, shifted, AllScenes(), "all", config);
  ASSERT_OK(at_198.status());
  EXPECT_EQ(at_198->summary.matched, base->summary.matched);
  EXPECT_EQ(at_198->summary.windows, base->summary.windows);
  // A false positive far from everything: one more box, no more windows.
  nuscenes::Results with_fp = tracks;
  nuscenes::ResultBox fp = with_fp.boxes.begin()->second.front();
  fp.translation[0] += 500;
  fp.tracking_id = "false-positive";
  with_fp.boxes.begin()->second.push_back(fp);
  auto fp_built = BuildTrackerWindows(*nusc_, with_fp, AllScenes(), "all", config);
  ASSERT_OK(fp_built.status());
  EXPECT_EQ(fp_built->summary.boxes, base->summary.boxes + 1);
  EXPECT_EQ(fp_built->summary.matched, base->summary.matched);
}

TEST_F(TrackerWindowsTest, ANewIdRestartsTheHistory) {
  nuscenes::Results tracks = PerfectTracks();
  // One instance's id changes at its 4th keyframe.
  const std::string id = tracks.boxes.at(tracks.samples[0]).front().tracking_id;
  int seen = 0;
  for (const std::string& sample : tracks.samples) {
    for (auto& b : tracks.boxes[sample]) {
      if (b.tracking_id == id && ++seen >= 4) b.tracking_id = "switched";
    }
  }
  auto built = BuildTrackerWindows(*nusc_, tracks, AllScenes(), "all", TrackerWindowConfig());
  ASSERT_OK(built.status());
  std::vector<int> frames;  // of the instance's windows, in time order
  for (const WindowTracks& t : built->tracks) {
    if (t.window->instance_token() == id) frames.push_back(t.window->frames_size());
  }
  // By hand: its n-th annotation has a history of n boxes, n - 3 from the 4th on; a window
  // where that is at least 2 and the annotation has a point and a velocity.
  std::vector<int> expected;
  int n = 0;
  for (int32_t a : nusc_->InstanceAnnotations(nusc_->FindInstance(*nuscenes::Token::Parse(id)))) {
    ++n;
    const auto& ann = nusc_->sample_annotations()[a];
    const int history = n < 4 ? n : n - 3;
    if (history < 2 || ann.num_lidar_pts + ann.num_radar_pts == 0 ||
        !nuscenes::BoxVelocity(*nusc_, a).allFinite()) {
      continue;
    }
    expected.push_back(std::min(history, 4));
  }
  ASSERT_GE(n, 6);
  EXPECT_EQ(frames, expected);
}

TEST_F(TrackerWindowsTest, BadFilesAreErrorsNamingTheBox) {
  nuscenes::Results tracks = PerfectTracks();
  auto& boxes = tracks.boxes.at(tracks.samples[0]);
  boxes.push_back(boxes.front());
  EXPECT_THAT(BuildTrackerWindows(*nusc_, tracks, AllScenes(), "all", TrackerWindowConfig()),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr(absl::StrCat("perfect.json: sample ", tracks.samples[0]))));
  nuscenes::Results detections = PerfectTracks();
  detections.tracking = false;
  EXPECT_THAT(BuildTrackerWindows(*nusc_, detections, AllScenes(), "all", TrackerWindowConfig()),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not a tracking file")));
  EXPECT_THAT(
      BuildTrackerWindows(*nusc_, PerfectTracks(), {"no-such-scene"}, "all", TrackerWindowConfig()),
      StatusIs(absl::StatusCode::kNotFound, HasSubstr("no-such-scene")));
}

}  // namespace
}  // namespace bevel::estimation
