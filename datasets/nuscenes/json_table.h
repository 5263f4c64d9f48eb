// Internal to the nuScenes reader: streams one JSON table (an array of objects) with simdjson's
// On-Demand API, so that no DOM of a gigabyte file is ever built. Errors name the file, the
// record (index, and token once read) and the field.
#ifndef BEVEL_DATASETS_NUSCENES_JSON_TABLE_H_
#define BEVEL_DATASETS_NUSCENES_JSON_TABLE_H_

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>
#include "absl/strings/string_view.h"

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "base/parallel.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/token.h"
#include "simdjson.h"

namespace bevel::nuscenes::internal {

// Append-only storage for many short strings (sample_data filenames): each thread fills its
// own blocks, growing to 32 MiB (huge pages where allowed), so that neither a lock nor 4 KiB page
// faults slow the parse threads down.
class StringArena {
 public:
  StringArena();
  ~StringArena();
  StringArena(const StringArena&) = delete;
  StringArena& operator=(const StringArena&) = delete;

  // Thread-safe: the chunks of one table are parsed concurrently.
  absl::string_view Store(absl::string_view s);

 private:
  char* NewBlock(size_t bytes);

  static constexpr size_t kBlockBytes = 32 << 20;
  const uint64_t id_;  // tells this arena's blocks from a dead one's at the same address
  std::mutex mu_;
  std::vector<std::pair<char*, size_t>> blocks_;  // guarded by mu_
};

// Reads the fields of one record.
class RecordReader {
 public:
  RecordReader(const std::string& path, size_t index) : path_(path), index_(index) {}

  absl::Status Error(absl::string_view field, absl::string_view what) const;
  void set_token(const Token& token) { token_ = token; }

  absl::Status ReadToken(simdjson::ondemand::value value, absl::string_view field, Token* out);
  absl::Status ReadString(simdjson::ondemand::value value, absl::string_view field,
                          std::string* out);
  absl::Status ReadStringView(simdjson::ondemand::value value, absl::string_view field,
                              StringArena* arena, absl::string_view* out);
  absl::Status ReadDouble(simdjson::ondemand::value value, absl::string_view field, double* out);
  absl::Status ReadInt64(simdjson::ondemand::value value, absl::string_view field, int64_t* out);
  absl::Status ReadInt32(simdjson::ondemand::value value, absl::string_view field, int32_t* out);
  absl::Status ReadBool(simdjson::ondemand::value value, absl::string_view field, bool* out);
  absl::Status ReadTokens(simdjson::ondemand::value value, absl::string_view field,
                          std::vector<Token>* out);
  // A JSON array of exactly `n` finite numbers.
  absl::Status ReadDoubles(simdjson::ondemand::value value, absl::string_view field, double* out,
                           size_t n);
  template <size_t N>
  absl::Status ReadArray(simdjson::ondemand::value value, absl::string_view field,
                         std::array<double, N>* out) {
    return ReadDoubles(value, field, out->data(), N);
  }

 private:
  const std::string& path_;
  size_t index_;
  Token token_;
};

// Calls `on_field(key, value, reader, record)` for every field of every record of the JSON
// array in `path`, appending records to `out`. `fields` lists the schema's fields; every record
// must have those whose bit is set in `required` (bit i for fields[i]); each may appear once.
// `on_field` receives the index into `fields`, or -1 for a field the schema does not name, which it
// should ignore: other datasets in the nuScenes schema add fields. `on_field` must be safe to call
// from `num_threads` threads at once (records are independent).
template <typename Record, size_t NumFields, typename OnField>
absl::Status ReadTable(const std::string& path, const std::array<const char*, NumFields>& fields,
                       uint32_t required, std::vector<Record>* out, OnField on_field,
                       int num_threads, int64_t chunk_bytes);

absl::Status JsonError(const std::string& path, simdjson::error_code error,
                       absl::string_view where);

absl::Status LoadPadded(const std::string& path, simdjson::padded_string* json);

// True only for a JSON null. simdjson's is_null() is an error for a value that merely starts
// with 'n' (`nope`), and converting that error to bool throws.
inline bool IsNull(simdjson::ondemand::value& value) {
  bool null = false;
  return !value.is_null().get(null) && null;
}

// True when nothing but whitespace follows the top-level array.
inline bool parser_at_end(simdjson::ondemand::document& doc) {
  const char* location = nullptr;
  // current_location() fails with OUT_OF_BOUNDS once the whole document is consumed.
  return doc.current_location().get(location) == simdjson::OUT_OF_BOUNDS;
}

template <size_t NumFields>
int FieldIndex(const std::array<const char*, NumFields>& fields, absl::string_view key) {
  for (size_t i = 0; i < NumFields; ++i) {
    if (key == fields[i]) return static_cast<int>(i);
  }
  return -1;
}

// A byte range of a table file holding whole records of its top-level array, without the
// brackets and the commas between ranges.
struct Chunk {
  int64_t begin = 0;
  int64_t end = 0;
};

// Splits the top-level array of `path` into ranges of about `target_bytes` at record
// boundaries (a '}' then ',' then '{', whitespace allowed between). An empty result means the
// file is not a plain array of objects; the caller then parses it whole and reports why.
// A boundary found inside a string makes a chunk invalid JSON, which the caller detects.
absl::StatusOr<std::vector<Chunk>> SplitRecords(const std::string& path, int64_t target_bytes);

// Asks the kernel to back [data, data + bytes) with transparent huge pages, where it allows
// madvise: trainval's tables are touched once each, and 4 KiB page faults would cost more than
// the parsing.
void AdviseHugePages(const void* data, size_t bytes);

// Huge pages for [data, data + bytes), then a write to each page from `threads` threads: the
// memory is fresh from the allocator and not yet used, so its contents do not matter.
void PrefaultParallel(void* data, size_t bytes, int threads);

// How often `byte` occurs in a chunk, read through a small buffer that stays in cache.
absl::StatusOr<size_t> CountByte(const std::string& path, const Chunk& chunk, char byte);

// Reads a chunk into `json` as its own array: '[' + records + ']'.
absl::Status ReadChunk(const std::string& path, const Chunk& chunk, simdjson::padded_string* json);

// Parses every record of the array in `json`; record numbers in errors start at `first_index`.
// Where parsed records go: appended to a vector, or into a preallocated range.
template <typename Record>
struct VectorSink {
  std::vector<Record>* out;
  Record* Next() { return &out->emplace_back(); }
};
template <typename Record>
struct RangeSink {
  Record* next;
  Record* end;
  Record* Next() { return next < end ? next++ : nullptr; }
};

template <typename Record, size_t NumFields, typename OnField, typename Sink>
absl::Status ParseRecords(const std::string& path, simdjson::padded_string& json,
                          const std::array<const char*, NumFields>& fields, uint32_t required,
                          size_t first_index, Sink& sink, OnField& on_field,
                          simdjson::ondemand::parser& parser) {
  static_assert(NumFields <= 32, "required fields are tracked in a 32-bit mask");
  simdjson::ondemand::document doc;
  if (auto error = parser.iterate(json).get(doc)) return JsonError(path, error, "document");
  simdjson::ondemand::array records;
  if (auto error = doc.get_array().get(records)) {
    return JsonError(path, error, "the top level, which must be an array of records");
  }
  std::array<std::string_view, NumFields> names;
  for (size_t i = 0; i < NumFields; ++i) names[i] = fields[i];
  size_t index = first_index;
  for (auto element : records) {
    RecordReader reader(path, index);
    simdjson::ondemand::object object;
    if (auto error = element.get_object().get(object)) {
      return JsonError(path, error, absl::StrCat("record ", index));
    }
    Record* slot = sink.Next();
    if (slot == nullptr) return absl::DataLossError("more records than counted");
    Record& record = *slot;
    uint32_t seen = 0;
    int expected = 0;  // files usually keep the schema's order: try the next field first
    for (auto field : object) {
      simdjson::ondemand::raw_json_string raw_key;
      if (auto error = field.key().get(raw_key)) {
        return JsonError(path, error, absl::StrCat("a key of record ", index));
      }
      // The key as written, read in place with no unescaping copy, unless it holds an escape.
      const char* raw = raw_key.raw();
      size_t length = 0;
      while (raw[length] != '"' && raw[length] != '\\') ++length;
      std::string_view key_text(raw, length);
      if (raw[length] == '\\') {
        if (auto error = field.unescaped_key().get(key_text)) {
          return JsonError(path, error, absl::StrCat("a key of record ", index));
        }
      }
      int i = -1;
      if (expected < static_cast<int>(NumFields) && names[expected] == key_text) {
        i = expected;
      } else {
        for (size_t k = 0; k < NumFields && i < 0; ++k) {
          if (names[k] == key_text) i = static_cast<int>(k);
        }
      }
      const absl::string_view key(key_text.data(), key_text.size());
      simdjson::ondemand::value value;
      if (auto error = field.value().get(value)) {
        return JsonError(path, error, absl::StrCat("record ", index, " field '", key, "'"));
      }
      expected = i + 1;
      if (i >= 0) {
        if (seen & (1u << i)) return reader.Error(key, "appears twice");
        seen |= 1u << i;
      }
      BEVEL_RETURN_IF_ERROR(on_field(i, value, reader, record));
    }
    if ((seen & required) != required) {
      for (size_t i = 0; i < NumFields; ++i) {
        if ((required & ~seen) & (1u << i)) return reader.Error(fields[i], "is missing");
      }
    }
    ++index;
  }
  if (!parser_at_end(doc)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": malformed JSON: content after the array of records"));
  }
  return absl::OkStatus();
}

// Reads a table: its top-level array is cut into chunks of about 4 MiB that `num_threads`
// threads read and parse concurrently, so memory stays at a few chunks whatever the file's
// size (simdjson indexes a whole document at 4 bytes per byte). On any error the file is
// parsed again whole and in order, so that the error names the true record index.
template <typename Record, size_t NumFields, typename OnField>
absl::Status ReadTable(const std::string& path, const std::array<const char*, NumFields>& fields,
                       uint32_t required, std::vector<Record>* out, OnField on_field,
                       int num_threads, int64_t chunk_bytes) {
  auto parse_whole = [&]() -> absl::Status {
    out->clear();
    simdjson::padded_string json;
    BEVEL_RETURN_IF_ERROR(LoadPadded(path, &json));
    simdjson::ondemand::parser parser;
    VectorSink<Record> sink{out};
    return ParseRecords<Record>(path, json, fields, required, 0, sink, on_field, parser);
  };
  absl::StatusOr<std::vector<Chunk>> chunks = SplitRecords(path, std::max<int64_t>(1, chunk_bytes));
  if (!chunks.ok()) return chunks.status();
  if (chunks->empty()) return parse_whole();
  const size_t num_chunks = chunks->size();
  const int n = std::max(1, std::min<int>(num_threads, static_cast<int>(num_chunks)));
  // Pass 1: records per chunk, counted as '{' (nuScenes records hold no nested objects; a '{'
  // inside a string shows up as a count mismatch in pass 2, which then falls back).
  std::vector<size_t> counts(num_chunks, 0);
  std::vector<absl::Status> status(num_chunks);
  ParallelFor(num_chunks, n, [&](size_t c) {
    absl::StatusOr<size_t> count = CountByte(path, (*chunks)[c], '{');
    if (count.ok()) counts[c] = *count;
    status[c] = count.status();
  });
  for (const absl::Status& s : status) BEVEL_RETURN_IF_ERROR(s);
  std::vector<size_t> offsets(num_chunks + 1, 0);
  for (size_t c = 0; c < num_chunks; ++c) offsets[c + 1] = offsets[c] + counts[c];
  // Pass 2: each chunk parses straight into its place in the table.
  out->clear();
  out->reserve(offsets.back());
  // Fresh pages cost more to fault in (zeroing, and in a VM the host's own fault) than the
  // parse takes: fault them in on every thread, before the one-thread value-initialization.
  PrefaultParallel(out->data(), out->capacity() * sizeof(Record), n);
  out->resize(offsets.back());
  // One chunk buffer and parser per thread, reused from chunk to chunk.
  std::vector<simdjson::padded_string> buffers(n);
  std::vector<simdjson::ondemand::parser> parsers(n);
  ParallelForWorkers(num_chunks, n, [&](size_t c, int worker) {
    simdjson::padded_string& json = buffers[worker];
    simdjson::ondemand::parser& parser = parsers[worker];
    status[c] = ReadChunk(path, (*chunks)[c], &json);
    if (!status[c].ok()) return;
    Record* begin = out->data() + offsets[c];
    RangeSink<Record> sink{begin, out->data() + offsets[c + 1]};
    status[c] = ParseRecords<Record>(path, json, fields, required, 0, sink, on_field, parser);
    if (status[c].ok() && sink.next != sink.end) {
      status[c] = absl::DataLossError("fewer records than counted");
    }
  });
  for (const absl::Status& s : status) {
    // A bad record, or a chunk cut inside a string or a nested object: parse again, whole and
    // in order, which either succeeds or names the true record.
    if (!s.ok()) return parse_whole();
  }
  return absl::OkStatus();
}

}  // namespace bevel::nuscenes::internal

#endif  // BEVEL_DATASETS_NUSCENES_JSON_TABLE_H_
