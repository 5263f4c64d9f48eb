// The catalogue's first family of issue 29: a user's files are never lost. A run directory's
// lock that is a link, a user's folder or file given as --out (with --overwrite too), and a run
// folder that holds a link: each is refused naming the path, or handled, and leaves the user's
// files exactly as they were. (refine_tracks' two outputs on one path: tests/replay.)
#include <unistd.h>

#include <string>
#include <vector>

#include "absl/flags/declare.h"
#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "experiments/pipeline.h"
#include "gtest/gtest.h"
#include "tests/catalogue/catalogue.h"

ABSL_DECLARE_FLAG(bool, overwrite);

namespace bevel::catalogue {
namespace {

using C = absl::StatusCode;

absl::Status Start(const std::string& dir, const std::string& out) {
  return experiments::StartRun(dir + "/c.textproto", "", out).status();
}

std::vector<Case> UserFileCases() {
  return {
      Case{"user files",
           "a run directory's lock file that is a link to a user's file",
           [](const std::string& dir) { return Start(dir, dir + "/run"); },
           C::kFailedPrecondition,
           {"run.lock", "symbolic link"},
           [](const std::string& dir) {
             WriteRunConfig(dir);
             EXPECT_TRUE(WriteFileAtomically(dir + "/notes.txt", "my notes\n").ok());
             EXPECT_EQ(::symlink((dir + "/notes.txt").c_str(), (dir + "/run.lock").c_str()), 0);
           }},
      Case{"user files",
           "--out at a folder of the user's",
           [](const std::string& dir) { return Start(dir, dir + "/mine"); },
           C::kFailedPrecondition,
           {"/mine", "2 entries, the first: figures", "did not make"},
           [](const std::string& dir) {
             WriteRunConfig(dir);
             EXPECT_TRUE(WriteFileAtomically(dir + "/mine/thesis.tex", "text").ok());
             EXPECT_TRUE(WriteFileAtomically(dir + "/mine/figures/a.png", "png").ok());
           }},
      Case{"user files",
           "--overwrite at a folder of the user's",
           [](const std::string& dir) {
             absl::SetFlag(&FLAGS_overwrite, true);
             const absl::Status s = Start(dir, dir + "/mine");
             absl::SetFlag(&FLAGS_overwrite, false);
             return s;
           },
           C::kFailedPrecondition,
           {"/mine", "thesis.tex"},
           [](const std::string& dir) {
             WriteRunConfig(dir, "seed: 3\n");
             EXPECT_TRUE(WriteFileAtomically(dir + "/mine/thesis.tex", "text").ok());
           }},
      Case{"user files",
           "an existing regular file as --out",
           [](const std::string& dir) -> absl::Status {
             const absl::Status s = Start(dir, dir + "/results.json");
             if (FileExists(dir + "/results.json.lock")) {
               return absl::InternalError("a lock was made beside the user's file");
             }
             return s;
           },
           C::kFailedPrecondition,
           {"results.json", "not a directory"},
           [](const std::string& dir) {
             WriteRunConfig(dir);
             EXPECT_TRUE(WriteFileAtomically(dir + "/results.json", "{}").ok());
           }},
      Case{"user files",
           "a run folder holding a link (checkpoint.pt on shared storage)",
           [](const std::string& dir) -> absl::Status {
             const std::string run = dir + "/run", shared = dir + "/shared/checkpoint.pt";
             WriteRunConfig(dir);
             {
               BEVEL_ASSIGN_OR_RETURN(auto first,
                                      experiments::StartRun(dir + "/c.textproto", "", run));
               BEVEL_RETURN_IF_ERROR(first.dir.Commit());
             }
             BEVEL_RETURN_IF_ERROR(WriteFileAtomically(shared, "weights"));
             if (::symlink(shared.c_str(), (run + "/checkpoint.pt").c_str()) != 0) {
               return absl::InternalError("symlink");
             }
             BEVEL_ASSIGN_OR_RETURN(auto again,
                                    experiments::StartRun(dir + "/c.textproto", "", run));
             BEVEL_RETURN_IF_ERROR(WriteFileAtomically(again.dir.path() + "/report.md", "r"));
             BEVEL_RETURN_IF_ERROR(again.dir.Commit());
             char target[4096];
             const ssize_t n = ::readlink((run + "/checkpoint.pt").c_str(), target, sizeof(target));
             if (n <= 0 || std::string(target, n) != shared) {
               return absl::InternalError("checkpoint.pt is no longer the link");
             }
             BEVEL_ASSIGN_OR_RETURN(const std::string weights, ReadFileToString(shared));
             if (weights != "weights") return absl::InternalError("the shared file changed");
             return absl::OkStatus();
           },
           C::kOk,
           {}},
  };
}

TEST(UserFilesCatalogue, NoUserFileIsEverLost) {
  const std::vector<Case> cases = UserFileCases();
  RunCases(cases, "user");
  EXPECT_EQ(cases.size(), 5u);
}

}  // namespace
}  // namespace bevel::catalogue
