// The experiment steps are chained by what they write: train (and evaluate) into a directory
// that prepare filled read its window index, and train reads its normalization statistics,
// refusing ones made from another config.
#include <cstdlib>

#include "absl/flags/declare.h"
#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/windows.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "learning/window_dataset.h"

ABSL_DECLARE_FLAG(bool, overwrite);

namespace bevel::experiments {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr char kConfig[] = R"txt(
name: "steps_test"
data { dataroot: "DATAROOT" version: "v1.0-synthetic-tiny" synthetic_preset: "tiny" }
windows { split_file: "splits.textproto" }
input { bev { extent_m: 100 cell_size_m: 4 } crop { size_cells: 16 cell_size_m: 1 } }
model {
  bev_stem_channels: 8 bev_stage_channels: [8, 16] bev_blocks_per_stage: 1
  bev_pool_cells: 2 bev_embed_dim: 16 crop_channels: [8, 16] crop_pool_cells: 2
  crop_embed_dim: 16 box_embed_dim: 16 transformer_ffn_dim: 32 head_hidden_dim: 32
}
)txt";

TEST(StepsTest, TrainReadsWhatPrepareWrote) {
  const std::string tmp = std::getenv("TEST_TMPDIR");
  const std::string path = absl::StrCat(tmp, "/steps.textproto");
  ASSERT_OK(WriteFileAtomically(
      path, absl::StrReplaceAll(kConfig, {{"DATAROOT", absl::StrCat(tmp, "/data")}})));
  ASSERT_OK_AND_ASSIGN(ExperimentConfig config, LoadExperimentConfig(path, ""));
  ASSERT_OK_AND_ASSIGN(auto nusc, LoadData(config.data()));
  const std::string run = absl::StrCat(tmp, "/run");

  // The window index: built and written once, then read back by the next step.
  ASSERT_OK_AND_ASSIGN(nuscenes::WindowIndex built, PrepareWindows(*nusc, &config, run));
  ASSERT_GT(built.windows_size(), 2);
  // Drop a window from the file: a step that reads it sees one fewer.
  nuscenes::WindowIndex edited = built;
  edited.mutable_windows()->RemoveLast();
  ASSERT_OK(nuscenes::WriteWindowIndex(run, edited));
  ASSERT_OK_AND_ASSIGN(nuscenes::WindowIndex read, PrepareWindows(*nusc, &config, run));
  EXPECT_EQ(read.windows_size(), built.windows_size() - 1);
  // Another window config is built again, not read.
  ExperimentConfig strided = config;
  strided.mutable_windows()->set_stride(2);
  ASSERT_OK_AND_ASSIGN(nuscenes::WindowIndex rebuilt, PrepareWindows(*nusc, &strided, run));
  EXPECT_LT(rebuilt.windows_size(), built.windows_size());
  EXPECT_EQ(rebuilt.config().stride(), 2);

  // The normalization: absent at first, then exactly what was written.
  ASSERT_OK_AND_ASSIGN(auto none, ReadPreparedNormalization(run, config));
  EXPECT_FALSE(none.has_value());
  ASSERT_OK_AND_ASSIGN(auto train,
                       learning::WindowDataset::Build(*nusc, WindowsOf(built, config.train_split()),
                                                      config.input(), config.model(), 2));
  ASSERT_OK_AND_ASSIGN(const learning::Normalization written,
                       TrainingNormalization(*train, config));
  ASSERT_OK(WriteNormalization(run, written, config));
  ASSERT_OK_AND_ASSIGN(auto prepared, ReadPreparedNormalization(run, config));
  ASSERT_TRUE(prepared.has_value());
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(*prepared, written));
  // Computing them again gives the same statistics: one training noise draw, not two seeds.
  ASSERT_OK_AND_ASSIGN(const learning::Normalization again, TrainingNormalization(*train, config));
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(again, written));

  // Statistics made from another config are refused, naming the file.
  for (int change = 0; change < 3; ++change) {
    ExperimentConfig other = config;
    if (change == 0) other.mutable_train()->set_seed(config.train().seed() + 1);
    if (change == 1) other.mutable_input()->mutable_bev()->set_cell_size_m(5);
    if (change == 2) other.mutable_windows()->set_stride(2);
    EXPECT_THAT(ReadPreparedNormalization(run, other),
                StatusIs(absl::StatusCode::kFailedPrecondition,
                         HasSubstr(absl::StrCat(run, "/normalization.textproto"))))
        << change;
  }
  // Settings the statistics do not depend on change nothing.
  ExperimentConfig later = config;
  later.mutable_train()->set_epochs(config.train().epochs() + 3);
  later.set_bootstrap_resamples(config.bootstrap_resamples() + 100);
  EXPECT_OK(ReadPreparedNormalization(run, later).status());
}

TEST(StepsTest, ARunDirectoryHoldsOneConfig) {
  const std::string tmp = std::getenv("TEST_TMPDIR");
  const std::string path = absl::StrCat(tmp, "/guard.textproto");
  const std::string text = absl::StrReplaceAll(kConfig, {{"DATAROOT", absl::StrCat(tmp, "/data")}});
  ASSERT_OK(WriteFileAtomically(path, text));
  const std::string run = absl::StrCat(tmp, "/guarded");
  {
    // A step that stops before committing leaves no run directory.
    ASSERT_OK(StartRun(path, "", run).status());
    EXPECT_FALSE(FileExists(run));
  }
  {
    ASSERT_OK_AND_ASSIGN(StartedRun first, StartRun(path, "", run));
    ASSERT_OK(WriteFileAtomically(absl::StrCat(first.dir.path(), "/checkpoint.pt"),
                                  "from the first config"));
    ASSERT_OK(first.dir.Commit());
  }
  EXPECT_TRUE(FileExists(absl::StrCat(run, "/config.textproto")));
  ASSERT_OK(StartRun(path, "", run).status());  // the same config again: fine
  // Another config into the same directory: refused, naming the difference; nothing changed.
  ASSERT_OK(WriteFileAtomically(path, text + "seed: 99\n"));
  EXPECT_THAT(StartRun(path, "", run),
              StatusIs(absl::StatusCode::kFailedPrecondition,
                       AllOf(HasSubstr(run), HasSubstr("seed"), HasSubstr("--overwrite"))));
  EXPECT_TRUE(FileExists(absl::StrCat(run, "/checkpoint.pt")));
  // --overwrite replaces that run, but only when the new step commits.
  absl::SetFlag(&FLAGS_overwrite, true);
  ASSERT_OK_AND_ASSIGN(StartedRun second, StartRun(path, "", run));
  absl::SetFlag(&FLAGS_overwrite, false);
  EXPECT_EQ(second.config.seed(), 99u);
  EXPECT_TRUE(FileExists(absl::StrCat(run, "/checkpoint.pt")));
  EXPECT_FALSE(FileExists(absl::StrCat(second.dir.path(), "/checkpoint.pt")));
  ASSERT_OK(second.dir.Commit());
  EXPECT_FALSE(FileExists(absl::StrCat(run, "/checkpoint.pt")));
  // Another live process holds the directory: refused, naming it.
  const std::string other = absl::StrCat(tmp, "/held");
  ASSERT_OK_AND_ASSIGN(DirectoryLock lock, DirectoryLock::Acquire(other));
  EXPECT_THAT(StartRun(path, "", other),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("in use by process")));
}

}  // namespace
}  // namespace bevel::experiments
