#include "base/file.h"

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <set>
#include <sstream>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"

namespace bevel {
namespace {

absl::Status ErrnoStatus(int error, absl::string_view what, absl::string_view path) {
  std::string message = absl::StrCat(path, ": cannot ", what, ": ", std::strerror(error));
  switch (error) {
    case ENOENT:
      return absl::NotFoundError(message);
    case EACCES:
    case EPERM:
    case EROFS:
      return absl::PermissionDeniedError(message);
    case ENOSPC:
    case EDQUOT:
      return absl::ResourceExhaustedError(message);
    default:
      return absl::InternalError(message);
  }
}

}  // namespace

absl::Status CheckRegularFile(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) return ErrnoStatus(errno, "stat", path);
  if (S_ISREG(st.st_mode)) return absl::OkStatus();
  const char* kind = S_ISFIFO(st.st_mode)   ? "a FIFO"
                     : S_ISDIR(st.st_mode)  ? "a directory"
                     : S_ISSOCK(st.st_mode) ? "a socket"
                     : S_ISCHR(st.st_mode)  ? "a character device"
                                            : "not a plain file";
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": is ", kind, ", not a regular file; bevel reads files whole"));
}

absl::StatusOr<std::string> ReadFileToString(const std::string& path) {
  return ReadFileToString(path, std::numeric_limits<uint64_t>::max(), "");
}

absl::StatusOr<std::string> ReadFileToString(const std::string& path, uint64_t max_bytes,
                                             const std::string& limit) {
  // Before open: opening a FIFO for reading would wait for a writer forever.
  absl::Status regular = CheckRegularFile(path);
  if (!regular.ok()) return regular;
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return ErrnoStatus(errno, "open", path);
  struct stat st;
  if (::fstat(fd, &st) != 0) {
    int error = errno;
    ::close(fd);
    return ErrnoStatus(error, "stat", path);
  }
  if (S_ISDIR(st.st_mode)) {
    ::close(fd);
    return absl::InvalidArgumentError(absl::StrCat(path, ": is a directory, not a file"));
  }
  if (static_cast<uint64_t>(st.st_size) > max_bytes) {
    ::close(fd);
    return absl::ResourceExhaustedError(absl::StrCat(path, ": ", st.st_size,
                                                     " bytes, more than the limit of ", max_bytes,
                                                     " bytes (", limit, "); not read"));
  }
  std::string contents;
  contents.resize(static_cast<size_t>(st.st_size));
  size_t done = 0;
  while (done < contents.size()) {
    ssize_t n = ::read(fd, contents.data() + done, contents.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      int error = errno;
      ::close(fd);
      return ErrnoStatus(error, "read", path);
    }
    if (n == 0) break;
    done += static_cast<size_t>(n);
  }
  ::close(fd);
  contents.resize(done);
  return contents;
}

absl::Status MakeDirectories(const std::string& path) {
  if (path.empty()) return absl::OkStatus();
  std::error_code error;
  std::filesystem::create_directories(path, error);
  if (error) return ErrnoStatus(error.value(), "create directory", path);
  return absl::OkStatus();
}

bool FileExists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
}

namespace {

// Writes `contents` to <path>.tmp.<pid> (never through a link planted there) and flushes it;
// returns that name. Nothing is left on an error.
absl::StatusOr<std::string> WriteTemporary(const std::string& path, absl::string_view contents) {
  std::filesystem::path target(path);
  if (target.has_parent_path()) {
    absl::Status made = MakeDirectories(target.parent_path().string());
    if (!made.ok()) return made;
  }
  std::string temp = absl::StrCat(path, ".tmp.", ::getpid());
  int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOFOLLOW, 0644);
  if (fd < 0) return ErrnoStatus(errno, "create", temp);
  size_t done = 0;
  while (done < contents.size()) {
    ssize_t n = ::write(fd, contents.data() + done, contents.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      int error = errno;
      ::close(fd);
      ::unlink(temp.c_str());
      return ErrnoStatus(error, "write", temp);
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    int error = errno;
    ::unlink(temp.c_str());
    return ErrnoStatus(error, "flush", temp);
  }
  return temp;
}

}  // namespace

absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents) {
  absl::StatusOr<std::string> temp = WriteTemporary(path, contents);
  if (!temp.ok()) return temp.status();
  if (::rename(temp->c_str(), path.c_str()) != 0) {
    int error = errno;
    ::unlink(temp->c_str());
    return ErrnoStatus(error, "rename into place", path);
  }
  return absl::OkStatus();
}

absl::Status WriteFilesAtomically(const std::vector<std::pair<std::string, std::string>>& files) {
  std::vector<std::pair<std::string, std::string>> named;
  for (size_t i = 0; i < files.size(); ++i)
    named.emplace_back(absl::StrCat("file ", i + 1), files[i].first);
  absl::Status distinct = CheckDistinctPaths(named);
  if (!distinct.ok()) return distinct;
  std::vector<std::string> temps;
  auto discard = [&temps] {
    for (const std::string& t : temps) ::unlink(t.c_str());
  };
  for (const auto& [path, contents] : files) {
    absl::StatusOr<std::string> temp = WriteTemporary(path, contents);
    if (!temp.ok()) {
      discard();
      return temp.status();
    }
    temps.push_back(*std::move(temp));
  }
  // Every file is whole on disk before the first is put in place: what can fail from here on is
  // a rename, which needs no space.
  for (size_t i = 0; i < files.size(); ++i) {
    if (::rename(temps[i].c_str(), files[i].first.c_str()) != 0) {
      int error = errno;
      temps.erase(temps.begin(), temps.begin() + static_cast<std::ptrdiff_t>(i));
      discard();
      return ErrnoStatus(error, "rename into place", files[i].first);
    }
  }
  return absl::OkStatus();
}

absl::Status CheckDistinctPaths(const std::vector<std::pair<std::string, std::string>>& named) {
  std::vector<std::string> canonical;
  for (const auto& [name, path] : named) {
    std::error_code error;
    const std::filesystem::path c = std::filesystem::weakly_canonical(path, error);
    canonical.push_back(error ? std::filesystem::path(path).lexically_normal().string()
                              : c.string());
  }
  for (size_t i = 0; i < named.size(); ++i) {
    for (size_t j = 0; j < i; ++j) {
      if (canonical[i] == canonical[j]) {
        return absl::InvalidArgumentError(absl::StrCat(named[j].first, " and ", named[i].first,
                                                       " name one file (", named[i].second,
                                                       "); give each its own"));
      }
    }
  }
  return absl::OkStatus();
}

namespace {

// "runs/demo/" and "runs/demo" name one directory; their siblings and locks are named alike.
std::string WithoutTrailingSlashes(std::string path) {
  while (path.size() > 1 && path.back() == '/') path.pop_back();
  return path;
}

}  // namespace

absl::Status RemoveTree(const std::string& path) {
  std::error_code error;
  std::filesystem::remove_all(path, error);
  if (error) return absl::InternalError(absl::StrCat(path, ": cannot remove: ", error.message()));
  return absl::OkStatus();
}

absl::StatusOr<std::string> MakeStagingDirectory(const std::string& target) {
  const std::string path = WithoutTrailingSlashes(target);
  const std::string staged = absl::StrCat(path, ".partial.", ::getpid());
  absl::Status s = RemoveTree(staged);
  if (!s.ok()) return s;
  s = MakeDirectories(staged);
  if (!s.ok()) return s;
  return staged;
}

namespace {

// The names in `dir`, sorted (so that errors name the same first one on every machine).
absl::StatusOr<std::vector<std::string>> SortedEntries(const std::string& dir) {
  std::error_code error;
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(dir, error)) {
    names.push_back(entry.path().filename().string());
  }
  if (error) return absl::InternalError(absl::StrCat(dir, " cannot be listed: ", error.message()));
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

absl::Status CheckOnlyOwnFiles(const std::string& dir,
                               const std::function<bool(const std::string& name)>& ours,
                               const std::string& tool) {
  if (!FileExists(dir)) return absl::OkStatus();
  absl::StatusOr<std::vector<std::string>> names = SortedEntries(dir);
  if (!names.ok()) {
    return absl::FailedPreconditionError(absl::StrCat("--out=", names.status().message()));
  }
  for (const std::string& name : *names) {
    if (!ours(name)) {
      return absl::FailedPreconditionError(absl::StrCat("--out=", dir, " holds ", name, ", which ",
                                                        tool,
                                                        " did not write; give a new or an "
                                                        "earlier ",
                                                        tool, " directory"));
    }
  }
  return absl::OkStatus();
}

absl::Status ReplaceDirectory(const std::string& staged, const std::string& target) {
  if (!FileExists(target)) {
    if (::rename(staged.c_str(), target.c_str()) != 0) {
      return ErrnoStatus(errno, absl::StrCat("rename ", staged, " into place as"), target);
    }
    return absl::OkStatus();
  }
  // An atomic swap: the staged tree takes target's name and the old tree staged's.
  if (::renameat2(AT_FDCWD, staged.c_str(), AT_FDCWD, target.c_str(), RENAME_EXCHANGE) != 0) {
    return ErrnoStatus(errno, absl::StrCat("swap ", staged, " into place as"), target);
  }
  return RemoveTree(staged);
}

namespace {

// The staging folders this process has open, for the signal path (RemoveOwnStaging). Leaked:
// a signal may come during static destruction.
std::mutex& StagingMutex() {
  static auto* mu = new std::mutex();
  return *mu;
}
std::set<std::string>& OpenStaging() {
  static auto* open = new std::set<std::string>();
  return *open;
}
void AddStaging(const std::string& path) {
  std::lock_guard<std::mutex> guard(StagingMutex());
  OpenStaging().insert(path);
}
void DropStaging(const std::string& path) {
  std::lock_guard<std::mutex> guard(StagingMutex());
  OpenStaging().erase(path);
}

}  // namespace

int RemoveOwnStaging() {
  std::lock_guard<std::mutex> guard(StagingMutex());
  int removed = 0;
  for (const std::string& path : OpenStaging()) {
    std::error_code ignored;
    removed += std::filesystem::remove_all(path, ignored) > 0;
  }
  OpenStaging().clear();
  return removed;
}

StagedDirectory::StagedDirectory(std::string target, std::string staged)
    : target_(std::move(target)), staged_(std::move(staged)) {
  AddStaging(staged_);
}

absl::StatusOr<StagedDirectory> StagedDirectory::Begin(const std::string& dir, bool empty) {
  const std::string target = WithoutTrailingSlashes(dir);
  absl::StatusOr<std::string> staged = MakeStagingDirectory(target);
  if (!staged.ok()) return staged.status();
  StagedDirectory out(target, *staged);  // removes the staging copy on any error below
  if (empty || !FileExists(target)) return out;
  namespace fs = std::filesystem;
  std::error_code error;
  const fs::path root(target);
  for (fs::recursive_directory_iterator it(root, error), end; !error && it != end;
       it.increment(error)) {
    // Lexically: fs::relative would follow a link inside the directory to where it points.
    const fs::path to = fs::path(*staged) / it->path().lexically_relative(root);
    const fs::file_status status = it->symlink_status(error);
    if (error) break;
    if (fs::is_symlink(status)) {
      fs::copy_symlink(it->path(), to, error);
    } else if (fs::is_directory(status)) {
      fs::create_directory(to, error);
    } else if (fs::is_regular_file(status)) {
      fs::create_hard_link(it->path(), to, error);
    } else {
      return absl::FailedPreconditionError(absl::StrCat(
          it->path().string(), ": not a regular file, directory or link; cannot stage ", target));
    }
    if (error) {
      return absl::InternalError(absl::StrCat("staging ", target, ": cannot link ",
                                              it->path().string(), ": ", error.message()));
    }
  }
  if (error) {
    return absl::InternalError(absl::StrCat("staging ", target, ": ", error.message()));
  }
  return out;
}

StagedDirectory::StagedDirectory(StagedDirectory&& other) noexcept
    : target_(std::move(other.target_)), staged_(std::exchange(other.staged_, "")) {}

StagedDirectory& StagedDirectory::operator=(StagedDirectory&& other) noexcept {
  if (this != &other) {
    Discard();
    target_ = std::move(other.target_);
    staged_ = std::exchange(other.staged_, "");
  }
  return *this;
}

StagedDirectory::~StagedDirectory() { Discard(); }

void StagedDirectory::Discard() {
  if (staged_.empty()) return;
  std::error_code ignored;  // best effort: a leftover is stale once this process is gone
  std::filesystem::remove_all(staged_, ignored);
  DropStaging(staged_);
  staged_.clear();
}

absl::Status StagedDirectory::CommitAndContinue() {
  absl::Status s = Commit();
  if (!s.ok()) return s;
  absl::StatusOr<StagedDirectory> next = Begin(target_);
  if (!next.ok()) return next.status();
  *this = std::move(*next);
  return absl::OkStatus();
}

absl::Status StagedDirectory::Commit() {
  if (staged_.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(target_, ": committed already"));
  }
  absl::Status s = ReplaceDirectory(staged_, target_);
  if (s.ok()) {
    DropStaging(staged_);
    staged_.clear();
  }
  return s;
}

namespace {

// The pid after `marker` at the end of `name` (".partial.123"), or -1.
int PidAfter(const std::string& name, const std::string& marker) {
  const size_t at = name.rfind(marker);
  if (at == std::string::npos) return -1;
  const std::string digits = name.substr(at + marker.size());
  if (digits.empty() || digits.size() > 9 ||
      digits.find_first_not_of("0123456789") != std::string::npos) {
    return -1;
  }
  return std::stoi(digits);
}

}  // namespace

bool ProcessAlive(int pid) { return pid > 0 && (::kill(pid, 0) == 0 || errno == EPERM); }

absl::StatusOr<int> RemoveStaleTemporaries(const std::string& dir, bool lock_held) {
  int removed = 0;
  auto remove_if_stale = [&](const std::string& path, int pid) -> absl::Status {
    if (pid < 0 || pid == ::getpid()) return absl::OkStatus();
    // Under the lock no other process stages here: a live pid is a reused one.
    if (!lock_held && ProcessAlive(pid)) return absl::OkStatus();
    std::fprintf(stderr, "removing %s, left by a process (%d) that %s\n", path.c_str(), pid,
                 ProcessAlive(pid) ? "does not hold the lock" : "is gone");
    ++removed;
    return RemoveTree(path);
  };
  const std::string path = WithoutTrailingSlashes(dir);
  const std::filesystem::path self(path);
  const std::string parent = self.has_parent_path() ? self.parent_path().string() : ".";
  const std::string stem = self.filename().string() + ".partial.";
  std::error_code error;
  for (const auto& entry : std::filesystem::directory_iterator(parent, error)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(stem, 0) == 0) {
      absl::Status s = remove_if_stale(entry.path().string(), PidAfter(name, ".partial."));
      if (!s.ok()) return s;
    }
  }
  if (!FileExists(path)) return removed;
  for (const auto& entry : std::filesystem::directory_iterator(path, error)) {
    const std::string name = entry.path().filename().string();
    if (name.find(".tmp.") != std::string::npos) {
      absl::Status s = remove_if_stale(entry.path().string(), PidAfter(name, ".tmp."));
      if (!s.ok()) return s;
    }
  }
  if (error) return absl::InternalError(absl::StrCat(path, ": cannot list: ", error.message()));
  return removed;
}

absl::StatusOr<DirectoryLock> DirectoryLock::Acquire(const std::string& dir) {
  const std::string path = WithoutTrailingSlashes(dir);
  const std::string lock = absl::StrCat(path, ".lock");
  const std::filesystem::path lock_path(lock);
  if (lock_path.has_parent_path()) {
    absl::Status made = MakeDirectories(lock_path.parent_path().string());
    if (!made.ok()) return made;
  }
  // Never through a link: a lock file that is one would truncate whatever it points to.
  const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
  if (fd < 0 && errno == ELOOP) {
    return absl::FailedPreconditionError(absl::StrCat(
        lock,
        " is a symbolic link, not a lock file bevel made; remove it, or choose another "
        "directory than ",
        path));
  }
  if (fd < 0) return ErrnoStatus(errno, "open", lock);
  struct stat st;
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    return absl::FailedPreconditionError(
        absl::StrCat(lock, " is not a regular file; choose another directory than ", path));
  }
  // flock: the kernel releases it when the holder dies, so a dead holder's lock is free again
  // (its file, with its pid, stays; the file is never removed, which would let two processes
  // lock two different files of one name).
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    absl::StatusOr<std::string> holder = ReadFileToString(lock);
    ::close(fd);
    if (error != EWOULDBLOCK) return ErrnoStatus(error, "lock", lock);
    return absl::FailedPreconditionError(absl::StrCat(
        path, ": in use by process ", holder.ok() ? absl::StripAsciiWhitespace(*holder) : "?", " (",
        lock, "); wait for it to finish or choose another directory"));
  }
  absl::StatusOr<std::string> previous = ReadFileToString(lock);
  if (previous.ok() && !previous->empty()) {
    std::fprintf(stderr, "%s: taking over the lock of process %s, which is gone\n", lock.c_str(),
                 std::string(absl::StripAsciiWhitespace(*previous)).c_str());
  }
  const std::string pid = absl::StrCat(::getpid(), "\n");
  if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, pid.data(), pid.size(), 0) < 0) {
    const int error = errno;
    ::close(fd);
    return ErrnoStatus(error, "write", lock);
  }
  return DirectoryLock(lock, fd);
}

DirectoryLock::DirectoryLock(DirectoryLock&& other) noexcept
    : path_(std::exchange(other.path_, std::string())), fd_(std::exchange(other.fd_, -1)) {}

DirectoryLock& DirectoryLock::operator=(DirectoryLock&& other) noexcept {
  if (this != &other) {
    Release();
    path_ = std::exchange(other.path_, std::string());
    fd_ = std::exchange(other.fd_, -1);
  }
  return *this;
}

void DirectoryLock::Release() {
  if (fd_ < 0) return;
  // Emptied, so that the next holder does not report a takeover.
  if (::ftruncate(fd_, 0) != 0) {
    // The lock is released by close below either way.
  }
  ::close(fd_);
  fd_ = -1;
}

DirectoryLock::~DirectoryLock() { Release(); }

namespace {

// The locks HoldDirectoryForProcess holds. Leaked: they live until the process ends.
std::mutex& HeldMutex() {
  static auto* mu = new std::mutex();
  return *mu;
}
std::vector<DirectoryLock>& Held() {
  static auto* held = new std::vector<DirectoryLock>();
  return *held;
}

}  // namespace

absl::Status HoldDirectoryForProcess(const std::string& dir) {
  const std::string lock = WithoutTrailingSlashes(dir) + ".lock";
  std::lock_guard<std::mutex> guard(HeldMutex());
  for (const DirectoryLock& l : Held()) {
    if (l.path() == lock) return absl::OkStatus();  // this process holds it already
  }
  absl::StatusOr<DirectoryLock> acquired = DirectoryLock::Acquire(dir);
  if (!acquired.ok()) return acquired.status();
  Held().push_back(*std::move(acquired));
  return absl::OkStatus();
}

void ReleaseHeldDirectories() {
  std::lock_guard<std::mutex> guard(HeldMutex());
  Held().clear();  // each lock emptied and released, as a normal exit would leave it
}

absl::Status ClaimRunDirectory(const std::string& dir) {
  const std::string path = WithoutTrailingSlashes(dir);
  struct stat st;
  if (::lstat(path.c_str(), &st) == 0) {
    if (S_ISLNK(st.st_mode)) {
      return absl::FailedPreconditionError(absl::StrCat(
          path, " is a symbolic link; give the directory it points to as the run directory"));
    }
    if (!S_ISDIR(st.st_mode)) {
      return absl::FailedPreconditionError(absl::StrCat(
          path,
          " exists and is not a directory; a run directory (--out) is a new or an earlier "
          "run's directory"));
    }
    const bool ours = FileExists(absl::StrCat(path, "/", kRunMarker)) ||
                      FileExists(absl::StrCat(path, "/config.textproto"));
    if (!ours) {
      absl::StatusOr<std::vector<std::string>> entries = SortedEntries(path);
      if (!entries.ok()) return absl::FailedPreconditionError(entries.status().message());
      const std::vector<std::string>& names = *entries;
      if (!names.empty()) {
        return absl::FailedPreconditionError(absl::StrCat(
            path, " is not a run directory: it holds what bevel did not make (", names.size(),
            names.size() == 1 ? " entry: " : " entries, the first: ", names.front(),
            "); give a new or an empty directory"));
      }
    }
  }
  absl::Status held = HoldDirectoryForProcess(path);
  if (!held.ok()) return held;
  return RemoveStaleTemporaries(path, /*lock_held=*/true).status();
}

absl::Status MarkRunDirectory(const std::string& staged) {
  const std::string marker = absl::StrCat(WithoutTrailingSlashes(staged), "/", kRunMarker);
  if (FileExists(marker)) return absl::OkStatus();
  // Empty: it needs no data block, so it is made even on a full disk, where the step's own
  // writes then fail and name their files.
  return WriteFileAtomically(marker, "");
}

}  // namespace bevel
