#include "base/cli.h"

#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <thread>

#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/flags/usage_config.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "base/file.h"

namespace bevel {
namespace {

// --help shows the flags defined in bevel's own files, not Abseil's.
bool IsProjectFile(absl::string_view file) {
  return !absl::StrContains(file, "absl/") && !absl::StrContains(file, "/usr/include");
}

std::string& ProgramName() {
  static std::string* name = new std::string("bevel");
  return *name;
}

}  // namespace

void CleanUpOnSignals() {
  static bool installed = false;
  if (installed) return;
  installed = true;
  // Blocked here, before any other thread exists, so every thread inherits the mask and only
  // the watcher below takes them: the cleanup runs as ordinary code, not in a handler.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  std::thread([signals] {
    int sig = 0;
    if (sigwait(&signals, &sig) != 0) return;
    const int removed = RemoveOwnStaging();
    std::fprintf(stderr, "%s: %s: stopped; %d unfinished step%s removed, earlier outputs kept\n",
                 ProgramName().c_str(), sig == SIGINT ? "interrupted (SIGINT)" : "SIGTERM", removed,
                 removed == 1 ? "" : "s");
    ReleaseHeldDirectories();
    std::_Exit(128 + sig);
  }).detach();
}

std::vector<char*> InitProgram(int argc, char** argv, const char* usage) {
  if (argc > 0) {
    std::string name = argv[0];
    size_t slash = name.find_last_of('/');
    ProgramName() = slash == std::string::npos ? name : name.substr(slash + 1);
  }
  absl::FlagsUsageConfig config;
  config.contains_help_flags = IsProjectFile;
  config.contains_helpshort_flags = IsProjectFile;
  absl::SetFlagsUsageConfig(config);
  absl::SetProgramUsageMessage(usage);
  CleanUpOnSignals();
  return absl::ParseCommandLine(argc, argv);
}

std::string ResolveUserPath(const std::string& path) {
  if (path.empty() || path[0] == '/') return path;
  const char* cwd = std::getenv("BUILD_WORKING_DIRECTORY");
  if (cwd == nullptr || cwd[0] == '\0') return path;
  return absl::StrCat(cwd, "/", path);
}

std::string ErrorText(const absl::Status& status) {
  // A staging folder's name is this process's business: the user gave the path without it.
  return absl::StrReplaceAll(status.message(), {{absl::StrCat(".partial.", ::getpid()), ""}});
}

int ExitWith(const absl::Status& status) {
  if (status.ok()) return 0;
  std::fprintf(stderr, "%s: error: %s\n", ProgramName().c_str(), ErrorText(status).c_str());
  return 1;
}

}  // namespace bevel
