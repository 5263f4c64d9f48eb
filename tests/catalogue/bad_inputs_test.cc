// The catalogue of bad inputs and faults: each case is one bad input or fault as a user would
// meet it, with the error it must give (the status code, and the file, record and field its
// message names) and a check that it left nothing behind (the case's directory is exactly as it
// was, or holds exactly the previous outputs). The documented warnings, where the devkit accepts
// an input, are cases too: they must succeed and say so.
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/export.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/point_cloud.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/test/small_dataset.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "estimation/evaluation.h"
#include "estimation/track.h"
#include "experiments/pipeline.h"
#include "gtest/gtest.h"
#include "learning/checkpoint.h"
#include "learning/learning_config.h"
#include "learning/model.h"
#include "learning/window_dataset.h"
#include "tests/catalogue/catalogue.h"

namespace bevel::catalogue {
namespace {

namespace fs = std::filesystem;
using nuscenes::testing::kVersion;

std::string Table(const std::string& dir, const std::string& table) {
  return absl::StrCat(dir, "/", kVersion, "/", table, ".json");
}
// Replaces the first `from` in a table with `to` (which must be there).
void Corrupt(const std::string& dir, const std::string& table, const std::string& from,
             const std::string& to) {
  std::string text = *ReadFileToString(Table(dir, table));
  const size_t at = text.find(from);
  ASSERT_NE(at, std::string::npos) << from << " not in " << table;
  text.replace(at, from.size(), to);
  ASSERT_OK(WriteFileAtomically(Table(dir, table), text));
}
absl::Status Load(const std::string& dir) {
  return nuscenes::NuScenes::Load(dir, kVersion).status();
}
// The text span of the value of `field` in record `record` of a table as written (a number or
// a flat array).
std::pair<size_t, size_t> FieldSpan(const std::string& text, int record, const std::string& field) {
  const std::string key = "\"" + field + "\":";
  size_t at = text.find(key);
  for (int r = 0; r < record && at != std::string::npos; ++r) at = text.find(key, at + 1);
  if (at == std::string::npos) return {std::string::npos, 0};
  const size_t begin = at + key.size();
  const size_t end =
      text[begin] == '[' ? text.find(']', begin) + 1 : text.find_first_of(",}", begin);
  return {begin, end - begin};
}
// Sets the value of `field` in record `record` of `table` to `value`.
void SetField(const std::string& dir, const std::string& table, int record,
              const std::string& field, const std::string& value) {
  std::string text = *ReadFileToString(Table(dir, table));
  const auto [begin, size] = FieldSpan(text, record, field);
  ASSERT_NE(begin, std::string::npos) << field << " of record " << record << " not in " << table;
  text.replace(begin, size, value);
  ASSERT_OK(WriteFileAtomically(Table(dir, table), text));
}
std::string GetField(const std::string& dir, const std::string& table, int record,
                     const std::string& field) {
  const std::string text = *ReadFileToString(Table(dir, table));
  const auto [begin, size] = FieldSpan(text, record, field);
  return begin == std::string::npos ? "" : text.substr(begin, size);
}
// The first token of a table, as written.
std::string FirstToken(const std::string& dir, const std::string& table, const std::string& key) {
  const std::string text = *ReadFileToString(Table(dir, table));
  const size_t at = text.find("\"" + key + "\":\"") + key.size() + 4;
  return text.substr(at, text.find('"', at) - at);
}

// Tables: one case per way a nuScenes table can be wrong.
std::vector<Case> TableCases() {
  auto table = [](std::string name, std::function<void(const std::string&)> corrupt,
                  absl::StatusCode code, std::vector<std::string> named) {
    return Case{
        "tables", std::move(name), Load, code, std::move(named), [corrupt](const std::string& dir) {
          SmallDataroot(dir);
          corrupt(dir);
        }};
  };
  using C = absl::StatusCode;
  return {
      table("a missing table", [](auto& d) { fs::remove(Table(d, "category")); }, C::kNotFound,
            {"category.json", "missing"}),
      table("a table that is a FIFO",
            [](auto& d) {
              fs::remove(Table(d, "log"));
              ::mkfifo(Table(d, "log").c_str(), 0644);
            },
            C::kInvalidArgument, {"log.json", "FIFO"}),
      table("a truncated table",
            [](auto& d) {
              const std::string t = *ReadFileToString(Table(d, "sample"));
              ASSERT_OK(WriteFileAtomically(Table(d, "sample"), t.substr(0, t.size() / 2)));
            },
            C::kInvalidArgument, {"sample.json"}),
      table("a table that is not an array",
            [](auto& d) { ASSERT_OK(WriteFileAtomically(Table(d, "sensor"), "{\"token\": 1}")); },
            C::kInvalidArgument, {"sensor.json", "array"}),
      table("a record without a required field",
            [](auto& d) { Corrupt(d, "ego_pose", "\"timestamp\":", "\"time\":"); },
            C::kInvalidArgument, {"ego_pose.json", "record 0", "'timestamp'", "missing"}),
      table(
          "a field given twice",
          [](auto& d) { Corrupt(d, "sample", "\"timestamp\":", "\"timestamp\":1,\"timestamp\":"); },
          C::kInvalidArgument, {"sample.json", "record 0", "'timestamp'", "twice"}),
      table("a value that only starts like null",
            [](auto& d) { Corrupt(d, "log", "\"vehicle\":\"", "\"vehicle\":n\""); },
            C::kInvalidArgument, {"log.json", "record 0", "'vehicle'", "not a string"}),
      table("a number where a count is",
            [](auto& d) {
              Corrupt(d, "sample_annotation",
                      "\"num_lidar_pts\":", "\"num_lidar_pts\":\"x\",\"a\":");
            },
            C::kInvalidArgument, {"sample_annotation.json", "record 0", "'num_lidar_pts'"}),
      table(
          "a rotation of five numbers",
          [](auto& d) { Corrupt(d, "calibrated_sensor", "\"rotation\":[", "\"rotation\":[0.5,"); },
          C::kInvalidArgument, {"calibrated_sensor.json", "record 0", "'rotation'"}),
      table("a number out of a double's range",
            [](auto& d) { Corrupt(d, "ego_pose", "\"translation\":[", "\"translation\":[1e400,"); },
            C::kInvalidArgument, {"ego_pose.json"}),
      table("a link to no record",
            [](auto& d) {
              Corrupt(d, "sample_annotation",
                      "\"sample_token\":\"" + FirstToken(d, "sample_annotation", "sample_token"),
                      "\"sample_token\":\"" + std::string(32, 'f'));
            },
            C::kInvalidArgument,
            {"sample_annotation.json", "record 0", "'sample_token'",
             "names no record of sample.json"}),
      table("an empty required link",
            [](auto& d) {
              Corrupt(d, "instance",
                      "\"category_token\":\"" + FirstToken(d, "instance", "category_token"),
                      "\"category_token\":\"");
            },
            C::kInvalidArgument, {"instance.json", "record 0", "'category_token'", "empty"}),
      table("a repeated token",
            [](auto& d) {
              const std::string sample = FirstToken(d, "sample", "token");
              std::string s = *ReadFileToString(Table(d, "sample"));
              const size_t second = s.find("\"token\":\"", s.find("\"token\":\"") + 1) + 9;
              s.replace(second, 32, sample);
              ASSERT_OK(WriteFileAtomically(Table(d, "sample"), s));
            },
            C::kInvalidArgument, {"sample.json", "repeats record 0"}),
      table("an empty map table",
            [](auto& d) { ASSERT_OK(WriteFileAtomically(Table(d, "map"), "[]")); },
            C::kInvalidArgument, {"map.json", "empty"}),
      table("a map file that is missing", [](auto& d) { fs::remove_all(d + "/maps"); },
            C::kNotFound, {"map.json", "record 0", "'filename'"}),
      table("a camera without intrinsics",
            [](auto& d) {
              std::string t = *ReadFileToString(Table(d, "calibrated_sensor"));
              const size_t at = t.find("\"camera_intrinsic\":[[");
              t.replace(at, t.find("]]", at) + 2 - at, "\"camera_intrinsic\":[]");
              ASSERT_OK(WriteFileAtomically(Table(d, "calibrated_sensor"), t));
            },
            C::kInvalidArgument, {"calibrated_sensor.json", "'camera_intrinsic'"}),
      // Issue 29, family 4: the invariants the devkit assumes, checked at load.
      table("an ego translation of 1e300 (inf in every derived box)",
            [](auto& d) { SetField(d, "ego_pose", 0, "translation", "[1e300,0,0]"); },
            C::kInvalidArgument,
            {"ego_pose.json", "record 0", "(token", "'translation'", "1e+300"}),
      table("a sensor mounted 1 km from the ego",
            [](auto& d) { SetField(d, "calibrated_sensor", 0, "translation", "[1000,0,1.8]"); },
            C::kInvalidArgument, {"calibrated_sensor.json", "record 0", "'translation'", "100 m"}),
      table("a zero quaternion in an ego pose (it was read as the identity)",
            [](auto& d) { SetField(d, "ego_pose", 1, "rotation", "[0,0,0,0]"); },
            C::kInvalidArgument, {"ego_pose.json", "record 1", "(token", "'rotation'", "norm 0"}),
      table("an annotation's quaternion of norm 2",
            [](auto& d) { SetField(d, "sample_annotation", 0, "rotation", "[2,0,0,0]"); },
            C::kInvalidArgument, {"sample_annotation.json", "record 0", "'rotation'", "norm 2"}),
      table("an annotation of zero width",
            [](auto& d) { SetField(d, "sample_annotation", 1, "size", "[0,4.6,1.7]"); },
            C::kInvalidArgument, {"sample_annotation.json", "record 1", "(token", "'size'"}),
      table("a sample at timestamp 0", [](auto& d) { SetField(d, "sample", 0, "timestamp", "0"); },
            C::kInvalidArgument, {"sample.json", "record 0", "'timestamp'", "2^52"}),
      table("two samples whose timestamps are swapped",
            [](auto& d) {
              const std::string t0 = GetField(d, "sample", 0, "timestamp");
              const std::string t1 = GetField(d, "sample", 1, "timestamp");
              SetField(d, "sample", 0, "timestamp", t1);
              SetField(d, "sample", 1, "timestamp", t0);
            },
            C::kInvalidArgument, {"sample.json", "record 0", "(token", "'next'", "time order"}),
      table("two samples at one timestamp (a velocity of inf)",
            [](auto& d) {
              SetField(d, "sample", 1, "timestamp", GetField(d, "sample", 0, "timestamp"));
            },
            C::kInvalidArgument, {"sample.json", "record 0", "'next'", "not after"}),
      // Records 7 and 8 are the two LIDAR_TOP sweeps before the second keyframe (0 is the first
      // keyframe's, 1-6 its cameras').
      table("two LIDAR_TOP sweeps at one timestamp",
            [](auto& d) {
              SetField(d, "sample_data", 8, "timestamp",
                       GetField(d, "sample_data", 7, "timestamp"));
            },
            C::kInvalidArgument, {"sample_data.json", "record 7", "'next'", "not after"}),
      table("a camera image without a width",
            [](auto& d) { Corrupt(d, "sample_data", "\"width\":1600", "\"width\":0"); },
            C::kInvalidArgument, {"sample_data.json", "'width'"}),
  };
}

// Point files: read through the loader's sweep accumulation path (ReadPcdBin).
std::vector<Case> PointCases() {
  auto point = [](std::string name, std::string bytes, absl::StatusCode code,
                  std::vector<std::string> named, bool directory = false) {
    return Case{"point files",
                std::move(name),
                [](const std::string& dir) {
                  return nuscenes::ReadPcdBin(dir + "/sweep.pcd.bin").status();
                },
                code,
                std::move(named),
                [bytes, directory](const std::string& dir) {
                  const std::string path = dir + "/sweep.pcd.bin";
                  ASSERT_OK(directory ? MakeDirectories(path) : WriteFileAtomically(path, bytes));
                }};
  };
  auto floats = [](std::vector<float> v) {
    return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float));
  };
  using C = absl::StatusCode;
  return {
      point("a truncated point file", std::string(47, '\0'), C::kDataLoss,
            {"sweep.pcd.bin", "47 bytes", "20-byte points"}),
      point("a NaN coordinate", floats({1, 2, 3, 4, 0, 1, std::nanf(""), 3, 4, 0}),
            C::kInvalidArgument, {"sweep.pcd.bin", "point 1", "column y"}),
      point("an infinite intensity", floats({1, 2, 3, INFINITY, 0}), C::kInvalidArgument,
            {"sweep.pcd.bin", "point 0", "column intensity"}),
      point("a point file that is a directory", "", C::kInvalidArgument,
            {"sweep.pcd.bin", "directory"}, /*directory=*/true),
      point("an empty point file (the devkit reads no points: a warning)", "", C::kOk, {}),
      // Issue 29, family 3: a point file's size is checked before it is read.
      Case{"point files",
           "a point file above InputConfig.max_point_file_mib",
           [](const std::string& dir) {
             learning::InputConfig input;
             input.set_max_point_file_mib(1);
             return nuscenes::ReadPcdBin(dir + "/two_mib.pcd.bin",
                                         learning::PointFileLimitOf(input))
                 .status();
           },
           C::kResourceExhausted,
           {"two_mib.pcd.bin", "2097160 bytes", "InputConfig.max_point_file_mib = 1", "not read"},
           [](const std::string& dir) {
             ASSERT_OK(WriteFileAtomically(dir + "/two_mib.pcd.bin", std::string(2097160, '\0')));
           }},
      Case{"point files",
           "an 8 GB sparse point file (read whole, it would abort under a 4 GB address limit)",
           [](const std::string& dir) {
             const std::string path = dir + "/huge.pcd.bin";
             if (absl::Status s = WriteFileAtomically(path, ""); !s.ok()) return s;
             std::filesystem::resize_file(path, uint64_t{8} << 30);
             const absl::Status s = nuscenes::ReadPcdBin(path).status();
             std::filesystem::remove(path);  // the runner reads what is left
             return s;
           },
           C::kResourceExhausted,
           {"huge.pcd.bin", "8589934592 bytes", "point_cloud.h", "not read"},
           nullptr},
      Case{"point files",
           "one crop point at x = y = 1e6 m (it sized a tile grid of 6e10 tiles)",
           [](const std::string&) -> absl::Status {
             learning::InputConfig input;
             BEVEL_RETURN_IF_ERROR(learning::ResolveInputConfig(&input));
             std::vector<float> points = {1, 2, 0, 10, -30, 40, 1, 20, 1e6f, 1e6f, 0, 5};
             learning::Keyframe kf;
             learning::TileCropPoints(points, input.crop_point_range_m(), &kf);
             const int most =
                 static_cast<int>(2 * input.crop_point_range_m() / learning::Keyframe::kCropTileM) +
                 1;
             if (kf.crop_points.size() != 8 || kf.tile_rows > most || kf.tile_cols > most) {
               return absl::InternalError(absl::StrCat(kf.crop_points.size() / 4, " points in ",
                                                       kf.tile_rows, " x ", kf.tile_cols,
                                                       " tiles"));
             }
             return absl::OkStatus();
           },
           C::kOk,
           {}},
      Case{"point files",
           "one crop point at x = 1e12 m (it threw std::length_error)",
           [](const std::string&) -> absl::Status {
             std::vector<float> points = {1, 2, 0, 10, 1e12f, 3, 0, 5};
             learning::Keyframe kf;
             learning::TileCropPoints(points, 200, &kf);
             return kf.crop_points.size() == 4 && kf.tile_rows == 1
                        ? absl::OkStatus()
                        : absl::InternalError(absl::StrCat(kf.tile_rows, " tile rows"));
           },
           C::kOk,
           {}},
      Case{"point files",
           "a missing point file",
           [](const std::string& dir) {
             return nuscenes::ReadPcdBin(dir + "/absent.pcd.bin").status();
           },
           C::kNotFound,
           {"absent.pcd.bin"}},
  };
}

const char kBox[] =
    R"({"sample_token": "S", "translation": [1.5, -2, 0.9], "size": [1.9, 4.6, 1.7],
        "rotation": [1, 0, 0, 0], "velocity": [3.25, -0.5], "detection_name": "car",
        "detection_score": 0.8, "attribute_name": "vehicle.moving"})";
const char kMeta[] =
    R"({"use_camera": false, "use_lidar": true, "use_radar": false, "use_map": false,
        "use_external": false})";

// Reads and validates a results file as results_check does: structural errors are the read's
// status, semantic problems an InvalidArgument listing them.
absl::Status CheckResults(const std::string& path) {
  std::vector<std::string> warnings;
  BEVEL_ASSIGN_OR_RETURN(nuscenes::Results results, nuscenes::ReadResults(path, &warnings));
  const std::vector<std::string> problems =
      nuscenes::ValidateResults(results, nullptr, nullptr, &warnings);
  if (!problems.empty()) return absl::InvalidArgumentError(absl::StrJoin(problems, "; "));
  for (const std::string& w : warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  return absl::OkStatus();
}

std::vector<Case> ResultsCases() {
  auto results = [](std::string name, std::string from, std::string to, absl::StatusCode code,
                    std::vector<std::string> named) {
    return Case{"results files",
                std::move(name),
                [](const std::string& dir) { return CheckResults(dir + "/detections.json"); },
                code,
                std::move(named),
                [from, to](const std::string& dir) {
                  std::string box = kBox;
                  const size_t at = box.find(from);
                  ASSERT_NE(at, std::string::npos) << from;
                  box.replace(at, from.size(), to);
                  ASSERT_OK(WriteFileAtomically(
                      dir + "/detections.json",
                      absl::StrCat(R"({"meta": )", kMeta, R"(, "results": {"S": [)", kBox, ", ",
                                   box, "]}}")));
                }};
  };
  using C = absl::StatusCode;
  return {
      results("an unknown class", "\"detection_name\": \"car\"", "\"detection_name\": \"cat\"",
              C::kInvalidArgument, {"detections.json", "S", "1", "detection_name"}),
      results("an unknown attribute", "\"vehicle.moving\"", "\"vehicle.flying\"",
              C::kInvalidArgument, {"detections.json", "S", "1", "attribute_name"}),
      results("a zero rotation", "[1, 0, 0, 0]", "[0, 0, 0, 0]", C::kInvalidArgument,
              {"detections.json", "S", "1", "rotation"}),
      results("a size of zero", "[1.9, 4.6, 1.7]", "[1.9, 0, 1.7]", C::kInvalidArgument,
              {"detections.json", "S", "1", "size"}),
      results("a negative size", "[1.9, 4.6, 1.7]", "[-1.9, 4.6, 1.7]", C::kInvalidArgument,
              {"detections.json", "S", "1", "size"}),
      results("a velocity beyond a double", "[3.25, -0.5]", "[1e400, -0.5]", C::kInvalidArgument,
              {"detections.json", "S", "1", "velocity"}),
      results("an infinite velocity", "[3.25, -0.5]", "[Infinity, -0.5]", C::kInvalidArgument,
              {"detections.json", "S", "1", "velocity"}),
      results("a string where a score is", "\"detection_score\": 0.8",
              "\"detection_score\": \"high\"", C::kInvalidArgument,
              {"detections.json", "S", "1", "detection_score"}),
      results("a NaN velocity (the devkit's no-velocity: a warning)", "[3.25, -0.5]", "[NaN, NaN]",
              C::kOk, {}),
      // Issue 29, family 5: results_check and refine_tracks agree (both run ValidateResults).
      Case{"results files",
           "a tracking file with one tracking_id twice in a sample",
           [](const std::string& dir) { return CheckResults(dir + "/tracks.json"); },
           C::kInvalidArgument,
           {"tracks.json", "S", "tracking_id", "7"},
           [](const std::string& dir) {
             const std::string box =
                 R"({"sample_token": "S", "translation": [1.5, -2, 0.9], "size": [1.9, 4.6, 1.7],
                     "rotation": [1, 0, 0, 0], "velocity": [3.25, -0.5], "tracking_id": "7",
                     "tracking_name": "car", "tracking_score": 0.8})";
             ASSERT_OK(
                 WriteFileAtomically(dir + "/tracks.json",
                                     absl::StrCat(R"({"meta": )", kMeta, R"(, "results": {"S": [)",
                                                  box, ", ", box, "]}}")));
           }},
      Case{"results files",
           "malformed JSON",
           [](const std::string& dir) { return CheckResults(dir + "/r.json"); },
           C::kInvalidArgument,
           {"r.json"},
           [](const std::string& dir) {
             ASSERT_OK(WriteFileAtomically(dir + "/r.json", "{\"meta\": {}, \"res"));
           }},
      Case{"results files",
           "no results section",
           [](const std::string& dir) { return CheckResults(dir + "/r.json"); },
           C::kInvalidArgument,
           {"r.json", "results"},
           [](const std::string& dir) {
             ASSERT_OK(
                 WriteFileAtomically(dir + "/r.json", absl::StrCat("{\"meta\": ", kMeta, "}")));
           }},
  };
}

// `item` `n` times, comma-separated.
std::string Repeated(const std::string& item, int n) {
  return absl::StrJoin(std::vector<std::string>(n, item), ", ");
}

// Configs: each through the experiment loader and its one resolve step.
std::vector<Case> ConfigCases() {
  auto config = [](std::string name, std::string text, absl::StatusCode code,
                   std::vector<std::string> named) {
    return Case{
        "configs",
        std::move(name),
        [](const std::string& dir) {
          return experiments::LoadExperimentConfig(dir + "/c.textproto", "").status();
        },
        code,
        std::move(named),
        [text](const std::string& dir) {
          ASSERT_OK(WriteFileAtomically(dir + "/c.textproto",
                                        absl::StrReplaceAll(text, {{"DATAROOT", dir + "/data"}})));
        }};
  };
  using C = absl::StatusCode;
  const std::string data = "data { dataroot: \"DATAROOT\" version: \"v1.0-synthetic-tiny\" }\n";
  return {
      config("an unknown field", data + "trian { epochs: 2 }", C::kInvalidArgument,
             {"c.textproto", "2:", "trian"}),
      config("an infinite learning rate", data + "train { learning_rate: inf }",
             C::kInvalidArgument, {"c.textproto", "learning_rate"}),
      config("a NaN noise level", data + "noise { depth_log_std: nan }", C::kInvalidArgument,
             {"c.textproto", "noise.depth_log_std"}),
      config("a learning rate beyond 1", data + "train { learning_rate: 50 }", C::kInvalidArgument,
             {"c.textproto", "TrainConfig.learning_rate"}),
      config("a grid of a billion cells",
             data + "input { bev { extent_m: 100000 cell_size_m: 0.01 } }", C::kInvalidArgument,
             {"c.textproto", "BevConfig.extent_m / cell_size_m", "MiB", "max_bev_mib"}),
      config("a thousand threads, each rasterizing a paper-sized BEV",
             data + "threads: 1000 input { bev { extent_m: 100 cell_size_m: 0.1 } }",
             C::kInvalidArgument, {"c.textproto", "threads", "MiB", "max_bev_mib"}),
      config("a billion bootstrap resamples", data + "bootstrap_resamples: 1000000000",
             C::kInvalidArgument, {"c.textproto", "bootstrap_resamples", "MiB"}),
      config("a crop of 100000 cells", data + "input { crop { size_cells: 100000 } }",
             C::kInvalidArgument, {"c.textproto", "CropConfig.size_cells"}),
      config("a test split that is also the training split",
             data + "windows { build_splits: [\"train\", \"val\"] } test_split: \"train\"",
             C::kInvalidArgument, {"c.textproto", "test_split"}),
      config("input.num_frames against windows.num_frames",
             data + "windows { num_frames: 4 } input { num_frames: 5 }", C::kInvalidArgument,
             {"c.textproto", "input.num_frames", "windows.num_frames"}),
      config("too few bootstrap resamples", data + "bootstrap_resamples: 10", C::kInvalidArgument,
             {"c.textproto", "bootstrap_resamples"}),
      config("a base that names itself", "base: \"c.textproto\"\n" + data, C::kInvalidArgument,
             {"c.textproto", "base"}),
      // Issue 29, family 3: bounds before allocation.
      config("twenty thousand cameras",
             data + "windows { cameras: [" + Repeated("'CAM_FRONT'", 20000) + "] }",
             C::kInvalidArgument,
             {"c.textproto", "windows.cameras", "20000 entries", "max_repeated_entries"}),
      config("forty BEV stages", data + "model { bev_stage_channels: [" + Repeated("8", 40) + "] }",
             C::kInvalidArgument,
             {"c.textproto", "ModelConfig.bev_stage_channels", "of 40", "1-cell BEV grid"}),
      config("20,000 BEV stages (they trained for 116 s before a NaN)",
             data + "model { bev_stage_channels: [" + Repeated("8", 20000) + "] }",
             C::kInvalidArgument,
             {"c.textproto", "model.bev_stage_channels", "20000 entries", "max_repeated_entries"}),
      config("a model of a trillion parameters", data + "model { transformer_ffn_dim: 1000000000 }",
             C::kInvalidArgument, {"c.textproto", "ModelConfig.max_parameters"}),
      config("crop points clipped inside the BEV grid", data + "input { crop_point_range_m: 10 }",
             C::kInvalidArgument, {"c.textproto", "InputConfig.crop_point_range_m"}),
      config("a point-file limit of 0 MiB", data + "input { max_point_file_mib: 0 }",
             C::kInvalidArgument, {"c.textproto", "InputConfig.max_point_file_mib"}),
  };
}

// Checkpoints.
std::vector<Case> CheckpointCases() {
  using C = absl::StatusCode;
  return {
      Case{"checkpoints",
           "a missing checkpoint",
           [](const std::string& dir) {
             learning::CheckpointMeta meta;
             return learning::LoadCheckpoint(dir + "/none.pt", &meta).status();
           },
           C::kNotFound,
           {"none.pt"}},
      Case{"checkpoints",
           "a file that is not a checkpoint",
           [](const std::string& dir) {
             learning::CheckpointMeta meta;
             return learning::LoadCheckpoint(dir + "/junk.pt", &meta).status();
           },
           C::kDataLoss,
           {"junk.pt"},
           [](const std::string& dir) {
             ASSERT_OK(WriteFileAtomically(dir + "/junk.pt", "not a checkpoint"));
           }},
      Case{"checkpoints",
           "a truncated checkpoint",
           [](const std::string& dir) -> absl::Status {
             BEVEL_RETURN_IF_ERROR(SaveTestCheckpoint(dir + "/cut.pt"));
             learning::CheckpointMeta meta;
             const std::string bytes = *ReadFileToString(dir + "/cut.pt");
             BEVEL_RETURN_IF_ERROR(
                 WriteFileAtomically(dir + "/cut.pt", bytes.substr(0, bytes.size() / 2)));
             return learning::LoadCheckpoint(dir + "/cut.pt", &meta).status();
           },
           C::kDataLoss,
           {"cut.pt"}},
      Case{"checkpoints",
           "a checkpoint with 16 bytes flipped in its middle",
           [](const std::string& dir) -> absl::Status {
             BEVEL_RETURN_IF_ERROR(SaveTestCheckpoint(dir + "/flipped.pt"));
             std::string bytes = *ReadFileToString(dir + "/flipped.pt");
             for (size_t i = bytes.size() / 2; i < bytes.size() / 2 + 16; ++i) bytes[i] = ~bytes[i];
             BEVEL_RETURN_IF_ERROR(WriteFileAtomically(dir + "/flipped.pt", bytes));
             learning::CheckpointMeta meta;
             return learning::LoadCheckpoint(dir + "/flipped.pt", &meta).status();
           },
           C::kDataLoss,
           {"flipped.pt", "corrupted"}},
  };
}

// The reports of `results` written into a started run's staged directory.
absl::Status WriteMadeUpReports(const experiments::StartedRun& run,
                                const std::vector<estimation::WindowResult>& results) {
  estimation::EvaluateOptions options;
  options.bootstrap.resamples = 50;
  const estimation::Report report = estimation::Evaluate(results, {"fd", "kalman_rts"}, options);
  return experiments::WriteReports(report, results, run.config, "made up", run.dir.path());
}

// A config of the run directory cases (no step here reads its data).
absl::StatusOr<std::string> RunConfig(const std::string& dir) {
  const std::string path = dir + "/c.textproto";
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(
      path,
      absl::StrCat("data { dataroot: \"", dir, "/data\" version: \"v1.0-synthetic-tiny\" }\n")));
  return path;
}

// A run of RunConfig(dir) in `run` whose step committed a report of 6 windows; the config's
// path.
absl::StatusOr<std::string> RunWithAReport(const std::string& dir, const std::string& run) {
  BEVEL_ASSIGN_OR_RETURN(const std::string config, RunConfig(dir));
  BEVEL_ASSIGN_OR_RETURN(auto first, experiments::StartRun(config, "", run));
  BEVEL_RETURN_IF_ERROR(WriteMadeUpReports(first, MadeUpResults(6)));
  BEVEL_RETURN_IF_ERROR(first.dir.Commit());
  return config;
}

// Forks `work` and SIGKILLs it once `ready` holds (polled every 0.2 ms, for at most 60 s).
// An error when the child ended on its own first: the fault did not happen.
absl::Status KillWhen(const std::function<void()>& work, const std::function<bool(pid_t)>& ready) {
  const pid_t child = ::fork();
  if (child == 0) {
    work();
    ::_exit(0);
  }
  bool seen = false;
  for (int i = 0; i < 300000 && !seen; ++i) {
    seen = ready(child);
    if (!seen) {
      int status = 0;
      if (::waitpid(child, &status, WNOHANG) == child) {
        return absl::InternalError("the child finished before the fault could be injected");
      }
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
  }
  ::kill(child, SIGKILL);
  int status = 0;
  ::waitpid(child, &status, 0);
  if (!seen) return absl::DeadlineExceededError("the moment to kill never came");
  if (!WIFSIGNALED(status)) return absl::InternalError("the child was not killed");
  return absl::OkStatus();
}

// Faults: a killed process, a failed step over earlier outputs, two runs on one directory.
std::vector<Case> FaultCases() {
  using C = absl::StatusCode;
  return {
      Case{"faults",
           "kill -9 during generation, then a rerun",
           [](const std::string& dir) -> absl::Status {
             synthetic::SyntheticConfig config = *synthetic::PresetConfig("tiny", 7);
             // Killed once it has written a few sweeps, before its tables.
             BEVEL_RETURN_IF_ERROR(KillWhen([&] { (void)synthetic::GenerateDataset(config, dir); },
                                            [&](pid_t) {
                                              std::error_code error;
                                              const std::string sweeps = dir + "/sweeps/LIDAR_TOP";
                                              return fs::exists(sweeps, error) &&
                                                     std::distance(
                                                         fs::directory_iterator(sweeps, error),
                                                         fs::directory_iterator()) > 5;
                                            }));
             if (FileExists(dir + "/v1.0-synthetic-tiny")) {
               return absl::InternalError("a killed generation left a version folder");
             }
             BEVEL_RETURN_IF_ERROR(synthetic::GenerateDataset(config, dir).status());
             return nuscenes::NuScenes::Load(dir, "v1.0-synthetic-tiny").status();
           },
           C::kOk,
           {}},
      Case{"faults",
           "kill -9 during a checkpoint write, then a run",
           [](const std::string& dir) -> absl::Status {
             const std::string run = dir + "/run", path = run + "/checkpoint.pt";
             BEVEL_RETURN_IF_ERROR(SaveTestCheckpoint(path));
             const std::string before = *ReadFileToString(path);
             // Killed while its temporary is half written: the checkpoint is rewritten until then.
             std::string torn;
             BEVEL_RETURN_IF_ERROR(KillWhen(
                 [&] {
                   while (SaveTestCheckpoint(path, 1).ok()) {
                   }
                 },
                 [&](pid_t child) {
                   torn = absl::StrCat(path, ".tmp.", child);
                   struct stat st;
                   return ::stat(torn.c_str(), &st) == 0 && st.st_size > 0;
                 }));
             // (Almost always torn: a kill right after the rename leaves a whole checkpoint.)
             if (*ReadFileToString(path) != before) {
               // A write of the child may have completed before the kill: it is whole too.
               learning::CheckpointMeta loaded;
               BEVEL_RETURN_IF_ERROR(learning::LoadCheckpoint(path, &loaded).status());
             }
             // The next step removes the torn temporary; the checkpoint loads (checksum verified).
             BEVEL_RETURN_IF_ERROR(RemoveStaleTemporaries(run).status());
             if (FileExists(torn)) return absl::InternalError("the torn write is still there");
             learning::CheckpointMeta loaded;
             return learning::LoadCheckpoint(path, &loaded).status();
           },
           C::kOk,
           {}},
      Case{"faults",
           "an export whose keyframe file went missing",
           [](const std::string& dir) -> absl::Status {
             SmallDataroot(dir + "/root");
             BEVEL_ASSIGN_OR_RETURN(auto nusc, nuscenes::NuScenes::Load(dir + "/root", kVersion));
             nuscenes::ExportOptions options;
             options.samples = 3;
             BEVEL_RETURN_IF_ERROR(
                 nuscenes::ExportForPython(*nusc, options, dir + "/export").status());
             const auto before = Snapshot(dir + "/export");
             const int32_t s = nuscenes::FirstKeyframes(*nusc, 1)[0];
             fs::remove(nusc->PathOf(nusc->sample_data()[nusc->SampleDataOf(s, "LIDAR_TOP")]));
             const absl::Status failed =
                 nuscenes::ExportForPython(*nusc, options, dir + "/export").status();
             if (Snapshot(dir + "/export") != before) {
               return absl::InternalError("the earlier export changed");
             }
             return failed;
           },
           C::kNotFound,
           {".pcd.bin"}},
      Case{"faults",
           "two processes on one run directory",
           [](const std::string& dir) -> absl::Status {
             // Another process holds the run directory, as a second `train` would find it.
             int ready[2];
             if (::pipe(ready) != 0) return absl::InternalError("pipe");
             const pid_t child = ::fork();
             if (child == 0) {
               auto lock = DirectoryLock::Acquire(dir + "/run");
               const char byte = lock.ok() ? 'y' : 'n';
               if (::write(ready[1], &byte, 1) != 1) ::_exit(2);
               ::pause();
               ::_exit(0);
             }
             char byte = 0;
             const bool held = ::read(ready[0], &byte, 1) == 1 && byte == 'y';
             const std::string config = dir + "/c.textproto";
             absl::Status status = WriteFileAtomically(
                 config, absl::StrCat("data { dataroot: \"", dir,
                                      "/data\" version: \"v1.0-synthetic-tiny\" }\n"));
             if (status.ok()) status = experiments::StartRun(config, "", dir + "/run").status();
             ::kill(child, SIGKILL);
             ::waitpid(child, nullptr, 0);
             ::close(ready[0]);
             ::close(ready[1]);
             if (!held) return absl::InternalError("the other process did not get the lock");
             return status;
           },
           C::kFailedPrecondition,
           {"/run", "in use by process"}},
      Case{"faults",
           "a run directory made with another config",
           [](const std::string& dir) -> absl::Status {
             const std::string a = dir + "/a.textproto", b = dir + "/b.textproto";
             const std::string base = absl::StrCat("data { dataroot: \"", dir,
                                                   "/data\" version: \"v1.0-synthetic-tiny\" }\n");
             BEVEL_RETURN_IF_ERROR(WriteFileAtomically(a, base));
             BEVEL_RETURN_IF_ERROR(WriteFileAtomically(b, base + "seed: 5\n"));
             {
               BEVEL_ASSIGN_OR_RETURN(auto first, experiments::StartRun(a, "", dir + "/run"));
               BEVEL_RETURN_IF_ERROR(first.dir.Commit());
             }
             const auto before = Snapshot(dir + "/run");
             const absl::Status mixed = experiments::StartRun(b, "", dir + "/run").status();
             if (Snapshot(dir + "/run") != before) return absl::InternalError("the run changed");
             return mixed;
           },
           C::kFailedPrecondition,
           {"/run", "seed", "--overwrite"}},
      Case{"faults",
           "kill -9 during a report write, then a rerun",
           [](const std::string& dir) -> absl::Status {
             const std::string run = dir + "/run";
             BEVEL_ASSIGN_OR_RETURN(const std::string config, RunWithAReport(dir, run));
             const auto before = Snapshot(run);
             // The step writes the reports of 20000 windows until it is killed between
             // report.json and the files after it.
             BEVEL_RETURN_IF_ERROR(KillWhen(
                 [&] {
                   auto again = experiments::StartRun(config, "", run);
                   const auto results = MadeUpResults(20000);
                   while (again.ok() && WriteMadeUpReports(*again, results).ok()) {
                   }
                 },
                 [&](pid_t child) {
                   // Written anew: no longer the hard link to the committed report.json.
                   struct stat staged, committed;
                   return ::stat(absl::StrCat(run, ".partial.", child, "/report.json").c_str(),
                                 &staged) == 0 &&
                          ::stat((run + "/report.json").c_str(), &committed) == 0 &&
                          staged.st_ino != committed.st_ino;
                 }));
             if (Snapshot(run) != before) return absl::InternalError("the run changed");
             // The next step removes what the killed one left, and finds the earlier reports.
             BEVEL_ASSIGN_OR_RETURN(auto rerun, experiments::StartRun(config, "", run));
             if (*ReadFileToString(rerun.dir.path() + "/report.md") != before.at("report.md")) {
               return absl::InternalError("the rerun does not see the earlier report");
             }
             return absl::OkStatus();
           },
           C::kOk,
           {}},
      Case{"faults",
           "a NaN estimate: no report written over the earlier one",
           [](const std::string& dir) -> absl::Status {
             const std::string run = dir + "/run";
             BEVEL_ASSIGN_OR_RETURN(const std::string config, RunWithAReport(dir, run));
             const auto before = Snapshot(run);
             absl::Status failed;
             {
               BEVEL_ASSIGN_OR_RETURN(auto second, experiments::StartRun(config, "", run));
               auto results = MadeUpResults(6);
               results[3].estimates["fd"].y() = std::nan("");
               failed = WriteMadeUpReports(second, results);
             }  // not committed
             if (Snapshot(run) != before) return absl::InternalError("the run changed");
             return failed;
           },
           C::kInvalidArgument,
           {"/run", "window 3", "method fd", "not finite"}},
      Case{"faults",
           "a dataroot regenerated with another seed keeps no point file of the old seed",
           [](const std::string& dir) -> absl::Status {
             const std::string root = dir + "/data";
             BEVEL_ASSIGN_OR_RETURN(synthetic::SyntheticConfig config,
                                    synthetic::PresetConfig("tiny", 7));
             BEVEL_RETURN_IF_ERROR(synthetic::GenerateDataset(config, root).status());
             config.set_seed(8);
             BEVEL_ASSIGN_OR_RETURN(const synthetic::GenerationReport report,
                                    synthetic::GenerateDataset(config, root));
             BEVEL_ASSIGN_OR_RETURN(auto nusc,
                                    nuscenes::NuScenes::Load(root, "v1.0-synthetic-tiny"));
             std::set<std::string> named;
             for (const auto& sd : nusc->sample_data()) named.insert(std::string(sd.filename));
             for (const char* folder : {"/samples/LIDAR_TOP", "/sweeps/LIDAR_TOP"}) {
               for (const auto& entry : fs::directory_iterator(root + folder)) {
                 const std::string rel =
                     absl::StrCat(folder + 1, "/", entry.path().filename().string());
                 if (!named.count(rel)) return absl::InternalError(rel + " was left");
               }
             }
             return report.removed_point_files > 0
                        ? absl::OkStatus()
                        : absl::InternalError("nothing was removed: the seeds wrote one set");
           },
           C::kOk,
           {}},
      Case{"faults",
           "kill -9 during an export, then a rerun",
           [](const std::string& dir) -> absl::Status {
             BEVEL_ASSIGN_OR_RETURN(
                 auto nusc, nuscenes::NuScenes::Load(TinySynthetic(), "v1.0-synthetic-tiny"));
             const std::string out = dir + "/export";
             nuscenes::ExportOptions few;
             few.samples = 2;
             BEVEL_RETURN_IF_ERROR(nuscenes::ExportForPython(*nusc, few, out).status());
             const auto before = Snapshot(out);
             nuscenes::ExportOptions all;
             all.samples = 1000;
             // Killed once it has written its first file.
             BEVEL_RETURN_IF_ERROR(KillWhen(
                 [&] { (void)nuscenes::ExportForPython(*nusc, all, out); },
                 [&](pid_t child) {
                   // Listed, not read: the files are being written and renamed.
                   std::error_code error;
                   const fs::directory_iterator it(absl::StrCat(out, ".partial.", child), error);
                   return !error && it != fs::directory_iterator();
                 }));
             if (Snapshot(out) != before) return absl::InternalError("the earlier export changed");
             // The rerun removes the killed export's staging folder and puts a whole one in place.
             BEVEL_ASSIGN_OR_RETURN(auto summary, nuscenes::ExportForPython(*nusc, all, out));
             if (summary.samples != 16) {
               return absl::InternalError(absl::StrCat("the rerun exported ", summary.samples,
                                                       " samples, not the tiny preset's 16"));
             }
             return absl::OkStatus();
           },
           C::kOk,
           {}},
  };
}

// Scores `results_file` (a file in `dir`, written by the case) on split `split` of the small
// dataroot in `dir`, as //tools:nuscenes_eval does.
absl::Status Evaluate(const std::string& dir, const std::string& split,
                      const std::string& eval_config = "detection_cvpr_2019") {
  BEVEL_ASSIGN_OR_RETURN(const nuscenes::DetectionEvalConfig config,
                         nuscenes::DetectionEvalConfigNamed(eval_config));
  BEVEL_ASSIGN_OR_RETURN(auto nusc, nuscenes::NuScenes::Load(dir, kVersion));
  BEVEL_ASSIGN_OR_RETURN(const std::vector<std::string> scenes,
                         nuscenes::EvalSplitScenes(*nusc, split));
  BEVEL_ASSIGN_OR_RETURN(const nuscenes::Results results,
                         nuscenes::ReadResults(dir + "/results.json"));
  return nuscenes::EvaluateDetections(*nusc, results, scenes, config).status();
}

// A results file for the small dataroot's samples, all but the last `drop` of them.
void WriteResultsForSamples(const std::string& dir, int drop) {
  auto nusc = nuscenes::NuScenes::Load(dir, kVersion);
  ASSERT_OK(nusc.status());
  std::string results;
  const auto& samples = (*nusc)->samples();
  for (size_t s = 0; s + drop < samples.size(); ++s) {
    absl::StrAppend(&results, results.empty() ? "" : ", ", "\"", samples[s].token.ToString(),
                    "\": []");
  }
  ASSERT_OK(
      WriteFileAtomically(dir + "/results.json",
                          absl::StrCat(R"({"meta": )", kMeta, R"(, "results": {)", results, "}}")));
}

// The detection metrics: what the devkit's DetectionEval refuses, refused with a Status.
std::vector<Case> EvaluationCases() {
  using C = absl::StatusCode;
  // The dataroot's own split file: "own" holds its one scene, "elsewhere" none of its scenes.
  auto prepare = [](const std::string& dir, int drop) {
    SmallDataroot(dir);
    ASSERT_OK(WriteFileAtomically(absl::StrCat(dir, "/", kVersion, "/splits.textproto"),
                                  "splits { name: 'own' scenes: 'scene-0061' }\n"
                                  "splits { name: 'elsewhere' scenes: 'scene-9999' }\n"));
    WriteResultsForSamples(dir, drop);
  };
  auto eval = [prepare](std::string name, std::string split, std::string eval_config, int drop,
                        absl::StatusCode code, std::vector<std::string> named) {
    return Case{
        "detection metrics",
        std::move(name),
        [split, eval_config](const std::string& dir) { return Evaluate(dir, split, eval_config); },
        code,
        std::move(named),
        [prepare, drop](const std::string& dir) { prepare(dir, drop); }};
  };
  return {
      eval("the split's samples, no box at all (AP 0, errors 1)", "own", "detection_cvpr_2019", 0,
           C::kOk, {}),
      eval("a results file without one of the split's samples", "own", "detection_cvpr_2019", 1,
           C::kInvalidArgument, {"results.json", "1 missing"}),
      eval("a split none of whose scenes is in the dataroot", "elsewhere", "detection_cvpr_2019", 0,
           C::kInvalidArgument, {"none of the split's", kVersion}),
      eval("an official split of another version (the devkit's assertion)", "val",
           "detection_cvpr_2019", 0, C::kInvalidArgument,
           {"'val'", kVersion, "trainval", "splits.textproto"}),
      eval("an unknown split", "holdout", "detection_cvpr_2019", 0, C::kInvalidArgument,
           {"holdout", "own", "mini_val"}),
      eval("an unknown eval config", "own", "detection_2077", 0, C::kInvalidArgument,
           {"detection_2077", "detection_cvpr_2019"}),
      Case{"detection metrics",
           "an annotation with two attributes",
           [](const std::string& dir) { return Evaluate(dir, "own"); },
           C::kInvalidArgument,
           {"sample_annotation.json", "attribute_tokens"},
           [prepare](const std::string& dir) {
             prepare(dir, 0);
             const std::string attribute = FirstToken(dir, "attribute", "token");
             Corrupt(dir, "sample_annotation", "\"attribute_tokens\":[",
                     absl::StrCat("\"attribute_tokens\":[\"", attribute, "\","));
           }},
  };
}

TEST(BadInputsCatalogue, EveryCaseGivesItsErrorAndLeavesNothingBehind) {
  std::vector<Case> cases;
  for (auto make : {TableCases, PointCases, ResultsCases, EvaluationCases, ConfigCases,
                    CheckpointCases, FaultCases}) {
    for (Case& c : make()) cases.push_back(std::move(c));
  }
  RunCases(cases, "case");
  EXPECT_GE(cases.size(), 40u);
}

}  // namespace
}  // namespace bevel::catalogue
