#include "datasets/nuscenes/token.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>

#include "absl/strings/str_cat.h"

namespace bevel::nuscenes {
namespace {

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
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
  for (int i = 0; i < 32; ++i) {
    const int v = HexValue(text[i]);
    if (v < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("token '", text, "' has a non-hex character at ", i));
    }
    halves[i / 16] = (halves[i / 16] << 4) | static_cast<uint64_t>(v);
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
