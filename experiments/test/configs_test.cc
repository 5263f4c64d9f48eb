// Every checked-in experiment config parses strictly and resolves; the paper's and the
// ablations' say what they claim.
#include <functional>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "base/textproto.h"
#include "experiments/pipeline.h"
#include "experiments/tracker_training.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "learning/learning_config.h"

namespace bevel::experiments {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

ExperimentConfig Load(const std::string& name) {
  auto config = LoadExperimentConfig(absl::StrCat("experiments/configs/", name), "");
  EXPECT_OK(config.status()) << name;
  return config.ok() ? *config : ExperimentConfig();
}

TEST(ConfigsTest, PaperConfigurationIsTheSpecs) {
  const ExperimentConfig c = Load("paper.textproto");
  EXPECT_EQ(c.input().bev().extent_m() / c.input().bev().cell_size_m(), 500);
  EXPECT_EQ(c.input().bev().nsweeps(), 10);
  EXPECT_EQ(c.input().crop().size_cells(), 64);
  EXPECT_EQ(c.input().crop().nsweeps(), 3);
  EXPECT_EQ(c.input().num_frames(), 4);
  EXPECT_EQ(learning::FusionWidth(c.model()), 448);
  EXPECT_EQ(c.model().head_hidden_dim(), 318);
  EXPECT_EQ(c.train().epochs(), 30);
  EXPECT_EQ(c.train().batch_size(), 10);
  EXPECT_EQ(c.train().accumulation_steps(), 4);
  EXPECT_DOUBLE_EQ(c.train().learning_rate(), 2e-4);
  EXPECT_DOUBLE_EQ(c.train().huber_delta(), 0.5);
  EXPECT_DOUBLE_EQ(c.noise().scale(), 0.5);
  EXPECT_TRUE(c.model().use_bev() && c.model().use_crop() && c.model().residual());
}

TEST(ConfigsTest, PerClassModelsAreTheCarGradeModelsOnTheirClass) {
  // issue30/: each seed's lidar (and seed 1's camera) grade model with the class's windows (and
  // the pedestrian's crop cells), from the same seed's box-noise model; nothing else differs.
  for (const auto& [file, category, cell_m, seeds] :
       {std::tuple{"pedestrian", "human.pedestrian.adult", 0.25, 3},
        std::tuple{"truck", "vehicle.truck", 0.5, 3},
        std::tuple{"bus", "vehicle.bus.rigid", 0.5, 1},
        std::tuple{"motorcycle", "vehicle.motorcycle", 0.25, 1},
        std::tuple{"bicycle", "vehicle.bicycle", 0.25, 1},
        std::tuple{"trailer", "vehicle.trailer", 0.5, 1}}) {
    for (const std::string grade : {"lidar", "camera"}) {
      for (int s = 1; s <= (grade == "lidar" ? seeds : 1); ++s) {
        SCOPED_TRACE(absl::StrCat(file, " ", grade, " seed ", s));
        ExperimentConfig c =
            Load(absl::StrCat("issue30/", file, "_", grade, "_seed", s, ".textproto"));
        const ExperimentConfig car =
            Load(absl::StrCat("issue27/", grade, "_warm_seed", s, ".textproto"));
        EXPECT_EQ(c.windows().category(), category);
        EXPECT_EQ(c.input().crop().cell_size_m(), cell_m);
        c.mutable_windows()->set_category(car.windows().category());
        c.mutable_input()->mutable_crop()->set_cell_size_m(car.input().crop().cell_size_m());
        c.set_name(car.name());
        EXPECT_EQ(ToTextProto(c), ToTextProto(car));
      }
    }
  }
}

TEST(ConfigsTest, CovarianceConfigsAreTheCarGradeModelsWithAHeadAlone) {
  // issue31/: the grade's car model (issue27/<grade>_warm_seed1) with a covariance head and
  // every other submodule frozen, warm from its trained checkpoint; the fresh variant fits the
  // head on unseen tracker draws with that model's normalization. Nothing else differs.
  for (const std::string grade : {"lidar", "camera"}) {
    SCOPED_TRACE(grade);
    const ExperimentConfig car = Load(absl::StrCat("issue27/", grade, "_warm_seed1.textproto"));
    for (const std::string variant : {"covariance", "covariance_fresh"}) {
      ExperimentConfig c = Load(absl::StrCat("issue31/", grade, "_", variant, "_seed1.textproto"));
      EXPECT_TRUE(c.model().uncertainty());
      EXPECT_EQ(c.train().freeze_size(), 5);
      EXPECT_EQ(c.tracker_training().init_checkpoint(),
                absl::StrCat("runs/i45/", grade, "_car/checkpoint.pt"));
      const bool fresh = variant == "covariance_fresh";
      EXPECT_EQ(c.tracker_training().first_draw(), fresh ? 3 : 0);
      EXPECT_EQ(c.tracker_training().init_normalization(), fresh);
      c.mutable_model()->set_uncertainty(false);
      *c.mutable_train() = car.train();
      *c.mutable_tracker_training() = car.tracker_training();
      c.set_name(car.name());
      EXPECT_EQ(ToTextProto(c), ToTextProto(car));
    }
  }
}

// `offline` with its window's frames set back to `base`'s: equal to `base` but for the name.
void ExpectTheOfflineTwinOf(ExperimentConfig offline, const ExperimentConfig& base) {
  EXPECT_EQ(offline.windows().num_frames(), 7);
  EXPECT_EQ(offline.input().num_future_frames(), 3);
  offline.mutable_windows()->set_num_frames(base.windows().num_frames());
  offline.mutable_windows()->clear_num_future_frames();
  offline.mutable_input()->set_num_frames(base.input().num_frames());
  offline.mutable_input()->set_min_frames(base.input().min_frames());
  offline.mutable_input()->clear_num_future_frames();
  offline.set_name(base.name());
  EXPECT_EQ(ToTextProto(offline), ToTextProto(base));
}

TEST(ConfigsTest, TheOfflineConfigIsTheBenchWithCentredWindowsOnVal) {
  // issue32/offline_val: the bench with 3 + 1 + 3 windows, scored on val; nothing else differs.
  const ExperimentConfig bench = Load("bench.textproto");
  ExperimentConfig c = Load("issue32/offline_val.textproto");
  EXPECT_EQ(c.windows().num_frames(), 7);
  EXPECT_EQ(c.windows().num_future_frames(), 3);
  EXPECT_EQ(FinalSplit(c), "val");
  c.mutable_windows()->set_num_frames(bench.windows().num_frames());
  c.mutable_windows()->clear_num_future_frames();
  // The model input's frame counts follow the windows' (resolved from them).
  EXPECT_EQ(c.input().num_frames(), 7);
  c.mutable_input()->set_num_frames(bench.input().num_frames());
  c.mutable_input()->set_min_frames(bench.input().min_frames());
  c.mutable_input()->clear_num_future_frames();
  c.set_test_split(bench.test_split());
  c.set_name(bench.name());
  EXPECT_EQ(ToTextProto(c), ToTextProto(bench));
  // issue32/offline_val_tuned: the same with lidar_fused's knobs tuned on those windows.
  ExperimentConfig tuned = Load("issue32/offline_val_tuned.textproto");
  EXPECT_EQ(tuned.lidar().fused_flow_std_mps(), 0.2);
  *tuned.mutable_lidar() = Load("issue32/offline_val.textproto").lidar();
  tuned.set_name("bench_offline_val");
  EXPECT_EQ(ToTextProto(tuned), ToTextProto(Load("issue32/offline_val.textproto")));
  // issue32/offline_test: that config on the test split, nothing else.
  ExperimentConfig final_config = Load("issue32/offline_test.textproto");
  EXPECT_EQ(FinalSplit(final_config), "test");
  final_config.set_test_split("");
  final_config.set_name("bench_offline_val_tuned");
  EXPECT_EQ(ToTextProto(final_config), ToTextProto(Load("issue32/offline_val_tuned.textproto")));
  // issue32/offline_seed1: issue27/seed1's model on those windows, an offline model input.
  const ExperimentConfig seed1 = Load("issue27/seed1.textproto");
  EXPECT_FALSE(seed1.input().has_num_future_frames());  // causal configs stay as they were
  ExpectTheOfflineTwinOf(Load("issue32/offline_seed1.textproto"), seed1);
}

TEST(ConfigsTest, TheWholeTrackModelsAreTheirOnlineTwinsOnCentredWindows) {
  // issue32/lidar_offline_seed1: bench_detector_lidar (tracker-trained) on offline windows.
  const ExperimentConfig lidar = Load("issue32/lidar_offline_seed1.textproto");
  EXPECT_EQ(lidar.input().min_frames(), 1);
  ExpectTheOfflineTwinOf(lidar, Load("bench_detector_lidar.textproto"));
  // issue32/lidar_offline_rts_seed1 and _fd_seed1: that model correcting the Kalman + RTS
  // velocity, or the finite difference, instead.
  for (const auto& [file, prior] :
       {std::pair{"issue32/lidar_offline_rts_seed1.textproto", learning::ModelConfig::KALMAN_RTS},
        std::pair{"issue32/lidar_offline_fd_seed1.textproto",
                  learning::ModelConfig::FINITE_DIFFERENCE}}) {
    ExperimentConfig other = Load(file);
    EXPECT_EQ(other.model().prior(), prior);
    EXPECT_EQ(other.input().min_frames(), 2);
    other.mutable_model()->set_prior(lidar.model().prior());
    other.mutable_input()->set_min_frames(lidar.input().min_frames());
    other.set_name(lidar.name());
    EXPECT_EQ(ToTextProto(other), ToTextProto(lidar)) << file;
  }
  // issue32/camera_offline_seed1: issue32/camera_online_seed1 on offline windows, and that the
  // camera grade's model with one tracker draw and 8 epochs.
  const ExperimentConfig camera = Load("issue32/camera_online_seed1.textproto");
  EXPECT_EQ(camera.tracker_training().train_draws(), 1);
  EXPECT_EQ(camera.train().epochs(), 8);
  ExpectTheOfflineTwinOf(Load("issue32/camera_offline_seed1.textproto"), camera);
  // issue32/camera_offline_fd_seed1: that on the finite-difference prior.
  ExperimentConfig camera_fd = Load("issue32/camera_offline_fd_seed1.textproto");
  EXPECT_EQ(camera_fd.model().prior(), learning::ModelConfig::FINITE_DIFFERENCE);
  EXPECT_EQ(camera_fd.input().min_frames(), 2);
  camera_fd.mutable_model()->set_prior(learning::ModelConfig::DETECTOR);
  camera_fd.mutable_input()->set_min_frames(1);
  camera_fd.set_name("bench_detector_camera_offline_seed1");
  EXPECT_EQ(ToTextProto(camera_fd), ToTextProto(Load("issue32/camera_offline_seed1.textproto")));
  // issue32/demo_offline: the demo's model on offline windows.
  const ExperimentConfig demo = Load("issue32/demo_offline.textproto");
  ExpectTheOfflineTwinOf(demo, Load("demo.textproto"));
  // issue32/demo_offline_tracker: that, trained as the demo's second model is.
  ExperimentConfig tracker = Load("issue32/demo_offline_tracker.textproto");
  ASSERT_OK_AND_ASSIGN(ExperimentConfig expected, TrackerTrainedConfig(demo, "camera", 12));
  tracker.set_name(expected.name());
  EXPECT_EQ(ToTextProto(tracker), ToTextProto(expected));
}

TEST(ConfigsTest, AblationsChangeOneThingEach) {
  const ExperimentConfig demo = Load("demo.textproto");
  EXPECT_TRUE(demo.model().use_bev() && demo.model().use_crop() && demo.model().residual());
  EXPECT_EQ(demo.model().prior(), learning::ModelConfig::FINITE_DIFFERENCE);
  const ExperimentConfig no_crop = Load("ablation_no_crop.textproto");
  EXPECT_FALSE(no_crop.model().use_crop());
  EXPECT_TRUE(no_crop.model().use_bev());
  const ExperimentConfig no_bev = Load("ablation_no_bev.textproto");
  EXPECT_FALSE(no_bev.model().use_bev());
  EXPECT_TRUE(no_bev.model().use_crop());
  const ExperimentConfig direct = Load("ablation_direct.textproto");
  EXPECT_FALSE(direct.model().residual());
  const ExperimentConfig kalman = Load("ablation_kalman_prior.textproto");
  EXPECT_EQ(kalman.model().prior(), learning::ModelConfig::KALMAN_RTS);
  const ExperimentConfig lidar = Load("ablation_lidar_prior.textproto");
  EXPECT_EQ(lidar.model().prior(), learning::ModelConfig::LIDAR_REFIT_KALMAN);
  // The LiDAR prior's settings travel in the checkpoint's input; no other prior carries them.
  EXPECT_TRUE(lidar.input().has_lidar());
  EXPECT_FALSE(demo.input().has_lidar());
  EXPECT_EQ(lidar.input().lidar().margin_m(), demo.lidar().margin_m());
  for (const ExperimentConfig* c : {&no_crop, &no_bev, &direct, &kalman, &lidar}) {
    EXPECT_EQ(c->train().epochs(), demo.train().epochs()) << c->name();
    EXPECT_NE(c->name(), demo.name());
  }
}

// The benchmark: an untouched test split, three seeds, the demo's model; its LiDAR twin differs
// in the prior only.
TEST(ConfigsTest, BenchmarkConfigs) {
  const ExperimentConfig demo = Load("demo.textproto");
  const ExperimentConfig bench = Load("bench.textproto");
  EXPECT_EQ(bench.test_split(), "test");
  EXPECT_EQ(bench.eval_split(), "val");
  EXPECT_EQ(bench.train_split(), "train");
  EXPECT_EQ(bench.train_seeds_size(), 3);
  EXPECT_EQ(bench.data().synthetic_preset(), "bench");
  EXPECT_TRUE(bench.lidar_baselines());
  // The detector-like second noise mode; training keeps the default.
  EXPECT_EQ(bench.second_noise().temporal_correlation(), 0.8);
  EXPECT_EQ(bench.second_noise().occlusion_gain(), 1.5);
  EXPECT_EQ(bench.noise().occlusion_gain(), 0);
  EXPECT_EQ(ToTextProto(bench.model()), ToTextProto(demo.model()));
  EXPECT_EQ(ToTextProto(bench.input()), ToTextProto(demo.input()));
  ExperimentConfig twin = Load("bench_lidar_prior.textproto");
  EXPECT_EQ(twin.model().prior(), learning::ModelConfig::LIDAR_REFIT_KALMAN);
  twin.mutable_model()->set_prior(bench.model().prior());
  twin.mutable_input()->clear_lidar();
  twin.set_name(bench.name());
  EXPECT_EQ(ToTextProto(twin), ToTextProto(bench));
  // The one-seed benchmark: the same but for its seeds.
  ExperimentConfig one = Load("bench_one_seed.textproto");
  ASSERT_EQ(one.train_seeds_size(), 1);
  EXPECT_EQ(one.train_seeds(0), 1u);
  *one.mutable_train_seeds() = bench.train_seeds();
  one.set_name(bench.name());
  EXPECT_EQ(ToTextProto(one), ToTextProto(bench));
  // Trained where it is used: each of the benchmark's grade models is the one-seed benchmark
  // as TrackerTrainedConfig makes it (the demo's second model) with its draws, epochs and rate
  // (chosen per grade on val, docs/benchmark.md). bench_detector_<grade>.textproto trains the
  // same model alone, from a fresh start, with the draws and epochs chosen on val for that.
  ASSERT_EQ(bench.grade_models_size(), 2);
  EXPECT_EQ(bench.grade_models(0).grade(), "lidar");
  EXPECT_EQ(bench.grade_models(1).grade(), "camera");
  for (const GradeModelConfig& g : bench.grade_models()) {
    ExperimentConfig c = Load(absl::StrCat("bench_detector_", g.grade(), ".textproto"));
    EXPECT_EQ(c.model().prior(), learning::ModelConfig::DETECTOR);
    EXPECT_EQ(c.input().min_frames(), 1);
    ASSERT_OK_AND_ASSIGN(
        ExperimentConfig expected,
        TrackerTrainedConfig(Load("bench_one_seed.textproto"), g.grade(), g.epochs()));
    expected.set_name(c.name());
    expected.mutable_tracker_training()->set_train_draws(g.train_draws());
    if (g.learning_rate() > 0) expected.mutable_train()->set_learning_rate(g.learning_rate());
    c.mutable_tracker_training()->set_train_draws(g.train_draws());
    c.mutable_train()->set_epochs(g.epochs());
    if (g.learning_rate() > 0) c.mutable_train()->set_learning_rate(g.learning_rate());
    EXPECT_EQ(ToTextProto(c), ToTextProto(expected)) << g.grade();
  }
}

// The models of docs/benchmark.md's warm-started grade models, trained one at a time with
// `train` from configs/issue27/: each is what the benchmark trains for that seed (SeedConfig)
// and grade entry (warm from runs/i27/seed_<s>/ instead of the benchmark's own seed_<s>/).
TEST(ConfigsTest, Issue27OverlaysAreTheBenchmarksModels) {
  const ExperimentConfig bench = Load("bench.textproto");
  for (int s = 1; s <= 3; ++s) {
    ExperimentConfig seed = Load(absl::StrCat("issue27/seed", s, ".textproto"));
    ExperimentConfig expected = bench;
    expected.mutable_train()->set_seed(s);
    EXPECT_EQ(ToTextProto(seed.train()), ToTextProto(expected.train())) << s;
    EXPECT_EQ(ToTextProto(seed.model()), ToTextProto(expected.model())) << s;
    EXPECT_EQ(ToTextProto(seed.input()), ToTextProto(expected.input())) << s;
    for (const GradeModelConfig& g : bench.grade_models()) {
      EXPECT_TRUE(g.warm_start()) << g.grade();
      ExperimentConfig c = Load(absl::StrCat("issue27/", g.grade(), "_warm_seed", s, ".textproto"));
      EXPECT_THAT(c.tracker_training().init_checkpoint(),
                  ::testing::EndsWith(absl::StrCat("runs/i27/seed_", s, "/checkpoint.pt")));
      ASSERT_OK_AND_ASSIGN(ExperimentConfig want,
                           TrackerTrainedConfig(expected, g.grade(), g.epochs()));
      want.mutable_tracker_training()->set_train_draws(g.train_draws());
      if (g.learning_rate() > 0) want.mutable_train()->set_learning_rate(g.learning_rate());
      want.mutable_tracker_training()->set_init_checkpoint(c.tracker_training().init_checkpoint());
      for (ExperimentConfig* x : {&c, &want}) {
        x->clear_name();
        x->clear_train_seeds();
      }
      EXPECT_EQ(ToTextProto(c), ToTextProto(want)) << g.grade() << " seed " << s;
    }
  }
}

TEST(ConfigsTest, OneFrameWindowsNeedTheDetectorPrior) {
  const std::string dir = std::getenv("TEST_TMPDIR");
  ASSERT_OK(
      WriteFileAtomically(absl::StrCat(dir, "/one_frame.textproto"), "input { min_frames: 1 }\n"));
  EXPECT_THAT(LoadExperimentConfig(absl::StrCat(dir, "/one_frame.textproto"), "").status(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("input.min_frames 1 needs model.prior DETECTOR")));
  ASSERT_OK(WriteFileAtomically(absl::StrCat(dir, "/draws.textproto"),
                                "tracker_training { grade: \"lidar\" train_draws: 0 }\n"));
  EXPECT_THAT(LoadExperimentConfig(absl::StrCat(dir, "/draws.textproto"), "").status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("train_draws (0)")));
  ASSERT_OK(WriteFileAtomically(absl::StrCat(dir, "/grade.textproto"),
                                "tracker_training { grade: \"radar\" }\n"));
  EXPECT_THAT(LoadExperimentConfig(absl::StrCat(dir, "/grade.textproto"), "").status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("radar")));
  // The benchmark's grade models: each field checked and named.
  for (const auto& [text, message] :
       {std::pair("grade_models { grade: \"radar\" }", "grade_models[0].grade"),
        std::pair("grade_models { grade: \"lidar\" epochs: 0 }", "grade_models[0].epochs (0)"),
        std::pair("grade_models { grade: \"lidar\" learning_rate: -0.001 }",
                  "grade_models[0].learning_rate (-0.001)"),
        std::pair("grade_models { grade: \"camera\" } grade_models { train_draws: 101 }",
                  "grade_models[1].train_draws (101)"),
        std::pair("grade_models { grade: \"camera\" } grade_models { grade: \"camera\" }",
                  "grade_models[1].grade \"camera\" is also grade_models[0]'s")}) {
    ASSERT_OK(WriteFileAtomically(absl::StrCat(dir, "/grade_models.textproto"), text));
    EXPECT_THAT(LoadExperimentConfig(absl::StrCat(dir, "/grade_models.textproto"), "").status(),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(message)))
        << text;
  }
}

// The ablations are overlays of demo.textproto: resolved, each is the resolved demo with exactly
// its intended change (and the derived values that change brings), nothing else.
TEST(ConfigsTest, AblationOverlaysDifferFromTheDemoExactlyAsIntended) {
  const ExperimentConfig demo = Load("demo.textproto");
  const std::vector<std::pair<std::string, std::function<void(ExperimentConfig*)>>> cases = {
      {"ablation_no_crop", [&](ExperimentConfig* c) { c->mutable_model()->set_use_crop(true); }},
      {"ablation_no_bev", [&](ExperimentConfig* c) { c->mutable_model()->set_use_bev(true); }},
      {"ablation_direct", [&](ExperimentConfig* c) { c->mutable_model()->set_residual(true); }},
      {"ablation_kalman_prior",
       [&](ExperimentConfig* c) { c->mutable_model()->set_prior(demo.model().prior()); }},
      {"ablation_lidar_prior",
       [&](ExperimentConfig* c) {
         c->mutable_model()->set_prior(demo.model().prior());
         c->mutable_input()->clear_lidar();  // derived from the prior
       }},
  };
  for (const auto& [name, undo] : cases) {
    ExperimentConfig c = Load(name + ".textproto");
    EXPECT_EQ(c.name(), name);
    EXPECT_FALSE(c.has_base());  // resolved: everything explicit
    c.set_name(demo.name());
    EXPECT_NE(ToTextProto(c), ToTextProto(demo)) << name << " changes nothing";
    undo(&c);
    EXPECT_EQ(ToTextProto(c), ToTextProto(demo)) << name << " changes more than intended";
  }
}

TEST(ConfigsTest, OverlaysReplaceRepeatedFieldsAndNameTheirBase) {
  const std::string dir = std::getenv("TEST_TMPDIR");
  ASSERT_OK(WriteFileAtomically(absl::StrCat(dir, "/base.textproto"),
                                "name: \"b\"\nmodel { bev_stage_channels: [8, 16, 32] }\n"));
  ASSERT_OK(WriteFileAtomically(absl::StrCat(dir, "/over.textproto"),
                                "base: \"base.textproto\"\nmodel { bev_stage_channels: [4] }\n"));
  ASSERT_OK_AND_ASSIGN(ExperimentConfig c,
                       LoadExperimentConfig(absl::StrCat(dir, "/over.textproto"), ""));
  EXPECT_EQ(c.name(), "b");
  ASSERT_EQ(c.model().bev_stage_channels_size(), 1);
  EXPECT_EQ(c.model().bev_stage_channels(0), 4);
  ASSERT_OK(
      WriteFileAtomically(absl::StrCat(dir, "/lost.textproto"), "base: \"nowhere.textproto\"\n"));
  EXPECT_THAT(LoadExperimentConfig(absl::StrCat(dir, "/lost.textproto"), "").status(),
              StatusIs(absl::StatusCode::kNotFound,
                       AllOf(HasSubstr("lost.textproto: base \"nowhere.textproto\""),
                             HasSubstr("nowhere.textproto"))));
  ASSERT_OK(
      WriteFileAtomically(absl::StrCat(dir, "/loop.textproto"), "base: \"loop.textproto\"\n"));
  EXPECT_THAT(LoadExperimentConfig(absl::StrCat(dir, "/loop.textproto"), "").status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("a cycle?")));
}

TEST(ConfigsTest, AUserValueThatContradictsADerivedOneIsAnError) {
  const std::string dir = std::getenv("TEST_TMPDIR");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"input { num_frames: 6 }", "input.num_frames"},
      {"input { num_future_frames: 2 }", "input.num_future_frames"},
      {"windows { num_frames: 7 num_future_frames: 3 } input { num_future_frames: 1 }",
       "input.num_future_frames"},
      {"input { reference_channel: \"CAM_FRONT\" }", "input.reference_channel"},
      {"input { estimators { sigma_a_mps2: 3 } }", "input.estimators"},
      {"input { lidar { margin_m: 2 } }", "input.lidar"},
      {"noise { scale: 0.8 } estimators { noise_scale: 0.5 }", "estimators.noise_scale (0.5)"},
      {"estimators { noise_scale: 0.7 }", "contradicts noise.scale (0.5)"},
  };
  for (const auto& [text, field] : cases) {
    const std::string path = absl::StrCat(dir, "/derived.textproto");
    ASSERT_OK(WriteFileAtomically(path, text));
    EXPECT_THAT(LoadExperimentConfig(path, "").status(),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         AllOf(HasSubstr("derived.textproto"), HasSubstr(field))))
        << text;
  }
  // The same value as the derived one is fine.
  const std::string path = absl::StrCat(dir, "/same.textproto");
  ASSERT_OK(WriteFileAtomically(path, "input { reference_channel: \"LIDAR_TOP\" }"));
  EXPECT_OK(LoadExperimentConfig(path, "").status());
  // The estimators' noise scale follows the box noise's.
  ASSERT_OK(WriteFileAtomically(path, "noise { scale: 0.8 }"));
  ASSERT_OK_AND_ASSIGN(const ExperimentConfig scaled, LoadExperimentConfig(path, ""));
  EXPECT_EQ(scaled.estimators().noise_scale(), 0.8);
  EXPECT_EQ(scaled.input().estimators().noise_scale(), 0.8);
}

TEST(ConfigsTest, UnknownFieldIsAnErrorNamingFileAndField) {
  const std::string path = absl::StrCat(std::getenv("TEST_TMPDIR"), "/bad.textproto");
  ASSERT_OK(WriteFileAtomically(path, "name: \"x\"\nmodel { bev_embed_dimm: 3 }\n"));
  EXPECT_THAT(LoadExperimentConfig(path, "").status(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       ::testing::AllOf(HasSubstr("bad.textproto"), HasSubstr("bev_embed_dimm"))));
  ASSERT_OK(WriteFileAtomically(path, "input { num_frames: 5 }\n"));
  EXPECT_THAT(LoadExperimentConfig(path, "").status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("num_frames")));
}

}  // namespace
}  // namespace bevel::experiments
