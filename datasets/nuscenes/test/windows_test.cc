#include "datasets/nuscenes/windows.h"

#include <cmath>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "base/test_dir.h"
#include "base/textproto.h"
#include "datasets/nuscenes/test/small_dataset.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;
using testing::kVersion;
using testing::SmallDataset;

WindowConfig ResolvedConfig(const std::string& text = "") {
  WindowConfig config;
  EXPECT_OK(ParseTextProto(text, "test config", &config));
  EXPECT_OK(ResolveWindowConfig(&config));
  return config;
}

WindowConfig TrainConfig(const std::string& extra = "") {
  return ResolvedConfig(absl::StrCat("split { name: 'train' scenes: 'handmade-0001' } ", extra));
}

// Six keyframes, the ego at 5 m/s along +x from (100, 200).
class WindowsTest : public ::testing::Test {
 protected:
  void Load() { ASSERT_OK_AND_ASSIGN(nusc_, NuScenes::Load(data_.Write(TestDir()), kVersion)); }
  KeepResult Check(int32_t instance, int k, Eigen::Vector2d* label = nullptr) {
    return CheckAnnotation(*nusc_, nusc_->InstanceAnnotations(instance)[k], TrainConfig(), label);
  }

  SmallDataset data_{6, 0, 5.0, "handmade-0001"};
  std::unique_ptr<NuScenes> nusc_;
};

TEST_F(WindowsTest, ResolveFillsCamerasSplitsAndChecksRanges) {
  const WindowConfig config = ResolvedConfig();
  EXPECT_EQ(config.cameras_size(), 6);
  EXPECT_EQ(config.cameras(0), "CAM_FRONT");
  ASSERT_EQ(config.build_splits_size(), 2);
  EXPECT_EQ(config.build_splits(0), "train");
  EXPECT_TRUE(config.has_num_frames());  // defaults made explicit
  EXPECT_EQ(config.num_frames(), 4);

  for (const char* bad : {"num_frames: 1", "num_frames: 9", "stride: 0", "min_speed_mps: -1",
                          "min_speed_mps: 5 max_speed_mps: 4", "max_distance_m: 0",
                          "min_visible_cameras: 7", "max_time_diff_s: 0"}) {
    WindowConfig config;
    ASSERT_OK(ParseTextProto(bad, "test config", &config));
    const std::string field = std::string(bad).substr(0, std::string(bad).find(':'));
    EXPECT_THAT(ResolveWindowConfig(&config),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(field)))
        << bad;
  }
}

TEST_F(WindowsTest, EachFilterRemovesWhatItShould) {
  const int32_t good = data_.AddCar({115, 202, 0.8}, {8, 0});
  const int32_t truck = data_.AddCar({115, 196, 0.8}, {8, 0}, {}, "vehicle.truck");
  const int32_t lone = data_.AddCar({120, 195, 0.8}, {8, 0}, {3});  // NaN label
  const int32_t slow = data_.AddCar({110, 205, 0.8}, {0.2, 0});     // under 0.5 m/s
  const int32_t fast = data_.AddCar({110, 190, 0.8}, {31, 0});      // over 30 m/s
  const int32_t far = data_.AddCar({100, 260, 0.8}, {5, 0});        // 60 m to the left
  const int32_t overhead = data_.AddCar({101, 200, 30.0}, {5, 0});  // seen by no camera
  Load();
  Eigen::Vector2d label;
  EXPECT_EQ(Check(good, 2, &label), KeepResult::kKept);
  EXPECT_NEAR(label.x(), 8.0, 1e-9);
  EXPECT_NEAR(label.y(), 0.0, 1e-9);
  EXPECT_EQ(Check(truck, 2), KeepResult::kCategory);
  EXPECT_EQ(Check(lone, 0), KeepResult::kNanLabel);
  EXPECT_EQ(Check(slow, 2), KeepResult::kSpeed);
  EXPECT_EQ(Check(fast, 2), KeepResult::kSpeed);
  EXPECT_EQ(Check(far, 2), KeepResult::kDistance);
  EXPECT_EQ(Check(overhead, 2), KeepResult::kVisibility);

  // The same annotations counted in the summary: 6 frames each but `lone`.
  ASSERT_OK_AND_ASSIGN(const WindowIndex index, BuildWindows(*nusc_, TrainConfig()));
  const WindowSummary& s = index.summary();
  EXPECT_EQ(s.annotations(), 6 * 6 + 1);
  EXPECT_EQ(s.removed_by_category(), 6);
  EXPECT_EQ(s.removed_by_nan_label(), 1);
  EXPECT_EQ(s.removed_by_speed(), 12);
  EXPECT_EQ(s.removed_by_distance(), 6);
  EXPECT_EQ(s.removed_by_visibility(), 6);
  EXPECT_EQ(s.kept(), 6);
  // Only `good` makes windows: 6 keyframes, T = 4, stride 1.
  ASSERT_EQ(index.windows_size(), 3);
  for (int w = 0; w < 3; ++w) {
    EXPECT_EQ(index.windows(w).id(), w);
    EXPECT_EQ(index.windows(w).split(), "train");
    EXPECT_EQ(index.windows(w).instance_token(), nusc_->instances()[good].token.ToString());
    ASSERT_EQ(index.windows(w).frames_size(), 4);
    for (int k = 0; k < 4; ++k) {
      EXPECT_EQ(index.windows(w).frames(k).timestamp_us(),
                testing::kStartUs + (w + k) * testing::kKeyframeStepUs);
    }
    EXPECT_NEAR(index.windows(w).label_vx_mps(), 8.0, 1e-9);
  }
  ASSERT_EQ(s.splits_size(), 2);  // train and val, even when val is empty
  EXPECT_EQ(s.splits(0).split(), "train");
  EXPECT_EQ(s.splits(0).scenes(), 1);
  EXPECT_EQ(s.splits(0).scenes_with_windows(), 1);
  EXPECT_EQ(s.splits(0).instances(), 1);
  EXPECT_EQ(s.splits(0).windows(), 3);
  EXPECT_EQ(s.splits(1).split(), "val");
  EXPECT_EQ(s.splits(1).windows(), 0);
}

TEST_F(WindowsTest, ThresholdsAreInclusiveConfigFields) {
  const int32_t car = data_.AddCar({110, 205, 0.8}, {0.2, 0});
  Load();
  const int32_t a = nusc_->InstanceAnnotations(car)[2];
  EXPECT_EQ(CheckAnnotation(*nusc_, a, TrainConfig(), nullptr), KeepResult::kSpeed);
  EXPECT_EQ(CheckAnnotation(*nusc_, a, TrainConfig("min_speed_mps: 0.2"), nullptr),
            KeepResult::kKept);
  EXPECT_EQ(
      CheckAnnotation(*nusc_, a, TrainConfig("min_speed_mps: 0.1 max_speed_mps: 0.15"), nullptr),
      KeepResult::kSpeed);
  // The ego is at (105, 200) at keyframe 2, the car at (110.2, 205): 7.21 m away.
  EXPECT_EQ(CheckAnnotation(*nusc_, a, TrainConfig("min_speed_mps: 0 max_distance_m: 7"), nullptr),
            KeepResult::kDistance);
  EXPECT_EQ(
      CheckAnnotation(*nusc_, a, TrainConfig("min_speed_mps: 0 category: 'vehicle.bus'"), nullptr),
      KeepResult::kCategory);
  EXPECT_EQ(
      CheckAnnotation(*nusc_, a, TrainConfig("min_speed_mps: 0 cameras: 'CAM_BACK'"), nullptr),
      KeepResult::kVisibility);  // it is ahead and to the left
  EXPECT_EQ(CheckAnnotation(*nusc_, a, TrainConfig("min_speed_mps: 0 cameras: 'CAM_FRONT_LEFT'"),
                            nullptr),
            KeepResult::kKept);
}

TEST_F(WindowsTest, GapsAndMissingFramesSplitRuns) {
  // Keyframes 0, 1, 2, then 4, 5: two runs of 3 and 2.
  const int32_t car = data_.AddCar({115, 202, 0.8}, {8, 0}, {0, 1, 2, 4, 5});
  Load();
  ASSERT_OK_AND_ASSIGN(WindowIndex t2, BuildWindows(*nusc_, TrainConfig("num_frames: 2")));
  ASSERT_EQ(t2.windows_size(), 3);  // (0,1), (1,2), (4,5)
  EXPECT_EQ(t2.windows(2).frames(0).timestamp_us(),
            testing::kStartUs + 4 * testing::kKeyframeStepUs);
  ASSERT_OK_AND_ASSIGN(WindowIndex t3, BuildWindows(*nusc_, TrainConfig("num_frames: 3")));
  ASSERT_EQ(t3.windows_size(), 1);
  EXPECT_EQ(t3.windows(0).frames(2).annotation_token(),
            nusc_->sample_annotations()[nusc_->InstanceAnnotations(car)[2]].token.ToString());
  ASSERT_OK_AND_ASSIGN(WindowIndex t4, BuildWindows(*nusc_, TrainConfig()));
  EXPECT_EQ(t4.windows_size(), 0);
  EXPECT_EQ(t4.summary().splits(0).scenes_with_windows(), 0);
  ASSERT_OK_AND_ASSIGN(WindowIndex s2,
                       BuildWindows(*nusc_, TrainConfig("num_frames: 2 stride: 2")));
  EXPECT_EQ(s2.windows_size(), 2);  // (0,1) and (4,5)
}

// Offline windows (issue 32): num_future_frames keyframes after the target, which is labelled.
TEST_F(WindowsTest, OfflineWindowsLabelTheirTargetFrame) {
  const int32_t car = data_.AddCar({115, 202, 0.8}, {8, 0});
  Load();
  ASSERT_OK_AND_ASSIGN(WindowIndex causal, BuildWindows(*nusc_, TrainConfig("num_frames: 5")));
  ASSERT_OK_AND_ASSIGN(WindowIndex offline,
                       BuildWindows(*nusc_, TrainConfig("num_frames: 5 num_future_frames: 2")));
  // The same runs of five; only the target differs.
  ASSERT_EQ(offline.windows_size(), 2);
  ASSERT_EQ(causal.windows_size(), 2);
  for (int i = 0; i < 2; ++i) {
    const Window& w = offline.windows(i);
    EXPECT_FALSE(causal.windows(i).has_target_frame());
    EXPECT_EQ(TargetFrameOf(causal.windows(i)), 4);
    ASSERT_TRUE(w.has_target_frame());
    EXPECT_EQ(TargetFrameOf(w), 2);
    const int32_t a = nusc_->InstanceAnnotations(car)[i + 2];
    EXPECT_EQ(w.frames(2).annotation_token(), nusc_->sample_annotations()[a].token.ToString());
    Eigen::Vector2d label;
    ASSERT_EQ(Check(car, i + 2, &label), KeepResult::kKept);
    EXPECT_EQ(w.label_vx_mps(), label.x());
    EXPECT_EQ(w.label_vy_mps(), label.y());
    EXPECT_EQ(w.frames_size(), 5);
  }
  EXPECT_THAT(WindowSummaryText(offline), HasSubstr("(2 past, the target, 2 future)"));
  for (const char* bad : {"num_frames: 5 num_future_frames: 5",
                          "num_frames: 5 num_future_frames: 4", "num_future_frames: -1"}) {
    WindowConfig config;
    ASSERT_OK(ParseTextProto(bad, "test config", &config));
    EXPECT_THAT(ResolveWindowConfig(&config),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("num_future_frames")))
        << bad;
  }
}

TEST_F(WindowsTest, SplitsFromConfigFileOrOfficialNames) {
  data_.AddCar({115, 202, 0.8}, {8, 0});
  Load();
  // No split: a hand-made scene name is in no official split.
  ASSERT_OK_AND_ASSIGN(WindowIndex none, BuildWindows(*nusc_, ResolvedConfig()));
  EXPECT_EQ(none.windows_size(), 0);
  EXPECT_EQ(none.summary().scenes_outside_splits(), 1);
  EXPECT_THAT(WindowSummaryText(none), HasSubstr("1 scenes are in no split"));

  // A split file beside the tables.
  ASSERT_OK(WriteFileAtomically(absl::StrCat(TestDir(), "/", kVersion, "/splits.textproto"),
                                "splits { name: 'val' scenes: 'handmade-0001' }\n"));
  ASSERT_OK_AND_ASSIGN(WindowIndex from_file,
                       BuildWindows(*nusc_, ResolvedConfig("split_file: 'splits.textproto'")));
  ASSERT_EQ(from_file.windows_size(), 3);
  EXPECT_EQ(from_file.windows(0).split(), "val");

  // A bad split file names the file.
  ASSERT_OK(WriteFileAtomically(absl::StrCat(TestDir(), "/bad_split.textproto"),
                                "splits { nmae: 'val' }\n"));
  EXPECT_THAT(BuildWindows(*nusc_, ResolvedConfig(absl::StrCat("split_file: '", TestDir(),
                                                               "/bad_split.textproto'"))),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("bad_split.textproto")));
  // A scene in two splits is an error.
  EXPECT_THAT(BuildWindows(*nusc_, ResolvedConfig("split { name: 'train' scenes: 'handmade-0001' }"
                                                  "split { name: 'val' scenes: 'handmade-0001' }")),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("handmade-0001")));
}

TEST(WindowsOfficialSplit, OfficialSceneNamesNeedNoSplit) {
  SmallDataset data(6, 0, 5.0, "scene-0103");  // an official val scene
  data.AddCar({115, 202, 0.8}, {8, 0});
  const std::string dir = absl::StrCat(std::getenv("TEST_TMPDIR"), "/official");
  ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(data.Write(dir), kVersion));
  ASSERT_OK_AND_ASSIGN(WindowIndex index, BuildWindows(*nusc, ResolvedConfig()));
  ASSERT_EQ(index.windows_size(), 3);
  EXPECT_EQ(index.windows(0).split(), "val");
  EXPECT_EQ(index.summary().splits(1).split(), "val");
  EXPECT_EQ(index.summary().splits(1).windows(), 3);
}

TEST(WindowsEgoFrame, LabelIsRotatedIntoTheKeyframesEgoFrame) {
  // The ego heads along global +y; a car driving along global +y at 8 m/s is seen moving
  // along the ego's +x.
  SmallDataset data(6, 0, 5.0, "handmade-0001", M_PI / 2);
  data.AddCar({101, 215, 0.8}, {0, 8});
  const std::string dir = absl::StrCat(std::getenv("TEST_TMPDIR"), "/rotated");
  ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(data.Write(dir), kVersion));
  ASSERT_OK_AND_ASSIGN(WindowIndex index, BuildWindows(*nusc, TrainConfig()));
  ASSERT_EQ(index.windows_size(), 3);
  for (const Window& w : index.windows()) {
    EXPECT_NEAR(w.label_vx_mps(), 8.0, 1e-9);
    EXPECT_NEAR(w.label_vy_mps(), 0.0, 1e-9);
  }
}

TEST_F(WindowsTest, IndexRoundTripsThroughDisk) {
  data_.AddCar({115, 202, 0.8}, {8, 0});
  Load();
  ASSERT_OK_AND_ASSIGN(WindowIndex index, BuildWindows(*nusc_, TrainConfig()));
  const std::string out = absl::StrCat(TestDir(), "/prep");
  ASSERT_OK(MakeDirectories(out));
  ASSERT_OK(WriteWindowIndex(out, index));
  ASSERT_OK_AND_ASSIGN(WindowIndex back, ReadWindowIndex(absl::StrCat(out, "/windows.pb")));
  EXPECT_EQ(back.SerializeAsString(), index.SerializeAsString());
  ASSERT_OK_AND_ASSIGN(std::string summary,
                       ReadFileToString(absl::StrCat(out, "/windows_summary.txt")));
  EXPECT_THAT(summary, HasSubstr("kept"));
  EXPECT_EQ(summary, WindowSummaryText(index));

  ASSERT_OK(WriteFileAtomically(absl::StrCat(out, "/broken.pb"), "\xff\xff\xff"));
  EXPECT_THAT(ReadWindowIndex(absl::StrCat(out, "/broken.pb")),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("broken.pb")));
  EXPECT_THAT(ReadWindowIndex(absl::StrCat(out, "/missing.pb")),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("missing.pb")));

  // A target outside a window's frames, or one that disagrees with the config's future frames,
  // is refused on reading, naming the window.
  for (int target : {9, -1, 1}) {
    WindowIndex bad = index;
    bad.mutable_windows(1)->set_target_frame(target);
    ASSERT_OK(WriteWindowIndex(out, bad));
    EXPECT_THAT(
        ReadWindowIndex(absl::StrCat(out, "/windows.pb")),
        StatusIs(absl::StatusCode::kDataLoss, HasSubstr(absl::StrCat("window ", bad.windows(1).id(),
                                                                     ": target_frame ", target))))
        << target;
  }
}

}  // namespace
}  // namespace bevel::nuscenes
