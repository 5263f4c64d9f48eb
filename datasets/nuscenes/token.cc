#include "datasets/nuscenes/token.h"

#include <array>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <cstdio>
#include <cstdlib>

#include <mutex>
#include <string>
#include <vector>

#include "absl/container/node_hash_map.h"
#include "absl/strings/str_cat.h"

namespace bevel::nuscenes {
namespace {

// Hex digit values, 0xff for anything else: a table keeps the 6 M tokens of trainval cheap.
constexpr std::array<uint8_t, 256> kHex = [] {
  std::array<uint8_t, 256> t{};
  for (auto& v : t) v = 0xff;
  for (int c = '0'; c <= '9'; ++c) t[c] = static_cast<uint8_t>(c - '0');
  for (int c = 'a'; c <= 'f'; ++c) t[c] = static_cast<uint8_t>(c - 'a' + 10);
  return t;
}();

// 16 hex digits to 64 bits, or false. Trainval holds about 15 M tokens, so this is worth
// doing 16 characters at a time.
bool DecodeHex16(const char* p, uint64_t* out) {
#if defined(__SSE2__)
  const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p));
  // Letters to lower case; digits already have the 0x20 bit. Bytes >= 0x80 compare negative,
  // so they are neither digits nor letters.
  // Lower case only: an upper-case token is another string, kept as text.
  const __m128i lower = v;
  const __m128i digit = _mm_and_si128(_mm_cmpgt_epi8(v, _mm_set1_epi8('0' - 1)),
                                      _mm_cmplt_epi8(v, _mm_set1_epi8('9' + 1)));
  const __m128i letter = _mm_and_si128(_mm_cmpgt_epi8(lower, _mm_set1_epi8('a' - 1)),
                                       _mm_cmplt_epi8(lower, _mm_set1_epi8('f' + 1)));
  if (_mm_movemask_epi8(_mm_or_si128(digit, letter)) != 0xffff) return false;
  const __m128i offset = _mm_or_si128(_mm_and_si128(digit, _mm_set1_epi8('0')),
                                      _mm_andnot_si128(digit, _mm_set1_epi8('a' - 10)));
  const __m128i nibbles = _mm_sub_epi8(lower, offset);
  // Each 16-bit lane holds digits 2k (low byte) and 2k+1: make it one byte, high nibble first.
  const __m128i bytes =
      _mm_or_si128(_mm_slli_epi16(_mm_and_si128(nibbles, _mm_set1_epi16(0x00ff)), 4),
                   _mm_srli_epi16(nibbles, 8));
  const uint64_t packed = static_cast<uint64_t>(_mm_cvtsi128_si64(_mm_packus_epi16(bytes, bytes)));
  *out = __builtin_bswap64(packed);  // the first digit pair is the most significant byte
  return true;
#else
  uint64_t x = 0;
  uint8_t bad = 0;
  for (int i = 0; i < 16; ++i) {
    const uint8_t v = kHex[static_cast<unsigned char>(p[i])];
    bad |= v;
    x = (x << 4) | (v & 0xf);
  }
  if (bad & 0xf0) return false;
  *out = x;
  return true;
#endif
}

// Text tokens, interned: id -> text and text -> id, for the life of the process.
class TextPool {
 public:
  static TextPool& Get() {
    static TextPool* pool = new TextPool;  // never destroyed: tokens outlive static order
    return *pool;
  }
  uint64_t Intern(absl::string_view text) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto [it, fresh] = ids_.try_emplace(std::string(text), texts_.size());
    if (fresh) texts_.push_back(&it->first);
    return it->second;
  }
  std::string Text(uint64_t id) {
    std::lock_guard<std::mutex> lock(mutex_);
    return *texts_[id];
  }
  bool Less(uint64_t a, uint64_t b) {
    std::lock_guard<std::mutex> lock(mutex_);
    return *texts_[a] < *texts_[b];
  }

 private:
  std::mutex mutex_;
  absl::node_hash_map<std::string, uint64_t> ids_;  // nodes: the keys' addresses stay
  std::vector<const std::string*> texts_;
};

}  // namespace

bool Token::TextLess(uint64_t a, uint64_t b) { return TextPool::Get().Less(a, b); }

bool Token::ParseHex32(const char* digits, Token* out) {
  uint64_t hi = 0, lo = 0;
  if (!DecodeHex16(digits, &hi) || !DecodeHex16(digits + 16, &lo)) return false;
  *out = Token(hi, lo);
  return true;
}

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
  Token token;
  if (text.size() == 32 && ParseHex32(text.data(), &token)) return token;
  token.kind_ = Kind::kText;
  token.hi_ = TextPool::Get().Intern(text);
  return token;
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
  if (kind_ == Kind::kText) return TextPool::Get().Text(hi_);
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
