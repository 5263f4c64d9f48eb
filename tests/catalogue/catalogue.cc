#include "tests/catalogue/catalogue.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/test/small_dataset.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "estimation/track.h"
#include "gtest/gtest.h"
#include "learning/checkpoint.h"
#include "learning/learning_config.h"
#include "learning/model.h"

namespace bevel::catalogue {

namespace fs = std::filesystem;

std::string Tmp() { return std::getenv("TEST_TMPDIR"); }

std::map<std::string, std::string> Snapshot(const std::string& root) {
  std::map<std::string, std::string> out;
  std::error_code error;
  if (!fs::exists(root, error)) return out;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    // A lock file holds its last holder's pid: not an output.
    if (entry.is_regular_file() && entry.path().extension() != ".lock") {
      out[fs::relative(entry.path(), root).string()] = *ReadFileToString(entry.path().string());
    }
  }
  return out;
}

std::map<std::string, int> RunCases(const std::vector<Case>& cases, const std::string& prefix) {
  std::map<std::string, int> per_category;
  for (size_t i = 0; i < cases.size(); ++i) {
    const Case& c = cases[i];
    SCOPED_TRACE(absl::StrCat(c.category, ": ", c.name));
    const std::string dir = absl::StrCat(Tmp(), "/", prefix, i);
    EXPECT_OK(MakeDirectories(dir));
    if (c.prepare) c.prepare(dir);
    const auto prepared = Snapshot(dir);
    const absl::Status status = c.run(dir);
    if (c.prepare) {
      EXPECT_TRUE(Snapshot(dir) == prepared) << "the step changed its directory";
    }
    EXPECT_EQ(status.code(), c.code) << status;
    for (const std::string& n : c.named) {
      EXPECT_NE(status.message().find(n), absl::string_view::npos)
          << "the message does not name \"" << n << "\": " << status;
    }
    // Nothing left behind: no staging folder or temporary beside or inside the directory.
    for (const auto& [path, bytes] : Snapshot(dir)) {
      EXPECT_EQ(path.find(".partial."), std::string::npos) << path;
      EXPECT_EQ(path.find(".tmp."), std::string::npos) << path;
    }
    std::printf("[%s] %s: %s\n", c.category.c_str(), c.name.c_str(), status.ToString().c_str());
    ++per_category[c.category];
  }
  std::string counts;
  for (const auto& [category, n] : per_category) absl::StrAppend(&counts, category, " ", n, "; ");
  std::printf("catalogue: %zu cases (%s)\n", cases.size(), counts.c_str());
  return per_category;
}

std::string SmallDataroot(const std::string& dir) {
  static const std::string* source = [] {
    nuscenes::testing::SmallDataset data(6, 2, 5.0);
    data.AddCar({115, 202, 0.8}, {8, 1});
    data.AddCar({120, 195, 0.8}, {3, 0}, {2});
    return new std::string(data.Write(Tmp() + "/source_dataroot"));
  }();
  fs::copy(*source, dir, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
  return dir;
}

std::vector<estimation::WindowResult> MadeUpResults(int n) {
  std::vector<estimation::WindowResult> results(n);
  for (int i = 0; i < n; ++i) {
    estimation::WindowResult& r = results[i];
    r.window_id = i;
    r.instance_token = absl::StrCat("inst", i / 2);
    r.sample_tokens = {"a", "b", "c", "d"};
    for (int k = 0; k < 4; ++k) {
      estimation::TrackFrame f;
      f.timestamp_us = 1'000'000 + 500'000 * k;
      f.box = {5.0 + (i % 40) + 1.5 * k, 0, 0.8, 4.6, 1.95, 1.73, 0};
      r.truth.push_back(f);
    }
    r.noisy = r.truth;
    r.label = {3, 0};
    r.estimates["fd"] = {3 + 1.0 + 0.1 * (i % 10), 0};
    r.estimates["kalman_rts"] = {3, 0.25};
  }
  return results;
}

std::string WriteRunConfig(const std::string& dir, const std::string& extra) {
  const std::string path = dir + "/c.textproto";
  EXPECT_TRUE(
      WriteFileAtomically(path, absl::StrCat("data { dataroot: \"", dir,
                                             "/data\" version: \"v1.0-synthetic-tiny\" }\n", extra))
          .ok());
  return path;
}

learning::CheckpointMeta TestCheckpointMeta() {
  learning::CheckpointMeta meta;
  EXPECT_OK(learning::ResolveModelConfig(meta.mutable_model()));
  meta.mutable_input()->set_num_frames(kTestCheckpointFrames);
  for (int c = 0; c < kTestCheckpointChannels; ++c) {
    meta.mutable_normalization()->mutable_bev()->add_mean(0);
    meta.mutable_normalization()->mutable_bev()->add_std(1);
  }
  return meta;
}

absl::Status SaveTestCheckpoint(const std::string& path, int epochs_done) {
  learning::CheckpointMeta meta = TestCheckpointMeta();
  learning::TemporalVelocityPredictor net(meta.model(), kTestCheckpointFrames,
                                          kTestCheckpointChannels);
  meta.set_epochs_done(epochs_done);
  return learning::SaveCheckpoint(path, meta, net, nullptr);
}

const std::string& TinySynthetic() {
  static const std::string* root = [] {
    const std::string dir = Tmp() + "/tiny_synthetic";
    absl::StatusOr<synthetic::SyntheticConfig> config = synthetic::PresetConfig("tiny", 7);
    if (!config.ok() || !synthetic::GenerateDataset(*config, dir).ok()) {
      std::fprintf(stderr, "catalogue: cannot generate the tiny synthetic dataset\n");
      std::abort();
    }
    return new std::string(dir);
  }();
  return *root;
}

}  // namespace bevel::catalogue
