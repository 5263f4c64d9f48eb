#include "base/json.h"

#include <cmath>
#include <limits>
#include <string>

#include "base/file.h"
#include "gtest/gtest.h"
#include "simdjson.h"

namespace bevel {
namespace {

// Parses `text` with simdjson, the independent reader bevel uses everywhere else.
simdjson::dom::element Parse(simdjson::dom::parser& parser, const std::string& text) {
  simdjson::dom::element root;
  const auto error = parser.parse(text).get(root);
  EXPECT_EQ(error, simdjson::SUCCESS) << simdjson::error_message(error) << "\n" << text;
  return root;
}

TEST(Json, NumbersRoundTripExactlyThroughSimdjson) {
  const double values[] = {
      0.1, -1e-300, 1.0 / 3.0, 12345678.901234567, 5e-324, 1.7976931348623157e308};
  Json j = Json::array();
  for (double v : values) j.push_back(v);
  j.push_back(int64_t{1533151603547590});  // a nuScenes timestamp, exact as an integer
  auto text = DumpJson(j, -1);
  ASSERT_TRUE(text.ok());
  simdjson::dom::parser parser;
  simdjson::dom::array array = Parse(parser, *text).get_array();
  size_t i = 0;
  for (simdjson::dom::element e : array) {
    if (i < std::size(values)) {
      EXPECT_EQ(e.get_double().value(), values[i]) << i;
    } else {
      EXPECT_EQ(e.get_int64().value(), 1533151603547590);
    }
    ++i;
  }
  EXPECT_EQ(i, std::size(values) + 1);
}

TEST(Json, KeysKeepInsertionOrder) {
  Json j;
  j["zeta"] = 1;
  j["alpha"] = 2;
  auto text = DumpJson(j, -1);
  ASSERT_TRUE(text.ok());
  EXPECT_EQ(*text, "{\"zeta\":1,\"alpha\":2}");
}

TEST(Json, ControlCharactersQuotesAndBadUtf8StayValidJson) {
  Json j;
  j["s"] = std::string("a\"b\\c\nd\x01\x1f") + "\xff\xfe" + "e";
  auto text = DumpJson(j, 2);
  ASSERT_TRUE(text.ok());
  simdjson::dom::parser parser;
  std::string_view s = Parse(parser, *text)["s"].get_string().value();
  EXPECT_EQ(s.substr(0, 9), std::string_view("a\"b\\c\nd\x01\x1f", 9));
  EXPECT_EQ(s.substr(9),
            "\xEF\xBF\xBD\xEF\xBF\xBD"
            "e");  // each bad byte is U+FFFD
}

TEST(Json, NonFiniteNumbersAreErrorsNamingTheirPointer) {
  Json j;
  j["methods"] = Json::array({Json{{"name", "fd"}, {"mean_mps", 0.5}},
                              Json{{"name", "a/b~c"}, {"mean_mps", std::nan("")}}});
  EXPECT_EQ(FirstNonFinite(j), "/methods/1/mean_mps");
  auto text = DumpJson(j);
  ASSERT_FALSE(text.ok());
  EXPECT_NE(text.status().message().find("/methods/1/mean_mps"), std::string::npos)
      << text.status();
  Json k;
  k["a/b~c"] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(FirstNonFinite(k), "/a~1b~0c");
  EXPECT_EQ(FirstNonFinite(Json(-std::numeric_limits<double>::infinity())), "/");
  EXPECT_EQ(FirstNonFinite(Json{{"x", 1.0}}), "");
}

TEST(Json, FiniteOrNullWritesNullOnPurpose) {
  Json j = Json::array({FiniteOrNull(2.5), FiniteOrNull(std::nan(""))});
  auto text = DumpJson(j, -1);
  ASSERT_TRUE(text.ok());
  EXPECT_EQ(*text, "[2.5,null]");
}

TEST(Json, WriteJsonAtomicallyLeavesNoFileOnError) {
  const std::string path = std::string(std::getenv("TEST_TMPDIR")) + "/bad.json";
  const absl::Status s = WriteJsonAtomically(path, Json{{"v", std::nan("")}});
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find(path), std::string::npos) << s;
  EXPECT_FALSE(FileExists(path));
  ASSERT_TRUE(WriteJsonAtomically(path, Json{{"v", 1}}).ok());
  auto text = ReadFileToString(path);
  ASSERT_TRUE(text.ok());
  EXPECT_EQ(*text, "{\n  \"v\": 1\n}\n");
}

}  // namespace
}  // namespace bevel
