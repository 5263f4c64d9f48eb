#include "datasets/nuscenes/results.h"

#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "simdjson.h"
#include "tools/base/file.h"
#include "tools/base/json.h"
#include "tools/base/status_macros.h"

namespace bevel::nuscenes {
namespace {

using simdjson::dom::element;
using simdjson::dom::object;

class BoxError {
 public:
  BoxError(const std::string& path, const std::string& sample, size_t index)
      : path_(path), sample_(sample), index_(index) {}
  absl::Status operator()(absl::string_view field, absl::string_view what) const {
    return absl::InvalidArgumentError(
        absl::StrCat(path_, ": results[\"", sample_, "\"][", index_, "].", field, ": ", what));
  }

 private:
  const std::string& path_;
  const std::string& sample_;
  size_t index_;
};

template <size_t N>
absl::Status ReadArray(const object& box, const char* field, const BoxError& error,
                       std::array<double, N>* out) {
  simdjson::dom::array array;
  if (box[field].get(array) != simdjson::SUCCESS) {
    return error(field, "missing or not an array");
  }
  if (array.size() != N) {
    return error(field, absl::StrCat("has ", array.size(), " numbers, expected ", N));
  }
  size_t i = 0;
  for (element v : array) {
    double d;
    if (v.get(d) != simdjson::SUCCESS) {
      int64_t n;
      if (v.get(n) != simdjson::SUCCESS)
        return error(field, absl::StrCat("[", i, "] is not a number"));
      d = static_cast<double>(n);
    }
    if (!std::isfinite(d)) return error(field, absl::StrCat("[", i, "] is not finite"));
    (*out)[i++] = d;
  }
  return absl::OkStatus();
}

absl::Status ReadString(const object& box, const char* field, const BoxError& error,
                        std::string* out) {
  std::string_view s;
  if (box[field].get(s) != simdjson::SUCCESS) return error(field, "missing or not a string");
  *out = std::string(s);
  return absl::OkStatus();
}

absl::Status ReadNumber(const object& box, const char* field, const BoxError& error, double* out) {
  element v;
  if (box[field].get(v) != simdjson::SUCCESS) return error(field, "missing");
  if (v.get(*out) != simdjson::SUCCESS) {
    int64_t n;
    if (v.get(n) != simdjson::SUCCESS) return error(field, "not a number");
    *out = static_cast<double>(n);
  }
  if (!std::isfinite(*out)) return error(field, "not finite");
  return absl::OkStatus();
}

// ReadResults' "results[\"S\"][3].velocity" form of a non-finite number's place in a box, from
// its JSON pointer (e.g. /velocity/1).
std::string BoxField(const std::string& sample, size_t index, const std::string& pointer) {
  std::vector<std::string> tokens = absl::StrSplit(pointer.substr(1), '/');
  std::string out = absl::StrCat("results[\"", sample, "\"][", index, "].", tokens[0]);
  for (size_t i = 1; i < tokens.size(); ++i) absl::StrAppend(&out, "[", tokens[i], "]");
  return out;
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

absl::StatusOr<Results> ReadResults(const std::string& path) {
  if (!FileExists(path)) return absl::NotFoundError(absl::StrCat(path, ": no such results file"));
  simdjson::dom::parser parser;
  element root;
  if (auto error = parser.load(path).get(root)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": malformed JSON: ", simdjson::error_message(error)));
  }
  Results out;
  object meta, results;
  if (root["meta"].get(meta) != simdjson::SUCCESS) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": no \"meta\" object"));
  }
  out.meta_json = simdjson::minify(meta);
  if (root["results"].get(results) != simdjson::SUCCESS) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": no \"results\" object"));
  }
  bool first_box = true;
  for (auto field : results) {
    const std::string sample(field.key);
    simdjson::dom::array list;
    if (field.value.get(list) != simdjson::SUCCESS) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": results[\"", sample, "\"] is not an array of boxes"));
    }
    if (out.boxes.count(sample)) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": sample ", sample, " appears twice in \"results\""));
    }
    out.samples.push_back(sample);
    std::vector<ResultBox>& boxes = out.boxes[sample];
    size_t index = 0;
    for (element e : list) {
      const BoxError error(path, sample, index);
      object box;
      if (e.get(box) != simdjson::SUCCESS) return error("", "not an object");
      if (first_box) {
        out.tracking = box["tracking_name"].error() == simdjson::SUCCESS;
        first_box = false;
      }
      ResultBox b;
      absl::Status s = ReadString(box, "sample_token", error, &b.sample_token);
      if (s.ok()) s = ReadArray(box, "translation", error, &b.translation);
      if (s.ok()) s = ReadArray(box, "size", error, &b.size_wlh);
      if (s.ok()) s = ReadArray(box, "rotation", error, &b.rotation);
      if (s.ok()) s = ReadArray(box, "velocity", error, &b.velocity);
      if (out.tracking) {
        if (s.ok()) s = ReadString(box, "tracking_name", error, &b.name);
        if (s.ok()) s = ReadNumber(box, "tracking_score", error, &b.score);
        if (s.ok()) s = ReadString(box, "tracking_id", error, &b.tracking_id);
      } else {
        if (s.ok()) s = ReadString(box, "detection_name", error, &b.name);
        if (s.ok()) s = ReadNumber(box, "detection_score", error, &b.score);
      }
      if (s.ok() && box["attribute_name"].error() == simdjson::SUCCESS) {
        s = ReadString(box, "attribute_name", error, &b.attribute_name);
      } else if (s.ok() && !out.tracking) {
        s = error("attribute_name", "missing");
      }
      if (!s.ok()) return s;
      boxes.push_back(std::move(b));
      ++index;
    }
  }
  return out;
}

std::vector<std::string> ValidateResults(const Results& results, const NuScenes* nusc,
                                         const std::vector<std::string>* expected_samples) {
  std::vector<std::string> problems;
  const std::set<std::string> classes(DetectionClasses().begin(), DetectionClasses().end());
  for (const std::string& sample : results.samples) {
    const auto& boxes = results.boxes.at(sample);
    if (boxes.size() > kMaxBoxesPerSample) {
      problems.push_back(absl::StrCat("sample ", sample, ": ", boxes.size(), " boxes, at most ",
                                      kMaxBoxesPerSample, " are allowed"));
    }
    for (size_t i = 0; i < boxes.size(); ++i) {
      if (!classes.count(boxes[i].name)) {
        problems.push_back(
            absl::StrCat("sample ", sample, " box ", i, ": unknown class \"", boxes[i].name, "\""));
      }
      if (boxes[i].sample_token != sample) {
        problems.push_back(absl::StrCat("sample ", sample, " box ", i, ": sample_token ",
                                        boxes[i].sample_token, " differs from its key"));
      }
      if (boxes[i].score < 0 || boxes[i].score > 1) {
        problems.push_back(absl::StrCat("sample ", sample, " box ", i, ": score ", boxes[i].score,
                                        " outside [0, 1]"));
      }
    }
    if (nusc != nullptr) {
      auto token = Token::Parse(sample);
      if (!token.ok() || nusc->FindSample(*token) == kNone) {
        problems.push_back(absl::StrCat("sample ", sample, " is not in the dataset"));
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
        if (missing < 10) problems.push_back(absl::StrCat("sample ", s, " is missing"));
        ++missing;
      }
    }
    if (missing > 10) {
      problems.push_back(absl::StrCat("... ", missing, " samples missing in all"));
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
