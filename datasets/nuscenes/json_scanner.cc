#include "datasets/nuscenes/json_scanner.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <system_error>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/charconv.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "base/status_macros.h"

namespace bevel::nuscenes::json_scanner {

std::string Clip(absl::string_view s, size_t max) {
  if (s.size() <= max) return std::string(s);
  return absl::StrCat(s.substr(0, max), "...");
}

namespace {

class Scanner {
 public:
  explicit Scanner(absl::string_view text) : text_(text) {}

  // The first problem, as "where: what (line L, column C)"; or OK, and then patched() and
  // nan_sites() (in file order, so sorted) are set.
  absl::Status Run() {
    SkipSpace();
    if (pos_ == text_.size()) return Fail(pos_, "the file is empty");
    BEVEL_RETURN_IF_ERROR(Value(0));
    SkipSpace();
    if (pos_ != text_.size()) return Fail(pos_, "text after the end of the JSON value");
    patched_.append(text_.data() + copied_, text_.size() - copied_);
    return absl::OkStatus();
  }
  const std::string& patched() const { return patched_; }
  std::vector<NanSite>& nan_sites() { return nan_sites_; }

 private:
  static constexpr int kMaxDepth = 1024;  // simdjson's default

  struct Step {
    absl::string_view key;  // raw, between the quotes; empty for an array element
    size_t index;           // the element's index, or the member's ordinal in its object
    bool is_key;
  };

  static bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
  static bool IsDigit(char c) { return c >= '0' && c <= '9'; }
  static bool IsDelimiter(char c) {
    return IsSpace(c) || c == ',' || c == ':' || c == '[' || c == ']' || c == '{' || c == '}' ||
           c == '"';
  }

  void SkipSpace() {
    while (pos_ < text_.size() && IsSpace(text_[pos_])) ++pos_;
  }

  // results["S"][3].velocity[1]: the path as ReadResults names fields.
  std::string Path() const {
    std::string out;
    for (size_t i = 0; i < path_.size(); ++i) {
      const Step& s = path_[i];
      if (!s.is_key) {
        absl::StrAppend(&out, "[", s.index, "]");
      } else if (i == 0) {
        absl::StrAppend(&out, s.key);
      } else if (i == 1 && path_[0].key == "results") {
        absl::StrAppend(&out, "[\"", s.key, "\"]");
      } else {
        absl::StrAppend(&out, ".", s.key);
      }
    }
    return out;
  }

  absl::Status Fail(size_t at, absl::string_view what) const {
    at = std::min(at, text_.size());
    size_t line = 1, line_start = 0;
    for (size_t i = 0; i < at; ++i) {
      if (text_[i] == '\n') {
        ++line;
        line_start = i + 1;
      }
    }
    const std::string where = Path();
    return absl::InvalidArgumentError(absl::StrCat(where, where.empty() ? "" : ": ", what,
                                                   " (line ", line, ", column ",
                                                   at - line_start + 1, ")"));
  }

  // Replaces text_[begin, end) by `with` in the copy.
  void Patch(size_t begin, size_t end, absl::string_view with) {
    patched_.append(text_.data() + copied_, begin - copied_);
    patched_.append(with.data(), with.size());
    copied_ = end;
  }

  // Whether the path is results[S][i].velocity[c] in the file's first "results".
  bool AtVelocityComponent() const {
    return path_.size() == 5 && path_[0].is_key && path_[0].key == "results" &&
           path_[0].index == first_results_ && path_[1].is_key && !path_[2].is_key &&
           path_[3].is_key && path_[3].key == "velocity" && !path_[4].is_key;
  }

  absl::Status Value(int depth) {
    if (depth > kMaxDepth) return Fail(pos_, absl::StrCat("nested deeper than ", kMaxDepth));
    SkipSpace();
    if (pos_ == text_.size()) return Fail(pos_, "the text ends where a value is expected");
    const char c = text_[pos_];
    switch (c) {
      case '{':
        return Object(depth);
      case '[':
        return Array(depth);
      case '"': {
        absl::string_view s;
        return String(&s);
      }
      case 't':
        return Literal("true");
      case 'f':
        return Literal("false");
      case 'n':
        return Literal("null");
      default:
        if (c == '-' || IsDigit(c)) return Number();
        return Word();
    }
  }

  absl::Status Object(int depth) {
    ++pos_;  // '{'
    SkipSpace();
    if (pos_ < text_.size() && text_[pos_] == '}') {
      ++pos_;
      return absl::OkStatus();
    }
    for (size_t ordinal = 0;; ++ordinal) {
      SkipSpace();
      if (pos_ == text_.size() || text_[pos_] != '"') {
        return Fail(pos_, "expected a \"key\" string");
      }
      absl::string_view key;
      BEVEL_RETURN_IF_ERROR(String(&key));
      if (depth == 0 && key == "results" && first_results_ == kNoResults) first_results_ = ordinal;
      path_.push_back({key, ordinal, true});
      SkipSpace();
      if (pos_ == text_.size() || text_[pos_] != ':') return Fail(pos_, "expected ':' after a key");
      ++pos_;
      BEVEL_RETURN_IF_ERROR(Value(depth + 1));
      bool closed = false;
      BEVEL_RETURN_IF_ERROR(CommaOrClose('}', &closed));
      path_.pop_back();
      if (closed) return absl::OkStatus();
    }
  }

  // After a member or an element: ',' (another follows) or `close`, which ends the container.
  absl::Status CommaOrClose(char close, bool* closed) {
    SkipSpace();
    if (pos_ < text_.size() && (text_[pos_] == ',' || text_[pos_] == close)) {
      *closed = text_[pos_++] == close;
      return absl::OkStatus();
    }
    return Fail(pos_, close == '}' ? "expected ',' or '}' after a value"
                                   : "expected ',' or ']' after a value");
  }

  absl::Status Array(int depth) {
    ++pos_;  // '['
    SkipSpace();
    if (pos_ < text_.size() && text_[pos_] == ']') {
      ++pos_;
      return absl::OkStatus();
    }
    for (size_t index = 0;; ++index) {
      path_.push_back({absl::string_view(), index, false});
      BEVEL_RETURN_IF_ERROR(Value(depth + 1));
      bool closed = false;
      BEVEL_RETURN_IF_ERROR(CommaOrClose(']', &closed));
      path_.pop_back();
      if (closed) return absl::OkStatus();
    }
  }

  // A string at pos_; `content` is what lies between the quotes, escapes as they are.
  absl::Status String(absl::string_view* content) {
    const size_t begin = pos_++;
    while (pos_ < text_.size()) {
      const unsigned char c = static_cast<unsigned char>(text_[pos_]);
      if (c == '"') {
        *content = text_.substr(begin + 1, pos_ - begin - 1);
        ++pos_;
        return absl::OkStatus();
      }
      if (c == '\\') {
        if (pos_ + 1 >= text_.size()) break;
        const char e = text_[pos_ + 1];
        if (e == 'u') {
          for (size_t i = pos_ + 2; i < pos_ + 6; ++i) {
            if (i >= text_.size() || !std::isxdigit(static_cast<unsigned char>(text_[i]))) {
              return Fail(pos_, "a \\u escape without four hex digits in a string");
            }
          }
          pos_ += 6;
        } else if (absl::string_view("\"\\/bfnrt").find(e) != absl::string_view::npos) {
          pos_ += 2;
        } else {
          return Fail(pos_,
                      absl::StrCat("a bad escape \\", absl::string_view(&e, 1), " in a string"));
        }
        continue;
      }
      if (c < 0x20) return Fail(pos_, "an unescaped control character in a string");
      if (c < 0x80) {
        ++pos_;
        continue;
      }
      // UTF-8, as simdjson checks it: a lead byte and its continuation bytes, shortest form,
      // no surrogates, at most U+10FFFF.
      size_t n;
      uint32_t cp;
      if (c >= 0xC2 && c <= 0xDF) {
        n = 2, cp = c & 0x1F;
      } else if (c >= 0xE0 && c <= 0xEF) {
        n = 3, cp = c & 0x0F;
      } else if (c >= 0xF0 && c <= 0xF4) {
        n = 4, cp = c & 0x07;
      } else {
        return Fail(pos_, "invalid UTF-8 in a string");
      }
      if (pos_ + n > text_.size()) return Fail(pos_, "invalid UTF-8 in a string");
      for (size_t i = 1; i < n; ++i) {
        const unsigned char d = static_cast<unsigned char>(text_[pos_ + i]);
        if ((d & 0xC0) != 0x80) return Fail(pos_, "invalid UTF-8 in a string");
        cp = (cp << 6) | (d & 0x3F);
      }
      if ((n == 3 && (cp < 0x800 || (cp >= 0xD800 && cp <= 0xDFFF))) ||
          (n == 4 && (cp < 0x10000 || cp > 0x10FFFF))) {
        return Fail(pos_, "invalid UTF-8 in a string");
      }
      pos_ += n;
    }
    return Fail(begin, "a string that is not closed");
  }

  absl::Status Literal(absl::string_view word) {
    if (text_.substr(pos_, word.size()) == word &&
        (pos_ + word.size() == text_.size() || IsDelimiter(text_[pos_ + word.size()]))) {
      pos_ += word.size();
      return absl::OkStatus();
    }
    return Word();
  }

  // A token that is no JSON value: NaN, Infinity or anything else.
  absl::Status Word() {
    const size_t begin = pos_;
    size_t end = pos_;
    while (end < text_.size() && !IsDelimiter(text_[end])) ++end;
    const absl::string_view token = text_.substr(begin, end - begin);
    if (token.empty()) {
      return Fail(begin, absl::StrCat("expected a value, found '", text_.substr(begin, 1), "'"));
    }
    if (token == "NaN") {
      if (!AtVelocityComponent()) {
        return Fail(begin,
                    "NaN is not JSON; the devkit reads a NaN only as a velocity component (no "
                    "velocity), and so does bevel");
      }
      nan_sites_.emplace_back(path_[1].index, path_[2].index, path_[4].index);
      Patch(begin, end, "null");
      pos_ = end;
      return absl::OkStatus();
    }
    if (token == "Infinity" || token == "-Infinity") {
      return Fail(begin, absl::StrCat(token, " is not JSON, and not a finite number"));
    }
    return Fail(begin, absl::StrCat("unexpected '", Clip(token), "'"));
  }

  absl::Status Number() {
    const size_t begin = pos_;
    size_t p = pos_;
    if (text_[p] == '-') ++p;
    if (p < text_.size() && !IsDigit(text_[p])) return Word();  // -Infinity, -NaN, -x
    bool integer = true, ok = true;
    if (p < text_.size() && text_[p] == '0') {
      ++p;
    } else {
      while (p < text_.size() && IsDigit(text_[p])) ++p;
    }
    if (p < text_.size() && text_[p] == '.') {
      integer = false;
      ++p;
      const size_t digits = p;
      while (p < text_.size() && IsDigit(text_[p])) ++p;
      ok = ok && p > digits;
    }
    if (p < text_.size() && (text_[p] == 'e' || text_[p] == 'E')) {
      integer = false;
      ++p;
      if (p < text_.size() && (text_[p] == '+' || text_[p] == '-')) ++p;
      const size_t digits = p;
      while (p < text_.size() && IsDigit(text_[p])) ++p;
      ok = ok && p > digits;
    }
    if (!ok || (p < text_.size() && !IsDelimiter(text_[p]))) {
      while (p < text_.size() && !IsDelimiter(text_[p])) ++p;
      return Fail(begin,
                  absl::StrCat(Clip(text_.substr(begin, p - begin)), " is not a JSON number"));
    }
    pos_ = p;
    const absl::string_view token = text_.substr(begin, p - begin);
    if (integer) {
      int64_t i;
      uint64_t u;
      if (absl::SimpleAtoi(token, &i) || absl::SimpleAtoi(token, &u)) return absl::OkStatus();
    }
    double value;
    const absl::from_chars_result r =
        absl::from_chars(token.data(), token.data() + token.size(), value);
    if (r.ec == std::errc::result_out_of_range && std::abs(value) > 1) {
      return Fail(begin, absl::StrCat(Clip(token), " is out of range of a double"));
    }
    if (integer) Patch(p, p, ".0");  // beyond 64 bits: a double for simdjson
    return absl::OkStatus();
  }

  static constexpr size_t kNoResults = static_cast<size_t>(-1);
  const absl::string_view text_;
  size_t pos_ = 0;
  std::vector<Step> path_;
  size_t first_results_ = kNoResults;  // the ordinal of the root's first "results" member
  std::string patched_;
  size_t copied_ = 0;  // text_[0, copied_) is in patched_
  std::vector<NanSite> nan_sites_;
};

}  // namespace

absl::StatusOr<Scanned> Scan(absl::string_view text) {
  Scanner scanner(text);
  BEVEL_RETURN_IF_ERROR(scanner.Run());
  return Scanned{scanner.patched(), std::move(scanner.nan_sites())};
}

}  // namespace bevel::nuscenes::json_scanner
