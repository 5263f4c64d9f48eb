// The catalogue's filesystem faults: a full disk and a read-only output under a step that
// writes a run's reports, a checkpoint, an export or a generated dataset. Each case mounts a
// small tmpfs of its own, so this test needs root (or CAP_SYS_ADMIN): it is tagged manual and
// .ci/run runs it. A step on a full or read-only filesystem must fail with an error naming the
// file and the cause, and leave what was there before exactly as it was, with no staging
// folder or temporary behind.
#include <sys/mount.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "base/status_matchers.h"
#include "base/textproto.h"
#include "datasets/nuscenes/export.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/test/small_dataset.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "estimation/evaluation.h"
#include "experiments/pipeline.h"
#include "gtest/gtest.h"
#include "tests/catalogue/catalogue.h"

namespace bevel::catalogue {
namespace {

// Large enough for a checkpoint of the default model.
constexpr char kFsOptions[] = "size=48m";

std::vector<std::string>& Mounts() {
  static auto* mounts = new std::vector<std::string>();
  return *mounts;
}

// A fresh tmpfs at <dir>/fs; its path.
std::string MountSmallFilesystem(const std::string& dir) {
  const std::string fs = dir + "/fs";
  EXPECT_OK(MakeDirectories(fs));
  EXPECT_EQ(::mount("tmpfs", fs.c_str(), "tmpfs", 0, kFsOptions), 0)
      << "mount tmpfs at " << fs << ": " << std::strerror(errno)
      << " (this test needs root or CAP_SYS_ADMIN)";
  Mounts().push_back(fs);
  return fs;
}

// Fills the filesystem at `fs` to the last byte with one file.
void Fill(const std::string& fs) {
  std::ofstream filler(fs + "/filler", std::ios::binary);
  const std::string block(4096, 'x');
  while (filler.write(block.data(), block.size())) {
  }
}

void RemountReadOnly(const std::string& fs) {
  EXPECT_EQ(::mount("tmpfs", fs.c_str(), "tmpfs", MS_REMOUNT | MS_RDONLY, kFsOptions), 0)
      << "remount " << fs << " read-only: " << std::strerror(errno);
}

// Earlier outputs of a run, as a step of that config left them (written directly: a step
// started here would keep its lock file open, and a filesystem with a file open for writing
// cannot be remounted read-only). Returns the config's path.
absl::StatusOr<std::string> EarlierRun(const std::string& dir, const std::string& fs) {
  const std::string config = dir + "/c.textproto";
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(
      config,
      absl::StrCat("data { dataroot: \"", dir, "/data\" version: \"v1.0-synthetic-tiny\" }\n")));
  BEVEL_ASSIGN_OR_RETURN(const experiments::ExperimentConfig resolved,
                         experiments::LoadExperimentConfig(config, ""));
  BEVEL_RETURN_IF_ERROR(WriteTextProto(fs + "/run/config.textproto", resolved));
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(fs + "/run/report.md", "the earlier report"));
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(fs + "/run.lock", "1\n"));  // the step's lock file
  return config;
}

// A report of 2000 made-up windows written by a step of the run.
absl::Status ReportStep(const std::string& config, const std::string& run_dir) {
  BEVEL_ASSIGN_OR_RETURN(auto run, experiments::StartRun(config, "", run_dir));
  const std::vector<estimation::WindowResult> results = MadeUpResults(2000);
  estimation::EvaluateOptions options;
  options.bootstrap.resamples = 50;
  BEVEL_RETURN_IF_ERROR(experiments::WriteReports(estimation::Evaluate(results, {"fd"}, options),
                                                  results, run.config, "t", run.dir.path()));
  return run.dir.Commit();
}

absl::Status Export(const std::string& dir, int samples, const std::string& out) {
  BEVEL_ASSIGN_OR_RETURN(auto nusc,
                         nuscenes::NuScenes::Load(dir + "/root", nuscenes::testing::kVersion));
  nuscenes::ExportOptions options;
  options.samples = samples;
  return nuscenes::ExportForPython(*nusc, options, out).status();
}

absl::Status Generate(const std::string& dataroot) {
  BEVEL_ASSIGN_OR_RETURN(synthetic::SyntheticConfig config, synthetic::PresetConfig("tiny", 7));
  return synthetic::GenerateDataset(config, dataroot).status();
}

std::vector<Case> FilesystemCases() {
  using C = absl::StatusCode;
  return {
      Case{"faults",
           "a full disk during a report write",
           [](const std::string& dir) { return ReportStep(dir + "/c.textproto", dir + "/fs/run"); },
           C::kResourceExhausted,
           {"/fs/run.partial.", "report", "No space left on device"},
           [](const std::string& dir) {
             const std::string fs = MountSmallFilesystem(dir);
             ASSERT_OK(EarlierRun(dir, fs).status());
             Fill(fs);
           }},
      Case{"faults",
           "a full disk during a checkpoint write",
           [](const std::string& dir) { return SaveTestCheckpoint(dir + "/fs/checkpoint.pt"); },
           C::kResourceExhausted,
           {"/fs/checkpoint.pt", "No space left on device"},
           [](const std::string& dir) {
             const std::string fs = MountSmallFilesystem(dir);
             ASSERT_OK(SaveTestCheckpoint(fs + "/checkpoint.pt"));
             Fill(fs);
           }},
      Case{"faults",
           "a full disk during an export",
           [](const std::string& dir) { return Export(dir, 6, dir + "/fs/export"); },
           C::kResourceExhausted,
           {"/fs/export.partial.", "No space left on device"},
           [](const std::string& dir) {
             SmallDataroot(dir + "/root");
             const std::string fs = MountSmallFilesystem(dir);
             ASSERT_OK(Export(dir, 2, fs + "/export"));
             Fill(fs);
           }},
      Case{"faults",
           "a full disk during generation",
           [](const std::string& dir) { return Generate(dir + "/fs/data"); },
           C::kResourceExhausted,
           {"/fs/data.partial.", "No space left on device"},
           [](const std::string& dir) { Fill(MountSmallFilesystem(dir)); }},
      Case{"faults",
           "a read-only run directory",
           [](const std::string& dir) { return ReportStep(dir + "/c.textproto", dir + "/fs/run"); },
           C::kPermissionDenied,
           {"/fs/run", "Read-only file system"},
           [](const std::string& dir) {
             const std::string fs = MountSmallFilesystem(dir);
             ASSERT_OK(EarlierRun(dir, fs).status());
             RemountReadOnly(fs);
           }},
      Case{"faults",
           "a read-only checkpoint folder",
           [](const std::string& dir) { return SaveTestCheckpoint(dir + "/fs/checkpoint.pt"); },
           C::kPermissionDenied,
           {"/fs/checkpoint.pt", "Read-only file system"},
           [](const std::string& dir) {
             const std::string fs = MountSmallFilesystem(dir);
             ASSERT_OK(SaveTestCheckpoint(fs + "/checkpoint.pt"));
             RemountReadOnly(fs);
           }},
      Case{"faults",
           "a read-only export folder",
           [](const std::string& dir) { return Export(dir, 6, dir + "/fs/export"); },
           C::kPermissionDenied,
           {"/fs/export", "Read-only file system"},
           [](const std::string& dir) {
             SmallDataroot(dir + "/root");
             const std::string fs = MountSmallFilesystem(dir);
             ASSERT_OK(Export(dir, 2, fs + "/export"));
             RemountReadOnly(fs);
           }},
      Case{"faults",
           "a read-only dataroot for generation",
           [](const std::string& dir) { return Generate(dir + "/fs/data"); },
           C::kPermissionDenied,
           {"/fs/data", "Read-only file system"},
           [](const std::string& dir) { RemountReadOnly(MountSmallFilesystem(dir)); }},
  };
}

TEST(FilesystemFaultsCatalogue, AFullOrReadOnlyFilesystemGivesItsErrorAndChangesNothing) {
  const std::vector<Case> cases = FilesystemCases();
  RunCases(cases, "fs_case");
  for (const std::string& fs : Mounts()) {
    EXPECT_EQ(::umount2(fs.c_str(), MNT_DETACH), 0) << fs << ": " << std::strerror(errno);
  }
}

}  // namespace
}  // namespace bevel::catalogue
