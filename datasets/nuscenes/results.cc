#include "datasets/nuscenes/results.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <limits>
#include <set>
#include <system_error>
#include <tuple>
#include <utility>

#include "absl/strings/charconv.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "simdjson.h"
#include "tools/base/file.h"
#include "tools/base/json.h"
#include "tools/base/status_macros.h"

namespace bevel::nuscenes {
namespace {

using simdjson::dom::element;
using simdjson::dom::object;

// A text for messages: at most `max` characters of `s`.
std::string Clip(absl::string_view s, size_t max = 40) {
  if (s.size() <= max) return std::string(s);
  return absl::StrCat(s.substr(0, max), "...");
}

// Warnings, at most kMaxWarningsOfAKind of a kind with their place, then a count of the rest.
class WarningList {
 public:
  explicit WarningList(std::vector<std::string>* out) : out_(out) {}
  WarningList(const WarningList&) = delete;
  WarningList& operator=(const WarningList&) = delete;
  ~WarningList() {
    if (out_ == nullptr) return;
    for (const auto& [kind, n] : counts_) {
      if (n > kMaxWarningsOfAKind) {
        out_->push_back(
            absl::StrCat("... and ", n - kMaxWarningsOfAKind, " more warnings: ", kind));
      }
    }
  }
  // `make` gives the message; it is called only for the warnings that are listed.
  template <typename Make>
  void Add(const std::string& kind, Make make) {
    if (out_ == nullptr) return;
    if (++counts_[kind] <= kMaxWarningsOfAKind) out_->push_back(make());
  }

 private:
  std::vector<std::string>* out_;
  std::map<std::string, int> counts_;
};

// ---------------------------------------------------------------------------------------------
// The scan of the text. simdjson's DOM parser refuses a whole document for one bad number and
// says neither where nor which; it also refuses what the devkit's Python json module reads:
// bare NaN (the devkit's "no velocity") and integers beyond 64 bits. So when the text has "NaN"
// in it, or simdjson refuses it, this scan walks the JSON grammar once, keeping the path of
// keys and indices down to the current token:
//  - the first problem becomes an error naming that path (results["S"][3].velocity[1]) and the
//    line and column: a number out of range of a double, Infinity, a NaN outside a velocity, a
//    stray character, a bad string;
//  - otherwise it gives a copy of the text in which every NaN velocity component is `null`
//    (noting where: ReadBox maps exactly those nulls back to NaN; a null the file itself has
//    stays an error) and every integer beyond 64 bits has ".0" appended (a double then, as
//    Python's float() of it), for simdjson to parse.

// A NaN velocity component: its sample's ordinal in "results", the box index, the component.
using NanSite = std::tuple<size_t, size_t, size_t>;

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

// ---------------------------------------------------------------------------------------------
// Reading the parsed document, box by box.

// What a JSON value is, for messages: `the string "high" is not a number`.
std::string Describe(const element& v) {
  switch (v.type()) {
    case simdjson::dom::element_type::ARRAY:
      return "an array";
    case simdjson::dom::element_type::OBJECT:
      return "an object";
    case simdjson::dom::element_type::STRING:
      return absl::StrCat(
          "the string \"",
          Clip(absl::string_view(v.get_string().value().data(), v.get_string().value().size())),
          "\"");
    case simdjson::dom::element_type::BOOL:
      return v.get_bool().value() ? "true" : "false";
    case simdjson::dom::element_type::NULL_VALUE:
      return "null";
    default:
      return absl::StrCat("the number ", v.get_double().value());
  }
}

// One box of the file: reads its fields, naming the file, the sample, the box and the field in
// every error and warning.
class BoxReader {
 public:
  BoxReader(const std::string& path, const std::string& sample, size_t sample_ordinal, size_t index,
            const object& box, const std::vector<NanSite>& nan_sites, WarningList* warnings)
      : path_(path),
        sample_(sample),
        sample_ordinal_(sample_ordinal),
        index_(index),
        box_(box),
        nan_sites_(nan_sites),
        warnings_(warnings) {}

  std::string Where(absl::string_view field) const {
    return absl::StrCat(path_, ": results[\"", sample_, "\"][", index_, "]",
                        field.empty() ? "" : ".", field);
  }
  absl::Status Error(absl::string_view field, absl::string_view what) const {
    return absl::InvalidArgumentError(absl::StrCat(Where(field), ": ", what));
  }

  bool Has(const char* field) const { return box_[field].error() == simdjson::SUCCESS; }

  absl::Status String(const char* field, std::string* out) const {
    element v;
    if (box_[field].get(v) != simdjson::SUCCESS) return Error(field, "missing");
    std::string_view s;
    if (v.get(s) != simdjson::SUCCESS) return Error(field, Describe(v) + " is not a string");
    *out = std::string(s);
    return absl::OkStatus();
  }

  absl::Status Number(const char* field, double* out) const {
    element v;
    if (box_[field].get(v) != simdjson::SUCCESS) return Error(field, "missing");
    return ToDouble(v, field, out);
  }

  // A fixed number of numbers; with `nan_allowed`, the nulls that the scan made of NaN are NaN.
  template <size_t N>
  absl::Status Numbers(const char* field, bool nan_allowed, std::array<double, N>* out) const {
    element v;
    if (box_[field].get(v) != simdjson::SUCCESS) return Error(field, "missing");
    simdjson::dom::array array;
    if (v.get(array) != simdjson::SUCCESS) {
      return Error(field, absl::StrCat(Describe(v), " is not an array of ", N, " numbers"));
    }
    if (array.size() != N) {
      return Error(field, absl::StrCat("has ", array.size(), " numbers, expected ", N));
    }
    size_t i = 0;
    for (element e : array) {
      const std::string component = absl::StrCat(field, "[", i, "]");
      if (nan_allowed && e.is_null() &&
          std::binary_search(nan_sites_.begin(), nan_sites_.end(),
                             NanSite(sample_ordinal_, index_, i))) {
        (*out)[i] = std::numeric_limits<double>::quiet_NaN();
        warnings_->Add("NaN velocities", [&] {
          return absl::StrCat(Where(component),
                              ": NaN, which is not JSON; read as NaN (no velocity), as the "
                              "devkit reads it");
        });
      } else {
        BEVEL_RETURN_IF_ERROR(ToDouble(e, component, &(*out)[i]));
      }
      ++i;
    }
    return absl::OkStatus();
  }

  // A string, or an integer read as its decimal text (the devkit takes any JSON value).
  absl::Status StringOrInteger(const char* field, std::string* out) const {
    element v;
    if (box_[field].get(v) != simdjson::SUCCESS) return Error(field, "missing");
    std::string_view s;
    int64_t i;
    uint64_t u;
    if (v.get(s) == simdjson::SUCCESS) {
      *out = std::string(s);
      return absl::OkStatus();
    }
    if (v.get(i) == simdjson::SUCCESS) {
      *out = absl::StrCat(i);
    } else if (v.get(u) == simdjson::SUCCESS) {
      *out = absl::StrCat(u);
    } else {
      return Error(field, Describe(v) + " is neither a string nor an integer");
    }
    warnings_->Add(absl::StrCat("integer ", field, "s"), [&] {
      return absl::StrCat(Where(field), ": the integer ", *out,
                          " where the format has a string; read as \"", *out, "\"");
    });
    return absl::OkStatus();
  }

 private:
  absl::Status ToDouble(const element& v, absl::string_view field, double* out) const {
    if (!v.is_number() || v.get(*out) != simdjson::SUCCESS) {
      return Error(field, Describe(v) + " is not a number");
    }
    // simdjson parses no non-finite number; kept for safety.
    if (!std::isfinite(*out)) return Error(field, "is not finite");
    return absl::OkStatus();
  }

  const std::string& path_;
  const std::string& sample_;
  const size_t sample_ordinal_;
  const size_t index_;
  const object& box_;
  const std::vector<NanSite>& nan_sites_;
  WarningList* const warnings_;
};

// ReadResults' "results[\"S\"][3].velocity" form of a non-finite number's place in a box, from
// its JSON pointer (e.g. /velocity/1).
std::string BoxField(const std::string& sample, size_t index, const std::string& pointer) {
  std::vector<std::string> tokens = absl::StrSplit(pointer.substr(1), '/');
  std::string out = absl::StrCat("results[\"", sample, "\"][", index, "].", tokens[0]);
  for (size_t i = 1; i < tokens.size(); ++i) absl::StrAppend(&out, "[", tokens[i], "]");
  return out;
}

std::string JoinQuoted(const std::vector<std::string>& names) {
  return absl::StrJoin(names, ", ", [](std::string* out, const std::string& s) {
    absl::StrAppend(out, "\"", s, "\"");
  });
}

}  // namespace

size_t Results::num_boxes() const {
  size_t n = 0;
  for (const auto& [sample, list] : boxes) n += list.size();
  return n;
}

const std::vector<std::string>& DetectionClasses() {
  static const auto* classes = new std::vector<std::string>{
      "car",        "truck",      "bus",     "trailer",      "construction_vehicle",
      "pedestrian", "motorcycle", "bicycle", "traffic_cone", "barrier"};
  return *classes;
}

const std::vector<std::string>& TrackingClasses() {
  static const auto* classes = new std::vector<std::string>{
      "bicycle", "bus", "car", "motorcycle", "pedestrian", "trailer", "truck"};
  return *classes;
}

const std::vector<std::string>& AttributeNames() {
  static const auto* names =
      new std::vector<std::string>{"pedestrian.moving",   "pedestrian.sitting_lying_down",
                                   "pedestrian.standing", "cycle.with_rider",
                                   "cycle.without_rider", "vehicle.moving",
                                   "vehicle.parked",      "vehicle.stopped"};
  return *names;
}

const std::vector<std::string>& AttributesOfClass(const std::string& detection_name) {
  static const auto* none = new std::vector<std::string>;
  static const auto* vehicle =
      new std::vector<std::string>{"vehicle.moving", "vehicle.parked", "vehicle.stopped"};
  static const auto* cycle =
      new std::vector<std::string>{"cycle.with_rider", "cycle.without_rider"};
  static const auto* pedestrian = new std::vector<std::string>{
      "pedestrian.moving", "pedestrian.standing", "pedestrian.sitting_lying_down"};
  if (detection_name == "car" || detection_name == "truck" || detection_name == "bus" ||
      detection_name == "trailer" || detection_name == "construction_vehicle") {
    return *vehicle;
  }
  if (detection_name == "bicycle" || detection_name == "motorcycle") return *cycle;
  if (detection_name == "pedestrian") return *pedestrian;
  return *none;
}

absl::StatusOr<Results> ReadResults(const std::string& path, std::vector<std::string>* warnings) {
  if (!FileExists(path)) return absl::NotFoundError(absl::StrCat(path, ": no such results file"));
  simdjson::padded_string text;
  if (auto error = simdjson::padded_string::load(path).get(text)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot read: ", simdjson::error_message(error)));
  }
  simdjson::dom::parser parser;
  element root;
  // See Scanner: the scan runs only where simdjson alone cannot do.
  const absl::string_view view(text.data(), text.size());
  simdjson::padded_string patched;
  std::vector<NanSite> nan_sites;
  bool parsed = false;
  if (view.find("NaN") == absl::string_view::npos) {
    parsed = parser.parse(text).get(root) == simdjson::SUCCESS;
  }
  if (!parsed) {
    Scanner scanner(view);
    if (absl::Status s = scanner.Run(); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": ", s.message()));
    }
    patched = simdjson::padded_string(scanner.patched());
    nan_sites = std::move(scanner.nan_sites());
    if (auto error = parser.parse(patched).get(root)) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": malformed JSON: ", simdjson::error_message(error), " (not located)"));
    }
  }

  WarningList warned(warnings);
  Results out;
  out.source = path;
  object top, meta, results;
  if (root.get(top) != simdjson::SUCCESS) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": the file is not a JSON object"));
  }
  if (top["meta"].get(meta) != simdjson::SUCCESS) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": no \"meta\" object"));
  }
  out.meta_json = simdjson::minify(meta);
  if (top["results"].get(results) != simdjson::SUCCESS) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": no \"results\" object"));
  }
  bool first_box = true;
  size_t ordinal = 0;
  for (auto field : results) {
    const std::string sample(field.key);
    simdjson::dom::array list;
    if (field.value.get(list) != simdjson::SUCCESS) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": results[\"", sample, "\"] is not an array of boxes"));
    }
    if (out.boxes.count(sample)) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": results[\"", sample, "\"]: the sample appears twice"));
    }
    out.samples.push_back(sample);
    std::vector<ResultBox>& boxes = out.boxes[sample];
    size_t index = 0;
    for (element e : list) {
      object box;
      if (e.get(box) != simdjson::SUCCESS) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": results[\"", sample, "\"][", index,
                                                       "]: ", Describe(e), " is not a box object"));
      }
      const BoxReader read(path, sample, ordinal, index, box, nan_sites, &warned);
      if (first_box) {
        out.tracking = read.Has("tracking_name");
        first_box = false;
      }
      ResultBox b;
      BEVEL_RETURN_IF_ERROR(read.String("sample_token", &b.sample_token));
      BEVEL_RETURN_IF_ERROR(read.Numbers("translation", false, &b.translation));
      BEVEL_RETURN_IF_ERROR(read.Numbers("size", false, &b.size_wlh));
      BEVEL_RETURN_IF_ERROR(read.Numbers("rotation", false, &b.rotation));
      BEVEL_RETURN_IF_ERROR(read.Numbers("velocity", true, &b.velocity));
      if (out.tracking) {
        BEVEL_RETURN_IF_ERROR(read.StringOrInteger("tracking_id", &b.tracking_id));
        BEVEL_RETURN_IF_ERROR(read.String("tracking_name", &b.name));
        BEVEL_RETURN_IF_ERROR(read.Number("tracking_score", &b.score));
        // TrackingBox has no attribute; kept where a file has one.
        if (read.Has("attribute_name")) {
          BEVEL_RETURN_IF_ERROR(read.String("attribute_name", &b.attribute_name));
        }
      } else {
        BEVEL_RETURN_IF_ERROR(read.String("detection_name", &b.name));
        BEVEL_RETURN_IF_ERROR(read.Number("detection_score", &b.score));
        BEVEL_RETURN_IF_ERROR(read.String("attribute_name", &b.attribute_name));
      }
      if (read.Has("num_pts")) {
        double num_pts = 0;
        BEVEL_RETURN_IF_ERROR(read.Number("num_pts", &num_pts));
        if (!(std::abs(num_pts) < 2147483647.0)) {
          return absl::InvalidArgumentError(absl::StrCat(path, ": results[\"", sample, "\"][",
                                                         index, "]: num_pts ", num_pts,
                                                         " is not an int"));
        }
        b.num_pts = static_cast<int>(std::trunc(num_pts));  // Python's int()
      }
      boxes.push_back(std::move(b));
      ++index;
    }
    ++ordinal;
  }
  return out;
}

std::vector<std::string> ValidateResults(const Results& results, const NuScenes* nusc,
                                         const std::vector<std::string>* expected_samples,
                                         std::vector<std::string>* warnings) {
  std::vector<std::string> problems;
  WarningList warned(warnings);
  const std::string file = results.source.empty() ? "" : absl::StrCat(results.source, ": ");

  // The five booleans of the format's meta.
  const Json meta = Json::parse(results.meta_json, nullptr, /*allow_exceptions=*/false);
  if (!meta.is_object()) {
    problems.push_back(absl::StrCat(file, "meta: not a JSON object"));
  } else {
    for (const char* key : {"use_camera", "use_lidar", "use_radar", "use_map", "use_external"}) {
      const auto it = meta.find(key);
      if (it == meta.end()) {
        problems.push_back(absl::StrCat(file, "meta.", key,
                                        ": missing; a meta has the booleans use_camera, "
                                        "use_lidar, use_radar, use_map and use_external"));
      } else if (!it->is_boolean()) {
        problems.push_back(
            absl::StrCat(file, "meta.", key, ": ", Clip(it->dump()), " is not a boolean"));
      }
    }
  }

  const std::vector<std::string>& class_list =
      results.tracking ? TrackingClasses() : DetectionClasses();
  const std::set<std::string> classes(class_list.begin(), class_list.end());
  const std::set<std::string> attributes(AttributeNames().begin(), AttributeNames().end());
  const char* const name_field = results.tracking ? "tracking_name" : "detection_name";
  const char* const score_field = results.tracking ? "tracking_score" : "detection_score";
  for (const std::string& sample : results.samples) {
    const auto& boxes = results.boxes.at(sample);
    if (boxes.size() > kMaxBoxesPerSample) {
      problems.push_back(absl::StrCat(file, "results[\"", sample, "\"]: ", boxes.size(),
                                      " boxes, at most ", kMaxBoxesPerSample, " are allowed"));
    }
    for (size_t i = 0; i < boxes.size(); ++i) {
      const ResultBox& b = boxes[i];
      auto at = [&](absl::string_view field) {
        return absl::StrCat(file, "results[\"", sample, "\"][", i, "].", field, ": ");
      };
      if (!classes.count(b.name)) {
        problems.push_back(absl::StrCat(
            at(name_field), "\"", Clip(b.name), "\" is not one of the ", class_list.size(), " ",
            results.tracking ? "tracking" : "detection", " classes: ", JoinQuoted(class_list)));
      }
      if (b.sample_token != sample) {
        problems.push_back(absl::StrCat(at("sample_token"), "\"", Clip(b.sample_token),
                                        "\" differs from its key"));
      }
      if (b.score < 0 || b.score > 1) {
        problems.push_back(absl::StrCat(at(score_field), b.score, " is outside [0, 1]"));
      }
      for (size_t k = 0; k < 3; ++k) {
        if (!(b.size_wlh[k] > 0)) {
          problems.push_back(
              absl::StrCat(at(absl::StrCat("size[", k, "]")), b.size_wlh[k], " is not > 0"));
        }
      }
      const double norm = std::sqrt(b.rotation[0] * b.rotation[0] + b.rotation[1] * b.rotation[1] +
                                    b.rotation[2] * b.rotation[2] + b.rotation[3] * b.rotation[3]);
      if (norm == 0) {
        problems.push_back(absl::StrCat(at("rotation"), "[0, 0, 0, 0] is no rotation"));
      } else if (!(std::abs(norm - 1) <= kUnitQuaternionTolerance)) {
        problems.push_back(absl::StrCat(at("rotation"), "[", absl::StrJoin(b.rotation, ", "),
                                        "] has norm ", norm, "; a rotation is a unit quaternion",
                                        " (w, x, y, z), its norm within ", kUnitQuaternionTolerance,
                                        " of 1"));
      }
      if (results.tracking) continue;  // a TrackingBox has no attribute
      if (!b.attribute_name.empty() && !attributes.count(b.attribute_name)) {
        problems.push_back(absl::StrCat(at("attribute_name"), "\"", Clip(b.attribute_name),
                                        "\" is not \"\" nor one of the attributes ",
                                        JoinQuoted(AttributeNames())));
      } else if (classes.count(b.name)) {
        const std::vector<std::string>& own = AttributesOfClass(b.name);
        if (own.empty() && !b.attribute_name.empty()) {
          warned.Add("attributes of classes without attributes", [&] {
            return absl::StrCat(at("attribute_name"), "\"", b.attribute_name, "\" for a ", b.name,
                                ", which has no attributes (the devkit ignores it)");
          });
        } else if (!own.empty() &&
                   std::find(own.begin(), own.end(), b.attribute_name) == own.end()) {
          warned.Add("attributes not of their class", [&] {
            return absl::StrCat(at("attribute_name"), "\"", b.attribute_name, "\" for a ", b.name,
                                ", whose attributes are ", JoinQuoted(own),
                                ": the devkit accepts it, and scores it a wrong attribute where "
                                "the ground truth has one");
          });
        }
      }
    }
    if (nusc != nullptr) {
      auto token = Token::Parse(sample);
      if (!token.ok() || nusc->FindSample(*token) == kNone) {
        problems.push_back(
            absl::StrCat(file, "results[\"", sample, "\"]: not a sample of the dataset"));
      }
    }
  }
  if (nusc != nullptr || expected_samples != nullptr) {
    std::vector<std::string> expected;
    if (expected_samples != nullptr) {
      expected = *expected_samples;
    } else {
      for (const Sample& s : nusc->samples()) expected.push_back(s.token.ToString());
    }
    size_t missing = 0;
    for (const std::string& s : expected) {
      if (!results.boxes.count(s)) {
        if (missing < 10) problems.push_back(absl::StrCat(file, "sample ", s, " is missing"));
        ++missing;
      }
    }
    if (missing > 10) {
      problems.push_back(absl::StrCat(file, "... ", missing, " samples missing in all"));
    }
  }
  return problems;
}

absl::StatusOr<std::string> ResultsToJson(const Results& results) {
  Json root = Json::object();
  // Parsed back so that a malformed meta fails here rather than in the reader; keys keep their
  // order.
  Json meta = Json::parse(results.meta_json, nullptr, /*allow_exceptions=*/false);
  if (!meta.is_object()) {
    return absl::InvalidArgumentError(
        absl::StrCat("meta_json is not a JSON object: \"", results.meta_json, "\""));
  }
  root["meta"] = std::move(meta);
  Json& samples = root["results"] = Json::object();
  for (const std::string& sample : results.samples) {
    const std::vector<ResultBox>& boxes = results.boxes.at(sample);
    Json list = Json::array();
    for (size_t i = 0; i < boxes.size(); ++i) {
      const ResultBox& b = boxes[i];
      Json box = {{"sample_token", b.sample_token},
                  {"translation", b.translation},
                  {"size", b.size_wlh},
                  {"rotation", b.rotation},
                  {"velocity", b.velocity}};
      if (results.tracking) {
        box["tracking_id"] = b.tracking_id;
        box["tracking_name"] = b.name;
        box["tracking_score"] = b.score;
      } else {
        box["detection_name"] = b.name;
        box["detection_score"] = b.score;
      }
      box["attribute_name"] = b.attribute_name;
      if (b.num_pts != -1) box["num_pts"] = b.num_pts;
      // Checked box by box so that the error names the sample and the box, as ReadResults'.
      const std::string bad = FirstNonFinite(box);
      if (!bad.empty()) {
        return absl::InvalidArgumentError(
            absl::StrCat(BoxField(sample, i, bad), " is not finite; JSON has no NaN or inf"));
      }
      list.push_back(std::move(box));
    }
    samples[sample] = std::move(list);
  }
  // Compact, as the devkit writes them: submission files hold up to 500 boxes a sample.
  return DumpJson(root, -1);
}

absl::Status WriteResults(const std::string& path, const Results& results) {
  absl::StatusOr<std::string> text = ResultsToJson(results);
  if (!text.ok()) return Annotate(text.status(), path);
  return WriteFileAtomically(path, *text);
}

}  // namespace bevel::nuscenes
