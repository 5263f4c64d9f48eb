#include "datasets/nuscenes/results.h"

#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tools/base/file.h"
#include "tools/base/status_matchers.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

const char kBox[] =
    R"({"sample_token": "S", "translation": [1.5, -2, 0.9], "size": [1.9, 4.6, 1.7],
        "rotation": [1, 0, 0, 0], "velocity": [3.25, -0.5], "detection_name": "car",
        "detection_score": 0.8, "attribute_name": "vehicle.moving"})";

std::string File(const std::string& boxes_of_s) {
  return absl::StrCat(R"({"meta": {"use_camera": true, "use_lidar": false}, "results": {"S": [)",
                      boxes_of_s, "]}}");
}

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = absl::StrCat(std::getenv("TEST_TMPDIR"), "/", name);
  EXPECT_OK(WriteFileAtomically(path, text));
  return path;
}

TEST(ResultsTest, ReadsBoxesAndRoundTrips) {
  ASSERT_OK_AND_ASSIGN(Results r, ReadResults(Write("ok.json", File(kBox))));
  EXPECT_FALSE(r.tracking);
  ASSERT_EQ(r.samples, std::vector<std::string>{"S"});
  const ResultBox& b = r.boxes.at("S")[0];
  EXPECT_EQ(b.translation[0], 1.5);
  EXPECT_EQ(b.translation[1], -2.0);  // integers are numbers too
  EXPECT_EQ(b.size_wlh[1], 4.6);
  EXPECT_EQ(b.velocity[0], 3.25);
  EXPECT_EQ(b.name, "car");
  EXPECT_EQ(b.score, 0.8);
  EXPECT_TRUE(ValidateResults(r, nullptr).empty());

  const std::string again_path = absl::StrCat(std::getenv("TEST_TMPDIR"), "/again.json");
  ASSERT_OK(WriteResults(again_path, r));
  ASSERT_OK_AND_ASSIGN(Results again, ReadResults(again_path));
  EXPECT_EQ(again.meta_json, r.meta_json);
  EXPECT_EQ(again.samples, r.samples);
  const ResultBox& c = again.boxes.at("S")[0];
  EXPECT_EQ(c.translation, b.translation);
  EXPECT_EQ(c.rotation, b.rotation);
  EXPECT_EQ(c.size_wlh, b.size_wlh);
  EXPECT_EQ(c.velocity, b.velocity);
  EXPECT_EQ(c.name, b.name);
  EXPECT_EQ(c.score, b.score);
  EXPECT_EQ(c.attribute_name, b.attribute_name);
}

TEST(ResultsTest, TrackingFiles) {
  const std::string box = absl::StrReplaceAll(
      kBox, {{"\"detection_name\": \"car\"", "\"tracking_name\": \"car\", \"tracking_id\": \"7\""},
             {"detection_score", "tracking_score"}});
  ASSERT_OK_AND_ASSIGN(Results r, ReadResults(Write("track.json", File(box))));
  EXPECT_TRUE(r.tracking);
  EXPECT_EQ(r.boxes.at("S")[0].tracking_id, "7");

  const std::string again_path = absl::StrCat(std::getenv("TEST_TMPDIR"), "/track_again.json");
  ASSERT_OK(WriteResults(again_path, r));
  ASSERT_OK_AND_ASSIGN(Results again, ReadResults(again_path));
  EXPECT_TRUE(again.tracking);
  EXPECT_EQ(again.boxes.at("S")[0].tracking_id, "7");
  EXPECT_EQ(again.boxes.at("S")[0].score, 0.8);
}

TEST(ResultsTest, StructuralErrorsNameSampleBoxAndField) {
  EXPECT_THAT(ReadResults(Write("bad.json", "{\"meta\": {}, \"results\": {")).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("malformed JSON")));
  EXPECT_THAT(ReadResults("/nonexistent/results.json").status(),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("results.json")));
  const std::string short_size = absl::StrReplaceAll(kBox, {{"[1.9, 4.6, 1.7]", "[1.9, 4.6]"}});
  EXPECT_THAT(ReadResults(Write("size.json", File(absl::StrCat(kBox, ",", short_size)))).status(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1].size: has 2 numbers, expected 3")));
  const std::string text_score = absl::StrReplaceAll(kBox, {{"0.8", "\"high\""}});
  EXPECT_THAT(ReadResults(Write("score.json", File(text_score))).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("detection_score")));
  const std::string no_velocity = absl::StrReplaceAll(kBox, {{"\"velocity\"", "\"speed\""}});
  EXPECT_THAT(ReadResults(Write("vel.json", File(no_velocity))).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("velocity: missing")));
  // JSON has no NaN; a huge exponent overflows to infinity.
  const std::string inf = absl::StrReplaceAll(kBox, {{"3.25", "1e999"}});
  EXPECT_FALSE(ReadResults(Write("inf.json", File(inf))).ok());
}

TEST(ResultsTest, SemanticProblemsAreListed) {
  std::string many;
  for (int i = 0; i < 501; ++i) absl::StrAppend(&many, i ? "," : "", kBox);
  ASSERT_OK_AND_ASSIGN(Results r, ReadResults(Write("many.json", File(many))));
  auto problems = ValidateResults(r, nullptr);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_THAT(problems[0], HasSubstr("501 boxes, at most 500"));

  const std::string odd = absl::StrReplaceAll(kBox, {{"\"car\"", "\"spaceship\""}});
  ASSERT_OK_AND_ASSIGN(Results u, ReadResults(Write("class.json", File(odd))));
  problems = ValidateResults(u, nullptr);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_THAT(problems[0], HasSubstr("unknown class \"spaceship\""));

  const std::vector<std::string> expected = {"S", "T"};
  problems = ValidateResults(*ReadResults(Write("ok2.json", File(kBox))), nullptr, &expected);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_THAT(problems[0], HasSubstr("sample T is missing"));
}

}  // namespace
}  // namespace bevel::nuscenes
