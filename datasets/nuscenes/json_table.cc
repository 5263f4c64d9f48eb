#include "datasets/nuscenes/json_table.h"

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <memory>
#include <utility>

#include "base/file.h"

namespace bevel::nuscenes::internal {

namespace {
std::atomic<uint64_t> next_arena_id{1};
constexpr size_t kHugePage = size_t{2} << 20;

// The block a thread is filling, and for which arena.
struct ArenaCursor {
  uint64_t arena = 0;
  char* next = nullptr;
  char* end = nullptr;
  size_t block_bytes = 0;  // of the thread's next block in this arena
};
// A thread's first block in an arena is small and each next one twice as large, so that loading
// a small table does not allocate (and, under sanitizers, poison) 32 MiB.
constexpr size_t kFirstBlockBytes = size_t{64} << 10;
thread_local ArenaCursor arena_cursor;
}  // namespace

StringArena::StringArena() : id_(next_arena_id++) {}

namespace {
// Large blocks are aligned so that huge pages cover all of them; small ones need no more than
// malloc's alignment (a 2 MiB alignment would cost a mapping per block).
std::align_val_t BlockAlignment(size_t bytes) {
  return std::align_val_t(bytes >= kHugePage ? kHugePage : alignof(std::max_align_t));
}
}  // namespace

StringArena::~StringArena() {
  for (auto& [block, bytes] : blocks_) ::operator delete(block, BlockAlignment(bytes));
}

char* StringArena::NewBlock(size_t bytes) {
  // Uninitialized: the strings are copied in.
  char* block = static_cast<char*>(::operator new(bytes, BlockAlignment(bytes)));
  if (bytes >= kHugePage) AdviseHugePages(block, bytes);
  std::lock_guard<std::mutex> lock(mu_);
  blocks_.emplace_back(block, bytes);
  return block;
}

absl::string_view StringArena::Store(absl::string_view s) {
  // No JSON string is near 2^40 bytes; saying so keeps GCC's -Wstringop-overflow quiet.
  if (s.size() > (size_t{1} << 40)) std::abort();
  ArenaCursor& cursor = arena_cursor;
  if (s.size() > kBlockBytes / 16) {
    // Its own block, so that the thread's current one keeps filling.
    char* own = NewBlock(s.size());
    std::copy(s.begin(), s.end(), own);
    return absl::string_view(own, s.size());
  }
  if (cursor.arena != id_) cursor = ArenaCursor{id_, nullptr, nullptr, kFirstBlockBytes};
  if (static_cast<size_t>(cursor.end - cursor.next) < s.size()) {
    const size_t bytes = std::max(cursor.block_bytes, s.size());
    cursor.next = NewBlock(bytes);
    cursor.end = cursor.next + bytes;
    cursor.block_bytes = std::min(kBlockBytes, 2 * cursor.block_bytes);
  }
  char* dst = cursor.next;
  std::copy(s.begin(), s.end(), dst);
  cursor.next += s.size();
  return absl::string_view(dst, s.size());
}

absl::Status JsonError(const std::string& path, simdjson::error_code error,
                       absl::string_view where) {
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": malformed JSON at ", where, ": ", simdjson::error_message(error)));
}

namespace {

// An open file, closed on scope exit.
class File {
 public:
  static absl::StatusOr<File> Open(const std::string& path) {
    File f;
    f.fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (f.fd_ < 0) return Errno(path, "open");
    struct stat st;
    if (::fstat(f.fd_, &st) != 0) return Errno(path, "stat");
    f.size_ = st.st_size;
    return f;
  }
  File() = default;
  File(File&& o) noexcept : fd_(std::exchange(o.fd_, -1)), size_(o.size_) {}
  ~File() {
    if (fd_ >= 0) ::close(fd_);
  }
  int64_t size() const { return size_; }
  // Reads exactly `n` bytes at `offset`.
  absl::Status ReadAt(const std::string& path, int64_t offset, int64_t n, char* dst) const {
    while (n > 0) {
      const ssize_t got = ::pread(fd_, dst, static_cast<size_t>(n), offset);
      if (got < 0 && errno == EINTR) continue;
      if (got < 0) return Errno(path, "read");
      if (got == 0) return absl::DataLossError(absl::StrCat(path, ": file shrank while reading"));
      dst += got;
      offset += got;
      n -= got;
    }
    return absl::OkStatus();
  }

 private:
  static absl::Status Errno(const std::string& path, const char* what) {
    const int e = errno;
    const std::string message = absl::StrCat(path, ": cannot ", what, ": ", std::strerror(e));
    return e == ENOENT ? absl::NotFoundError(message) : absl::InternalError(message);
  }
  int fd_ = -1;
  int64_t size_ = 0;
};

bool IsSpace(char c) { return c == ' ' || c == '\n' || c == '\r' || c == '\t'; }

}  // namespace

void AdviseHugePages(const void* data, size_t bytes) {
  constexpr uintptr_t kHuge = uintptr_t{2} << 20;
  const uintptr_t begin = (reinterpret_cast<uintptr_t>(data) + kHuge - 1) & ~(kHuge - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(data) + bytes) & ~(kHuge - 1);
  if (end > begin) ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
}

void PrefaultParallel(void* data, size_t bytes, int threads) {
  AdviseHugePages(data, bytes);
  constexpr size_t kPage = 4096;
  char* base = static_cast<char*>(data);
  const size_t pages = (bytes + kPage - 1) / kPage;
  threads = std::max(1, std::min<int>(threads, static_cast<int>(pages / 256) + 1));
  if (bytes == 0) return;
  // Contiguous blocks, so that each huge page is faulted by one thread.
  ParallelFor(threads, threads, [&](size_t t) {
    for (size_t p = pages * t / threads; p < pages * (t + 1) / threads; ++p) {
      static_cast<volatile char*>(base)[std::min(p * kPage, bytes - 1)] = 0;
    }
  });
}

absl::StatusOr<size_t> CountByte(const std::string& path, const Chunk& chunk, char byte) {
  BEVEL_ASSIGN_OR_RETURN(File file, File::Open(path));
  constexpr int64_t kBuffer = 256 << 10;
  thread_local std::unique_ptr<char[]> buffer(new char[kBuffer]);
  size_t count = 0;
  for (int64_t at = chunk.begin; at < chunk.end; at += kBuffer) {
    const int64_t n = std::min(kBuffer, chunk.end - at);
    BEVEL_RETURN_IF_ERROR(file.ReadAt(path, at, n, buffer.get()));
    // memchr is vectorized; records are hundreds of bytes apart.
    const char* end = buffer.get() + n;
    for (const char* p = buffer.get();
         (p = static_cast<const char*>(std::memchr(p, byte, end - p))) != nullptr; ++p) {
      ++count;
    }
  }
  return count;
}

absl::Status LoadPadded(const std::string& path, simdjson::padded_string* json) {
  BEVEL_ASSIGN_OR_RETURN(File file, File::Open(path));
  simdjson::padded_string buffer(static_cast<size_t>(file.size()));
  BEVEL_RETURN_IF_ERROR(file.ReadAt(path, 0, file.size(), buffer.data()));
  *json = std::move(buffer);
  return absl::OkStatus();
}

absl::StatusOr<std::vector<Chunk>> SplitRecords(const std::string& path, int64_t target_bytes) {
  BEVEL_ASSIGN_OR_RETURN(File file, File::Open(path));
  const int64_t size = file.size();
  std::vector<Chunk> chunks;
  // The array's brackets: first and last non-space bytes.
  // No larger than the file: a small table does not allocate 64 KiB.
  const int64_t window_bytes = std::min<int64_t>(size, 1 << 16);
  std::string window(static_cast<size_t>(window_bytes), '\0');
  const int64_t head = std::min(size, window_bytes);
  BEVEL_RETURN_IF_ERROR(file.ReadAt(path, 0, head, window.data()));
  int64_t open = 0;
  while (open < head && IsSpace(window[open])) ++open;
  if (open >= head || window[open] != '[') return chunks;  // not an array: parse whole
  const int64_t tail = std::min(size, window_bytes);
  BEVEL_RETURN_IF_ERROR(file.ReadAt(path, size - tail, tail, window.data()));
  int64_t close = tail - 1;
  while (close >= 0 && IsSpace(window[close])) --close;
  if (close < 0 || window[close] != ']') return chunks;
  close += size - tail;
  if (close <= open) return chunks;

  int64_t begin = open + 1;
  while (close - begin > target_bytes) {
    // The first record boundary at or after begin + target_bytes.
    int64_t at = begin + target_bytes, comma = -1;
    while (comma < 0 && at < close) {
      const int64_t n = std::min(window_bytes, close - at);
      BEVEL_RETURN_IF_ERROR(file.ReadAt(path, at, n, window.data()));
      for (int64_t i = 0; i < n && comma < 0; ++i) {
        if (window[i] != '}') continue;
        // '}' ws* ',' ws* '{' within the window (a boundary straddling it is found later).
        int64_t j = i + 1;
        while (j < n && IsSpace(window[j])) ++j;
        if (j >= n || window[j] != ',') continue;
        int64_t k = j + 1;
        while (k < n && IsSpace(window[k])) ++k;
        if (k >= n || window[k] != '{') continue;
        comma = at + j;
      }
      at += n > 64 ? n - 64 : n;  // overlap, so that no boundary is split between windows
    }
    if (comma < 0) break;
    chunks.push_back({begin, comma});
    begin = comma + 1;
  }
  chunks.push_back({begin, close});
  return chunks;
}

absl::Status ReadChunk(const std::string& path, const Chunk& chunk, simdjson::padded_string* json) {
  const int64_t n = chunk.end - chunk.begin;
  if (json->size() < static_cast<size_t>(n + 2) || json->size() > static_cast<size_t>(2 * n + 64)) {
    *json = simdjson::padded_string(static_cast<size_t>(n + 2));
  }
  BEVEL_ASSIGN_OR_RETURN(File file, File::Open(path));
  char* dst = json->data();
  dst[0] = '[';
  BEVEL_RETURN_IF_ERROR(file.ReadAt(path, chunk.begin, n, dst + 1));
  // Pad a reused, larger buffer with spaces after the closing bracket.
  std::fill(dst + n + 1, dst + json->size(), ' ');
  dst[n + 1] = ']';
  return absl::OkStatus();
}

absl::Status RecordReader::Error(absl::string_view field, absl::string_view what) const {
  std::string record = absl::StrCat("record ", index_);
  if (!token_.is_null()) absl::StrAppend(&record, " (token ", token_.ToString(), ")");
  return absl::InvalidArgumentError(
      absl::StrCat(path_, ": ", record, ": field '", field, "' ", what));
}

absl::Status RecordReader::ReadToken(simdjson::ondemand::value value, absl::string_view field,
                                     Token* out) {
  // Fast path for the usual 32 hex digits: read them in place, with no unescaping copy. The
  // buffer is padded, so looking 33 bytes ahead is safe; anything else takes the full path.
  simdjson::ondemand::raw_json_string raw;
  if (!value.get_raw_json_string().get(raw)) {
    const char* p = raw.raw();
    if (p[32] == '"' && Token::ParseHex32(p, out)) return absl::OkStatus();
  }
  std::string_view text;
  if (auto error = value.get_string().get(text)) {
    return Error(field, absl::StrCat("is not a string (", simdjson::error_message(error), ")"));
  }
  absl::StatusOr<Token> token = Token::Parse(absl::string_view(text.data(), text.size()));
  if (!token.ok()) return Error(field, token.status().message());
  *out = *token;
  return absl::OkStatus();
}

absl::Status RecordReader::ReadString(simdjson::ondemand::value value, absl::string_view field,
                                      std::string* out) {
  std::string_view text;
  if (IsNull(value)) {
    out->clear();
    return absl::OkStatus();
  }
  if (auto error = value.get_string().get(text)) {
    return Error(field, absl::StrCat("is not a string (", simdjson::error_message(error), ")"));
  }
  out->assign(text);
  return absl::OkStatus();
}

absl::Status RecordReader::ReadStringView(simdjson::ondemand::value value, absl::string_view field,
                                          StringArena* arena, absl::string_view* out) {
  std::string_view text;
  if (auto error = value.get_string().get(text)) {
    return Error(field, absl::StrCat("is not a string (", simdjson::error_message(error), ")"));
  }
  *out = arena->Store(absl::string_view(text.data(), text.size()));
  return absl::OkStatus();
}

absl::Status RecordReader::ReadDouble(simdjson::ondemand::value value, absl::string_view field,
                                      double* out) {
  if (auto error = value.get_double().get(*out)) {
    return Error(field, absl::StrCat("is not a number (", simdjson::error_message(error), ")"));
  }
  if (!std::isfinite(*out)) return Error(field, "is not finite");
  return absl::OkStatus();
}

absl::Status RecordReader::ReadInt64(simdjson::ondemand::value value, absl::string_view field,
                                     int64_t* out) {
  if (auto error = value.get_int64().get(*out)) {
    return Error(field, absl::StrCat("is not an integer (", simdjson::error_message(error), ")"));
  }
  return absl::OkStatus();
}

absl::Status RecordReader::ReadInt32(simdjson::ondemand::value value, absl::string_view field,
                                     int32_t* out) {
  int64_t wide = 0;
  BEVEL_RETURN_IF_ERROR(ReadInt64(value, field, &wide));
  if (wide < INT32_MIN || wide > INT32_MAX) return Error(field, "is out of range");
  *out = static_cast<int32_t>(wide);
  return absl::OkStatus();
}

absl::Status RecordReader::ReadBool(simdjson::ondemand::value value, absl::string_view field,
                                    bool* out) {
  if (auto error = value.get_bool().get(*out)) {
    return Error(field,
                 absl::StrCat("is not true or false (", simdjson::error_message(error), ")"));
  }
  return absl::OkStatus();
}

absl::Status RecordReader::ReadTokens(simdjson::ondemand::value value, absl::string_view field,
                                      std::vector<Token>* out) {
  simdjson::ondemand::array array;
  if (auto error = value.get_array().get(array)) {
    return Error(field, absl::StrCat("is not an array (", simdjson::error_message(error), ")"));
  }
  out->clear();
  for (auto element : array) {
    simdjson::ondemand::value item;
    if (auto error = element.get(item)) {
      return Error(field, simdjson::error_message(error));
    }
    Token token;
    BEVEL_RETURN_IF_ERROR(ReadToken(item, field, &token));
    out->push_back(token);
  }
  return absl::OkStatus();
}

absl::Status RecordReader::ReadDoubles(simdjson::ondemand::value value, absl::string_view field,
                                       double* out, size_t n) {
  simdjson::ondemand::array array;
  if (auto error = value.get_array().get(array)) {
    return Error(field, absl::StrCat("is not an array of ", n, " numbers (",
                                     simdjson::error_message(error), ")"));
  }
  size_t count = 0;
  for (auto element : array) {
    double v = 0;
    if (auto error = element.get_double().get(v)) {
      return Error(field, absl::StrCat("element ", count, " is not a number (",
                                       simdjson::error_message(error), ")"));
    }
    if (!std::isfinite(v)) return Error(field, absl::StrCat("element ", count, " is not finite"));
    if (count < n) out[count] = v;
    ++count;
  }
  if (count != n) return Error(field, absl::StrCat("has ", count, " elements, not ", n));
  return absl::OkStatus();
}

}  // namespace bevel::nuscenes::internal
