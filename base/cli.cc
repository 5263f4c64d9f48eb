#include "base/cli.h"

#include <cstdio>
#include <cstdlib>

#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/flags/usage_config.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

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
  return absl::ParseCommandLine(argc, argv);
}

std::string ResolveUserPath(const std::string& path) {
  if (path.empty() || path[0] == '/') return path;
  const char* cwd = std::getenv("BUILD_WORKING_DIRECTORY");
  if (cwd == nullptr || cwd[0] == '\0') return path;
  return absl::StrCat(cwd, "/", path);
}

int ExitWith(const absl::Status& status) {
  if (status.ok()) return 0;
  std::fprintf(stderr, "%s: error: %s\n", ProgramName().c_str(),
               std::string(status.message()).c_str());
  return 1;
}

}  // namespace bevel
