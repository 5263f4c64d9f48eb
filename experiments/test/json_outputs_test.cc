// Every JSON file the experiments write (report.json, results files, the transfer rows) goes
// through //base:json: read back here with simdjson, an independent parser, the values
// must be the ones written, and a non-finite number must fail the write rather than print.
#include <cmath>
#include <cstdlib>
#include <limits>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/results.h"
#include "estimation/evaluation.h"
#include "experiments/detector_transfer.h"
#include "experiments/pipeline.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "simdjson.h"

namespace bevel::experiments {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

std::string TmpPath(const std::string& name) {
  return absl::StrCat(std::getenv("TEST_TMPDIR"), "/", name);
}

// A fresh directory per test, so that "no file was written" means this test wrote none.
std::string TmpDir(const std::string& name) {
  const std::string dir = TmpPath(name);
  EXPECT_OK(MakeDirectories(dir));
  return dir;
}

simdjson::dom::element Load(simdjson::dom::parser& parser, const std::string& path) {
  simdjson::dom::element root;
  const auto error = parser.load(path).get(root);
  EXPECT_EQ(error, simdjson::SUCCESS) << path << ": " << simdjson::error_message(error);
  return root;
}

// A number (simdjson keeps integers apart from doubles); NaN and a failure when it is none.
double Double(simdjson::simdjson_result<simdjson::dom::element> e) {
  double d;
  if (e.get(d) == simdjson::SUCCESS) return d;
  int64_t n;
  if (e.get(n) == simdjson::SUCCESS) return static_cast<double>(n);
  ADD_FAILURE() << "not a number";
  return kNan;
}

// Six windows of three instances at 5, 15 and 25 m (no window at 30-50 m: empty bins); fd is
// off by 1 + k/10 m/s, kalman_rts by 0.25 m/s.
std::vector<estimation::WindowResult> Windows() {
  std::vector<estimation::WindowResult> results(6);
  for (int i = 0; i < 6; ++i) {
    estimation::WindowResult& r = results[i];
    r.window_id = i;
    r.instance_token = absl::StrCat("inst", i / 2);
    r.sample_tokens = {"a", "b", "c", "d"};
    for (int k = 0; k < 4; ++k) {
      estimation::TrackFrame f;
      f.timestamp_us = 1'000'000 + 500'000 * k;
      f.box = {5.0 + 10 * (i / 2) + 1.5 * k, 0, 0.8, 4.6, 1.95, 1.73, 0};
      r.truth.push_back(f);
    }
    r.noisy = r.truth;
    r.label = {3, 0};
    r.estimates["fd"] = {3 + 1.0 + 0.1 * i, 0};
    r.estimates["kalman_rts"] = {3, 0.25};
  }
  return results;
}

TEST(JsonOutputsTest, ReportJsonRoundTripsThroughSimdjson) {
  const auto results = Windows();
  estimation::EvaluateOptions options;
  options.bootstrap.resamples = 50;
  options.bootstrap.seed = 7;
  const estimation::Report report = estimation::Evaluate(results, {"fd", "kalman_rts"}, options);
  ASSERT_EQ(report.reference, "kalman_rts");
  const std::string dir = TmpDir("report");
  const Json extra = {{"test_split", "val \"quoted\"\n"}, {"transfer", Json::array()}};
  ASSERT_OK(WriteReports(report, results, ExperimentConfig(), "t", dir, extra));

  simdjson::dom::parser parser;
  const simdjson::dom::element root = Load(parser, absl::StrCat(dir, "/report.json"));
  // Keys in the order written, the extra members last.
  std::vector<std::string> keys;
  // A named object: a range-for over the temporary result's value() would outlive it.
  const simdjson::dom::object top = root.get_object().value();
  for (auto field : top) keys.emplace_back(field.key);
  EXPECT_EQ(keys, (std::vector<std::string>{"bootstrap", "methods", "reference",
                                            "paired_differences", "test_split", "transfer"}));
  EXPECT_EQ(root["bootstrap"]["seed"].get_uint64().value(), 7u);
  EXPECT_EQ(root["bootstrap"]["resamples"].get_int64().value(), 50);
  EXPECT_EQ(root["bootstrap"]["confidence"].get_double().value(), 0.95);
  EXPECT_EQ(root["test_split"].get_string().value(), "val \"quoted\"\n");
  EXPECT_EQ(root["reference"].get_string().value(), "kalman_rts");

  simdjson::dom::array methods = root["methods"].get_array().value();
  ASSERT_EQ(methods.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    const estimation::MethodReport& m = report.methods[i];
    const simdjson::dom::element j = methods.at(i).value();
    EXPECT_EQ(j["name"].get_string().value(), m.name);
    EXPECT_EQ(j["windows"].get_int64().value(), 6);
    EXPECT_EQ(j["instances"].get_int64().value(), 3);
    EXPECT_EQ(Double(j["mean_mps"]), m.all.mean);  // exactly
    EXPECT_EQ(Double(j["median_mps"]), m.all.median);
    EXPECT_EQ(Double(j["p90_mps"]), m.all.p90);
    EXPECT_EQ(Double(j["p95_mps"]), m.all.p95);
    EXPECT_EQ(Double(j["mean_ci_mps"].at(0).value()), m.ci.mean.lo);
    EXPECT_EQ(Double(j["mean_ci_mps"].at(1).value()), m.ci.mean.hi);
    // 0-10, 10-20 and 20-30 m hold two windows each; 30-40 and 40-50 m none: null.
    simdjson::dom::array bins = j["by_distance"].get_array().value();
    ASSERT_EQ(bins.size(), 5u);
    EXPECT_EQ(bins.at(1)["range"].get_string().value(), "10-20 m");
    EXPECT_EQ(bins.at(1)["windows"].get_int64().value(), 2);
    EXPECT_EQ(Double(bins.at(1)["mean_mps"].value()), m.by_distance[1].stats.mean);
    EXPECT_EQ(bins.at(3)["windows"].get_int64().value(), 0);
    EXPECT_TRUE(bins.at(3)["mean_mps"].is_null());
    EXPECT_TRUE(bins.at(3)["p95_mps"].is_null());
  }
  EXPECT_NEAR(report.methods[0].all.mean, 1.25, 1e-12);

  simdjson::dom::array paired = root["paired_differences"].get_array().value();
  ASSERT_EQ(paired.size(), 1u);
  EXPECT_EQ(paired.at(0)["method"].get_string().value(), "fd");
  EXPECT_EQ(Double(paired.at(0)["mean_mps"].value()), report.paired[0].mean_mps);
  EXPECT_EQ(Double(paired.at(0)["ci_mps"].at(0).value()), report.paired[0].ci.lo);
  EXPECT_EQ(paired.at(0)["verdict"].get_string().value(), report.paired[0].Verdict());

  // An extra member may not replace one of the report's own.
  EXPECT_THAT(
      WriteReports(report, results, ExperimentConfig(), "t", dir, Json{{"methods", Json::array()}}),
      bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("methods")));
}

TEST(JsonOutputsTest, NonFiniteReportStatisticIsAnErrorNotNan) {
  const auto results = Windows();
  estimation::Report report = estimation::Evaluate(results, {"fd", "kalman_rts"});
  report.methods[1].all.mean = kNan;
  const std::string dir = TmpDir("nan_report");
  const absl::Status status = WriteReports(report, results, ExperimentConfig(), "t", dir);
  EXPECT_THAT(status, bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument,
                                               HasSubstr("/methods/1/mean_mps")));
  EXPECT_FALSE(FileExists(absl::StrCat(dir, "/report.json")));
  EXPECT_FALSE(FileExists(absl::StrCat(dir, "/report.md")));  // written after report.json
  // A non-empty bin's NaN is not an empty bin: an error too.
  report = estimation::Evaluate(results, {"fd"});
  report.methods[0].by_speed[0].stats.p90 = kNan;
  EXPECT_THAT(DumpJson(estimation::ReportJson(report)).status(),
              bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument,
                                       HasSubstr("/methods/0/by_speed/0/p90_mps")));
  // A window's NaN estimate: no report, windows.csv included, naming the window and method.
  auto broken = results;
  broken[1].estimates["fd"] = Eigen::Vector2d(kNan, 0);
  const std::string nan_dir = TmpDir("nan_estimate");
  EXPECT_THAT(
      WriteReports(estimation::Evaluate(results, {"fd"}), broken, ExperimentConfig(), "t", nan_dir),
      bevel::testing::StatusIs(
          absl::StatusCode::kInvalidArgument,
          AllOf(HasSubstr(absl::StrCat("window ", broken[1].window_id)), HasSubstr("method fd"))));
  EXPECT_FALSE(FileExists(absl::StrCat(nan_dir, "/windows.csv")));
}

nuscenes::Results MakeResults() {
  nuscenes::Results r;
  // Free text with a quote, a newline and a control character, escaped in the meta's JSON.
  r.meta_json = R"({"use_lidar": true, "description": "say \"hi\"\n\u0001", "use_camera": false})";
  r.samples = {"tok_a", "tok_b"};
  nuscenes::ResultBox b;
  b.sample_token = "tok_a";
  b.translation = {0.1, -1234.5678901234567, 1.0 / 3.0};
  b.size_wlh = {1.9, 4.6, 1.7};
  b.rotation = {0.7071067811865476, 0, 0, -0.7071067811865475};
  b.velocity = {1e-7, -2.5};
  b.name = "car";
  b.score = 0.875;
  // Raw control characters and a quote in a string field: the old writer emitted them as is.
  b.attribute_name = "vehicle.\"moving\"\t\x01";
  r.boxes["tok_a"] = {b};
  nuscenes::ResultBox c = b;
  c.sample_token = "tok_b";
  c.translation = {5e-324, 1.7976931348623157e308, 0};
  c.velocity = {3.25, 0.1 + 0.2};
  c.name = "truck";
  c.attribute_name = "";
  r.boxes["tok_b"] = {b, c};
  r.boxes["tok_b"][0].sample_token = "tok_b";
  return r;
}

TEST(JsonOutputsTest, ResultsRoundTripThroughSimdjsonAndReadResults) {
  const nuscenes::Results r = MakeResults();
  const std::string path = TmpPath("detections.json");
  ASSERT_OK(nuscenes::WriteResults(path, r));

  simdjson::dom::parser parser;
  const simdjson::dom::element root = Load(parser, path);
  std::vector<std::string> meta_keys;
  const simdjson::dom::object meta = root["meta"].get_object().value();
  for (auto field : meta) meta_keys.emplace_back(field.key);
  EXPECT_EQ(meta_keys, (std::vector<std::string>{"use_lidar", "description", "use_camera"}));
  EXPECT_EQ(root["meta"]["description"].get_string().value(), "say \"hi\"\n\x01");
  const simdjson::dom::element box = root["results"]["tok_a"].at(0).value();
  EXPECT_EQ(box["attribute_name"].get_string().value(), "vehicle.\"moving\"\t\x01");
  EXPECT_EQ(Double(box["translation"].at(1).value()), -1234.5678901234567);
  EXPECT_EQ(Double(box["velocity"].at(0).value()), 1e-7);
  EXPECT_EQ(Double(box["detection_score"].value()), 0.875);

  ASSERT_OK_AND_ASSIGN(const nuscenes::Results again, nuscenes::ReadResults(path));
  EXPECT_FALSE(again.tracking);
  EXPECT_EQ(again.samples, r.samples);
  EXPECT_EQ(Json::parse(again.meta_json), Json::parse(r.meta_json));  // order included
  for (const std::string& s : r.samples) {
    const auto& in = r.boxes.at(s);
    const auto& out = again.boxes.at(s);
    ASSERT_EQ(in.size(), out.size()) << s;
    for (size_t i = 0; i < in.size(); ++i) {
      EXPECT_EQ(out[i].sample_token, in[i].sample_token);
      EXPECT_EQ(out[i].translation, in[i].translation) << s << " " << i;
      EXPECT_EQ(out[i].size_wlh, in[i].size_wlh);
      EXPECT_EQ(out[i].rotation, in[i].rotation);
      EXPECT_EQ(out[i].velocity, in[i].velocity) << s << " " << i;
      EXPECT_EQ(out[i].name, in[i].name);
      EXPECT_EQ(out[i].score, in[i].score);
      EXPECT_EQ(out[i].attribute_name, in[i].attribute_name);
    }
  }
}

TEST(JsonOutputsTest, NonFiniteResultsNameSampleBoxAndField) {
  // A NaN velocity is the devkit's "no velocity" and is written; an infinite one is not.
  nuscenes::Results r = MakeResults();
  r.boxes["tok_b"][1].velocity[1] = kNan;
  EXPECT_THAT(nuscenes::ResultsToJson(r), bevel::testing::IsOkAndHolds(HasSubstr(",NaN]")));
  r.boxes["tok_b"][1].velocity[1] = std::numeric_limits<double>::infinity();
  EXPECT_THAT(nuscenes::ResultsToJson(r).status(),
              bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument,
                                       HasSubstr("results[\"tok_b\"][1].velocity[1]")));
  const std::string path = TmpPath("nan_results.json");
  const absl::Status status = nuscenes::WriteResults(path, r);
  EXPECT_THAT(std::string(status.message()), HasSubstr(path));
  EXPECT_THAT(std::string(status.message()), HasSubstr("tok_b"));
  EXPECT_FALSE(FileExists(path));

  r = MakeResults();
  r.boxes["tok_a"][0].score = std::numeric_limits<double>::infinity();
  EXPECT_THAT(nuscenes::ResultsToJson(r).status(),
              bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument,
                                       HasSubstr("results[\"tok_a\"][0].detection_score")));

  r = MakeResults();
  r.meta_json = "{\"use_lidar\": tru";
  EXPECT_THAT(nuscenes::ResultsToJson(r).status(),
              bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("meta")));
}

TEST(JsonOutputsTest, TransferRowsWithoutWindowsAreNullOthersExact) {
  TransferRow scored;
  scored.threshold_m = 2;
  scored.target_frames = 40;
  scored.matched_frames = 31;
  scored.complete_windows = 12;
  scored.windows = 6;
  scored.pretrained_mps = 0.1 + 0.2;
  scored.finetuned_mps = 1.0 / 3.0;
  scored.detector_mps = 2.5;
  scored.fd_mps = 1.25;
  scored.kalman_rts_mps = 0.875;
  TransferRow empty;
  empty.threshold_m = 0.5;
  empty.target_frames = 40;
  empty.windows = 0;
  empty.pretrained_mps = empty.finetuned_mps = empty.detector_mps = empty.fd_mps =
      empty.kalman_rts_mps = kNan;
  const std::string path = TmpPath("transfer.json");
  ASSERT_OK(WriteJsonAtomically(path, Json{{"transfer", TransferJson({scored, empty})}}));

  simdjson::dom::parser parser;
  simdjson::dom::array rows = Load(parser, path)["transfer"].get_array().value();
  ASSERT_EQ(rows.size(), 2u);
  const simdjson::dom::element a = rows.at(0).value(), b = rows.at(1).value();
  EXPECT_EQ(Double(a["threshold_m"].value()), 2.0);
  EXPECT_EQ(a["target_frames"].get_int64().value(), 40);
  EXPECT_EQ(a["matched_frames"].get_int64().value(), 31);
  EXPECT_EQ(a["windows"].get_int64().value(), 6);
  EXPECT_EQ(Double(a["pretrained_mps"].value()), 0.1 + 0.2);
  EXPECT_EQ(Double(a["finetuned_mps"].value()), 1.0 / 3.0);
  EXPECT_EQ(Double(a["detector_mps"].value()), 2.5);
  EXPECT_EQ(Double(a["fd_mps"].value()), 1.25);
  EXPECT_EQ(Double(a["kalman_rts_mps"].value()), 0.875);
  EXPECT_EQ(Double(b["threshold_m"].value()), 0.5);
  EXPECT_EQ(b["windows"].get_int64().value(), 0);
  for (const char* key :
       {"pretrained_mps", "finetuned_mps", "detector_mps", "fd_mps", "kalman_rts_mps"}) {
    EXPECT_TRUE(b[key].is_null()) << key;
  }

  // A scored row's NaN is a bug, not "no windows": the write fails.
  scored.fd_mps = kNan;
  EXPECT_THAT(DumpJson(TransferJson({scored})).status(),
              bevel::testing::StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("/0/fd_mps")));
}

}  // namespace
}  // namespace bevel::experiments
