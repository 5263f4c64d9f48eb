#include "datasets/nuscenes/results.h"

#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "simdjson.h"
#include "tools/base/file.h"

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

std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

std::string Number(double v) { return absl::StrFormat("%.17g", v); }

template <size_t N>
std::string Array(const std::array<double, N>& a) {
  std::string out = "[";
  for (size_t i = 0; i < N; ++i) absl::StrAppend(&out, i ? ", " : "", Number(a[i]));
  return out + "]";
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

std::string ResultsToJson(const Results& results) {
  std::string out = absl::StrCat("{\"meta\": ", results.meta_json, ", \"results\": {");
  bool first_sample = true;
  for (const std::string& sample : results.samples) {
    absl::StrAppend(&out, first_sample ? "" : ", ", "\n", Quote(sample), ": [");
    first_sample = false;
    bool first = true;
    for (const ResultBox& b : results.boxes.at(sample)) {
      absl::StrAppend(&out, first ? "" : ", ", "{\"sample_token\": ", Quote(b.sample_token),
                      ", \"translation\": ", Array(b.translation),
                      ", \"size\": ", Array(b.size_wlh), ", \"rotation\": ", Array(b.rotation),
                      ", \"velocity\": ", Array(b.velocity));
      if (results.tracking) {
        absl::StrAppend(&out, ", \"tracking_id\": ", Quote(b.tracking_id),
                        ", \"tracking_name\": ", Quote(b.name),
                        ", \"tracking_score\": ", Number(b.score));
      } else {
        absl::StrAppend(&out, ", \"detection_name\": ", Quote(b.name),
                        ", \"detection_score\": ", Number(b.score));
      }
      absl::StrAppend(&out, ", \"attribute_name\": ", Quote(b.attribute_name), "}");
      first = false;
    }
    out += "]";
  }
  return out + "\n}}\n";
}

}  // namespace bevel::nuscenes
