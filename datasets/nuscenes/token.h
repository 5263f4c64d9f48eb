// nuScenes tokens: 32 lowercase hexadecimal characters, held as 128 bits (a quarter of the
// memory of a std::string, and hashable in one step). The empty string, used for missing
// prev/next links, is the null token. The visibility table's tokens are short decimal numbers
// ("1".."4"); those are kept as numbers and print back as they were. The devkit takes any
// string as a token, and nuScenes-format data from elsewhere uses other forms (Lyft Level 5's
// 64 hex digits, converters' UUIDs or names): every other string is a text token, interned
// once per process, and prints back exactly.
#ifndef BEVEL_DATASETS_NUSCENES_TOKEN_H_
#define BEVEL_DATASETS_NUSCENES_TOKEN_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace bevel::nuscenes {

class Token {
 public:
  Token() = default;
  Token(uint64_t hi, uint64_t lo) : hi_(hi), lo_(lo), kind_(Kind::kHex) {}

  // "" gives the null token; 32 lowercase hex digits a hex token; 1 to 18 decimal digits a
  // short numeric token; any other string a text token (never an error: the status is kept
  // for callers).
  static absl::StatusOr<Token> Parse(absl::string_view text);
  // The fast path for the usual token: exactly 32 lowercase hex digits at `digits` (no
  // terminator needed). False, leaving *out alone, for anything else.
  static bool ParseHex32(const char* digits, Token* out);
  // For literals in tests and tools; dies on a malformed token.
  static Token FromStringOrDie(absl::string_view text);

  bool is_null() const { return kind_ == Kind::kNull; }
  // The token as it was parsed ("" for the null token).
  std::string ToString() const;

  uint64_t hi() const { return hi_; }
  uint64_t lo() const { return lo_; }

  friend bool operator==(const Token& a, const Token& b) {
    return a.hi_ == b.hi_ && a.lo_ == b.lo_ && a.kind_ == b.kind_;
  }
  friend bool operator!=(const Token& a, const Token& b) { return !(a == b); }
  // Text tokens order by their text (their ids depend on the order threads met them).
  friend bool operator<(const Token& a, const Token& b) {
    if (a.kind_ != b.kind_) return a.kind_ < b.kind_;
    if (a.kind_ == Kind::kText) return TextLess(a.hi_, b.hi_);
    return a.hi_ != b.hi_ ? a.hi_ < b.hi_ : a.lo_ < b.lo_;
  }
  template <typename H>
  friend H AbslHashValue(H h, const Token& t) {
    return H::combine(std::move(h), t.hi_, t.lo_, static_cast<uint8_t>(t.kind_));
  }

 private:
  enum class Kind : uint8_t { kNull, kHex, kDecimal, kText };
  static bool TextLess(uint64_t a, uint64_t b);
  uint64_t hi_ = 0;
  uint64_t lo_ = 0;
  Kind kind_ = Kind::kNull;
};

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_TOKEN_H_
