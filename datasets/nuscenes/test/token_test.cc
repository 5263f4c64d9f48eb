#include "datasets/nuscenes/token.h"

#include <cctype>
#include <cstdlib>
#include <string>

#include "absl/container/flat_hash_set.h"
#include "gtest/gtest.h"
#include "tools/base/status_matchers.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

TEST(TokenTest, HexRoundTripAndNull) {
  ASSERT_OK_AND_ASSIGN(Token t, Token::Parse("ca9a282c9e77460f8360f564131a8af5"));
  EXPECT_EQ(t.ToString(), "ca9a282c9e77460f8360f564131a8af5");
  EXPECT_EQ(t.hi(), 0xca9a282c9e77460full);
  EXPECT_EQ(t.lo(), 0x8360f564131a8af5ull);
  ASSERT_OK_AND_ASSIGN(Token upper, Token::Parse("CA9A282C9E77460F8360F564131A8AF5"));
  EXPECT_EQ(upper, t);
  ASSERT_OK_AND_ASSIGN(Token null, Token::Parse(""));
  EXPECT_TRUE(null.is_null());
  EXPECT_EQ(null.ToString(), "");
  EXPECT_NE(null, Token(0, 0));
}

TEST(TokenTest, VisibilityStyleDecimalTokens) {
  ASSERT_OK_AND_ASSIGN(Token four, Token::Parse("4"));
  EXPECT_EQ(four.ToString(), "4");
  ASSERT_OK_AND_ASSIGN(Token padded, Token::Parse("04"));
  EXPECT_EQ(padded.ToString(), "04");
  EXPECT_NE(padded, four);
  ASSERT_OK_AND_ASSIGN(Token hex_four, Token::Parse("00000000000000000000000000000004"));
  EXPECT_NE(hex_four, four);
}

TEST(TokenTest, MalformedTokensAreErrors) {
  EXPECT_THAT(Token::Parse("ca9a282c"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("8 characters")));
  EXPECT_THAT(Token::Parse("za9a282c9e77460f8360f564131a8af5"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("non-hex")));
}

TEST(TokenTest, HashesDistinguishTokens) {
  absl::flat_hash_set<Token> set;
  for (uint64_t i = 0; i < 1000; ++i) set.insert(Token(i, i * 7));
  EXPECT_EQ(set.size(), 1000u);
  EXPECT_TRUE(set.contains(Token(5, 35)));
  EXPECT_FALSE(set.contains(Token(5, 36)));
}

TEST(TokenTest, Hex32FastPathAgreesWithStrtoullForEveryByte) {
  // Every byte value at every position: only hex digits pass, and the value is strtoull's.
  const std::string base = "0123456789abcdefABCDEF0123456789";
  for (int position = 0; position < 32; ++position) {
    for (int byte = 0; byte < 256; ++byte) {
      std::string text = base;
      text[position] = static_cast<char>(byte);
      Token token;
      const bool ok = Token::ParseHex32(text.data(), &token);
      ASSERT_EQ(ok, std::isxdigit(byte) != 0) << position << " " << byte;
      if (!ok) {
        EXPECT_FALSE(Token::Parse(text).ok());
        continue;
      }
      const uint64_t hi = std::strtoull(text.substr(0, 16).c_str(), nullptr, 16);
      const uint64_t lo = std::strtoull(text.substr(16).c_str(), nullptr, 16);
      ASSERT_EQ(token.hi(), hi) << text;
      ASSERT_EQ(token.lo(), lo) << text;
      ASSERT_EQ(*Token::Parse(text), token);
    }
  }
}

}  // namespace
}  // namespace bevel::nuscenes
