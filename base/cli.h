// Start-up shared by every bevel binary: --help that lists the binary's own flags, and paths
// resolved against the directory the user ran `bazel run` from.
//
//   ABSL_FLAG(std::string, out, "runs/demo", "Run directory.");
//   int main(int argc, char** argv) {
//     bevel::InitProgram(argc, argv, "Runs the demo.\nUsage: demo [--out=DIR]");
//     std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
//   }
#ifndef BEVEL_BASE_CLI_H_
#define BEVEL_BASE_CLI_H_

#include <string>
#include <vector>

#include "absl/status/status.h"

namespace bevel {

// Sets the usage text, parses flags (exits on --help or on an unknown flag) and returns the
// positional arguments, argv[0] first.
std::vector<char*> InitProgram(int argc, char** argv, const char* usage);

// `bazel run` starts binaries in their runfiles tree; BUILD_WORKING_DIRECTORY is where the user
// stands. Relative paths are taken from there, so --out=runs/demo lands beside the user.
std::string ResolveUserPath(const std::string& path);

// Prints `status` to stderr as "<program>: error: <message>" and returns the exit code 1
// (or 0 when OK). For `return ExitWith(Run());` at the end of main.
int ExitWith(const absl::Status& status);

}  // namespace bevel

#endif  // BEVEL_BASE_CLI_H_
