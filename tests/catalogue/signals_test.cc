// The catalogue's signals and leftovers (issue 29, family 5): SIGTERM or Ctrl-C during a step
// removes its staging and frees the run directory's lock, exiting with 128 + the signal; a
// staging folder whose pid a live process has taken again is removed; errors name the user's
// path, not the staging folder.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "experiments/pipeline.h"
#include "gtest/gtest.h"
#include "tests/catalogue/catalogue.h"

namespace bevel::catalogue {
namespace {

using C = absl::StatusCode;

std::vector<std::string> StagingOf(const std::string& run) {
  std::vector<std::string> out;
  const std::string stem = std::filesystem::path(run).filename().string() + ".partial.";
  for (const auto& e :
       std::filesystem::directory_iterator(std::filesystem::path(run).parent_path())) {
    if (e.path().filename().string().rfind(stem, 0) == 0) out.push_back(e.path().string());
  }
  return out;
}

// A step that is stopped by `sig` halfway: a committed run, then a second step that has written
// into its staging when the signal comes.
absl::Status StopAStepWith(const std::string& dir, int sig) {
  const std::string config = WriteRunConfig(dir), run = dir + "/run";
  {
    BEVEL_ASSIGN_OR_RETURN(auto first, experiments::StartRun(config, "", run));
    BEVEL_RETURN_IF_ERROR(WriteFileAtomically(first.dir.path() + "/report.md", "first"));
    BEVEL_RETURN_IF_ERROR(first.dir.Commit());
  }
  const auto before = Snapshot(run);
  int ready[2];
  if (::pipe(ready) != 0) return absl::InternalError("pipe");
  const pid_t child = ::fork();
  if (child == 0) {
    CleanUpOnSignals();
    auto step = experiments::StartRun(config, "", run);
    const bool ok = step.ok() && WriteFileAtomically(step->dir.path() + "/report.md", "half").ok();
    const char byte = ok ? 'y' : 'n';
    if (::write(ready[1], &byte, 1) != 1) ::_exit(2);
    for (;;) ::pause();
  }
  char byte = 0;
  const bool staged = ::read(ready[0], &byte, 1) == 1 && byte == 'y';
  ::close(ready[0]);
  ::close(ready[1]);
  const std::vector<std::string> staging = StagingOf(run);
  ::kill(child, sig);
  int wstatus = 0;
  ::waitpid(child, &wstatus, 0);
  if (!staged || staging.size() != 1) return absl::InternalError("the step did not stage");
  if (!WIFEXITED(wstatus) || WEXITSTATUS(wstatus) != 128 + sig) {
    return absl::InternalError(absl::StrCat("exit status ", wstatus, ", not 128 + ", sig));
  }
  if (!StagingOf(run).empty()) return absl::InternalError("the staging folder is still there");
  if (Snapshot(run) != before) return absl::InternalError("the committed run changed");
  BEVEL_ASSIGN_OR_RETURN(const std::string lock, ReadFileToString(run + ".lock"));
  if (!lock.empty()) return absl::InternalError("the lock still names the stopped process");
  // Free at once: the next step starts without a takeover.
  return experiments::StartRun(config, "", run).status();
}

std::vector<Case> SignalCases() {
  return {
      Case{"signals",
           "SIGTERM during a step",
           [](const std::string& dir) { return StopAStepWith(dir, SIGTERM); },
           C::kOk,
           {}},
      Case{"signals",
           "Ctrl-C (SIGINT) during a step",
           [](const std::string& dir) { return StopAStepWith(dir, SIGINT); },
           C::kOk,
           {}},
      Case{"signals",
           "a staging folder whose pid a live process took again",
           [](const std::string& dir) -> absl::Status {
             const std::string config = WriteRunConfig(dir), run = dir + "/run";
             // pid 1 is always alive; no bevel step of it holds this run's lock.
             BEVEL_RETURN_IF_ERROR(WriteFileAtomically(run + ".partial.1/report.md", "old"));
             BEVEL_RETURN_IF_ERROR(experiments::StartRun(config, "", run).status());
             if (FileExists(run + ".partial.1")) return absl::InternalError("not removed");
             return absl::OkStatus();
           },
           C::kOk,
           {}},
      Case{"signals",
           "an error inside a staging folder names the user's path",
           [](const std::string& dir) -> absl::Status {
             const std::string config = WriteRunConfig(dir), run = dir + "/run";
             BEVEL_ASSIGN_OR_RETURN(auto step, experiments::StartRun(config, "", run));
             // A folder where the step wants a file.
             BEVEL_RETURN_IF_ERROR(MakeDirectories(step.dir.path() + "/report.md/x"));
             const absl::Status failed = WriteFileAtomically(step.dir.path() + "/report.md", "r");
             const std::string text = ErrorText(failed);
             if (text.find(".partial.") != std::string::npos) {
               return absl::InternalError(absl::StrCat("names the staging folder: ", text));
             }
             return absl::Status(failed.code(), text);
           },
           C::kInternal,
           {"/run/report.md", "Is a directory"}},
  };
}

TEST(SignalsCatalogue, StoppedStepsLeaveNothingHalfMade) {
  const std::vector<Case> cases = SignalCases();
  RunCases(cases, "signal");
  EXPECT_EQ(cases.size(), 4u);
}

}  // namespace
}  // namespace bevel::catalogue
