#include "datasets/nuscenes/export.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "base/file.h"
#include "base/npy.h"
#include "base/status_matchers.h"
#include "base/test_dir.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/sweeps.h"
#include "datasets/nuscenes/test/small_dataset.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;
using testing::kVersion;
using testing::SmallDataset;

std::vector<std::vector<std::string>> Csv(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  const std::string text = *ReadFileToString(path);
  for (absl::string_view line : absl::StrSplit(text, '\n', absl::SkipEmpty())) {
    rows.push_back(absl::StrSplit(line, ','));
  }
  return rows;
}

TEST(ExportTest, WritesWhatTheDevkitWouldCompute) {
  SmallDataset data(6, 2, 5.0);
  const int32_t moving = data.AddCar({115, 202, 0.8}, {8, 1});
  data.AddCar({120, 195, 0.8}, {3, 0}, {2});  // a lone annotation: NaN velocity
  ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(data.Write(TestDir()), kVersion));
  const std::string out = TestDir() + "/export";
  ExportOptions options;
  options.samples = 4;
  options.nsweeps = 3;
  ASSERT_OK_AND_ASSIGN(ExportSummary summary, ExportForPython(*nusc, options, out));
  EXPECT_EQ(summary.annotations, 7);
  EXPECT_EQ(summary.nan_velocities, 1);
  EXPECT_EQ(summary.samples, 4);

  const auto velocities = Csv(out + "/velocities.csv");
  ASSERT_EQ(velocities.size(), 8u);
  EXPECT_EQ(velocities[0], (std::vector<std::string>{"token", "vx", "vy", "vz"}));
  int nan_rows = 0;
  for (size_t r = 1; r < velocities.size(); ++r) {
    ASSERT_EQ(velocities[r].size(), 4u);
    const int32_t a = static_cast<int32_t>(r - 1);
    EXPECT_EQ(velocities[r][0], nusc->sample_annotations()[a].token.ToString());
    const Eigen::Vector3d v = BoxVelocity(*nusc, a);
    for (int k = 0; k < 3; ++k) {
      if (std::isnan(v[k])) {
        EXPECT_EQ(velocities[r][k + 1], "nan");
        nan_rows += k == 0;
        continue;
      }
      double parsed;
      ASSERT_TRUE(absl::SimpleAtod(velocities[r][k + 1], &parsed));
      EXPECT_EQ(parsed, v[k]);  // shortest round-trip text: exact
    }
  }
  EXPECT_EQ(nan_rows, 1);
  EXPECT_NEAR(BoxVelocity(*nusc, nusc->InstanceAnnotations(moving)[1]).x(), 8.0, 1e-9);

  // Multisweep: the first 4 keyframes, (4, P) by column and (1, P) time lags.
  for (int32_t sample : FirstKeyframes(*nusc, 4)) {
    const std::string token = nusc->samples()[sample].token.ToString();
    SweepOptions sweep_options;
    sweep_options.nsweeps = 3;
    ASSERT_OK_AND_ASSIGN(PointCloud expected, AccumulateSweeps(*nusc, sample, sweep_options));
    ASSERT_OK_AND_ASSIGN(NpyArray points, ReadNpyFloat32(out + "/multisweep/" + token + ".npy"));
    ASSERT_OK_AND_ASSIGN(NpyArray times,
                         ReadNpyFloat32(out + "/multisweep/" + token + "_times.npy"));
    const int64_t P = static_cast<int64_t>(expected.size());
    ASSERT_EQ(points.shape, (std::vector<int64_t>{4, P}));
    ASSERT_EQ(times.shape, (std::vector<int64_t>{1, P}));
    for (int64_t p = 0; p < P; ++p) {
      EXPECT_EQ(points.data[p], expected.x(p));
      EXPECT_EQ(points.data[P + p], expected.y(p));
      EXPECT_EQ(points.data[2 * P + p], expected.z(p));
      EXPECT_EQ(points.data[3 * P + p], expected.intensity(p));
      EXPECT_EQ(times.data[p], expected.time_lag_s[p]);
    }
  }
  EXPECT_FALSE(FileExists(out + "/multisweep/" +
                          nusc->samples()[FirstKeyframes(*nusc, 5)[4]].token.ToString() + ".npy"));

  // Visibility: six rows per annotation of those keyframes.
  const auto visibility = Csv(out + "/visibility.csv");
  ASSERT_EQ(visibility[0], (std::vector<std::string>{"annotation_token", "camera", "visible"}));
  int annotations = 0;
  for (int32_t sample : FirstKeyframes(*nusc, 4)) {
    annotations += static_cast<int>(nusc->SampleAnnotations(sample).size());
  }
  EXPECT_EQ(visibility.size(), 1u + 6u * annotations);
  EXPECT_EQ(summary.visibility_rows, 6 * annotations);
  int visible = 0;
  for (size_t r = 1; r < visibility.size(); ++r) {
    ASSERT_TRUE(visibility[r][2] == "0" || visibility[r][2] == "1");
    visible += visibility[r][2] == "1";
  }
  EXPECT_GT(visible, 0);  // the car ahead is in CAM_FRONT
}

std::map<std::string, std::string> Snapshot(const std::string& root) {
  std::map<std::string, std::string> out;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(root)) {
    if (entry.is_regular_file()) out[entry.path().string()] = *ReadFileToString(entry.path());
  }
  return out;
}

TEST(ExportTest, AFailedExportLeavesThePreviousOneExactly) {
  SmallDataset data(6, 2, 5.0);
  data.AddCar({115, 202, 0.8}, {8, 1});
  const std::string root = data.Write(TestDir() + "/failing");
  ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(root, kVersion));
  const std::string out = TestDir() + "/failing_export";
  ExportOptions options;
  options.samples = 4;
  ASSERT_OK(ExportForPython(*nusc, options, out).status());
  const auto before = Snapshot(out);
  ASSERT_GT(before.size(), 4u);
  // A keyframe's point file goes missing: the export fails naming it, after velocities.csv
  // would have been written, and the earlier export is exactly as it was.
  const int32_t sample = FirstKeyframes(*nusc, 1)[0];
  const int32_t sd = nusc->SampleDataOf(sample, "LIDAR_TOP");
  const std::string missing = nusc->PathOf(nusc->sample_data()[sd]);
  ASSERT_EQ(std::remove(missing.c_str()), 0);
  const auto failed = ExportForPython(*nusc, options, out);
  ASSERT_FALSE(failed.ok());
  EXPECT_NE(failed.status().message().find(missing), std::string::npos) << failed.status();
  EXPECT_EQ(Snapshot(out), before);
  EXPECT_FALSE(FileExists(out + ".partial." + std::to_string(::getpid())));
  // A directory that is not an export is never replaced.
  const std::string other = TestDir() + "/not_an_export";
  ASSERT_OK(WriteFileAtomically(other + "/notes.txt", "mine"));
  EXPECT_THAT(ExportForPython(*nusc, options, other).status(),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("not an earlier export")));
  EXPECT_TRUE(FileExists(other + "/notes.txt"));
}

TEST(ExportTest, KeyframesOrderedBySceneNameThenTime) {
  SmallDataset data(3, 0, 5.0, "scene-0200");
  // A second scene whose name sorts first, added after it.
  const int32_t log = data.builder.AddLog("elsewhere", "log-2");
  const int32_t scene = data.builder.AddScene("scene-0100", "", log);
  std::vector<int32_t> later;
  for (int k = 0; k < 2; ++k) {
    later.push_back(data.builder.AddSample(scene, testing::kStartUs + 10'000'000 + k * 500'000));
  }
  data.builder.tables().map[0].log_tokens.push_back(data.builder.tables().log[log].token);
  ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(data.Write(TestDir()), kVersion));
  const std::vector<int32_t> order = FirstKeyframes(*nusc, -1);
  ASSERT_EQ(order.size(), 5u);
  EXPECT_EQ(order[0], later[0]);
  EXPECT_EQ(order[1], later[1]);
  EXPECT_EQ(order[2], data.samples[0]);
  EXPECT_EQ(FirstKeyframes(*nusc, 3).size(), 3u);
}

}  // namespace
}  // namespace bevel::nuscenes
