#include "base/file.h"

#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <string>
#include <thread>

#include "base/status_matchers.h"
#include "gtest/gtest.h"

namespace bevel {
namespace {

using ::bevel::testing::IsOkAndHolds;
using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

std::string TempDir() { return std::getenv("TEST_TMPDIR"); }

TEST(FileTest, AtomicWriteCreatesParentsAndReplaces) {
  const std::string path = TempDir() + "/a/b/c.txt";
  ASSERT_OK(WriteFileAtomically(path, "first"));
  EXPECT_THAT(ReadFileToString(path), IsOkAndHolds(std::string("first")));
  ASSERT_OK(WriteFileAtomically(path, std::string("sec\0ond", 7)));
  EXPECT_THAT(ReadFileToString(path), IsOkAndHolds(std::string("sec\0ond", 7)));
  // No temporary file is left behind.
  EXPECT_FALSE(FileExists(path + ".tmp." + std::to_string(::getpid())));
}

TEST(FileTest, ReadErrorsNameThePath) {
  EXPECT_THAT(ReadFileToString(TempDir() + "/missing.json"),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("missing.json")));
  EXPECT_THAT(ReadFileToString(TempDir()),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("directory")));
}

TEST(FileTest, WriteIntoUnwritablePlaceFails) {
  const std::string blocker = TempDir() + "/blocker";
  ASSERT_OK(WriteFileAtomically(blocker, "a file, not a directory"));
  EXPECT_FALSE(WriteFileAtomically(blocker + "/x.txt", "nope").ok());
}

// A pid that belonged to a process that has exited.
int DeadPid() {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  int status = 0;
  ::waitpid(child, &status, 0);
  return child;
}

TEST(FileTest, ReplaceDirectoryPutsAStagedTreeInPlaceWhole) {
  const std::string target = TempDir() + "/run";
  ASSERT_OK_AND_ASSIGN(std::string staged, MakeStagingDirectory(target));
  EXPECT_EQ(staged, target + ".partial." + std::to_string(::getpid()));
  ASSERT_OK(WriteFileAtomically(staged + "/a.txt", "one"));
  ASSERT_OK(ReplaceDirectory(staged, target));  // no target yet: a rename
  EXPECT_THAT(ReadFileToString(target + "/a.txt"), IsOkAndHolds(std::string("one")));
  EXPECT_FALSE(FileExists(staged));
  // Over an existing tree: swapped whole, nothing of the old one left.
  ASSERT_OK_AND_ASSIGN(staged, MakeStagingDirectory(target));
  ASSERT_OK(WriteFileAtomically(staged + "/b.txt", "two"));
  ASSERT_OK(ReplaceDirectory(staged, target));
  EXPECT_FALSE(FileExists(target + "/a.txt"));
  EXPECT_THAT(ReadFileToString(target + "/b.txt"), IsOkAndHolds(std::string("two")));
  EXPECT_FALSE(FileExists(staged));
  ASSERT_OK(RemoveTree(target));
  EXPECT_FALSE(FileExists(target));
  EXPECT_OK(RemoveTree(target));  // already gone: not an error
}

TEST(FileTest, AStagedDirectoryChangesNothingUntilCommitted) {
  const std::string run = TempDir() + "/staged_run";
  ASSERT_OK(WriteFileAtomically(run + "/config.textproto", "seed: 1"));
  ASSERT_OK(WriteFileAtomically(run + "/figures/loss.png", "png"));
  ASSERT_OK(WriteFileAtomically(run + "/report.md", "old report"));
  {
    ASSERT_OK_AND_ASSIGN(StagedDirectory staged, StagedDirectory::Begin(run));
    EXPECT_EQ(staged.path(), run + ".partial." + std::to_string(::getpid()));
    // The step sees the earlier outputs, and its writes do not reach the run through the links.
    EXPECT_THAT(ReadFileToString(staged.path() + "/figures/loss.png"),
                IsOkAndHolds(std::string("png")));
    ASSERT_OK(WriteFileAtomically(staged.path() + "/report.md", "new report"));
    ASSERT_OK(WriteFileAtomically(staged.path() + "/windows.csv", "a,b"));
    EXPECT_THAT(ReadFileToString(run + "/report.md"), IsOkAndHolds(std::string("old report")));
    EXPECT_FALSE(FileExists(run + "/windows.csv"));
  }  // a step that fails: never committed
  EXPECT_FALSE(FileExists(run + ".partial." + std::to_string(::getpid())));
  EXPECT_THAT(ReadFileToString(run + "/report.md"), IsOkAndHolds(std::string("old report")));
  EXPECT_FALSE(FileExists(run + "/windows.csv"));

  ASSERT_OK_AND_ASSIGN(StagedDirectory staged, StagedDirectory::Begin(run));
  ASSERT_OK(WriteFileAtomically(staged.path() + "/report.md", "new report"));
  ASSERT_OK(staged.Commit());
  EXPECT_THAT(ReadFileToString(run + "/report.md"), IsOkAndHolds(std::string("new report")));
  EXPECT_THAT(ReadFileToString(run + "/config.textproto"), IsOkAndHolds(std::string("seed: 1")));
  EXPECT_THAT(ReadFileToString(run + "/figures/loss.png"), IsOkAndHolds(std::string("png")));
  EXPECT_FALSE(FileExists(staged.path()));
  EXPECT_THAT(staged.Commit(),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("already")));

  // Empty: the committed directory is exactly what the step wrote.
  ASSERT_OK_AND_ASSIGN(StagedDirectory fresh, StagedDirectory::Begin(run, /*empty=*/true));
  ASSERT_OK(WriteFileAtomically(fresh.path() + "/config.textproto", "seed: 2"));
  ASSERT_OK(fresh.Commit());
  EXPECT_FALSE(FileExists(run + "/report.md"));
  EXPECT_THAT(ReadFileToString(run + "/config.textproto"), IsOkAndHolds(std::string("seed: 2")));
}

TEST(FileTest, CommitAndContinueKeepsEachCommittedStateAndStagesOnAtTheSamePath) {
  const std::string run = TempDir() + "/epochs";
  {
    ASSERT_OK_AND_ASSIGN(StagedDirectory staged, StagedDirectory::Begin(run));
    const std::string path = staged.path();
    ASSERT_OK(WriteFileAtomically(path + "/checkpoint.pt", "epoch 1"));
    ASSERT_OK(staged.CommitAndContinue());
    EXPECT_EQ(staged.path(), path);
    EXPECT_THAT(ReadFileToString(run + "/checkpoint.pt"), IsOkAndHolds(std::string("epoch 1")));
    EXPECT_THAT(ReadFileToString(path + "/checkpoint.pt"), IsOkAndHolds(std::string("epoch 1")));
    ASSERT_OK(WriteFileAtomically(path + "/checkpoint.pt", "epoch 2, then a failure"));
  }
  EXPECT_THAT(ReadFileToString(run + "/checkpoint.pt"), IsOkAndHolds(std::string("epoch 1")));
  EXPECT_FALSE(FileExists(run + ".partial." + std::to_string(::getpid())));
}

TEST(FileTest, AKilledStepLeavesTheDirectoryAsItWasAndItsStagingIsRemovedLater) {
  const std::string run = TempDir() + "/killed_run";
  ASSERT_OK(WriteFileAtomically(run + "/report.md", "old report"));
  const pid_t child = ::fork();
  if (child == 0) {
    auto staged = StagedDirectory::Begin(run);
    if (!staged.ok() || !WriteFileAtomically(staged->path() + "/report.md", "half").ok()) {
      ::_exit(1);
    }
    ::kill(::getpid(), SIGKILL);  // no destructor runs
  }
  int status = 0;
  ::waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  const std::string left = run + ".partial." + std::to_string(child);
  EXPECT_TRUE(FileExists(left + "/report.md"));
  EXPECT_THAT(ReadFileToString(run + "/report.md"), IsOkAndHolds(std::string("old report")));
  EXPECT_THAT(RemoveStaleTemporaries(run), IsOkAndHolds(1));
  EXPECT_FALSE(FileExists(left));
}

TEST(FileTest, StaleTemporariesOfDeadProcessesAreRemovedLiveOnesKept) {
  const std::string dir = TempDir() + "/out";
  ASSERT_OK(MakeDirectories(dir));
  const int dead = DeadPid();
  const std::string stale_dir = dir + ".partial." + std::to_string(dead);
  const std::string stale_file = dir + "/x.bin.tmp." + std::to_string(dead);
  const std::string live_file = dir + "/y.bin.tmp." + std::to_string(::getpid());
  ASSERT_OK(WriteFileAtomically(stale_dir + "/half.json", "["));
  ASSERT_OK(WriteFileAtomically(stale_file, "torn"));
  ASSERT_OK(WriteFileAtomically(live_file, "being written"));
  ASSERT_OK(WriteFileAtomically(dir + "/keep.tmp.txt", "not a temporary"));
  EXPECT_THAT(RemoveStaleTemporaries(dir), IsOkAndHolds(2));
  EXPECT_FALSE(FileExists(stale_dir));
  EXPECT_FALSE(FileExists(stale_file));
  EXPECT_TRUE(FileExists(live_file));
  EXPECT_TRUE(FileExists(dir + "/keep.tmp.txt"));
}

TEST(FileTest, DirectoryLockRefusesALiveHolderAndTakesOverADeadOne) {
  const std::string dir = TempDir() + "/locked";
  {
    ASSERT_OK_AND_ASSIGN(DirectoryLock lock, DirectoryLock::Acquire(dir));
    EXPECT_THAT(DirectoryLock::Acquire(dir),
                StatusIs(absl::StatusCode::kFailedPrecondition,
                         HasSubstr("in use by process " + std::to_string(::getpid()))));
  }
  // Released: free again.
  { ASSERT_OK(DirectoryLock::Acquire(dir).status()); }
  // A holder killed with SIGKILL leaves its lock file, which is free to take.
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  if (child == 0) {
    auto lock = DirectoryLock::Acquire(dir);
    const char byte = lock.ok() ? 'y' : 'n';
    if (::write(ready[1], &byte, 1) != 1) ::_exit(2);
    ::pause();
    ::_exit(0);
  }
  char byte = 0;
  ASSERT_EQ(::read(ready[0], &byte, 1), 1);
  ASSERT_EQ(byte, 'y');
  EXPECT_THAT(DirectoryLock::Acquire(dir),
              StatusIs(absl::StatusCode::kFailedPrecondition,
                       HasSubstr("in use by process " + std::to_string(child))));
  ::kill(child, SIGKILL);
  ::waitpid(child, nullptr, 0);
  EXPECT_OK(DirectoryLock::Acquire(dir).status());
  ::close(ready[0]);
  ::close(ready[1]);
}

TEST(FileTest, ALockFileThatIsALinkIsRefusedAndWhatItPointsToKept) {
  const std::string dir = TempDir() + "/linked_lock";
  const std::string users = TempDir() + "/users_notes.txt";
  ASSERT_OK(WriteFileAtomically(users, "my notes\n"));
  ASSERT_EQ(::symlink(users.c_str(), (dir + ".lock").c_str()), 0);
  EXPECT_THAT(DirectoryLock::Acquire(dir),
              StatusIs(absl::StatusCode::kFailedPrecondition,
                       AllOf(HasSubstr(dir + ".lock"), HasSubstr("symbolic link"))));
  EXPECT_THAT(ReadFileToString(users), IsOkAndHolds("my notes\n"));
  // A dangling link would be created through: refused too, and nothing is made.
  const std::string dangling = TempDir() + "/dangling_lock";
  ASSERT_EQ(::symlink((TempDir() + "/nowhere").c_str(), (dangling + ".lock").c_str()), 0);
  EXPECT_THAT(DirectoryLock::Acquire(dangling).status(),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("dangling_lock.lock")));
  EXPECT_FALSE(FileExists(TempDir() + "/nowhere"));
}

TEST(FileTest, ALinkInsideAStagedDirectoryStaysALink) {
  const std::string dir = TempDir() + "/with_link";
  const std::string shared = TempDir() + "/shared_checkpoint.pt";
  ASSERT_OK(WriteFileAtomically(shared, "weights"));
  ASSERT_OK(WriteFileAtomically(dir + "/report.md", "old"));
  ASSERT_EQ(::symlink(shared.c_str(), (dir + "/checkpoint.pt").c_str()), 0);
  ASSERT_OK_AND_ASSIGN(StagedDirectory staged, StagedDirectory::Begin(dir));
  struct stat st;
  ASSERT_EQ(::lstat((staged.path() + "/checkpoint.pt").c_str(), &st), 0);
  EXPECT_TRUE(S_ISLNK(st.st_mode));
  ASSERT_OK(WriteFileAtomically(staged.path() + "/report.md", "new"));
  ASSERT_OK(staged.CommitAndContinue());
  ASSERT_OK(staged.Commit());
  ASSERT_EQ(::lstat((dir + "/checkpoint.pt").c_str(), &st), 0);
  EXPECT_TRUE(S_ISLNK(st.st_mode));
  EXPECT_THAT(ReadFileToString(dir + "/checkpoint.pt"), IsOkAndHolds("weights"));
  EXPECT_THAT(ReadFileToString(dir + "/report.md"), IsOkAndHolds("new"));
  EXPECT_THAT(ReadFileToString(shared), IsOkAndHolds("weights"));
}

TEST(FileTest, FilesWrittenTogetherAppearTogetherOrNotAtAll) {
  const std::string dir = TempDir() + "/together";
  ASSERT_OK(WriteFilesAtomically({{dir + "/a.json", "a1"}, {dir + "/a.summary.json", "s1"}}));
  EXPECT_THAT(ReadFileToString(dir + "/a.json"), IsOkAndHolds("a1"));
  EXPECT_THAT(ReadFileToString(dir + "/a.summary.json"), IsOkAndHolds("s1"));
  // The second cannot be written (its folder is a file): neither changes, no temporary stays.
  ASSERT_OK(WriteFileAtomically(dir + "/blocker", "x"));
  EXPECT_FALSE(
      WriteFilesAtomically({{dir + "/a.json", "a2"}, {dir + "/blocker/s.json", "s2"}}).ok());
  EXPECT_THAT(ReadFileToString(dir + "/a.json"), IsOkAndHolds("a1"));
  EXPECT_FALSE(FileExists(dir + "/a.json.tmp." + std::to_string(::getpid())));
  // Two outputs on one path, also through "..", are refused before anything is written.
  EXPECT_THAT(WriteFilesAtomically({{dir + "/a.json", "a3"}, {dir + "/../together/a.json", "b"}}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("name one file")));
  EXPECT_THAT(ReadFileToString(dir + "/a.json"), IsOkAndHolds("a1"));
  // ... and through a link.
  ASSERT_EQ(::symlink((dir + "/a.json").c_str(), (dir + "/alias.json").c_str()), 0);
  EXPECT_THAT(CheckDistinctPaths({{"--out", dir + "/a.json"}, {"--summary", dir + "/alias.json"}}),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("--out and --summary"), HasSubstr("alias.json"))));
  EXPECT_OK(CheckDistinctPaths({{"--out", dir + "/a.json"}, {"--summary", dir + "/b.json"}}));
}

TEST(FileTest, ARunDirectoryIsNeverAUsersDirectoryOrFile) {
  const std::string root = TempDir() + "/claims";
  // A user's folder with files of their own: refused, named, untouched, no lock beside it.
  ASSERT_OK(WriteFileAtomically(root + "/mine/thesis.tex", "text"));
  EXPECT_THAT(ClaimRunDirectory(root + "/mine"),
              StatusIs(absl::StatusCode::kFailedPrecondition,
                       AllOf(HasSubstr(root + "/mine"), HasSubstr("1 entry: thesis.tex"),
                             HasSubstr("did not make"))));
  EXPECT_FALSE(FileExists(root + "/mine.lock"));
  // A regular file: refused, no lock beside it.
  ASSERT_OK(WriteFileAtomically(root + "/file.txt", "x"));
  EXPECT_THAT(ClaimRunDirectory(root + "/file.txt"),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("not a directory")));
  EXPECT_FALSE(FileExists(root + "/file.txt.lock"));
  // New, empty, marked, or made before the marker (its config.textproto): claimed.
  EXPECT_OK(ClaimRunDirectory(root + "/new"));
  ASSERT_OK(MakeDirectories(root + "/empty"));
  EXPECT_OK(ClaimRunDirectory(root + "/empty"));
  ASSERT_OK(MarkRunDirectory(root + "/marked"));
  ASSERT_OK(WriteFileAtomically(root + "/marked/report.md", "r"));
  EXPECT_OK(ClaimRunDirectory(root + "/marked"));
  ASSERT_OK(WriteFileAtomically(root + "/older/config.textproto", "seed: 1\n"));
  EXPECT_OK(ClaimRunDirectory(root + "/older"));
}

TEST(FileTest, AFifoIsRefusedInsteadOfWaitedOn) {
  const std::string fifo = TempDir() + "/table.json";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0644), 0);
  EXPECT_THAT(ReadFileToString(fifo), StatusIs(absl::StatusCode::kInvalidArgument,
                                               AllOf(HasSubstr(fifo), HasSubstr("a FIFO"))));
  EXPECT_THAT(CheckRegularFile(TempDir()),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("a directory")));
  EXPECT_THAT(CheckRegularFile(TempDir() + "/absent"),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("absent")));
}

TEST(FileTest, AProcessHoldsADirectoryUntilItExits) {
  const std::string dir = TempDir() + "/held_for_process";
  ASSERT_OK(HoldDirectoryForProcess(dir));
  ASSERT_OK(HoldDirectoryForProcess(dir + "/"));  // the same directory, held already
  EXPECT_THAT(DirectoryLock::Acquire(dir),
              StatusIs(absl::StatusCode::kFailedPrecondition,
                       HasSubstr("in use by process " + std::to_string(::getpid()))));
}

}  // namespace
}  // namespace bevel
