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

// Sets the usage text, parses flags (exits on --help or on an unknown flag), installs
// CleanUpOnSignals, and returns the positional arguments, argv[0] first.
std::vector<char*> InitProgram(int argc, char** argv, const char* usage);

// SIGINT (Ctrl-C) and SIGTERM end the program with exit code 128 + the signal, after removing
// the staging folders of its unfinished steps (RemoveOwnStaging): what was committed stays,
// nothing half-made is left, and the run directory's lock is free. Call before any thread
// starts (InitProgram does).
void CleanUpOnSignals();

// `bazel run` starts binaries in their runfiles tree; BUILD_WORKING_DIRECTORY is where the user
// stands. Relative paths are taken from there, so --out=runs/demo lands beside the user.
std::string ResolveUserPath(const std::string& path);

// Prints `status` to stderr as "<program>: error: <message>" and returns the exit code 1
// (or 0 when OK). Paths in this process's staging folders are printed as the user's paths. For
// `return ExitWith(Run());` at the end of main.
int ExitWith(const absl::Status& status);
// The message ExitWith prints.
std::string ErrorText(const absl::Status& status);

}  // namespace bevel

#endif  // BEVEL_BASE_CLI_H_
