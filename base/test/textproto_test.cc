#include "base/textproto.h"

#include <cstdlib>
#include <string>

#include "base/file.h"
#include "base/status_matchers.h"
#include "base/test/test_config.pb.h"
#include "gtest/gtest.h"

namespace bevel {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

std::string TempPath(const std::string& name) {
  return std::string(std::getenv("TEST_TMPDIR")) + "/" + name;
}

TEST(TextprotoTest, ParsesKnownFieldsAndKeepsDefaults) {
  test::TestConfig config;
  ASSERT_OK(
      ParseTextProto("name: 'demo'\ncameras: 'CAM_FRONT'\ncameras: 'CAM_BACK'", "inline", &config));
  EXPECT_EQ(config.name(), "demo");
  EXPECT_EQ(config.num_frames(), 4);  // default from the schema
  ASSERT_EQ(config.cameras_size(), 2);
  EXPECT_EQ(config.cameras(1), "CAM_BACK");
  EXPECT_DOUBLE_EQ(config.inner().cell_size_m(), 0.2);
}

TEST(TextprotoTest, UnknownFieldNamesFileLineAndField) {
  const std::string path = TempPath("unknown.textproto");
  ASSERT_OK(WriteFileAtomically(path, "name: 'x'\ninner {\n  cell_size: 0.1\n}\n"));
  test::TestConfig config;
  EXPECT_THAT(LoadTextProto(path, &config),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr(path + ":3:"), HasSubstr("cell_size"))));
}

TEST(TextprotoTest, BadValueNamesLineAndField) {
  test::TestConfig config;
  EXPECT_THAT(ParseTextProto("num_frames: 4\nnum_frames: 'four'\n", "cfg.textproto", &config),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("cfg.textproto:2:"), HasSubstr("num_frames"))));
  EXPECT_THAT(ParseTextProto("inner { cell_size_m: 1e999999x }", "cfg.textproto", &config),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("cfg.textproto:1:")));
}

TEST(TextprotoTest, MissingFileIsNotFound) {
  test::TestConfig config;
  EXPECT_THAT(LoadTextProto(TempPath("absent.textproto"), &config),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("absent.textproto")));
}

TEST(TextprotoTest, WrittenConfigNamesSchemaAndReadsBack) {
  test::TestConfig config;
  config.set_name("round trip");
  config.set_num_frames(6);
  config.mutable_inner()->set_cell_size_m(0.25);
  const std::string path = TempPath("resolved.textproto");
  ASSERT_OK(WriteTextProto(path, config));
  ASSERT_OK_AND_ASSIGN(std::string text, ReadFileToString(path));
  EXPECT_THAT(text, HasSubstr("# proto-message: bevel.test.TestConfig"));
  test::TestConfig back;
  ASSERT_OK(LoadTextProto(path, &back));
  EXPECT_EQ(back.SerializeAsString(), config.SerializeAsString());
}

TEST(TextProtoTest, CheckFiniteNamesTheFirstNonFiniteField) {
  test::TestConfig config;
  ASSERT_OK(ParseTextProto("inner { cell_size_m: inf }", "c.textproto", &config));
  EXPECT_THAT(CheckFinite(config, "c.textproto"),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("c.textproto"), HasSubstr("inner.cell_size_m = inf"))));
  ASSERT_OK(ParseTextProto("inner { cell_size_m: nan }", "d.textproto", &config));
  EXPECT_THAT(CheckFinite(config, "d.textproto"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("inner.cell_size_m = nan")));
  ASSERT_OK(ParseTextProto("inner { cell_size_m: 0.5 }", "e.textproto", &config));
  EXPECT_OK(CheckFinite(config, "e.textproto"));
}

}  // namespace
}  // namespace bevel
