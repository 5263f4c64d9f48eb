#include "datasets/nuscenes/token.h"

#include <cctype>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "base/status_matchers.h"
#include "gtest/gtest.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

TEST(TokenTest, HexRoundTripAndNull) {
  ASSERT_OK_AND_ASSIGN(Token t, Token::Parse("ca9a282c9e77460f8360f564131a8af5"));
  EXPECT_EQ(t.ToString(), "ca9a282c9e77460f8360f564131a8af5");
  EXPECT_EQ(t.hi(), 0xca9a282c9e77460full);
  EXPECT_EQ(t.lo(), 0x8360f564131a8af5ull);
  // The devkit compares tokens as strings: an upper-case token is another token, kept as text.
  ASSERT_OK_AND_ASSIGN(Token upper, Token::Parse("CA9A282C9E77460F8360F564131A8AF5"));
  EXPECT_NE(upper, t);
  EXPECT_EQ(upper.ToString(), "CA9A282C9E77460F8360F564131A8AF5");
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

TEST(TokenTest, EveryOtherStringIsATokenKeptExactly) {
  // Lyft Level 5's 64 hex digits, a converter's UUID, a name, a short hex string, a 32-character
  // string with one non-hex character: each parses, prints back as it was, equals itself parsed
  // again and differs from the others.
  const std::vector<std::string> texts = {
      "2f6ef7a2e5bb4b7c9e6c1a9b0c7d3e8f5a4b3c2d1e0f9a8b7c6d5e4f3a2b1c0d",
      "123e4567-e89b-12d3-a456-426614174000",
      "scene_0001/LIDAR_TOP/sample 7",
      "ca9a282c",
      "za9a282c9e77460f8360f564131a8af5",
      "ünïcødé token",
  };
  std::vector<Token> tokens;
  for (const std::string& text : texts) {
    ASSERT_OK_AND_ASSIGN(Token t, Token::Parse(text));
    EXPECT_FALSE(t.is_null());
    EXPECT_EQ(t.ToString(), text);
    ASSERT_OK_AND_ASSIGN(Token again, Token::Parse(text));
    EXPECT_EQ(again, t);
    for (const Token& other : tokens) EXPECT_NE(other, t) << text;
    tokens.push_back(t);
  }
  // Text tokens order by their text, whatever order they were first met in.
  ASSERT_OK_AND_ASSIGN(Token b, Token::Parse("zz-b"));
  ASSERT_OK_AND_ASSIGN(Token a, Token::Parse("zz-a"));
  EXPECT_TRUE(a < b);
  EXPECT_FALSE(b < a);
  // Hashes tell them apart.
  absl::flat_hash_set<Token> set(tokens.begin(), tokens.end());
  EXPECT_EQ(set.size(), tokens.size());
}

TEST(TokenTest, HashesDistinguishTokens) {
  absl::flat_hash_set<Token> set;
  for (uint64_t i = 0; i < 1000; ++i) set.insert(Token(i, i * 7));
  EXPECT_EQ(set.size(), 1000u);
  EXPECT_TRUE(set.contains(Token(5, 35)));
  EXPECT_FALSE(set.contains(Token(5, 36)));
}

TEST(TokenTest, Hex32FastPathAgreesWithStrtoullForEveryByte) {
  // Every byte value at every position: only lower-case hex digits pass, and the value is
  // strtoull's.
  const std::string base = "0123456789abcdef0123456789abcdef";
  for (int position = 0; position < 32; ++position) {
    for (int byte = 0; byte < 256; ++byte) {
      std::string text = base;
      text[position] = static_cast<char>(byte);
      Token token;
      const bool ok = Token::ParseHex32(text.data(), &token);
      // Lower-case hex digits only; 'A'..'F' make another string.
      ASSERT_EQ(ok, std::isdigit(byte) != 0 || (byte >= 'a' && byte <= 'f'))
          << position << " " << byte;
      if (!ok) {
        // Another string: a text token, exactly as it was.
        ASSERT_OK_AND_ASSIGN(Token text_token, Token::Parse(text));
        EXPECT_EQ(text_token.ToString(), text);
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
