#include "tools/base/file.h"

#include <sys/stat.h>

#include <cstdlib>
#include <string>

#include "gtest/gtest.h"
#include "tools/base/status_matchers.h"

namespace bevel {
namespace {

using ::bevel::testing::IsOkAndHolds;
using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

std::string TempDir() { return std::getenv("TEST_TMPDIR"); }

TEST(FileTest, AtomicWriteCreatesParentsAndReplaces) {
  const std::string path = TempDir() + "/a/b/c.txt";
  ASSERT_OK(WriteFileAtomically(path, "first"));
  EXPECT_THAT(ReadFileToString(path), IsOkAndHolds(std::string("first")));
  ASSERT_OK(WriteFileAtomically(path, std::string("sec\0ond", 7)));
  EXPECT_THAT(ReadFileToString(path), IsOkAndHolds(std::string("sec\0ond", 7)));
  // No temporary file is left behind.
  EXPECT_FALSE(FileExists(path + ".tmp." + std::to_string(::getpid())));
}

TEST(FileTest, ReadErrorsNameThePath) {
  EXPECT_THAT(ReadFileToString(TempDir() + "/missing.json"),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("missing.json")));
  EXPECT_THAT(ReadFileToString(TempDir()),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("directory")));
}

TEST(FileTest, WriteIntoUnwritablePlaceFails) {
  const std::string blocker = TempDir() + "/blocker";
  ASSERT_OK(WriteFileAtomically(blocker, "a file, not a directory"));
  EXPECT_FALSE(WriteFileAtomically(blocker + "/x.txt", "nope").ok());
}

}  // namespace
}  // namespace bevel
