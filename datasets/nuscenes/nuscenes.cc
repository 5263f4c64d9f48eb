#include "datasets/nuscenes/nuscenes.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <type_traits>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "base/file.h"
#include "base/parallel.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/invariants.h"
#include "datasets/nuscenes/json_table.h"
#include "datasets/nuscenes/schema.h"
#include "datasets/nuscenes/token_index.h"

namespace bevel::nuscenes {

using internal::ReadTable;
using internal::RecordReader;
using simdjson::ondemand::value;

namespace {

absl::Status NoRecordError(const std::string& path, size_t record, const Token& own,
                           const char* field, const Token& token, const char* target) {
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": record ", record, " (token ", own.ToString(), "): field '", field,
                   "' = ", token.ToString(), " names no record of ", target, ".json"));
}

// Resolves `token` to an index in the table `target` (records `table`, index `index`). An
// empty token is allowed only where `nullable` (prev/next links). `hint`, when not kNone, is
// tried first: the record the token most likely names, found without hashing.
template <typename Target>
absl::Status Resolve(const TokenIndex& index, const std::vector<Target>& table, const Token& token,
                     bool nullable, const std::string& path, size_t record, const Token& own,
                     const char* field, const char* target, int32_t* out, int32_t hint = kNone) {
  if (token.is_null()) {
    if (nullable) {
      *out = kNone;
      return absl::OkStatus();
    }
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": record ", record, " (token ", own.ToString(), "): field '", field, "' is empty"));
  }
  if (hint != kNone && table[hint].token == token) {
    *out = hint;
    return absl::OkStatus();
  }
  const int32_t found = index.Find(table, token);
  if (found == TokenIndex::kAbsent) return NoRecordError(path, record, own, field, token, target);
  *out = found;
  return absl::OkStatus();
}

// Links that a record's neighbours did not resolve, queued and looked up kSize at a time in
// three sweeps (fetch the slots, fetch the records they name, compare), so that their cache
// misses overlap: in a table whose order is no help every link is two misses in memory far
// bigger than the cache. Errors come out in queue order, as a sequential loop would meet them.
class LinkBatch {
 public:
  // `table` is the vector of records `index` was built from.
  template <typename Target>
  struct Into {
    const TokenIndex& index;
    const std::vector<Target>& table;
    const char* name;  // the target table, for errors
  };

  explicit LinkBatch(const std::string& path) : path_(path) {}

  // Resolves `token` into *out: at once when it is empty or `hint` names it, else queued.
  template <typename Target>
  absl::Status Add(const Into<Target>& into, size_t record, const Token& own, const Token& token,
                   bool nullable, const char* field, int32_t* out, int32_t hint) {
    if (token.is_null()) {
      return Resolve(into.index, into.table, token, nullable, path_, record, own, field, into.name,
                     out);
    }
    if (hint != kNone && into.table[hint].token == token) {
      *out = hint;
      return absl::OkStatus();
    }
    pending_[size_++] = {&into.index,
                         &into.table,
                         &FindIn<Target>,
                         &RecordAt<Target>,
                         into.name,
                         record,
                         &own,
                         &token,
                         field,
                         out};
    return size_ == kSize ? Flush() : absl::OkStatus();
  }

  // Resolves every queued link; fails with the first that names no record.
  absl::Status Flush() {
    for (size_t k = 0; k < size_; ++k) pending_[k].index->PrefetchSlot(*pending_[k].token);
    for (size_t k = 0; k < size_; ++k) {
      const Pending& p = pending_[k];
      const int32_t candidate = p.index->Candidate(*p.token);
      if (candidate != TokenIndex::kAbsent) __builtin_prefetch(p.record_at(p.table, candidate));
    }
    const size_t n = std::exchange(size_, 0);
    for (size_t k = 0; k < n; ++k) {
      const Pending& p = pending_[k];
      *p.out = p.find(*p.index, p.table, *p.token);
      if (*p.out == TokenIndex::kAbsent) {
        return NoRecordError(path_, p.record, *p.own, p.field, *p.token, p.target);
      }
    }
    return absl::OkStatus();
  }

  // `status`, the error of the record being read, unless a queued link of an earlier record
  // fails too: that one comes first.
  absl::Status FlushBefore(absl::Status status) {
    absl::Status queued = Flush();
    return queued.ok() ? status : queued;
  }

 private:
  template <typename Target>
  static int32_t FindIn(const TokenIndex& index, const void* table, const Token& token) {
    return index.Find(*static_cast<const std::vector<Target>*>(table), token);
  }
  template <typename Target>
  static const void* RecordAt(const void* table, int32_t i) {
    return &(*static_cast<const std::vector<Target>*>(table))[i];
  }
  struct Pending {
    const TokenIndex* index;
    const void* table;
    int32_t (*find)(const TokenIndex&, const void*, const Token&);
    const void* (*record_at)(const void*, int32_t);
    const char* target;
    size_t record;
    const Token* own;
    const Token* token;
    const char* field;
    int32_t* out;
  };
  static constexpr size_t kSize = 64;
  const std::string& path_;
  std::array<Pending, kSize> pending_;
  size_t size_ = 0;
};

// Resolves the prev and next links (`prev`, `next`) of records [begin, end) of a table whose
// records form one chain per group (a sensor's sample_data, an instance's annotations, a
// scene's samples), mostly in time order: the group's record before (after) one is usually the
// one its prev (next) names. `others(i)` first resolves record i's other links, among them the
// one that gives its group (`prev.group`).
template <typename Record, typename Others>
absl::Status ResolveChains(std::vector<Record>& records, const LinkBatch::Into<Record>& into,
                           size_t begin, size_t end, size_t num_groups, LinkBatch& links,
                           Others others, const schema::Field<Record>& prev,
                           const schema::Field<Record>& next) {
  std::vector<int32_t> neighbour(num_groups, kNone);
  auto forward = [&](size_t i) -> absl::Status {
    BEVEL_RETURN_IF_ERROR(others(i));
    Record& r = records[i];
    int32_t& before = neighbour[r.*prev.group];
    BEVEL_RETURN_IF_ERROR(
        links.Add(into, i, r.token, r.*prev.token, true, prev.name, &(r.*prev.index), before));
    before = static_cast<int32_t>(i);
    return absl::OkStatus();
  };
  for (size_t i = begin; i < end; ++i) {
    if (absl::Status s = forward(i); !s.ok()) return links.FlushBefore(std::move(s));
  }
  BEVEL_RETURN_IF_ERROR(links.Flush());
  std::fill(neighbour.begin(), neighbour.end(), kNone);
  for (size_t i = end; i-- > begin;) {
    Record& r = records[i];
    int32_t& after = neighbour[r.*next.group];
    if (absl::Status s =
            links.Add(into, i, r.token, r.*next.token, true, next.name, &(r.*next.index), after);
        !s.ok()) {
      return links.FlushBefore(std::move(s));
    }
    after = static_cast<int32_t>(i);
  }
  return links.Flush();
}

// Runs fn(begin, end) over [0, n) cut into one contiguous block per thread; the error of the
// lowest block wins, as a sequential loop would report it when each block stops at its first.
template <typename Fn>
absl::Status ParallelBlocks(size_t n, int threads, Fn fn) {
  threads = std::max(1, std::min<int>(threads, static_cast<int>(n / 4096) + 1));
  std::vector<absl::Status> status(threads);
  ParallelFor(threads, threads,
              [&](size_t t) { status[t] = fn(n * t / threads, n * (t + 1) / threads); });
  for (absl::Status& s : status) BEVEL_RETURN_IF_ERROR(s);
  return absl::OkStatus();
}

// What a field's reader needs beyond its record.
struct ReadContext {
  internal::StringArena* strings = nullptr;  // sample_data's filenames
  // Annotations' attribute tokens are resolved as they are read.
  const TokenIndex* attribute_index = nullptr;
  const std::vector<Attribute>* attributes = nullptr;
};

// [] for non-cameras, else 3 rows of 3.
absl::Status ReadIntrinsic(value v, RecordReader& r, CalibratedSensor& c) {
  simdjson::ondemand::array rows;
  if (v.get_array().get(rows)) return r.Error("camera_intrinsic", "is not an array");
  int row = 0;
  for (auto element : rows) {
    value row_value;
    if (element.get(row_value)) return r.Error("camera_intrinsic", "is malformed");
    if (row >= 3) return r.Error("camera_intrinsic", "has more than 3 rows");
    std::array<double, 3> values;
    BEVEL_RETURN_IF_ERROR(r.ReadArray(row_value, "camera_intrinsic", &values));
    for (int col = 0; col < 3; ++col) c.camera_intrinsic(row, col) = values[col];
    ++row;
  }
  if (row != 0 && row != 3) {
    return r.Error("camera_intrinsic", absl::StrCat("has ", row, " rows, not 3"));
  }
  c.has_camera_intrinsic = row == 3;
  return absl::OkStatus();
}

absl::Status ReadAttributeTokens(value v, RecordReader& r, const ReadContext& ctx,
                                 SampleAnnotation& a) {
  // Chunks are parsed on several threads: one scratch list each.
  thread_local std::vector<Token> scratch;
  BEVEL_RETURN_IF_ERROR(r.ReadTokens(v, "attribute_tokens", &scratch));
  for (const Token& t : scratch) {
    const int32_t attribute = ctx.attribute_index->Find(*ctx.attributes, t);
    if (attribute == TokenIndex::kAbsent) {
      return r.Error("attribute_tokens", absl::StrCat("names ", t.ToString(),
                                                      ", which is no record of attribute.json"));
    }
    a.attributes.push_back(attribute);
  }
  return absl::OkStatus();
}

// Reads one field of a record, as its descriptor says.
template <typename R>
absl::Status ReadField(const schema::Field<R>& f, value v, RecordReader& r, R& record,
                       const ReadContext& ctx) {
  using schema::Kind;
  switch (f.kind) {
    case Kind::kOwnToken:
      BEVEL_RETURN_IF_ERROR(r.ReadToken(v, f.name, &(record.*f.token)));
      r.set_token(record.*f.token);
      return absl::OkStatus();
    case Kind::kToken:
      return r.ReadToken(v, f.name, &(record.*f.token));
    case Kind::kString:
      return r.ReadString(v, f.name, &(record.*f.text));
    case Kind::kFilename:
      return r.ReadStringView(v, f.name, ctx.strings, &(record.*f.view));
    case Kind::kOptionalInt32:
      if (internal::IsNull(v)) return absl::OkStatus();
      return r.ReadInt32(v, f.name, &(record.*f.i32));
    case Kind::kInt32:
      return r.ReadInt32(v, f.name, &(record.*f.i32));
    case Kind::kInt64:
      return r.ReadInt64(v, f.name, &(record.*f.i64));
    case Kind::kBool:
      return r.ReadBool(v, f.name, &(record.*f.flag));
    case Kind::kVec3:
      return r.ReadArray(v, f.name, &(record.*f.vec3));
    case Kind::kQuaternion:
      return r.ReadArray(v, f.name, &(record.*f.quaternion));
    case Kind::kTokenList:
      return r.ReadTokens(v, f.name, &(record.*f.tokens));
    case Kind::kAttributeList:
      if constexpr (std::is_same_v<R, SampleAnnotation>) {
        return ReadAttributeTokens(v, r, ctx, record);
      }
      break;
    case Kind::kIntrinsic:
      if constexpr (std::is_same_v<R, CalibratedSensor>) return ReadIntrinsic(v, r, record);
      break;
    case Kind::kFileformat:  // derived from the filename when written; nothing to keep
      return absl::OkStatus();
  }
  return absl::InternalError(absl::StrCat("schema: field '", f.name, "' has no reader"));
}

}  // namespace

// Parses each table into the NuScenes object, then resolves tokens and builds the indices,
// every step driven by the schema (schema.h).
class NuScenesLoader {
 public:
  NuScenesLoader(NuScenes* nusc, const LoadOptions& options) : nusc_(*nusc), options_(options) {
    for (int k = 0; k < schema::kNumTables; ++k) index_[k] = &own_index_[k];
    // The indices the NuScenes object keeps for its Find* lookups.
    index_[static_cast<int>(schema::TableId::kSample)] = &nusc->sample_index_;
    index_[static_cast<int>(schema::TableId::kSampleData)] = &nusc->sample_data_index_;
    index_[static_cast<int>(schema::TableId::kSampleAnnotation)] = &nusc->annotation_index_;
    index_[static_cast<int>(schema::TableId::kInstance)] = &nusc->instance_index_;
    index_[static_cast<int>(schema::TableId::kScene)] = &nusc->scene_index_;
  }

  absl::Status Run();

 private:
  std::string TablePath(const char* table) const {
    return absl::StrCat(nusc_.dataroot_, "/", nusc_.version_, "/", table, ".json");
  }
  std::string TablePath(schema::TableId id) const { return TablePath(schema::TableName(id)); }

  // Table `id` (with the attribute table before sample_annotation).
  absl::Status ReadOne(schema::TableId id);
  template <typename R>
  absl::Status Read(const ReadContext& ctx);
  // Builds table id's token index once (on `threads` threads when it is big).
  absl::Status IndexOf(schema::TableId id, int threads);
  // Every link of table R, in file order.
  template <typename R>
  absl::Status ResolveLinks(int threads);
  // Link `f` of records[i], in the block starting at `begin`.
  template <typename R>
  absl::Status ResolveLink(const schema::Field<R>& f, std::vector<R>& records, size_t i,
                           size_t begin, const std::string& path, LinkBatch& links);
  absl::Status ResolveAndIndex();
  absl::Status Validate();

  NuScenes& nusc_;
  LoadOptions options_;
  // Threads that parse the chunks of one table (see internal::ReadTable).
  int chunk_threads_ = 1;
  std::array<TokenIndex*, schema::kNumTables> index_;
  std::array<TokenIndex, schema::kNumTables> own_index_;
  std::array<std::once_flag, schema::kNumTables> index_once_;
  std::array<absl::Status, schema::kNumTables> index_status_;
};

template <typename R>
absl::Status NuScenesLoader::Read(const ReadContext& ctx) {
  using S = schema::Schema<R>;
  static constexpr auto kNames = schema::FieldNames<R>();
  return ReadTable(
      TablePath(S::kId), kNames, schema::RequiredMask<R>(), &(nusc_.tables_.*S::kTable),
      [&ctx](int f, value v, RecordReader& r, R& record) -> absl::Status {
        // A field the schema does not name: other datasets in the nuScenes schema add some.
        if (f < 0) return absl::OkStatus();
        return ReadField(S::kFields[f], v, r, record, ctx);
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadOne(schema::TableId id) {
  ReadContext ctx;
  Tables& t = nusc_.tables_;
  if (id == schema::TableId::kSampleData) {
    auto arena = std::make_shared<internal::StringArena>();
    nusc_.string_storage_.push_back(arena);
    ctx.strings = arena.get();
  }
  if (id == schema::TableId::kSampleAnnotation) {
    // The attribute table first: annotations resolve their attribute tokens as they are read.
    BEVEL_RETURN_IF_ERROR(Read<Attribute>(ctx));
    BEVEL_RETURN_IF_ERROR(IndexOf(schema::TableId::kAttribute, 1));
    ctx.attribute_index = index_[static_cast<int>(schema::TableId::kAttribute)];
    ctx.attributes = &t.attribute;
  }
  return schema::VisitTable(t, id, [&](auto& records, auto) -> absl::Status {
    return Read<typename std::decay_t<decltype(records)>::value_type>(ctx);
  });
}

absl::Status NuScenesLoader::IndexOf(schema::TableId id, int threads) {
  const int k = static_cast<int>(id);
  std::call_once(index_once_[k], [&] {
    index_status_[k] = schema::VisitTable(nusc_.tables_, id, [&](auto& records, auto) {
      return index_[k]->Build(TablePath(id), records, records.size() >= (1 << 16) ? threads : 1);
    });
  });
  return index_status_[k];
}

template <typename R>
absl::Status NuScenesLoader::ResolveLink(const schema::Field<R>& f, std::vector<R>& records,
                                         size_t i, size_t begin, const std::string& path,
                                         LinkBatch& links) {
  R& r = records[i];
  const Token& token = r.*f.token;
  int32_t* out = &(r.*f.index);
  const int k = static_cast<int>(f.target);
  return schema::VisitTable(nusc_.tables_, f.target, [&](auto& target, auto) -> absl::Status {
    using Target = typename std::decay_t<decltype(target)>::value_type;
    switch (f.hint) {
      case schema::Hint::kPrevious:
        return Resolve(*index_[k], target, token, f.nullable, path, i, r.token, f.name,
                       schema::TableName(f.target), out,
                       i > begin ? records[i - 1].*f.index : kNone);
      case schema::Hint::kOwnIndex:
        // Same token and the same index: found without an index, and unique because this
        // table's tokens are.
        if (token == r.token && i < target.size() && target[i].token == token) {
          *out = static_cast<int32_t>(i);
          return absl::OkStatus();
        }
        BEVEL_RETURN_IF_ERROR(IndexOf(f.target, 1));
        return links.Add(LinkBatch::Into<Target>{*index_[k], target, schema::TableName(f.target)},
                         i, r.token, token, f.nullable, f.name, out, kNone);
      case schema::Hint::kNone:
      case schema::Hint::kChain:
        break;
    }
    return Resolve(*index_[k], target, token, f.nullable, path, i, r.token, f.name,
                   schema::TableName(f.target), out);
  });
}

template <typename R>
absl::Status NuScenesLoader::ResolveLinks(int threads) {
  using S = schema::Schema<R>;
  static constexpr int kPrev = schema::ChainField<R>("prev");
  static constexpr int kNext = schema::ChainField<R>("next");
  std::vector<R>& records = nusc_.tables_.*S::kTable;
  const std::string path = TablePath(S::kId);
  return ParallelBlocks(records.size(), threads, [&](size_t begin, size_t end) -> absl::Status {
    LinkBatch links(path);
    auto others = [&](size_t i) -> absl::Status {
      for (const schema::Field<R>& f : S::kFields) {
        if (!f.is_link() || f.hint == schema::Hint::kChain) continue;
        BEVEL_RETURN_IF_ERROR(ResolveLink(f, records, i, begin, path, links));
      }
      return absl::OkStatus();
    };
    if constexpr (kPrev < 0) {
      for (size_t i = begin; i < end; ++i) {
        if (absl::Status s = others(i); !s.ok()) return links.FlushBefore(std::move(s));
      }
      return links.Flush();
    } else {
      constexpr const schema::Field<R>& prev = S::kFields[kPrev];
      constexpr const schema::Field<R>& next = S::kFields[kNext];
      const LinkBatch::Into<R> into{*index_[static_cast<int>(S::kId)], records,
                                    schema::TableName(S::kId)};
      const size_t groups = schema::VisitTable(nusc_.tables_, prev.group_table,
                                               [](auto& group, auto) { return group.size(); });
      return ResolveChains(records, into, begin, end, groups, links, others, prev, next);
    }
  });
}

absl::Status NuScenesLoader::Run() {
  using Clock = std::chrono::steady_clock;
  using schema::TableId;
  auto is_annotation = [](TableId id) {
    return id == TableId::kSampleAnnotation || id == TableId::kInstance;
  };
  // Without options_.annotations the ground truth's two tables are neither required nor read.
  auto wanted = [&](TableId id) { return options_.annotations || !is_annotation(id); };
  // Biggest first, so that the big tables spread over the threads. sample_annotation resolves
  // attribute tokens as it reads, so one task reads both; without it the attribute table is a
  // small task of its own.
  std::vector<TableId> tasks;
  for (TableId id : {TableId::kSampleData, TableId::kSampleAnnotation, TableId::kEgoPose}) {
    if (wanted(id)) tasks.push_back(id);
  }
  const size_t num_big = tasks.size();
  for (TableId id : {TableId::kCategory, TableId::kVisibility, TableId::kInstance, TableId::kSensor,
                     TableId::kCalibratedSensor, TableId::kLog, TableId::kScene, TableId::kSample,
                     TableId::kMap}) {
    if (wanted(id)) tasks.push_back(id);
  }
  if (!wanted(TableId::kSampleAnnotation)) tasks.push_back(TableId::kAttribute);
  // Fail fast, before any parsing, on a missing table, naming every one that is missing.
  std::vector<std::string> missing;
  bool only_annotations_missing = true;
  for (int k = 0; k < schema::kNumTables; ++k) {
    const TableId id = static_cast<TableId>(k);
    if (!wanted(id) || FileExists(TablePath(id))) continue;
    missing.push_back(
        absl::StrCat(TablePath(id), ": table ", schema::TableName(id), " is missing"));
    only_annotations_missing &= is_annotation(id);
  }
  if (!missing.empty()) {
    return absl::NotFoundError(absl::StrCat(
        absl::StrJoin(missing, "; "), " (a v1.0 dataroot has all 13",
        only_annotations_missing ? "; LoadOptions::annotations = false loads one without "
                                   "sample_annotation and instance)"
                                 : ")"));
  }
  for (int k = 0; k < schema::kNumTables; ++k) {
    const TableId id = static_cast<TableId>(k);
    if (wanted(id)) BEVEL_RETURN_IF_ERROR(CheckRegularFile(TablePath(id)));
  }
  std::vector<absl::Status> status(tasks.size());
  std::vector<double> seconds(tasks.size());
  auto run_task = [&](size_t i) {
    const auto start = Clock::now();
    status[i] = ReadOne(tasks[i]);
    seconds[i] = std::chrono::duration<double>(Clock::now() - start).count();
  };
  // The big tables (the first tasks) one after another, each parsed in chunks on every thread;
  // memory then holds one table's chunks at a time. The small tables after them, one each.
  chunk_threads_ = std::max(1, options_.num_threads);
  for (size_t i = 0; i < num_big; ++i) run_task(i);
  chunk_threads_ = 1;
  ParallelFor(tasks.size() - num_big, std::max(1, options_.num_threads),
              [&](size_t i) { run_task(num_big + i); });
  for (size_t i = 0; i < tasks.size(); ++i) {
    BEVEL_RETURN_IF_ERROR(status[i]);
    if (options_.verbose) {
      std::fprintf(stderr, "nuscenes: read %-18s in %6.2f s\n", schema::TableName(tasks[i]),
                   seconds[i]);
    }
  }
  const auto index_start = Clock::now();
  BEVEL_RETURN_IF_ERROR(ResolveAndIndex());
  BEVEL_RETURN_IF_ERROR(Validate());
  if (options_.verbose) {
    std::fprintf(stderr, "nuscenes: indexed and checked   in %6.2f s\n",
                 std::chrono::duration<double>(Clock::now() - index_start).count());
  }
  return absl::OkStatus();
}

absl::Status NuScenesLoader::ResolveAndIndex() {
  NuScenes& n = nusc_;
  const int threads = std::max(1, options_.num_threads);
  // The tables links name. One named only by kOwnIndex links is indexed when a link misses.
  std::array<bool, schema::kNumTables> named{};
  std::array<int, schema::kNumTables> own_index_source;
  own_index_source.fill(-1);
  schema::ForEachTable(n.tables_, [&](auto&, auto s) {
    using S = decltype(s);
    for (const auto& f : S::kFields) {
      if (!f.is_link()) continue;
      const int k = static_cast<int>(f.target);
      if (f.hint == schema::Hint::kOwnIndex) {
        own_index_source[k] = static_cast<int>(S::kId);
      } else {
        named[k] = true;
      }
    }
  });
  for (int k = 0; k < schema::kNumTables; ++k) {
    if (named[k]) BEVEL_RETURN_IF_ERROR(IndexOf(static_cast<schema::TableId>(k), threads));
  }
  absl::Status links = absl::OkStatus();
  schema::ForEachTable(n.tables_, [&](auto& records, auto) {
    using R = typename std::decay_t<decltype(records)>::value_type;
    if constexpr (schema::HasLinks<R>()) {
      if (links.ok()) links = ResolveLinks<R>(threads);
    }
  });
  BEVEL_RETURN_IF_ERROR(links);
  // A table that only its own-index links name, and that has records beyond those of the table
  // naming it: the extras could repeat a token, which building its index checks.
  for (int k = 0; k < schema::kNumTables; ++k) {
    if (named[k] || own_index_source[k] < 0) continue;
    auto size_of = [&](int id) {
      return schema::VisitTable(n.tables_, static_cast<schema::TableId>(id),
                                [](auto& records, auto) { return records.size(); });
    };
    if (size_of(k) != size_of(own_index_source[k])) {
      BEVEL_RETURN_IF_ERROR(IndexOf(static_cast<schema::TableId>(k), 1));
    }
  }

  // Reverse indices, as the devkit's __make_reverse_index__ builds them.
  n.sample_channels_.assign(n.tables_.sample.size(), {});
  for (size_t i = 0; i < n.tables_.sample_data.size(); ++i) {
    const SampleData& sd = n.tables_.sample_data[i];
    if (!sd.is_key_frame) continue;
    const int32_t channel = n.tables_.calibrated_sensor[sd.calibrated_sensor].sensor;
    auto& channels = n.sample_channels_[sd.sample];
    auto it = std::find_if(channels.begin(), channels.end(),
                           [channel](const auto& p) { return p.first == channel; });
    // A later record overwrites an earlier one, as the devkit's dict assignment does.
    if (it != channels.end()) {
      it->second = static_cast<int32_t>(i);
    } else {
      channels.emplace_back(channel, static_cast<int32_t>(i));
    }
  }
  n.sample_annotation_offsets_.assign(n.tables_.sample.size() + 1, 0);
  for (const SampleAnnotation& a : n.tables_.sample_annotation)
    ++n.sample_annotation_offsets_[a.sample + 1];
  for (size_t s = 0; s < n.tables_.sample.size(); ++s) {
    n.sample_annotation_offsets_[s + 1] += n.sample_annotation_offsets_[s];
  }
  n.sample_annotation_list_.resize(n.tables_.sample_annotation.size());
  std::vector<int32_t> fill(n.sample_annotation_offsets_.begin(),
                            n.sample_annotation_offsets_.end() - 1);
  for (size_t i = 0; i < n.tables_.sample_annotation.size(); ++i) {
    n.sample_annotation_list_[fill[n.tables_.sample_annotation[i].sample]++] =
        static_cast<int32_t>(i);
  }
  return absl::OkStatus();
}

absl::Status NuScenesLoader::Validate() {
  const NuScenes& n = nusc_;
  BEVEL_RETURN_IF_ERROR(CheckTableInvariants(
      n.tables_, [&](absl::string_view table) { return TablePath(std::string(table).c_str()); }));
  // The devkit refuses a dataroot whose map table is empty, misses a log, or names map files
  // that do not exist.
  const std::string map_path = TablePath("map");
  if (n.tables_.map.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(map_path, ": the map table is empty; the devkit needs every log in a map"));
  }
  absl::flat_hash_map<Token, int32_t> log_in_map;
  for (size_t m = 0; m < n.tables_.map.size(); ++m) {
    for (const Token& t : n.tables_.map[m].log_tokens)
      log_in_map.emplace(t, static_cast<int32_t>(m));
    const std::string file = absl::StrCat(n.dataroot_, "/", n.tables_.map[m].filename);
    if (n.tables_.map[m].filename.empty() || !FileExists(file)) {
      return absl::NotFoundError(absl::StrCat(map_path, ": record ", m, " (token ",
                                              n.tables_.map[m].token.ToString(),
                                              "): field 'filename' ", file, " does not exist"));
    }
  }
  for (size_t l = 0; l < n.tables_.log.size(); ++l) {
    if (!log_in_map.contains(n.tables_.log[l].token)) {
      return absl::InvalidArgumentError(absl::StrCat(TablePath("log"), ": record ", l, " (token ",
                                                     n.tables_.log[l].token.ToString(),
                                                     "): no map's log_tokens name this log"));
    }
  }
  // Cameras need what box_in_image uses.
  const std::string cs_path = TablePath("calibrated_sensor");
  for (size_t i = 0; i < n.tables_.calibrated_sensor.size(); ++i) {
    const CalibratedSensor& cs = n.tables_.calibrated_sensor[i];
    if (n.tables_.sensor[cs.sensor].modality == "camera" && !cs.has_camera_intrinsic) {
      return absl::InvalidArgumentError(absl::StrCat(cs_path, ": record ", i, " (token ",
                                                     cs.token.ToString(),
                                                     "): field 'camera_intrinsic' is empty for "
                                                     "camera ",
                                                     n.tables_.sensor[cs.sensor].channel));
    }
  }
  const std::string sd_path = TablePath("sample_data");
  for (size_t i = 0; i < n.tables_.sample_data.size(); ++i) {
    const SampleData& sd = n.tables_.sample_data[i];
    const Sensor& sensor =
        n.tables_.sensor[n.tables_.calibrated_sensor[sd.calibrated_sensor].sensor];
    if (sensor.modality == "camera" && (sd.width <= 0 || sd.height <= 0)) {
      return absl::InvalidArgumentError(
          absl::StrCat(sd_path, ": record ", i, " (token ", sd.token.ToString(), "): field '",
                       sd.width <= 0 ? "width" : "height",
                       "' is missing or not positive for camera ", sensor.channel));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<NuScenes>> NuScenes::Load(const std::string& dataroot,
                                                         const std::string& version,
                                                         const LoadOptions& options) {
  std::unique_ptr<NuScenes> nusc(new NuScenes());
  nusc->dataroot_ = dataroot;
  nusc->version_ = version;
  nusc->annotations_loaded_ = options.annotations;
  const std::string version_dir = absl::StrCat(dataroot, "/", version);
  if (!FileExists(version_dir)) {
    return absl::NotFoundError(absl::StrCat(version_dir, ": no such folder (dataroot ", dataroot,
                                            ", version ", version, ")"));
  }
  NuScenesLoader loader(nusc.get(), options);
  BEVEL_RETURN_IF_ERROR(loader.Run());
  return nusc;
}

int32_t NuScenes::FindSceneByName(absl::string_view name) const {
  for (size_t i = 0; i < tables_.scene.size(); ++i) {
    if (tables_.scene[i].name == name) return static_cast<int32_t>(i);
  }
  return kNone;
}

int32_t NuScenes::SampleDataOf(int32_t sample, absl::string_view channel) const {
  for (const auto& [sensor, sd] : sample_channels_[sample]) {
    if (tables_.sensor[sensor].channel == channel) return sd;
  }
  return kNone;
}

absl::Span<const int32_t> NuScenes::SampleAnnotations(int32_t sample) const {
  const int32_t begin = sample_annotation_offsets_[sample];
  const int32_t end = sample_annotation_offsets_[sample + 1];
  return absl::MakeConstSpan(sample_annotation_list_.data() + begin, end - begin);
}

std::vector<int32_t> NuScenes::SceneSamples(int32_t scene) const {
  std::vector<int32_t> out;
  // Bounded by the table size, so that a cyclic next chain cannot loop forever.
  for (int32_t s = tables_.scene[scene].first_sample;
       s != kNone && out.size() <= tables_.sample.size(); s = tables_.sample[s].next) {
    out.push_back(s);
  }
  return out;
}

std::vector<int32_t> NuScenes::InstanceAnnotations(int32_t instance) const {
  std::vector<int32_t> out;
  for (int32_t a = tables_.instance[instance].first_annotation;
       a != kNone && out.size() <= tables_.sample_annotation.size();
       a = tables_.sample_annotation[a].next) {
    out.push_back(a);
  }
  return out;
}

const Sensor& NuScenes::SensorOf(const SampleData& sd) const {
  return tables_.sensor[tables_.calibrated_sensor[sd.calibrated_sensor].sensor];
}

const std::string& NuScenes::CategoryNameOf(const SampleAnnotation& ann) const {
  return tables_.category[tables_.instance[ann.instance].category].name;
}

std::string NuScenes::AttributeNameOf(const SampleAnnotation& ann) const {
  return ann.attributes.empty() ? "" : tables_.attribute[ann.attributes[0]].name;
}

std::string NuScenes::PathOf(const SampleData& sd) const {
  return absl::StrCat(dataroot_, "/", sd.filename);
}

}  // namespace bevel::nuscenes
