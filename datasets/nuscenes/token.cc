#include "datasets/nuscenes/token.h"

#include <array>

#include <algorithm>
#include <cstdio>
#include <cstdlib>

#include "absl/strings/str_cat.h"

namespace bevel::nuscenes {
namespace {

// Hex digit values, 0xff for anything else: a table keeps the 6 M tokens of trainval cheap.
constexpr std::array<uint8_t, 256> kHex = [] {
  std::array<uint8_t, 256> t{};
  for (auto& v : t) v = 0xff;
  for (int c = '0'; c <= '9'; ++c) t[c] = static_cast<uint8_t>(c - '0');
  for (int c = 'a'; c <= 'f'; ++c) t[c] = static_cast<uint8_t>(c - 'a' + 10);
  for (int c = 'A'; c <= 'F'; ++c) t[c] = static_cast<uint8_t>(c - 'A' + 10);
  return t;
}();

int HexValue(char c) {
  const uint8_t v = kHex[static_cast<unsigned char>(c)];
  return v == 0xff ? -1 : v;
}

}  // namespace

absl::StatusOr<Token> Token::Parse(absl::string_view text) {
  if (text.empty()) return Token();
  if (text.size() <= 18 &&
      std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    Token token;
    token.kind_ = Kind::kDecimal;
    for (char c : text) token.lo_ = token.lo_ * 10 + static_cast<uint64_t>(c - '0');
    // Leading zeros would not print back the same.
    token.hi_ = text.size();
    return token;
  }
  if (text.size() != 32) {
    return absl::InvalidArgumentError(
        absl::StrCat("token '", text, "' has ", text.size(), " characters, not 32"));
  }
  uint64_t halves[2] = {0, 0};
  uint8_t bad = 0;
  for (int h = 0; h < 2; ++h) {
    uint64_t x = 0;
    for (int i = 16 * h; i < 16 * h + 16; ++i) {
      const uint8_t v = kHex[static_cast<unsigned char>(text[i])];
      bad |= v;
      x = (x << 4) | (v & 0xf);
    }
    halves[h] = x;
  }
  if (bad & 0xf0) {
    for (int i = 0; i < 32; ++i) {
      if (HexValue(text[i]) < 0) {
        return absl::InvalidArgumentError(
            absl::StrCat("token '", text, "' has a non-hex character at ", i));
      }
    }
  }
  return Token(halves[0], halves[1]);
}

Token Token::FromStringOrDie(absl::string_view text) {
  absl::StatusOr<Token> token = Parse(text);
  if (!token.ok()) {
    std::fprintf(stderr, "%s\n", token.status().ToString().c_str());
    std::abort();
  }
  return *token;
}

std::string Token::ToString() const {
  if (kind_ == Kind::kNull) return "";
  if (kind_ == Kind::kDecimal) {
    std::string digits = std::to_string(lo_);
    return std::string(hi_ - std::min<uint64_t>(hi_, digits.size()), '0') + digits;
  }
  char buffer[33];
  std::snprintf(buffer, sizeof(buffer), "%016llx%016llx", static_cast<unsigned long long>(hi_),
                static_cast<unsigned long long>(lo_));
  return std::string(buffer, 32);
}

}  // namespace bevel::nuscenes
