// The refiner's contract on a made-up stream: fallbacks and their reasons, bad input refused
// with its place named and the refiner unchanged, bounded memory, determinism. Its equality
// with the offline Predictor is //experiments/test:refiner_equivalence_test.
#include "bevel/refiner.h"

#include <cmath>
#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/status_matchers.h"
#include "gtest/gtest.h"
#include "learning/refiner/test/refiner_testing.h"

namespace bevel::refiner {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

// The tests' small random-weight checkpoint at `path`, trained on `classes` (none recorded:
// car).
void SaveTestCheckpoint(const std::string& path, const std::vector<std::string>& classes,
                        bool uncertainty = false, double covariance_scale = 1.0,
                        int num_future_frames = 0) {
  learning::InputConfig input;
  if (num_future_frames > 0) input.set_num_future_frames(num_future_frames);
  input.mutable_bev()->set_extent_m(100);
  input.mutable_bev()->set_cell_size_m(4);
  input.mutable_crop()->set_size_cells(16);
  input.mutable_crop()->set_cell_size_m(1);
  learning::ModelConfig model;
  model.set_bev_stem_channels(8);
  model.add_bev_stage_channels(8);
  model.add_bev_stage_channels(16);
  model.set_bev_blocks_per_stage(1);
  model.set_bev_embed_dim(16);
  model.add_crop_channels(8);
  model.add_crop_channels(16);
  model.set_crop_embed_dim(16);
  model.set_box_embed_dim(16);
  model.set_transformer_ffn_dim(32);
  model.set_head_hidden_dim(32);
  model.set_uncertainty(uncertainty);
  if (!testing::SaveRandomCheckpoint(path, input, model, 3, classes, covariance_scale).ok()) {
    std::abort();
  }
}

const std::string& Checkpoint() {
  static const std::string* path = [] {
    auto* p = new std::string(absl::StrCat(std::getenv("TEST_TMPDIR"), "/refiner.pt"));
    SaveTestCheckpoint(*p, {});
    return p;
  }();
  return *path;
}

// The test checkpoint again, as one trained on `classes`.
std::string CheckpointOf(const std::string& name, const std::vector<std::string>& classes) {
  const std::string path = absl::StrCat(std::getenv("TEST_TMPDIR"), "/", name, ".pt");
  SaveTestCheckpoint(path, classes);
  return path;
}

std::vector<float> Points(int sweep) {
  std::vector<float> xyzi;
  for (int i = 0; i < 2000; ++i) {
    const double a = 0.01 * i + 0.1 * sweep, r = 3 + (i % 40);
    xyzi.insert(xyzi.end(),
                {static_cast<float>(r * std::cos(a)), static_cast<float>(r * std::sin(a)),
                 static_cast<float>(-1.5 + 0.001 * i), 10.0f});
  }
  return xyzi;
}

Pose EgoAt(double t_s) {
  Pose p;
  p.translation_m = {1000 + 5 * t_s, 2000, 0};
  const double yaw = 0.3;
  p.rotation_wxyz = {std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)};
  return p;
}

Track CarAt(const std::string& id, double t_s, double x0 = 10) {
  Track t;
  t.track_id = id;
  t.box.center_m = {1000 + x0 + 7 * t_s, 2005, 0.8};
  t.box.size_wlh_m = {1.9, 4.5, 1.6};
  return t;
}

int64_t Us(int sweep) { return 5'000'000 + int64_t{50'000} * sweep; }

// Sweeps from `*sweep` to the next keyframe (every tenth sweep).
void AddSweepsTo(Refiner* r, int* sweep, int keyframe) {
  for (; *sweep <= 10 * keyframe; ++*sweep) {
    const std::vector<float> p = Points(*sweep);
    ASSERT_OK(r->AddSweep(p.data(), p.size() / 4, EgoAt(0.05 * *sweep), Us(*sweep)));
  }
}

std::unique_ptr<Refiner> Make(Options options = {}) {
  auto r = Refiner::Create(Checkpoint(), options);
  EXPECT_OK(r.status());
  return *std::move(r);
}

TEST(RefinerTest, RefinesOnceATrackHasAFullWindowAndSaysWhyNotBefore) {
  auto r = Make();
  ASSERT_EQ(r->num_frames(), 4);
  int sweep = 0;
  for (int k = 0; k < 6; ++k) {
    AddSweepsTo(r.get(), &sweep, k);
    Track with_velocity = CarAt("b", 0.5 * k, -10);
    with_velocity.velocity_mps = std::array<double, 2>{6.5, 0.5};
    ASSERT_OK_AND_ASSIGN(auto results, r->Refine(Us(10 * k), {CarAt("a", 0.5 * k), with_velocity}));
    ASSERT_EQ(results.size(), 2u);
    EXPECT_EQ(results[0].track_id, "a");
    EXPECT_EQ(results[0].history_frames, std::min(k + 1, 4));
    if (k < 3) {
      EXPECT_EQ(results[0].outcome, Outcome::kShortHistory);
      EXPECT_THAT(results[0].reason, HasSubstr("the model needs 4"));
      EXPECT_FALSE(results[0].prior_mps.has_value());
      // The fallbacks: nothing at first, then the last two boxes' difference (7 m/s along x).
      if (k == 0) {
        EXPECT_EQ(results[0].source, VelocitySource::kNone);
        EXPECT_FALSE(results[0].has_velocity);
      } else {
        EXPECT_EQ(results[0].source, VelocitySource::kFiniteDifference);
        EXPECT_NEAR(results[0].velocity_mps[0], 7.0, 1e-9);
        EXPECT_NEAR(results[0].velocity_mps[1], 0.0, 1e-9);
      }
      EXPECT_EQ(results[1].source, VelocitySource::kTracker);
      EXPECT_EQ(results[1].velocity_mps[0], 6.5);
    } else {
      for (const Result& res : results) {
        EXPECT_EQ(res.outcome, Outcome::kRefined) << res.reason;
        EXPECT_EQ(res.source, VelocitySource::kModel);
        EXPECT_TRUE(std::isfinite(res.velocity_mps[0]) && std::isfinite(res.velocity_mps[1]));
        ASSERT_TRUE(res.prior_mps.has_value());
      }
      // The default prior is the finite difference of the window's first and last boxes.
      EXPECT_NEAR((*results[0].prior_mps)[0], 7.0, 1e-6);
      EXPECT_NEAR((*results[0].prior_mps)[1], 0.0, 1e-6);
    }
  }
}

// A model with a covariance head: every refined velocity comes with a positive definite
// covariance, scaled by the checkpoint's covariance_scale (the velocities unchanged); fallbacks
// and a model without the head give none.
TEST(RefinerTest, ACovarianceModelReturnsTheVelocitysCovariance) {
  const std::string base = absl::StrCat(std::getenv("TEST_TMPDIR"), "/covariance");
  SaveTestCheckpoint(base + "1.pt", {}, true, 1.0);
  SaveTestCheckpoint(base + "3.pt", {}, true, 3.0);
  std::vector<std::vector<Result>> runs;
  for (const std::string& path : {base + "1.pt", base + "3.pt", Checkpoint()}) {
    ASSERT_OK_AND_ASSIGN(auto r, Refiner::Create(path, Options()));
    int sweep = 0;
    std::vector<Result> all;
    for (int k = 0; k < 6; ++k) {
      AddSweepsTo(r.get(), &sweep, k);
      ASSERT_OK_AND_ASSIGN(auto results, r->Refine(Us(10 * k), {CarAt("a", 0.5 * k)}));
      all.insert(all.end(), results.begin(), results.end());
    }
    runs.push_back(all);
  }
  int refined = 0;
  for (size_t i = 0; i < runs[0].size(); ++i) {
    const Result& one = runs[0][i];
    const Result& three = runs[1][i];
    EXPECT_FALSE(runs[2][i].velocity_covariance_mps2.has_value()) << i;
    if (one.outcome != Outcome::kRefined) {
      EXPECT_FALSE(one.velocity_covariance_mps2.has_value()) << i;
      continue;
    }
    ++refined;
    ASSERT_TRUE(one.velocity_covariance_mps2.has_value()) << i;
    ASSERT_TRUE(three.velocity_covariance_mps2.has_value()) << i;
    const auto& c = *one.velocity_covariance_mps2;
    EXPECT_GT(c[0], 0) << i;
    EXPECT_GT(c[2], 0) << i;
    EXPECT_GT(c[0] * c[2] - c[1] * c[1], 0) << i;
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR((*three.velocity_covariance_mps2)[k], 3 * c[k], 1e-9 * (1 + std::abs(c[k])));
    }
    EXPECT_EQ(one.velocity_mps, three.velocity_mps) << i;
  }
  EXPECT_EQ(refined, 3);
}

TEST(RefinerTest, AMissedKeyframeOrAnIdSwitchStartsTheHistoryAgain) {
  auto r = Make();
  int sweep = 0;
  for (int k = 0; k < 4; ++k) {
    AddSweepsTo(r.get(), &sweep, k);
    std::vector<Track> tracks = {CarAt("kept", 0.5 * k)};
    if (k != 2) tracks.push_back(CarAt("missed", 0.5 * k, -8));
    tracks.push_back(CarAt(k < 3 ? "old-id" : "new-id", 0.5 * k, 20));
    ASSERT_OK_AND_ASSIGN(auto results, r->Refine(Us(10 * k), tracks));
    if (k == 3) {
      EXPECT_EQ(results[0].outcome, Outcome::kRefined);
      EXPECT_EQ(results[1].outcome, Outcome::kShortHistory);
      EXPECT_EQ(results[1].history_frames, 1);
      EXPECT_EQ(results[2].outcome, Outcome::kShortHistory);
      EXPECT_EQ(results[2].history_frames, 1);
    }
  }
}

TEST(RefinerTest, KeyframesTooFarApartAndBoxesOffTheGridFallBack) {
  auto r = Make();
  int sweep = 0;
  for (int k : {0, 1, 2, 5}) {  // 1.5 s between the last two
    AddSweepsTo(r.get(), &sweep, k);
    ASSERT_OK_AND_ASSIGN(auto results,
                         r->Refine(Us(10 * k), {CarAt("a", 0.5 * k), CarAt("far", 0.5 * k, 80)}));
    if (k == 5) {
      EXPECT_EQ(results[0].outcome, Outcome::kKeyframeGap);
      EXPECT_THAT(results[0].reason, HasSubstr("0.75 s"));
    }
  }
  for (int k = 6; k < 9; ++k) {
    AddSweepsTo(r.get(), &sweep, k);
    ASSERT_OK_AND_ASSIGN(auto results,
                         r->Refine(Us(10 * k), {CarAt("a", 0.5 * k), CarAt("far", 0.5 * k, 80)}));
    if (k == 8) {  // the window 2.5..4 s has no gap any more
      EXPECT_EQ(results[0].outcome, Outcome::kRefined) << results[0].reason;
      EXPECT_EQ(results[1].outcome, Outcome::kOutOfRange);
      EXPECT_THAT(results[1].reason, HasSubstr("50 m"));
    }
  }
}

TEST(RefinerTest, BadInputIsRefusedWithItsPlaceAndLeavesTheRefinerAsItWas) {
  auto r = Make();
  std::vector<float> p = Points(0);
  p[4 * 17 + 1] = std::nanf("");
  EXPECT_THAT(r->AddSweep(p.data(), p.size() / 4, EgoAt(0), Us(0)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("point 17 field y")));
  p = Points(0);
  Pose bad = EgoAt(0);
  bad.rotation_wxyz = {2, 0, 0, 0};
  EXPECT_THAT(r->AddSweep(p.data(), p.size() / 4, bad, Us(0)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not a unit quaternion")));
  EXPECT_EQ(r->BytesHeld().sweep_bytes, 0u);
  // The same timestamp is still free after the refusals.
  ASSERT_OK(r->AddSweep(p.data(), p.size() / 4, EgoAt(0), Us(0)));
  EXPECT_THAT(r->AddSweep(p.data(), p.size() / 4, EgoAt(0), Us(0)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not after the previous")));
  EXPECT_THAT(r->Refine(Us(1), {}), StatusIs(absl::StatusCode::kInvalidArgument,
                                             HasSubstr("AddSweep the keyframe's sweep first")));
  Track zero = CarAt("z", 0);
  zero.box.size_wlh_m[1] = 0;
  EXPECT_THAT(r->Refine(Us(0), {CarAt("a", 0), zero}),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("track 1 (id 'z'): box.size_wlh_m must be finite and > 0")));
  EXPECT_THAT(r->Refine(Us(0), {CarAt("a", 0), CarAt("a", 0)}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'a' is repeated")));
  Track nan_velocity = CarAt("v", 0);
  nan_velocity.velocity_mps = std::array<double, 2>{std::nan(""), 0};
  EXPECT_THAT(r->Refine(Us(0), {nan_velocity}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("velocity_mps")));
  EXPECT_THAT(r->Refine(Us(0), {Track{}}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("track_id is empty")));
  // None of that was taken: the keyframe is still new.
  ASSERT_OK_AND_ASSIGN(auto results, r->Refine(Us(0), {CarAt("a", 0)}));
  EXPECT_EQ(results[0].history_frames, 1);
  Options too_small;
  too_small.max_points_per_sweep = 10;
  EXPECT_THAT(Make(too_small)->AddSweep(p.data(), p.size() / 4, EgoAt(0), Us(0)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("max_points_per_sweep")));
}

TEST(RefinerTest, CreateNamesTheFileAndTheOption) {
  EXPECT_THAT(Refiner::Create("/nonexistent/checkpoint.pt").status(),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("/nonexistent/checkpoint.pt")));
  Options options;
  options.num_threads = 0;
  EXPECT_THAT(Refiner::Create(Checkpoint(), options).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("Options.num_threads")));
  options = {};
  options.T_ego_from_lidar.rotation_wxyz = {0, 0, 0, 0};
  EXPECT_THAT(Refiner::Create(Checkpoint(), options).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("T_ego_from_lidar")));
  // An offline model (frames after its target) cannot run online.
  const std::string offline = absl::StrCat(std::getenv("TEST_TMPDIR"), "/offline.pt");
  SaveTestCheckpoint(offline, {}, false, 1.0, /*num_future_frames=*/2);
  EXPECT_THAT(Refiner::Create(offline).status(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr(offline), HasSubstr("offline model"))));
}

TEST(RefinerTest, ClassesAreTheCheckpointsOrCarBeforeTheyWereRecorded) {
  ASSERT_OK_AND_ASSIGN(auto before, Refiner::Create(Checkpoint()));
  EXPECT_EQ(before->classes(), std::vector<std::string>{"car"});
  ASSERT_OK_AND_ASSIGN(auto two, Refiner::Create(CheckpointOf("two", {"pedestrian", "bicycle"})));
  EXPECT_EQ(two->classes(), (std::vector<std::string>{"pedestrian", "bicycle"}));
  for (const auto& [name, bad] : {std::pair{"horse", std::vector<std::string>{"car", "horse"}},
                                  std::pair{"twice", std::vector<std::string>{"car", "car"}}}) {
    const std::string path = CheckpointOf(name, bad);
    EXPECT_THAT(Refiner::Create(path).status(),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         AllOf(HasSubstr(path), HasSubstr("detection_names[1]"))));
  }
}

TEST(RefinerTest, MemoryStaysBoundedAndTracksThatLeaveAreForgotten) {
  auto r = Make();
  int sweep = 0;
  MemoryUse at8;
  for (int k = 0; k < 30; ++k) {
    AddSweepsTo(r.get(), &sweep, k);
    std::vector<Track> tracks;
    // 20 tracks that each live 3 keyframes: ids never come back.
    for (int i = 0; i < 20; ++i) {
      tracks.push_back(CarAt(absl::StrCat("t", (k / 3) * 100 + i), 0.5 * k, -30 + 3 * i));
    }
    ASSERT_OK(r->Refine(Us(10 * k), tracks).status());
    if (k == 8) at8 = r->BytesHeld();
  }
  const MemoryUse at30 = r->BytesHeld();
  EXPECT_EQ(at30.sweep_bytes, at8.sweep_bytes);  // the last nsweeps sweeps, all the same size
  EXPECT_LE(at30.keyframe_bytes, at8.keyframe_bytes * 11 / 10);
  EXPECT_LE(at30.track_bytes, at8.track_bytes * 11 / 10);
  // 10 sweeps of 2000 points, 16 bytes each.
  EXPECT_GE(at30.sweep_bytes, 10u * 2000 * 16);
  EXPECT_LE(at30.sweep_bytes, 10u * 2000 * 16 + 10 * 1024);
  r->Reset();
  EXPECT_EQ(r->BytesHeld().total(), 0u);
}

TEST(RefinerTest, TheSameStreamGivesTheSameVelocitiesWhateverTheThreads) {
  std::vector<std::vector<Result>> runs;
  for (int threads : {1, 2}) {
    Options options;
    options.num_threads = threads;
    auto r = Make(options);
    int sweep = 0;
    std::vector<Result> all;
    for (int k = 0; k < 6; ++k) {
      AddSweepsTo(r.get(), &sweep, k);
      std::vector<Track> tracks;
      for (int i = 0; i < 5; ++i) tracks.push_back(CarAt(absl::StrCat(i), 0.5 * k, -20 + 8 * i));
      ASSERT_OK_AND_ASSIGN(auto results, r->Refine(Us(10 * k), tracks));
      all.insert(all.end(), results.begin(), results.end());
    }
    runs.push_back(all);
  }
  ASSERT_EQ(runs[0].size(), runs[1].size());
  int refined = 0;
  for (size_t i = 0; i < runs[0].size(); ++i) {
    EXPECT_EQ(runs[0][i].outcome, runs[1][i].outcome);
    if (runs[0][i].outcome != Outcome::kRefined) continue;
    ++refined;
    EXPECT_EQ(runs[0][i].velocity_mps, runs[1][i].velocity_mps) << i;
  }
  EXPECT_EQ(refined, 15);
}

}  // namespace
}  // namespace bevel::refiner
