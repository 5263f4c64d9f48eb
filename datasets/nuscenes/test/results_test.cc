#include "datasets/nuscenes/results.h"

#include <cmath>
#include <cstdlib>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_matchers.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::IsOkAndHolds;
using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::SizeIs;

const char kBox[] =
    R"({"sample_token": "S", "translation": [1.5, -2, 0.9], "size": [1.9, 4.6, 1.7],
        "rotation": [1, 0, 0, 0], "velocity": [3.25, -0.5], "detection_name": "car",
        "detection_score": 0.8, "attribute_name": "vehicle.moving"})";

const char kTrackBox[] =
    R"({"sample_token": "S", "translation": [1.5, -2, 0.9], "size": [1.9, 4.6, 1.7],
        "rotation": [0.7071067811865476, 0, 0, -0.7071067811865475], "velocity": [3.25, -0.5],
        "tracking_id": "7", "tracking_name": "car", "tracking_score": 0.8})";

const char kMeta[] =
    R"({"use_camera": true, "use_lidar": false, "use_radar": false, "use_map": false,
        "use_external": false})";

std::string File(const std::string& boxes_of_s, const std::string& meta = kMeta) {
  return absl::StrCat(R"({"meta": )", meta, R"(, "results": {"S": [)", boxes_of_s, "]}}");
}

// kBox with `from` replaced by `to`, which must be there.
std::string Box(const std::string& from, const std::string& to, const std::string& box = kBox) {
  EXPECT_THAT(box, HasSubstr(from));
  return absl::StrReplaceAll(box, {{from, to}});
}

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = absl::StrCat(std::getenv("TEST_TMPDIR"), "/", name);
  EXPECT_OK(WriteFileAtomically(path, text));
  return path;
}

// The read's error, for a file of box 0 = kBox and box 1 = `second`.
absl::Status ReadError(const std::string& name, const std::string& second) {
  return ReadResults(Write(name, File(absl::StrCat(kBox, ",", second)))).status();
}

// The problems ValidateResults finds in a file of `boxes`, which must read.
std::vector<std::string> Problems(const std::string& name, const std::string& boxes,
                                  std::vector<std::string>* warnings = nullptr,
                                  const std::string& meta = kMeta) {
  auto r = ReadResults(Write(name, File(boxes, meta)));
  EXPECT_OK(r.status());
  if (!r.ok()) return {"unreadable"};
  return ValidateResults(*r, nullptr, nullptr, warnings);
}

TEST(ResultsTest, ReadsBoxesAndRoundTrips) {
  std::vector<std::string> warnings;
  const std::string path = Write("ok.json", File(kBox));
  ASSERT_OK_AND_ASSIGN(Results r, ReadResults(path, &warnings));
  EXPECT_FALSE(r.tracking);
  EXPECT_EQ(r.source, path);
  ASSERT_EQ(r.samples, std::vector<std::string>{"S"});
  const ResultBox& b = r.boxes.at("S")[0];
  EXPECT_EQ(b.translation[0], 1.5);
  EXPECT_EQ(b.translation[1], -2.0);  // integers are numbers too
  EXPECT_EQ(b.size_wlh[1], 4.6);
  EXPECT_EQ(b.velocity[0], 3.25);
  EXPECT_EQ(b.name, "car");
  EXPECT_EQ(b.score, 0.8);
  EXPECT_THAT(ValidateResults(r, nullptr, nullptr, &warnings), IsEmpty());
  EXPECT_THAT(warnings, IsEmpty());

  // The text: the devkit's layout, compact, keys in EvalBox.serialize()'s order; the same as
  // nlohmann's dump of the whole tree.
  const Json tree = {{"meta", Json::parse(r.meta_json)},
                     {"results",
                      {{"S",
                        {{{"sample_token", b.sample_token},
                          {"translation", b.translation},
                          {"size", b.size_wlh},
                          {"rotation", b.rotation},
                          {"velocity", b.velocity},
                          {"detection_name", b.name},
                          {"detection_score", b.score},
                          {"attribute_name", b.attribute_name}}}}}}};
  ASSERT_OK_AND_ASSIGN(const std::string expected, DumpJson(tree, -1));
  EXPECT_THAT(ResultsToJson(r), IsOkAndHolds(expected));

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

// bevel's extra "velocity_covariance" (the refiner's uncertainty): read, written back after the
// devkit's keys, and refused unless it is a positive definite [xx, xy, yy].
TEST(ResultsTest, VelocityCovarianceRoundTripsAndMustBePositiveDefinite) {
  const std::string with =
      Box(R"("tracking_score": 0.8})",
          R"("tracking_score": 0.8, "velocity_covariance": [0.25, -0.1, 0.5]})", kTrackBox);
  ASSERT_OK_AND_ASSIGN(Results r, ReadResults(Write("cov.json", File(with))));
  ASSERT_TRUE(r.boxes.at("S")[0].velocity_covariance.has_value());
  EXPECT_EQ(*r.boxes.at("S")[0].velocity_covariance, (std::array<double, 3>{0.25, -0.1, 0.5}));
  EXPECT_THAT(ValidateResults(r, nullptr), IsEmpty());
  ASSERT_OK_AND_ASSIGN(const std::string text, ResultsToJson(r));
  EXPECT_THAT(text, HasSubstr(R"("attribute_name":"","velocity_covariance":[0.25,-0.1,0.5]})"));
  const std::string again = Write("cov_again.json", text);
  ASSERT_OK_AND_ASSIGN(Results back, ReadResults(again));
  EXPECT_EQ(back.boxes.at("S")[0].velocity_covariance, r.boxes.at("S")[0].velocity_covariance);
  // Without it, none is written.
  ASSERT_OK_AND_ASSIGN(Results plain, ReadResults(Write("plain.json", File(kTrackBox))));
  EXPECT_FALSE(plain.boxes.at("S")[0].velocity_covariance.has_value());
  EXPECT_THAT(ResultsToJson(plain), IsOkAndHolds(::testing::Not(HasSubstr("covariance"))));
  for (const char* bad : {"[0.25, 1, 0.5]", "[-1, 0, 1]", "[1, 0, 0]", "[1, 0]", "[1, 0, \"x\"]"}) {
    const std::string box =
        Box(R"("tracking_score": 0.8})",
            absl::StrCat(R"("tracking_score": 0.8, "velocity_covariance": )", bad, "}"), kTrackBox);
    EXPECT_THAT(ReadResults(Write("bad_cov.json", File(box))).status(),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         AllOf(HasSubstr("bad_cov.json"), HasSubstr("velocity_covariance"))))
        << bad;
  }
}

TEST(ResultsTest, ValidTrackingFileHasNoProblemsNorWarnings) {
  std::vector<std::string> warnings;
  ASSERT_OK_AND_ASSIGN(Results r, ReadResults(Write("track.json", File(kTrackBox)), &warnings));
  EXPECT_TRUE(r.tracking);
  EXPECT_EQ(r.boxes.at("S")[0].tracking_id, "7");
  EXPECT_EQ(r.boxes.at("S")[0].name, "car");
  EXPECT_THAT(ValidateResults(r, nullptr, nullptr, &warnings), IsEmpty());
  EXPECT_THAT(warnings, IsEmpty());

  const std::string again_path = absl::StrCat(std::getenv("TEST_TMPDIR"), "/track_again.json");
  ASSERT_OK(WriteResults(again_path, r));
  ASSERT_OK_AND_ASSIGN(Results again, ReadResults(again_path));
  EXPECT_TRUE(again.tracking);
  EXPECT_EQ(again.boxes.at("S")[0].tracking_id, "7");
  EXPECT_EQ(again.boxes.at("S")[0].score, 0.8);
}

TEST(ResultsTest, StructuralErrorsNameFileSampleBoxAndField) {
  EXPECT_THAT(ReadResults("/nonexistent/results.json").status(),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("results.json")));
  EXPECT_THAT(ReadError("size.json", Box("[1.9, 4.6, 1.7]", "[1.9, 4.6]")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("size.json: "),
                             HasSubstr("results[\"S\"][1].size: has 2 numbers, expected 3"))));
  EXPECT_THAT(ReadError("vel.json", Box("\"velocity\"", "\"speed\"")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1].velocity: missing")));
}

TEST(ResultsTest, StringWhereANumberIsExpected) {
  EXPECT_THAT(ReadError("score.json", Box("0.8", "\"high\"")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("score.json: "),
                             HasSubstr("results[\"S\"][1].detection_score: the string \"high\" "
                                       "is not a number"))));
  EXPECT_THAT(ReadError("translation.json", Box("[1.5, -2, 0.9]", "[1.5, \"-2\", 0.9]")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1].translation[1]: the string \"-2\" is not a "
                                 "number")));
  // null is no number either: only a bare NaN in a velocity is read as NaN.
  EXPECT_THAT(ReadError("null.json", Box("[3.25, -0.5]", "[3.25, null]")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1].velocity[1]: null is not a number")));
}

TEST(ResultsTest, NumberOutOfRangeIsLocated) {
  const absl::Status status = ReadError("inf.json", Box("-0.5", "1e400"));
  EXPECT_THAT(status, StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("inf.json: "),
                                     HasSubstr("results[\"S\"][1].velocity[1]: 1e400 is out of "
                                               "range of a double"),
                                     HasSubstr("(line 5, column 54)"))));
  EXPECT_THAT(ReadError("big.json", Box("[1.9, 4.6, 1.7]", "[1.9, -4e999, 1.7]")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1].size[1]: -4e999 is out of range")));
  // Underflow is 0, as in Python.
  ASSERT_OK_AND_ASSIGN(Results r, ReadResults(Write("tiny.json", File(Box("3.25", "1e-400")))));
  EXPECT_EQ(r.boxes.at("S")[0].velocity[0], 0.0);
}

TEST(ResultsTest, InfinityIsRefused) {
  EXPECT_THAT(ReadError("infinity.json", Box("3.25", "Infinity")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("infinity.json: "),
                             HasSubstr("results[\"S\"][1].velocity[0]: Infinity is not JSON"))));
  EXPECT_THAT(ReadError("minus_infinity.json", Box("0.9]", "-Infinity]")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1].translation[2]: -Infinity is not JSON")));
}

TEST(ResultsTest, NanVelocityIsReadWithAWarning) {
  std::vector<std::string> warnings;
  // A NaN in a string is no NaN token, and stays as it is.
  const std::string meta = absl::StrReplaceAll(kMeta, {{"}", R"(, "note": "NaN [NaN]"})"}});
  const std::string path =
      Write("nan.json", File(absl::StrCat(kBox, ",", Box("[3.25, -0.5]", "[NaN,NaN]")), meta));
  ASSERT_OK_AND_ASSIGN(Results r, ReadResults(path, &warnings));
  const ResultBox& b = r.boxes.at("S")[1];
  EXPECT_TRUE(std::isnan(b.velocity[0]));
  EXPECT_TRUE(std::isnan(b.velocity[1]));
  EXPECT_EQ(r.boxes.at("S")[0].velocity[0], 3.25);
  EXPECT_EQ(b.attribute_name, "vehicle.moving");
  EXPECT_THAT(r.meta_json, HasSubstr("\"NaN [NaN]\""));
  ASSERT_THAT(warnings, SizeIs(2));
  EXPECT_THAT(warnings[0], AllOf(HasSubstr("nan.json: "),
                                 HasSubstr("results[\"S\"][1].velocity[0]"), HasSubstr("NaN")));
  EXPECT_THAT(warnings[1], HasSubstr("results[\"S\"][1].velocity[1]"));
  // A warning, not a problem.
  EXPECT_THAT(ValidateResults(r, nullptr), IsEmpty());
  // The writer writes it as the devkit's json module does, a bare NaN, and it reads back.
  ASSERT_OK_AND_ASSIGN(const std::string text, ResultsToJson(r));
  EXPECT_THAT(text, HasSubstr("\"velocity\":[NaN,NaN],"));
  const std::string again_path = Write("nan_again.json", text);
  ASSERT_OK_AND_ASSIGN(Results again, ReadResults(again_path));
  EXPECT_TRUE(std::isnan(again.boxes.at("S")[1].velocity[0]));
  EXPECT_TRUE(std::isnan(again.boxes.at("S")[1].velocity[1]));
  EXPECT_EQ(again.boxes.at("S")[0].velocity, r.boxes.at("S")[0].velocity);
  EXPECT_EQ(again.boxes.at("S")[1].translation, b.translation);
  ASSERT_OK_AND_ASSIGN(const std::string text_again, ResultsToJson(again));
  EXPECT_EQ(text_again, text);
  // An infinite velocity, or a NaN anywhere else, the writer refuses, naming where.
  Results inf = r;
  inf.boxes.at("S")[1].velocity[1] = std::numeric_limits<double>::infinity();
  EXPECT_THAT(ResultsToJson(inf).status(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1].velocity[1] is not finite")));
  Results nan_box = r;
  nan_box.boxes.at("S")[1].translation[2] = std::nan("");
  EXPECT_THAT(ResultsToJson(nan_box).status(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1].translation[2] is not finite")));
  // Only a velocity may be NaN, as in the devkit.
  EXPECT_THAT(ReadError("nan_size.json", Box("1.7]", "NaN]")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("nan_size.json: "),
                             HasSubstr("results[\"S\"][1].size[2]: NaN is not JSON"))));
  EXPECT_THAT(ReadError("nan_score.json", Box("0.8", "NaN")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1].detection_score: NaN is not JSON")));
}

TEST(ResultsTest, ManyNanWarningsAreCounted) {
  std::string boxes;
  for (int i = 0; i < kMaxWarningsOfAKind + 5; ++i) {
    absl::StrAppend(&boxes, i ? "," : "", Box("[3.25, -0.5]", "[NaN, 1]"));
  }
  std::vector<std::string> warnings;
  ASSERT_OK(ReadResults(Write("nans.json", File(boxes)), &warnings).status());
  ASSERT_THAT(warnings, SizeIs(kMaxWarningsOfAKind + 1));
  EXPECT_THAT(warnings.back(), HasSubstr("5 more warnings"));
}

TEST(ResultsTest, OtherMalformedJsonIsLocated) {
  EXPECT_THAT(ReadResults(Write("bad.json", "{\"meta\": {}, \"results\": {")).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("bad.json: ")));
  EXPECT_THAT(ReadError("comma.json", Box("\"size\"", "\"size\": [1, 2, 3],,\"x\"")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1]: expected a \"key\"")));
  EXPECT_THAT(ReadError("zero.json", Box("1.5,", "01.5,")),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("results[\"S\"][1].translation[0]: 01.5 is not a JSON number")));
  // Integers beyond 64 bits are JSON, and numbers to Python: read as doubles.
  ASSERT_OK_AND_ASSIGN(
      Results r,
      ReadResults(Write("bigint.json", File(Box("1.5,", "123456789012345678901234567890,")))));
  EXPECT_EQ(r.boxes.at("S")[0].translation[0], 1.2345678901234568e29);
}

TEST(ResultsTest, MissingTrackingId) {
  const std::string no_id = Box("\"tracking_id\": \"7\", ", "", kTrackBox);
  EXPECT_THAT(ReadResults(Write("no_id.json", File(absl::StrCat(kTrackBox, ",", no_id)))).status(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("no_id.json: "),
                             HasSubstr("results[\"S\"][1].tracking_id: missing"))));
  // An integer id, which the devkit takes, is read as its text with a warning.
  std::vector<std::string> warnings;
  ASSERT_OK_AND_ASSIGN(
      Results r, ReadResults(Write("int_id.json", File(Box("\"7\"", "7", kTrackBox))), &warnings));
  EXPECT_EQ(r.boxes.at("S")[0].tracking_id, "7");
  ASSERT_THAT(warnings, SizeIs(1));
  EXPECT_THAT(warnings[0], HasSubstr("results[\"S\"][0].tracking_id: the integer 7"));
}

TEST(ResultsTest, UnknownDetectionName) {
  const auto problems =
      Problems("class.json", absl::StrCat(kBox, ",", Box("\"car\"", "\"spaceship\"")));
  ASSERT_THAT(problems, SizeIs(1));
  EXPECT_THAT(problems[0],
              AllOf(HasSubstr("class.json: "),
                    HasSubstr("results[\"S\"][1].detection_name: \"spaceship\" is not one of the "
                              "10 detection classes")));
}

TEST(ResultsTest, OneTrackHasOneBoxPerSample) {
  // Box 2 repeats box 0's id in the same class: refused, naming both (refine_tracks and
  // results_check both run this check, so they agree).
  const std::string moved = Box("[1.5, -2, 0.9]", "[9, 4, 0.9]", kTrackBox);
  const std::string truck = Box("\"car\"", "\"truck\"", kTrackBox);
  const auto problems = Problems(
      "dup_id.json", absl::StrCat(kTrackBox, ",", Box("\"7\"", "\"8\"", kTrackBox), ",", moved));
  ASSERT_THAT(problems, SizeIs(1));
  EXPECT_THAT(problems[0],
              AllOf(HasSubstr("dup_id.json: "), HasSubstr("results[\"S\"][2].tracking_id: '7'"),
                    HasSubstr("also box 0's"), HasSubstr("car")));
  // The same id in another class is another track, as the devkit evaluates each class alone.
  EXPECT_THAT(Problems("id_two_classes.json", absl::StrCat(kTrackBox, ",", truck)), IsEmpty());
}

TEST(ResultsTest, UnknownTrackingName) {
  // A detection class that is no tracking class.
  const auto problems = Problems(
      "track_class.json", absl::StrCat(kTrackBox, ",", Box("\"car\"", "\"barrier\"", kTrackBox)));
  ASSERT_THAT(problems, SizeIs(1));
  EXPECT_THAT(problems[0],
              AllOf(HasSubstr("track_class.json: "),
                    HasSubstr("results[\"S\"][1].tracking_name: \"barrier\" is not one of the 7 "
                              "tracking classes")));
}

TEST(ResultsTest, UnknownAttributeName) {
  std::vector<std::string> warnings;
  const auto problems = Problems(
      "attr.json", absl::StrCat(kBox, ",", Box("vehicle.moving", "vehicle.flying")), &warnings);
  ASSERT_THAT(problems, SizeIs(1));
  EXPECT_THAT(problems[0],
              AllOf(HasSubstr("attr.json: "),
                    HasSubstr("results[\"S\"][1].attribute_name: \"vehicle.flying\" is not")));
  EXPECT_THAT(warnings, IsEmpty());
}

TEST(ResultsTest, AttributeNotOfTheClassIsAWarning) {
  // DetectionBox takes any of the eight attributes, or "", for any class; the evaluation counts
  // another class's attribute wrong, and ignores the attributes of barriers and cones.
  std::vector<std::string> warnings;
  const std::string pedestrian_car = Box("vehicle.moving", "pedestrian.moving");
  const std::string empty_car = Box("vehicle.moving", "");
  const std::string moving_cone = Box("\"car\"", "\"traffic_cone\"");  // still vehicle.moving
  const std::string plain_cone = Box("vehicle.moving", "", moving_cone);
  const auto problems = Problems(
      "class_attr.json",
      absl::StrCat(kBox, ",", pedestrian_car, ",", empty_car, ",", moving_cone, ",", plain_cone),
      &warnings);
  EXPECT_THAT(problems, IsEmpty());
  ASSERT_THAT(warnings, SizeIs(3));
  EXPECT_THAT(
      warnings[0],
      AllOf(HasSubstr("class_attr.json: "),
            HasSubstr("results[\"S\"][1].attribute_name: \"pedestrian.moving\" for a car")));
  EXPECT_THAT(warnings[1], HasSubstr("results[\"S\"][2].attribute_name: \"\" for a car"));
  EXPECT_THAT(warnings[2],
              HasSubstr("results[\"S\"][3].attribute_name: \"vehicle.moving\" for a traffic_cone"));
}

TEST(ResultsTest, ZeroRotation) {
  const auto problems =
      Problems("zero_rot.json", absl::StrCat(kBox, ",", Box("[1, 0, 0, 0]", "[0, 0, 0, 0]")));
  ASSERT_THAT(problems, SizeIs(1));
  EXPECT_THAT(problems[0], AllOf(HasSubstr("zero_rot.json: "),
                                 HasSubstr("results[\"S\"][1].rotation: [0, 0, 0, 0] is no "
                                           "rotation")));
}

TEST(ResultsTest, NonUnitRotation) {
  const auto problems =
      Problems("rot.json", absl::StrCat(kBox, ",", Box("[1, 0, 0, 0]", "[1, 0, 0, 0.1]"), ",",
                                        Box("[1, 0, 0, 0]", "[0.9999, 0, 0, 0.0001]")));
  ASSERT_THAT(problems, SizeIs(1));  // the last is within 1e-3 of a unit
  EXPECT_THAT(problems[0], AllOf(HasSubstr("rot.json: "), HasSubstr("results[\"S\"][1].rotation: "),
                                 HasSubstr("has norm 1.00499"), HasSubstr("unit quaternion")));
}

TEST(ResultsTest, SizeZeroAndNegative) {
  const auto problems =
      Problems("size0.json", absl::StrCat(kBox, ",", Box("[1.9, 4.6, 1.7]", "[1.9, 0, -1.7]")));
  EXPECT_THAT(problems, ElementsAre(AllOf(HasSubstr("size0.json: "),
                                          HasSubstr("results[\"S\"][1].size[1]: 0 is not > 0")),
                                    HasSubstr("results[\"S\"][1].size[2]: -1.7 is not > 0")));
}

TEST(ResultsTest, TooManyBoxesInASample) {
  std::string many;
  for (int i = 0; i < 501; ++i) absl::StrAppend(&many, i ? "," : "", kBox);
  const auto problems = Problems("many.json", many);
  ASSERT_THAT(problems, SizeIs(1));
  EXPECT_THAT(problems[0],
              AllOf(HasSubstr("many.json: "), HasSubstr("results[\"S\"]: 501 boxes, at most 500")));
  std::string five_hundred;
  for (int i = 0; i < 500; ++i) absl::StrAppend(&five_hundred, i ? "," : "", kBox);
  EXPECT_THAT(Problems("500.json", five_hundred), IsEmpty());
}

TEST(ResultsTest, MissingMetaField) {
  const std::string no_radar = absl::StrReplaceAll(kMeta, {{R"("use_radar": false,)", ""}});
  auto problems = Problems("meta.json", kBox, nullptr, no_radar);
  ASSERT_THAT(problems, SizeIs(1));
  EXPECT_THAT(problems[0], AllOf(HasSubstr("meta.json: "), HasSubstr("meta.use_radar: missing")));
  const std::string text_map =
      absl::StrReplaceAll(kMeta, {{R"("use_map": false)", R"("use_map": "no")"}});
  problems = Problems("meta_map.json", kBox, nullptr, text_map);
  ASSERT_THAT(problems, SizeIs(1));
  EXPECT_THAT(problems[0], HasSubstr("meta.use_map: \"no\" is not a boolean"));
  // No meta at all: the devkit's loader fails on it too.
  EXPECT_THAT(ReadResults(Write("no_meta.json", R"({"results": {}})")).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no \"meta\" object")));
}

TEST(ResultsTest, SamplesAgainstExpected) {
  const std::vector<std::string> expected = {"S", "T"};
  ASSERT_OK_AND_ASSIGN(Results r, ReadResults(Write("ok2.json", File(kBox))));
  const auto problems = ValidateResults(r, nullptr, &expected);
  ASSERT_THAT(problems, SizeIs(1));
  EXPECT_THAT(problems[0], HasSubstr("sample T is missing"));
}

}  // namespace
}  // namespace bevel::nuscenes
