// File helpers whose errors name the path: reading whole files, atomic writes, directories.
#ifndef BEVEL_BASE_FILE_H_
#define BEVEL_BASE_FILE_H_

#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace bevel {

// OK for a regular file (following links); kNotFound when absent; kInvalidArgument naming
// what it is instead (a FIFO, which a read would wait on forever, a directory, a device).
absl::Status CheckRegularFile(const std::string& path);

// The whole file. kNotFound if it does not exist, kInvalidArgument if it is not a regular
// file, kPermissionDenied or kInternal otherwise.
absl::StatusOr<std::string> ReadFileToString(const std::string& path);
// The same for a file of at most `max_bytes`, checked before anything is allocated: a larger
// one is kResourceExhausted naming the file, its size and `limit` (the config field that sets
// it, e.g. "InputConfig.max_point_file_mib = 64").
absl::StatusOr<std::string> ReadFileToString(const std::string& path, uint64_t max_bytes,
                                             const std::string& limit);

// Writes `contents` to a temporary file beside `path`, flushes it to disk and renames it over
// `path`, so that readers see the old file or the new one, never a torn one. Creates missing
// parent directories.
absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents);

// Several files (path, contents) put in place together: every one is written and flushed to a
// temporary before the first is renamed into place, so that a failure to write any of them
// (a full disk, a missing folder) changes none. Two entries on one path are refused.
absl::Status WriteFilesAtomically(const std::vector<std::pair<std::string, std::string>>& files);

// OK when no two (name, path) entries name one file, links and ".." resolved as far as the
// paths exist; otherwise InvalidArgument naming both entries: for the outputs and inputs of one
// command (--out, --summary, --tracking).
absl::Status CheckDistinctPaths(const std::vector<std::pair<std::string, std::string>>& named);

// mkdir -p.
absl::Status MakeDirectories(const std::string& path);

bool FileExists(const std::string& path);

// rm -rf; a path that does not exist is not an error.
absl::Status RemoveTree(const std::string& path);

// Where a step stages a directory it then puts in place whole: a sibling of `target` named
// <target>.partial.<pid>, empty (anything left there is removed first).
absl::StatusOr<std::string> MakeStagingDirectory(const std::string& target);

// Puts the directory `staged` in place of `target` in one step (an existing `target` is
// swapped out atomically, then removed), so that readers see the old directory or the new
// one, never a mix. Both must be on one filesystem (siblings are).
absl::Status ReplaceDirectory(const std::string& staged, const std::string& target);

// For a tool that replaces its output directory whole: OK when `dir` does not exist or holds
// only files `ours` accepts (by name); otherwise an error naming the first other file and
// `tool`, so that a user's directory given by mistake is never replaced.
absl::Status CheckOnlyOwnFiles(const std::string& dir,
                               const std::function<bool(const std::string& name)>& ours,
                               const std::string& tool);

// A directory that one step updates all or nothing. Begin() makes the staging sibling
// <dir>.partial.<pid> holding hard links to every file of `dir` (no copies: every writer here
// replaces a file by renaming a new one over it and never writes into one, so a committed file
// is never changed through its link); the step reads and writes in path(); Commit() swaps it in
// place of `dir` (ReplaceDirectory). Until then `dir` is exactly as it was, whatever happens to
// the step: an error or an exception removes the staging copy (the destructor), a kill leaves
// it for RemoveStaleTemporaries. Begin(dir, /*empty=*/true) stages an empty directory, which
// replaces `dir` whole on Commit.
class StagedDirectory {
 public:
  static absl::StatusOr<StagedDirectory> Begin(const std::string& dir, bool empty = false);
  StagedDirectory(StagedDirectory&& other) noexcept;
  StagedDirectory& operator=(StagedDirectory&& other) noexcept;
  StagedDirectory(const StagedDirectory&) = delete;
  StagedDirectory& operator=(const StagedDirectory&) = delete;
  ~StagedDirectory();

  const std::string& path() const { return staged_; }    // where the step writes
  const std::string& target() const { return target_; }  // what Commit replaces
  absl::Status Commit();
  // Commit, then go on staging at the same path: for a long step whose intermediate states
  // are each whole (training's checkpoint after every epoch), so that a kill loses only the
  // state since the last one.
  absl::Status CommitAndContinue();

 private:
  StagedDirectory(std::string target, std::string staged);
  void Discard();
  std::string target_;
  std::string staged_;  // empty once committed or moved from
};

// Removes every staging folder of this process's open StagedDirectory objects, for a process
// that is about to exit on a signal; returns how many. The directories they stage stay as
// they were.
int RemoveOwnStaging();

// Removes what a killed process of this kind left beside or inside `dir`: siblings
// <dir>.partial.<pid> and files <name>.tmp.<pid> directly in `dir` whose process is gone.
// Returns how many it removed; a live process's are left alone, unless `lock_held` (the caller
// holds dir's DirectoryLock, without which nobody stages there): then only this process's
// are, as a live pid is then a dead one's, reused.
absl::StatusOr<int> RemoveStaleTemporaries(const std::string& dir, bool lock_held = false);

// An exclusive claim on a directory for one process: an flock on the file <dir>.lock, which
// holds the holder's pid. A live holder's lock is an error naming its pid; a dead holder's is
// free (the kernel released it) and taken over with a warning. Released when the object goes.
class DirectoryLock {
 public:
  static absl::StatusOr<DirectoryLock> Acquire(const std::string& dir);
  DirectoryLock(DirectoryLock&& other) noexcept;
  DirectoryLock& operator=(DirectoryLock&& other) noexcept;
  DirectoryLock(const DirectoryLock&) = delete;
  DirectoryLock& operator=(const DirectoryLock&) = delete;
  ~DirectoryLock();
  const std::string& path() const { return path_; }  // the lock file

 private:
  DirectoryLock(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  void Release();
  std::string path_;
  int fd_ = -1;
};

// The file bevel writes into every run directory it makes, so that it never adopts (and, with
// --overwrite, never replaces) a directory of the user's.
inline constexpr char kRunMarker[] = ".bevel-run";

// Claims `dir` as a command's run directory (--out), before anything is made beside it:
// refuses a path that exists and is not a directory, and a non-empty directory that bevel did
// not make (no kRunMarker; a config.textproto there marks a run made before the marker
// existed), naming its first entry. Then holds it for this process (HoldDirectoryForProcess)
// and removes what killed steps left (RemoveStaleTemporaries).
absl::Status ClaimRunDirectory(const std::string& dir);

// Writes kRunMarker into the staged run directory `staged` unless it is there.
absl::Status MarkRunDirectory(const std::string& staged);

// A DirectoryLock on `dir` held until this process exits (the kernel then frees it, however the
// process ends). Holding it again from the same process is a no-op, not a conflict.
absl::Status HoldDirectoryForProcess(const std::string& dir);
// Releases them all now (a process about to exit on a signal).
void ReleaseHeldDirectories();

// Whether process `pid` is alive (on this machine).
bool ProcessAlive(int pid);

}  // namespace bevel

#endif  // BEVEL_BASE_FILE_H_
