#include "tests/fuzz/fuzz_support.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <unistd.h>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/geometry/box.h"
#include "base/geometry/rigid_transform.h"
#include "datasets/nuscenes/dataset_builder.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/point_cloud.h"

// --config=fuzz must really compile with clang: libFuzzer's -fsanitize=fuzzer is clang's.
#if defined(BEVEL_FUZZ) && !defined(__clang__)
#error \
    "--config=fuzz compiles with clang-14; this translation unit was compiled by another compiler"
#endif

namespace bevel::fuzz {

using geometry::RigidTransform;
using nuscenes::DatasetBuilder;

void Die(const std::string& what) {
  std::fprintf(stderr, "fuzz harness: %s\n", what.c_str());
  std::fflush(stderr);
  std::abort();
}

void Report(const std::string& what, const absl::Status& status) {
  static const bool verbose = std::getenv("BEVEL_FUZZ_VERBOSE") != nullptr;
  if (verbose) std::fprintf(stderr, "%s: %s\n", what.c_str(), status.ToString().c_str());
}

namespace {

std::vector<std::string>& TempDirs() {
  static auto* dirs = new std::vector<std::string>();
  return *dirs;
}

void RemoveTempDirs() {
  for (const std::string& dir : TempDirs()) {
    std::error_code ignored;
    std::filesystem::remove_all(dir, ignored);
  }
}

}  // namespace

std::string MakeTempDir(const std::string& name) {
  const char* tmp = std::getenv("TMPDIR");
  std::string pattern =
      absl::StrCat(tmp != nullptr && tmp[0] != '\0' ? tmp : "/tmp", "/bevel-", name, "-XXXXXX");
  if (::mkdtemp(pattern.data()) == nullptr) {
    Die(absl::StrCat("mkdtemp ", pattern, ": ", std::strerror(errno)));
  }
  if (TempDirs().empty()) std::atexit(RemoveTempDirs);
  TempDirs().push_back(pattern);
  return pattern;
}

void WriteFileOrDie(const std::string& path, absl::string_view contents) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
  out.close();
  if (!out) Die(absl::StrCat("cannot write ", path));
}

void RemoveFileOrDie(const std::string& path) {
  if (std::remove(path.c_str()) != 0 && errno != ENOENT) {
    Die(absl::StrCat("cannot remove ", path, ": ", std::strerror(errno)));
  }
}

std::string TinyDataset::TablePath(int table) const {
  return absl::StrCat(dataroot, "/", version, "/", nuscenes::schema::kTableNames[table], ".json");
}

TinyDataset BuildTinyDataset(const std::string& name) {
  constexpr int64_t kStartUs = 1'532'402'927'647'951;
  constexpr int64_t kStepUs = 500'000;
  constexpr int kKeyframes = 3;
  TinyDataset tiny;
  tiny.dataroot = MakeTempDir(name);
  tiny.version = "v1.0-fuzz-tiny";

  DatasetBuilder b(/*token_seed=*/7);
  b.AddStandardTaxonomy();
  const int32_t log = b.AddLog("fuzz-town", "fuzz-log");
  b.AddMap("semantic_prior", "maps/fuzz.png", {log});
  const DatasetBuilder::Rig rig = b.AddNuScenesRig();
  const int32_t scene = b.AddScene("scene-0001", "tiny fuzz scene", log);
  auto ego_at = [&](int64_t t_us) {
    const double t = 1e-6 * static_cast<double>(t_us - kStartUs);
    return RigidTransform::FromNuScenes({100.0 + 5.0 * t, 200.0, 0.0},
                                        geometry::QuaternionFromYaw(0.0));
  };
  std::vector<int32_t> samples;
  std::vector<std::pair<std::string, std::vector<float>>> point_files;
  for (int k = 0; k < kKeyframes; ++k) {
    const int64_t t = kStartUs + k * kStepUs;
    const int32_t sample = b.AddSample(scene, t);
    samples.push_back(sample);
    if (k > 0) {
      const int64_t ts = t - kStepUs / 2;
      const std::string file = absl::StrCat("sweeps/LIDAR_TOP/fuzz__LIDAR_TOP__", ts, ".pcd.bin");
      b.AddSampleData(sample, rig.lidar, ts, ego_at(ts), false, file);
      point_files.push_back({file, {}});
      if (k == 1) {
        tiny.sweep_file = absl::StrCat(tiny.dataroot, "/", file);
        tiny.sweep_sample = sample;
      }
    }
    const std::string file = absl::StrCat("samples/LIDAR_TOP/fuzz__LIDAR_TOP__", t, ".pcd.bin");
    b.AddSampleData(sample, rig.lidar, t, ego_at(t), true, file);
    point_files.push_back({file, {}});
    b.AddSampleData(sample, rig.cameras[0], t, ego_at(t), true,
                    absl::StrCat("samples/CAM_FRONT/fuzz__CAM_FRONT__", t, ".jpg"), rig.image_width,
                    rig.image_height);
  }
  for (size_t i = 0; i < point_files.size(); ++i) {
    const float tag = static_cast<float>(i);
    point_files[i].second = {10.f, 0.f,  -1.f, tag,   0.f,  //
                             0.5f, 0.5f, 0.f,  7.f,   1.f,  // inside the 1 m square: dropped
                             -3.f, 4.f,  1.f,  200.f, 31.f};
  }
  const int32_t car = b.AddInstance("vehicle.car");
  const int32_t pedestrian = b.AddInstance("human.pedestrian.adult");
  for (int k = 0; k < kKeyframes; ++k) {
    geometry::Box3d box;
    box.center_m = Eigen::Vector3d(120.0 + 4.0 * k, 203.0, 0.9);
    box.size_wlh_m = {1.95, 4.6, 1.73};
    box.rotation = geometry::QuaternionFromYaw(0.0);
    b.AddAnnotation(car, samples[k], box, 4, {"vehicle.moving"}, 50);
    if (k < 2) {
      geometry::Box3d p;
      p.center_m = Eigen::Vector3d(110.0, 195.0 + 0.7 * k, 0.9);
      p.size_wlh_m = {0.6, 0.7, 1.8};
      p.rotation = geometry::QuaternionFromYaw(M_PI / 2);
      b.AddAnnotation(pedestrian, samples[k], p, 2, {"pedestrian.moving"}, 7);
    }
  }
  for (int32_t s : samples) tiny.sample_tokens.push_back(b.tables().sample[s].token.ToString());

  absl::Status status = b.Write(tiny.dataroot, tiny.version);
  for (size_t i = 0; status.ok() && i < point_files.size(); ++i) {
    status = nuscenes::WritePcdBin(absl::StrCat(tiny.dataroot, "/", point_files[i].first),
                                   point_files[i].second);
  }
  if (!status.ok()) Die(absl::StrCat("BuildTinyDataset: ", status.ToString()));
  for (int t = 0; t < nuscenes::schema::kNumTables; ++t) {
    absl::StatusOr<std::string> text = ReadFileToString(tiny.TablePath(t));
    if (!text.ok()) Die(absl::StrCat("BuildTinyDataset: ", text.status().ToString()));
    tiny.tables[t] = *std::move(text);
  }
  return tiny;
}

std::unique_ptr<nuscenes::NuScenes> LoadOrDie(const TinyDataset& tiny) {
  nuscenes::LoadOptions options;
  options.num_threads = 1;
  auto nusc = nuscenes::NuScenes::Load(tiny.dataroot, tiny.version, options);
  if (!nusc.ok()) Die(absl::StrCat("the tiny dataset does not load: ", nusc.status().ToString()));
  return *std::move(nusc);
}

}  // namespace bevel::fuzz
