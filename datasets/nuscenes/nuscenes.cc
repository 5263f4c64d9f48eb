#include "datasets/nuscenes/nuscenes.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <functional>
#include <mutex>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/json_table.h"
#include "datasets/nuscenes/token_index.h"
#include "tools/base/file.h"
#include "tools/base/parallel.h"
#include "tools/base/status_macros.h"

namespace bevel::nuscenes {

using internal::ReadTable;
using internal::RecordReader;
using simdjson::ondemand::value;

// Parses each table into the NuScenes object, then resolves tokens and builds the indices.
class NuScenesLoader {
 public:
  NuScenesLoader(NuScenes* nusc, const LoadOptions& options) : nusc_(*nusc), options_(options) {}

  absl::Status Run();

 private:
  std::string TablePath(const char* table) const {
    return absl::StrCat(nusc_.dataroot_, "/", nusc_.version_, "/", table, ".json");
  }

  absl::Status ReadCategories();
  absl::Status ReadAttributes();
  absl::Status ReadVisibilities();
  absl::Status ReadInstances();
  absl::Status ReadSensors();
  absl::Status ReadCalibratedSensors();
  absl::Status ReadEgoPoses();
  absl::Status ReadLogs();
  absl::Status ReadScenes();
  absl::Status ReadSamples();
  absl::Status ReadSampleData();
  absl::Status ReadSampleAnnotations();
  absl::Status ReadAttributesAndAnnotations() {
    BEVEL_RETURN_IF_ERROR(ReadAttributes());
    return ReadSampleAnnotations();
  }
  absl::Status ReadMaps();
  absl::Status ResolveAndIndex();
  absl::Status Validate();

  NuScenes& nusc_;
  LoadOptions options_;
  // Threads that parse the chunks of one table (see internal::ReadTable).
  int chunk_threads_ = 1;
};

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

// Resolves prev and next of records [begin, end) of a table whose records form one chain per
// group (a sensor's sample_data, an instance's annotations), mostly in time order: the group's
// record before (after) one is usually the one its prev (next) names. `others(i)` first
// resolves record i's other links, which give its group, `group_of(record)`.
template <typename Record, typename Others, typename GroupOf>
absl::Status ResolveChains(std::vector<Record>& records, const LinkBatch::Into<Record>& into,
                           size_t begin, size_t end, size_t num_groups, LinkBatch& links,
                           Others others, GroupOf group_of) {
  std::vector<int32_t> neighbour(num_groups, kNone);
  auto forward = [&](size_t i) -> absl::Status {
    BEVEL_RETURN_IF_ERROR(others(i));
    Record& r = records[i];
    int32_t& before = neighbour[group_of(r)];
    BEVEL_RETURN_IF_ERROR(links.Add(into, i, r.token, r.prev_token, true, "prev", &r.prev, before));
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
    int32_t& after = neighbour[group_of(r)];
    if (absl::Status s = links.Add(into, i, r.token, r.next_token, true, "next", &r.next, after);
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

}  // namespace

absl::Status NuScenesLoader::ReadCategories() {
  static constexpr std::array<const char*, 2> kFields = {"token", "name"};
  return ReadTable(
      TablePath("category"), kFields, 2, &nusc_.tables_.category,
      [](int f, value v, RecordReader& r, Category& c) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &c.token));
            r.set_token(c.token);
            return absl::OkStatus();
          case 1:
            return r.ReadString(v, "name", &c.name);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadAttributes() {
  static constexpr std::array<const char*, 2> kFields = {"token", "name"};
  return ReadTable(
      TablePath("attribute"), kFields, 2, &nusc_.tables_.attribute,
      [](int f, value v, RecordReader& r, Attribute& a) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &a.token));
            r.set_token(a.token);
            return absl::OkStatus();
          case 1:
            return r.ReadString(v, "name", &a.name);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadVisibilities() {
  static constexpr std::array<const char*, 2> kFields = {"token", "level"};
  return ReadTable(
      TablePath("visibility"), kFields, 2, &nusc_.tables_.visibility,
      [](int f, value v, RecordReader& r, Visibility& vis) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &vis.token));
            r.set_token(vis.token);
            return absl::OkStatus();
          case 1:
            return r.ReadString(v, "level", &vis.level);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadInstances() {
  static constexpr std::array<const char*, 5> kFields = {
      "token", "category_token", "nbr_annotations", "first_annotation_token",
      "last_annotation_token"};
  return ReadTable(
      TablePath("instance"), kFields, 5, &nusc_.tables_.instance,
      [](int f, value v, RecordReader& r, Instance& i) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &i.token));
            r.set_token(i.token);
            return absl::OkStatus();
          case 1:
            return r.ReadToken(v, "category_token", &i.category_token);
          case 2:
            return r.ReadInt32(v, "nbr_annotations", &i.nbr_annotations);
          case 3:
            return r.ReadToken(v, "first_annotation_token", &i.first_annotation_token);
          case 4:
            return r.ReadToken(v, "last_annotation_token", &i.last_annotation_token);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadSensors() {
  static constexpr std::array<const char*, 3> kFields = {"token", "channel", "modality"};
  return ReadTable(
      TablePath("sensor"), kFields, 3, &nusc_.tables_.sensor,
      [](int f, value v, RecordReader& r, Sensor& s) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &s.token));
            r.set_token(s.token);
            return absl::OkStatus();
          case 1:
            return r.ReadString(v, "channel", &s.channel);
          case 2:
            return r.ReadString(v, "modality", &s.modality);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadCalibratedSensors() {
  static constexpr std::array<const char*, 5> kFields = {"token", "sensor_token", "translation",
                                                         "rotation", "camera_intrinsic"};
  return ReadTable(
      TablePath("calibrated_sensor"), kFields, 5, &nusc_.tables_.calibrated_sensor,
      [](int f, value v, RecordReader& r, CalibratedSensor& c) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &c.token));
            r.set_token(c.token);
            return absl::OkStatus();
          case 1:
            return r.ReadToken(v, "sensor_token", &c.sensor_token);
          case 2:
            return r.ReadArray(v, "translation", &c.translation);
          case 3:
            return r.ReadArray(v, "rotation", &c.rotation);
          case 4: {
            // [] for non-cameras, else 3 rows of 3.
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
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadEgoPoses() {
  static constexpr std::array<const char*, 4> kFields = {"token", "timestamp", "rotation",
                                                         "translation"};
  return ReadTable(
      TablePath("ego_pose"), kFields, 4, &nusc_.tables_.ego_pose,
      [](int f, value v, RecordReader& r, EgoPose& e) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &e.token));
            r.set_token(e.token);
            return absl::OkStatus();
          case 1:
            return r.ReadInt64(v, "timestamp", &e.timestamp_us);
          case 2:
            return r.ReadArray(v, "rotation", &e.rotation);
          case 3:
            return r.ReadArray(v, "translation", &e.translation);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadLogs() {
  static constexpr std::array<const char*, 5> kFields = {"token", "logfile", "vehicle",
                                                         "date_captured", "location"};
  return ReadTable(
      TablePath("log"), kFields, 5, &nusc_.tables_.log,
      [](int f, value v, RecordReader& r, Log& l) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &l.token));
            r.set_token(l.token);
            return absl::OkStatus();
          case 1:
            return r.ReadString(v, "logfile", &l.logfile);
          case 2:
            return r.ReadString(v, "vehicle", &l.vehicle);
          case 3:
            return r.ReadString(v, "date_captured", &l.date_captured);
          case 4:
            return r.ReadString(v, "location", &l.location);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadScenes() {
  static constexpr std::array<const char*, 7> kFields = {
      "token", "log_token",  "nbr_samples", "first_sample_token", "last_sample_token",
      "name",  "description"};
  return ReadTable(
      TablePath("scene"), kFields, 6, &nusc_.tables_.scene,
      [](int f, value v, RecordReader& r, Scene& s) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &s.token));
            r.set_token(s.token);
            return absl::OkStatus();
          case 1:
            return r.ReadToken(v, "log_token", &s.log_token);
          case 2:
            return r.ReadInt32(v, "nbr_samples", &s.nbr_samples);
          case 3:
            return r.ReadToken(v, "first_sample_token", &s.first_sample_token);
          case 4:
            return r.ReadToken(v, "last_sample_token", &s.last_sample_token);
          case 5:
            return r.ReadString(v, "name", &s.name);
          case 6:
            return r.ReadString(v, "description", &s.description);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadSamples() {
  static constexpr std::array<const char*, 5> kFields = {"token", "timestamp", "prev", "next",
                                                         "scene_token"};
  return ReadTable(
      TablePath("sample"), kFields, 5, &nusc_.tables_.sample,
      [](int f, value v, RecordReader& r, Sample& s) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &s.token));
            r.set_token(s.token);
            return absl::OkStatus();
          case 1:
            return r.ReadInt64(v, "timestamp", &s.timestamp_us);
          case 2:
            return r.ReadToken(v, "prev", &s.prev_token);
          case 3:
            return r.ReadToken(v, "next", &s.next_token);
          case 4:
            return r.ReadToken(v, "scene_token", &s.scene_token);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadSampleData() {
  static constexpr std::array<const char*, 11> kFields = {
      "token",     "sample_token", "ego_pose_token", "calibrated_sensor_token",
      "timestamp", "is_key_frame", "filename",       "prev",
      "next",      "width",        "height"};
  auto arena = std::make_shared<internal::StringArena>();
  nusc_.string_storage_.push_back(arena);
  internal::StringArena* strings = arena.get();
  return ReadTable(
      TablePath("sample_data"), kFields, 9, &nusc_.tables_.sample_data,
      [strings](int f, value v, RecordReader& r, SampleData& s) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &s.token));
            r.set_token(s.token);
            return absl::OkStatus();
          case 1:
            return r.ReadToken(v, "sample_token", &s.sample_token);
          case 2:
            return r.ReadToken(v, "ego_pose_token", &s.ego_pose_token);
          case 3:
            return r.ReadToken(v, "calibrated_sensor_token", &s.calibrated_sensor_token);
          case 4:
            return r.ReadInt64(v, "timestamp", &s.timestamp_us);
          case 5:
            return r.ReadBool(v, "is_key_frame", &s.is_key_frame);
          case 6:
            return r.ReadStringView(v, "filename", strings, &s.filename);
          case 7:
            return r.ReadToken(v, "prev", &s.prev_token);
          case 8:
            return r.ReadToken(v, "next", &s.next_token);
          case 9:
            if (v.is_null()) return absl::OkStatus();
            return r.ReadInt32(v, "width", &s.width);
          case 10:
            if (v.is_null()) return absl::OkStatus();
            return r.ReadInt32(v, "height", &s.height);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadSampleAnnotations() {
  static constexpr std::array<const char*, 12> kFields = {"token",
                                                          "sample_token",
                                                          "instance_token",
                                                          "visibility_token",
                                                          "attribute_tokens",
                                                          "translation",
                                                          "size",
                                                          "rotation",
                                                          "prev",
                                                          "next",
                                                          "num_lidar_pts",
                                                          "num_radar_pts"};
  // Attribute tokens are resolved on the fly: the attribute table is read first.
  TokenIndex attribute_index;
  BEVEL_RETURN_IF_ERROR(attribute_index.Build(TablePath("attribute"), nusc_.tables_.attribute, 1));
  return ReadTable(
      TablePath("sample_annotation"), kFields, 12, &nusc_.tables_.sample_annotation,
      [&](int f, value v, RecordReader& r, SampleAnnotation& a) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &a.token));
            r.set_token(a.token);
            return absl::OkStatus();
          case 1:
            return r.ReadToken(v, "sample_token", &a.sample_token);
          case 2:
            return r.ReadToken(v, "instance_token", &a.instance_token);
          case 3:
            return r.ReadToken(v, "visibility_token", &a.visibility_token);
          case 4: {
            // Chunks are parsed on several threads: one scratch list each.
            thread_local std::vector<Token> scratch;
            BEVEL_RETURN_IF_ERROR(r.ReadTokens(v, "attribute_tokens", &scratch));
            for (const Token& t : scratch) {
              const int32_t attribute = attribute_index.Find(nusc_.tables_.attribute, t);
              if (attribute == TokenIndex::kAbsent) {
                return r.Error(
                    "attribute_tokens",
                    absl::StrCat("names ", t.ToString(), ", which is no record of attribute.json"));
              }
              a.attributes.push_back(attribute);
            }
            return absl::OkStatus();
          }
          case 5:
            return r.ReadArray(v, "translation", &a.translation);
          case 6:
            return r.ReadArray(v, "size", &a.size_wlh);
          case 7:
            return r.ReadArray(v, "rotation", &a.rotation);
          case 8:
            return r.ReadToken(v, "prev", &a.prev_token);
          case 9:
            return r.ReadToken(v, "next", &a.next_token);
          case 10:
            return r.ReadInt32(v, "num_lidar_pts", &a.num_lidar_pts);
          case 11:
            return r.ReadInt32(v, "num_radar_pts", &a.num_radar_pts);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::ReadMaps() {
  static constexpr std::array<const char*, 4> kFields = {"token", "log_tokens", "category",
                                                         "filename"};
  return ReadTable(
      TablePath("map"), kFields, 4, &nusc_.tables_.map,
      [](int f, value v, RecordReader& r, Map& m) -> absl::Status {
        switch (f) {
          case 0:
            BEVEL_RETURN_IF_ERROR(r.ReadToken(v, "token", &m.token));
            r.set_token(m.token);
            return absl::OkStatus();
          case 1:
            return r.ReadTokens(v, "log_tokens", &m.log_tokens);
          case 2:
            return r.ReadString(v, "category", &m.category);
          case 3:
            return r.ReadString(v, "filename", &m.filename);
        }
        return absl::OkStatus();
      },
      chunk_threads_, options_.chunk_bytes);
}

absl::Status NuScenesLoader::Run() {
  using Clock = std::chrono::steady_clock;
  struct Task {
    const char* table;
    absl::Status (NuScenesLoader::*read)();
  };
  // Biggest first, so that the big three spread over the threads. sample_annotation resolves
  // attribute tokens as it reads, so one task reads both.
  std::vector<Task> tasks = {
      {"sample_data", &NuScenesLoader::ReadSampleData},
      {"sample_annotation", &NuScenesLoader::ReadAttributesAndAnnotations},
      {"ego_pose", &NuScenesLoader::ReadEgoPoses},
      {"category", &NuScenesLoader::ReadCategories},
      {"visibility", &NuScenesLoader::ReadVisibilities},
      {"instance", &NuScenesLoader::ReadInstances},
      {"sensor", &NuScenesLoader::ReadSensors},
      {"calibrated_sensor", &NuScenesLoader::ReadCalibratedSensors},
      {"log", &NuScenesLoader::ReadLogs},
      {"scene", &NuScenesLoader::ReadScenes},
      {"sample", &NuScenesLoader::ReadSamples},
      {"map", &NuScenesLoader::ReadMaps},
  };
  // Fail fast, before any parsing, on a missing table.
  for (const char* table :
       {"category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor",
        "ego_pose", "log", "scene", "sample", "sample_data", "sample_annotation", "map"}) {
    const std::string path = TablePath(table);
    if (!FileExists(path)) {
      return absl::NotFoundError(
          absl::StrCat(path, ": table ", table, " is missing (a v1.0 dataroot has all 13)"));
    }
  }
  std::vector<absl::Status> status(tasks.size());
  std::vector<double> seconds(tasks.size());
  auto run_task = [&](size_t i) {
    const auto start = Clock::now();
    status[i] = (this->*tasks[i].read)();
    seconds[i] = std::chrono::duration<double>(Clock::now() - start).count();
  };
  // The big three (the first tasks) one after another, each parsed in chunks on every thread;
  // memory then holds one table's chunks at a time. The small tables after them, one each.
  constexpr size_t kBig = 3;
  chunk_threads_ = std::max(1, options_.num_threads);
  for (size_t i = 0; i < kBig; ++i) run_task(i);
  chunk_threads_ = 1;
  ParallelFor(tasks.size() - kBig, std::max(1, options_.num_threads),
              [&](size_t i) { run_task(kBig + i); });
  for (size_t i = 0; i < tasks.size(); ++i) {
    BEVEL_RETURN_IF_ERROR(status[i]);
    if (options_.verbose) {
      std::fprintf(stderr, "nuscenes: read %-18s in %6.2f s\n", tasks[i].table, seconds[i]);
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
  Tables& t = n.tables_;
  const int threads = std::max(1, options_.num_threads);
  // The two big indices on every thread; the small ones are cheap.
  BEVEL_RETURN_IF_ERROR(
      n.sample_data_index_.Build(TablePath("sample_data"), t.sample_data, threads));
  BEVEL_RETURN_IF_ERROR(
      n.annotation_index_.Build(TablePath("sample_annotation"), t.sample_annotation, threads));
  TokenIndex category, visibility, sensor, calibrated, log;
  BEVEL_RETURN_IF_ERROR(category.Build(TablePath("category"), t.category, 1));
  BEVEL_RETURN_IF_ERROR(visibility.Build(TablePath("visibility"), t.visibility, 1));
  BEVEL_RETURN_IF_ERROR(sensor.Build(TablePath("sensor"), t.sensor, 1));
  BEVEL_RETURN_IF_ERROR(calibrated.Build(TablePath("calibrated_sensor"), t.calibrated_sensor, 1));
  BEVEL_RETURN_IF_ERROR(log.Build(TablePath("log"), t.log, 1));
  BEVEL_RETURN_IF_ERROR(n.sample_index_.Build(TablePath("sample"), t.sample, 1));
  BEVEL_RETURN_IF_ERROR(n.instance_index_.Build(TablePath("instance"), t.instance, threads));
  BEVEL_RETURN_IF_ERROR(n.scene_index_.Build(TablePath("scene"), t.scene, 1));

  {
    const std::string path = TablePath("instance");
    for (size_t i = 0; i < t.instance.size(); ++i) {
      Instance& r = t.instance[i];
      BEVEL_RETURN_IF_ERROR(Resolve(category, t.category, r.category_token, false, path, i, r.token,
                                    "category_token", "category", &r.category));
      BEVEL_RETURN_IF_ERROR(
          Resolve(n.annotation_index_, t.sample_annotation, r.first_annotation_token, false, path,
                  i, r.token, "first_annotation_token", "sample_annotation", &r.first_annotation));
      BEVEL_RETURN_IF_ERROR(
          Resolve(n.annotation_index_, t.sample_annotation, r.last_annotation_token, false, path, i,
                  r.token, "last_annotation_token", "sample_annotation", &r.last_annotation));
    }
  }
  {
    const std::string path = TablePath("calibrated_sensor");
    for (size_t i = 0; i < t.calibrated_sensor.size(); ++i) {
      CalibratedSensor& r = t.calibrated_sensor[i];
      BEVEL_RETURN_IF_ERROR(Resolve(sensor, t.sensor, r.sensor_token, false, path, i, r.token,
                                    "sensor_token", "sensor", &r.sensor));
    }
  }
  {
    const std::string path = TablePath("scene");
    for (size_t i = 0; i < t.scene.size(); ++i) {
      Scene& r = t.scene[i];
      BEVEL_RETURN_IF_ERROR(
          Resolve(log, t.log, r.log_token, false, path, i, r.token, "log_token", "log", &r.log));
      BEVEL_RETURN_IF_ERROR(Resolve(n.sample_index_, t.sample, r.first_sample_token, false, path, i,
                                    r.token, "first_sample_token", "sample", &r.first_sample));
      BEVEL_RETURN_IF_ERROR(Resolve(n.sample_index_, t.sample, r.last_sample_token, false, path, i,
                                    r.token, "last_sample_token", "sample", &r.last_sample));
    }
  }
  {
    const std::string path = TablePath("sample");
    for (size_t i = 0; i < t.sample.size(); ++i) {
      Sample& r = t.sample[i];
      BEVEL_RETURN_IF_ERROR(Resolve(n.scene_index_, t.scene, r.scene_token, false, path, i, r.token,
                                    "scene_token", "scene", &r.scene));
      BEVEL_RETURN_IF_ERROR(Resolve(n.sample_index_, t.sample, r.prev_token, true, path, i, r.token,
                                    "prev", "sample", &r.prev,
                                    i > 0 ? static_cast<int32_t>(i - 1) : kNone));
      BEVEL_RETURN_IF_ERROR(Resolve(n.sample_index_, t.sample, r.next_token, true, path, i, r.token,
                                    "next", "sample", &r.next,
                                    i + 1 < t.sample.size() ? static_cast<int32_t>(i + 1) : kNone));
    }
  }
  {
    // nuScenes gives each sample_data its own ego_pose under the same token, and ego_pose.json
    // usually lists them in the same order: then record i's pose is ego_pose[i], and the tokens
    // are unique because sample_data's are. Only otherwise is an ego_pose index built (which
    // also checks its tokens for repeats).
    const std::string path = TablePath("sample_data");
    const std::string ego_path = TablePath("ego_pose");
    auto& records = t.sample_data;
    TokenIndex ego_pose;
    std::once_flag ego_pose_once;
    absl::Status ego_pose_status;
    auto ego_pose_index = [&]() -> absl::Status {
      std::call_once(ego_pose_once,
                     [&] { ego_pose_status = ego_pose.Build(ego_path, t.ego_pose, 1); });
      return ego_pose_status;
    };
    const bool same_size = t.ego_pose.size() == records.size();
    const size_t num_calibrated = t.calibrated_sensor.size();
    BEVEL_RETURN_IF_ERROR(
        ParallelBlocks(records.size(), threads, [&](size_t begin, size_t end) -> absl::Status {
          LinkBatch links(path);
          const LinkBatch::Into<SampleData> into_sample_data{n.sample_data_index_, records,
                                                             "sample_data"};
          const LinkBatch::Into<EgoPose> into_ego_pose{ego_pose, t.ego_pose, "ego_pose"};
          auto others = [&](size_t i) -> absl::Status {
            SampleData& r = records[i];
            BEVEL_RETURN_IF_ERROR(Resolve(n.sample_index_, t.sample, r.sample_token, false, path, i,
                                          r.token, "sample_token", "sample", &r.sample,
                                          i > begin ? records[i - 1].sample : kNone));
            if (same_size && r.ego_pose_token == r.token && t.ego_pose[i].token == r.token) {
              r.ego_pose = static_cast<int32_t>(i);
            } else {
              BEVEL_RETURN_IF_ERROR(ego_pose_index());
              BEVEL_RETURN_IF_ERROR(links.Add(into_ego_pose, i, r.token, r.ego_pose_token, false,
                                              "ego_pose_token", &r.ego_pose, kNone));
            }
            return Resolve(calibrated, t.calibrated_sensor, r.calibrated_sensor_token, false, path,
                           i, r.token, "calibrated_sensor_token", "calibrated_sensor",
                           &r.calibrated_sensor,
                           i > begin ? records[i - 1].calibrated_sensor : kNone);
          };
          return ResolveChains(records, into_sample_data, begin, end, num_calibrated, links, others,
                               [](const SampleData& r) { return r.calibrated_sensor; });
        }));
    // Extra ego_pose records beyond sample_data's could repeat a token: index them to check.
    if (!same_size) BEVEL_RETURN_IF_ERROR(ego_pose_index());
  }
  {
    const std::string path = TablePath("sample_annotation");
    auto& records = t.sample_annotation;
    const size_t num_instances = t.instance.size();
    BEVEL_RETURN_IF_ERROR(
        ParallelBlocks(records.size(), threads, [&](size_t begin, size_t end) -> absl::Status {
          LinkBatch links(path);
          const LinkBatch::Into<SampleAnnotation> into_annotation{n.annotation_index_, records,
                                                                  "sample_annotation"};
          auto others = [&](size_t i) -> absl::Status {
            SampleAnnotation& r = records[i];
            BEVEL_RETURN_IF_ERROR(Resolve(n.sample_index_, t.sample, r.sample_token, false, path, i,
                                          r.token, "sample_token", "sample", &r.sample,
                                          i > begin ? records[i - 1].sample : kNone));
            BEVEL_RETURN_IF_ERROR(Resolve(n.instance_index_, t.instance, r.instance_token, false,
                                          path, i, r.token, "instance_token", "instance",
                                          &r.instance));
            return Resolve(visibility, t.visibility, r.visibility_token, true, path, i, r.token,
                           "visibility_token", "visibility", &r.visibility);
          };
          return ResolveChains(records, into_annotation, begin, end, num_instances, links, others,
                               [](const SampleAnnotation& r) { return r.instance; });
        }));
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

std::string NuScenes::PathOf(const SampleData& sd) const {
  return absl::StrCat(dataroot_, "/", sd.filename);
}

}  // namespace bevel::nuscenes
