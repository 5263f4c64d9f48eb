#include "datasets/nuscenes/results.h"

#include <cstdio>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <set>
#include <tuple>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/json_scanner.h"
#include "simdjson.h"

namespace bevel::nuscenes {
namespace {

using simdjson::dom::element;
using simdjson::dom::object;

using json_scanner::Clip;
using json_scanner::NanSite;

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

std::string DetectionNameOf(absl::string_view category) {
  static const auto* const kMap = new absl::flat_hash_map<std::string, std::string>{
      {"movable_object.barrier", "barrier"},
      {"vehicle.bicycle", "bicycle"},
      {"vehicle.bus.bendy", "bus"},
      {"vehicle.bus.rigid", "bus"},
      {"vehicle.car", "car"},
      {"vehicle.construction", "construction_vehicle"},
      {"vehicle.motorcycle", "motorcycle"},
      {"human.pedestrian.adult", "pedestrian"},
      {"human.pedestrian.child", "pedestrian"},
      {"human.pedestrian.construction_worker", "pedestrian"},
      {"human.pedestrian.police_officer", "pedestrian"},
      {"movable_object.trafficcone", "traffic_cone"},
      {"vehicle.trailer", "trailer"},
      {"vehicle.truck", "truck"}};
  auto it = kMap->find(category);
  return it == kMap->end() ? "" : it->second;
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

namespace {

// A results file parsed by simdjson: `root` points into `parser` and the text, kept here.
struct ParsedJson {
  simdjson::padded_string text, patched;
  simdjson::dom::parser parser;
  element root;
  std::vector<NanSite> nan_sites;
};

absl::Status ParseResultsJson(const std::string& path, ParsedJson* out) {
  if (auto error = simdjson::padded_string::load(path).get(out->text)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot read: ", simdjson::error_message(error)));
  }
  // See json_scanner.h: the scan runs only where simdjson alone cannot do.
  const absl::string_view view(out->text.data(), out->text.size());
  if (view.find("NaN") == absl::string_view::npos &&
      out->parser.parse(out->text).get(out->root) == simdjson::SUCCESS) {
    return absl::OkStatus();
  }
  absl::StatusOr<json_scanner::Scanned> scanned = json_scanner::Scan(view);
  if (!scanned.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", scanned.status().message()));
  }
  out->patched = simdjson::padded_string(scanned->patched);
  out->nan_sites = std::move(scanned->nan_sites);
  if (auto error = out->parser.parse(out->patched).get(out->root)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": malformed JSON: ", simdjson::error_message(error), " (not located)"));
  }
  return absl::OkStatus();
}

// One box of a detection or tracking file, its fields as the devkit's EvalBox reads them.
absl::StatusOr<ResultBox> ReadBox(const BoxReader& read, bool tracking) {
  ResultBox b;
  BEVEL_RETURN_IF_ERROR(read.String("sample_token", &b.sample_token));
  BEVEL_RETURN_IF_ERROR(read.Numbers("translation", false, &b.translation));
  BEVEL_RETURN_IF_ERROR(read.Numbers("size", false, &b.size_wlh));
  BEVEL_RETURN_IF_ERROR(read.Numbers("rotation", false, &b.rotation));
  BEVEL_RETURN_IF_ERROR(read.Numbers("velocity", true, &b.velocity));
  if (tracking) {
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
      return read.Error("num_pts", absl::StrCat(num_pts, " is not an int"));
    }
    b.num_pts = static_cast<int>(std::trunc(num_pts));  // Python's int()
  }
  if (read.Has("velocity_covariance")) {
    std::array<double, 3> c{};
    BEVEL_RETURN_IF_ERROR(read.Numbers("velocity_covariance", false, &c));
    if (!(c[0] > 0 && c[2] > 0 && c[0] * c[2] - c[1] * c[1] > 0)) {
      return read.Error("velocity_covariance",
                        absl::StrCat("[", c[0], ", ", c[1], ", ", c[2],
                                     "] is not a positive definite [xx, xy, yy]"));
    }
    b.velocity_covariance = c;
  }
  return b;
}

}  // namespace

absl::StatusOr<Results> ReadResults(const std::string& path, std::vector<std::string>* warnings) {
  if (!FileExists(path)) return absl::NotFoundError(absl::StrCat(path, ": no such results file"));
  ParsedJson json;
  BEVEL_RETURN_IF_ERROR(ParseResultsJson(path, &json));
  WarningList warned(warnings);
  Results out;
  out.source = path;
  object top, meta, results;
  if (json.root.get(top) != simdjson::SUCCESS) {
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
      const BoxReader read(path, sample, ordinal, index, box, json.nan_sites, &warned);
      if (first_box) {
        out.tracking = read.Has("tracking_name");
        first_box = false;
      }
      BEVEL_ASSIGN_OR_RETURN(ResultBox b, ReadBox(read, out.tracking));
      boxes.push_back(std::move(b));
      ++index;
    }
    ++ordinal;
  }
  return out;
}

namespace {

// The five booleans of the format's meta.
void CheckMeta(const std::string& file, const std::string& meta_json,
               std::vector<std::string>* problems) {
  const Json meta = Json::parse(meta_json, nullptr, /*allow_exceptions=*/false);
  if (!meta.is_object()) {
    problems->push_back(absl::StrCat(file, "meta: not a JSON object"));
    return;
  }
  for (const char* key : {"use_camera", "use_lidar", "use_radar", "use_map", "use_external"}) {
    const auto it = meta.find(key);
    if (it == meta.end()) {
      problems->push_back(absl::StrCat(file, "meta.", key,
                                       ": missing; a meta has the booleans use_camera, "
                                       "use_lidar, use_radar, use_map and use_external"));
    } else if (!it->is_boolean()) {
      problems->push_back(
          absl::StrCat(file, "meta.", key, ": ", Clip(it->dump()), " is not a boolean"));
    }
  }
}

// What one file's boxes are checked against.
struct BoxRules {
  explicit BoxRules(bool tracking_file)
      : tracking(tracking_file),
        class_list(tracking ? TrackingClasses() : DetectionClasses()),
        classes(class_list.begin(), class_list.end()),
        attributes(AttributeNames().begin(), AttributeNames().end()),
        name_field(tracking ? "tracking_name" : "detection_name"),
        score_field(tracking ? "tracking_score" : "detection_score") {}
  const bool tracking;
  const std::vector<std::string>& class_list;
  const std::set<std::string> classes, attributes;
  const char* const name_field;
  const char* const score_field;
};

// A detection box's attribute: a known one, and (a warning) one of its class.
void CheckAttribute(const BoxRules& rules, const ResultBox& b,
                    const std::function<std::string(absl::string_view)>& at,
                    std::vector<std::string>* problems, WarningList* warned) {
  if (!b.attribute_name.empty() && !rules.attributes.count(b.attribute_name)) {
    problems->push_back(absl::StrCat(at("attribute_name"), "\"", Clip(b.attribute_name),
                                     "\" is not \"\" nor one of the attributes ",
                                     JoinQuoted(AttributeNames())));
    return;
  }
  if (!rules.classes.count(b.name)) return;
  const std::vector<std::string>& own = AttributesOfClass(b.name);
  if (own.empty() && !b.attribute_name.empty()) {
    warned->Add("attributes of classes without attributes", [&] {
      return absl::StrCat(at("attribute_name"), "\"", b.attribute_name, "\" for a ", b.name,
                          ", which has no attributes (the devkit ignores it)");
    });
  } else if (!own.empty() && std::find(own.begin(), own.end(), b.attribute_name) == own.end()) {
    warned->Add("attributes not of their class", [&] {
      return absl::StrCat(at("attribute_name"), "\"", b.attribute_name, "\" for a ", b.name,
                          ", whose attributes are ", JoinQuoted(own),
                          ": the devkit accepts it, and scores it a wrong attribute where "
                          "the ground truth has one");
    });
  }
}

void CheckBox(const BoxRules& rules, const std::string& file, const std::string& sample, size_t i,
              const ResultBox& b, std::vector<std::string>* problems, WarningList* warned) {
  const std::function<std::string(absl::string_view)> at = [&](absl::string_view field) {
    return absl::StrCat(file, "results[\"", sample, "\"][", i, "].", field, ": ");
  };
  if (!rules.classes.count(b.name)) {
    problems->push_back(absl::StrCat(at(rules.name_field), "\"", Clip(b.name),
                                     "\" is not one of the ", rules.class_list.size(), " ",
                                     rules.tracking ? "tracking" : "detection",
                                     " classes: ", JoinQuoted(rules.class_list)));
  }
  if (b.sample_token != sample) {
    problems->push_back(
        absl::StrCat(at("sample_token"), "\"", Clip(b.sample_token), "\" differs from its key"));
  }
  if (b.score < 0 || b.score > 1) {
    problems->push_back(absl::StrCat(at(rules.score_field), b.score, " is outside [0, 1]"));
  }
  for (size_t k = 0; k < 3; ++k) {
    if (!(b.size_wlh[k] > 0)) {
      problems->push_back(
          absl::StrCat(at(absl::StrCat("size[", k, "]")), b.size_wlh[k], " is not > 0"));
    }
  }
  const double norm = std::sqrt(b.rotation[0] * b.rotation[0] + b.rotation[1] * b.rotation[1] +
                                b.rotation[2] * b.rotation[2] + b.rotation[3] * b.rotation[3]);
  if (norm == 0) {
    problems->push_back(absl::StrCat(at("rotation"), "[0, 0, 0, 0] is no rotation"));
  } else if (!(std::abs(norm - 1) <= kUnitQuaternionTolerance)) {
    problems->push_back(absl::StrCat(at("rotation"), "[", absl::StrJoin(b.rotation, ", "),
                                     "] has norm ", norm, "; a rotation is a unit quaternion",
                                     " (w, x, y, z), its norm within ", kUnitQuaternionTolerance,
                                     " of 1"));
  }
  if (!rules.tracking) CheckAttribute(rules, b, at, problems, warned);  // a TrackingBox has none
}

// Every expected sample is in the file (the first ten missing named).
void CheckMissingSamples(const Results& results, const std::string& file,
                         const std::vector<std::string>& expected,
                         std::vector<std::string>* problems) {
  size_t missing = 0;
  for (const std::string& s : expected) {
    if (!results.boxes.count(s)) {
      if (missing < 10) problems->push_back(absl::StrCat(file, "sample ", s, " is missing"));
      ++missing;
    }
  }
  if (missing > 10) {
    problems->push_back(absl::StrCat(file, "... ", missing, " samples missing in all"));
  }
}

}  // namespace

namespace {

// One track is one box per sample: the devkit's tracking evaluation, class by class, gives a
// hypothesis id to one box of a frame, and bevel's refiner keeps one history per id. The same
// id under two tracking names is two tracks, as the devkit evaluates each class alone.
void CheckTrackingIds(const std::string& file, const std::string& sample,
                      const std::vector<ResultBox>& boxes, std::vector<std::string>* problems) {
  std::map<std::pair<std::string, std::string>, size_t> first_box;
  for (size_t i = 0; i < boxes.size(); ++i) {
    const auto [at, inserted] =
        first_box.emplace(std::pair(boxes[i].name, boxes[i].tracking_id), i);
    if (!inserted) {
      problems->push_back(absl::StrCat(file, "results[\"", sample, "\"][", i, "].tracking_id: '",
                                       boxes[i].tracking_id, "' is also box ", at->second,
                                       "'s, of the same tracking_name ", boxes[i].name,
                                       ": one track has one box per sample"));
    }
  }
}

}  // namespace

std::vector<std::string> ValidateResults(const Results& results, const NuScenes* nusc,
                                         const std::vector<std::string>* expected_samples,
                                         std::vector<std::string>* warnings) {
  std::vector<std::string> problems;
  WarningList warned(warnings);
  const std::string file = results.source.empty() ? "" : absl::StrCat(results.source, ": ");
  CheckMeta(file, results.meta_json, &problems);
  const BoxRules rules(results.tracking);
  for (const std::string& sample : results.samples) {
    const auto& boxes = results.boxes.at(sample);
    if (boxes.size() > kMaxBoxesPerSample) {
      problems.push_back(absl::StrCat(file, "results[\"", sample, "\"]: ", boxes.size(),
                                      " boxes, at most ", kMaxBoxesPerSample, " are allowed"));
    }
    for (size_t i = 0; i < boxes.size(); ++i) {
      CheckBox(rules, file, sample, i, boxes[i], &problems, &warned);
    }
    if (results.tracking) CheckTrackingIds(file, sample, boxes, &problems);
    if (nusc != nullptr) {
      auto token = Token::Parse(sample);
      if (!token.ok() || nusc->FindSample(*token) == kNone) {
        problems.push_back(
            absl::StrCat(file, "results[\"", sample, "\"]: not a sample of the dataset"));
      }
    }
  }
  if (expected_samples != nullptr) {
    CheckMissingSamples(results, file, *expected_samples, &problems);
  } else if (nusc != nullptr) {
    std::vector<std::string> expected;
    for (const Sample& s : nusc->samples()) expected.push_back(s.token.ToString());
    CheckMissingSamples(results, file, expected, &problems);
  }
  return problems;
}

namespace {

// A box as the devkit's EvalBox.serialize() writes it, keys in its order. A NaN velocity
// component (the devkit's "no velocity", which its Python json module writes and reads as a
// bare NaN) is written as NaN; any other non-finite number is an error naming the field.
absl::StatusOr<std::string> BoxJson(const Results& results, const std::string& sample, size_t i) {
  const ResultBox& b = results.boxes.at(sample)[i];
  Json head = {{"sample_token", b.sample_token},
               {"translation", b.translation},
               {"size", b.size_wlh},
               {"rotation", b.rotation}};
  Json tail = Json::object();
  if (results.tracking) {
    tail["tracking_id"] = b.tracking_id;
    tail["tracking_name"] = b.name;
    tail["tracking_score"] = b.score;
  } else {
    tail["detection_name"] = b.name;
    tail["detection_score"] = b.score;
  }
  tail["attribute_name"] = b.attribute_name;
  if (b.num_pts != -1) tail["num_pts"] = b.num_pts;
  if (b.velocity_covariance.has_value()) tail["velocity_covariance"] = *b.velocity_covariance;
  // Checked box by box so that the error names the sample and the box, as ReadResults'.
  for (const Json* part : {&head, &tail}) {
    const std::string bad = FirstNonFinite(*part);
    if (!bad.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(BoxField(sample, i, bad), " is not finite; JSON has no NaN or inf"));
    }
  }
  std::string velocity = "[";
  for (size_t k = 0; k < b.velocity.size(); ++k) {
    const double v = b.velocity[k];
    if (std::isinf(v)) {
      return absl::InvalidArgumentError(absl::StrCat(
          BoxField(sample, i, absl::StrCat("/velocity/", k)), " is not finite; only NaN is"));
    }
    absl::StrAppend(&velocity, k == 0 ? "" : ",", std::isnan(v) ? "NaN" : Json(v).dump());
  }
  velocity += "]";
  BEVEL_ASSIGN_OR_RETURN(const std::string head_text, DumpJson(head, -1));
  BEVEL_ASSIGN_OR_RETURN(const std::string tail_text, DumpJson(tail, -1));
  // {"sample_token":..,"rotation":[..]} + "velocity" + {"tracking_id":..}, as one object.
  return absl::StrCat(head_text.substr(0, head_text.size() - 1), ",\"velocity\":", velocity, ",",
                      tail_text.substr(1));
}

}  // namespace

absl::StatusOr<std::string> ResultsToJson(const Results& results) {
  // Parsed back so that a malformed meta fails here rather than in the reader; keys keep their
  // order.
  const Json meta = Json::parse(results.meta_json, nullptr, /*allow_exceptions=*/false);
  if (!meta.is_object()) {
    return absl::InvalidArgumentError(
        absl::StrCat("meta_json is not a JSON object: \"", results.meta_json, "\""));
  }
  // Compact, as the devkit writes them: submission files hold up to 500 boxes a sample.
  BEVEL_ASSIGN_OR_RETURN(const std::string meta_text, DumpJson(meta, -1));
  std::string out = absl::StrCat("{\"meta\":", meta_text, ",\"results\":{");
  for (size_t s = 0; s < results.samples.size(); ++s) {
    const std::string& sample = results.samples[s];
    BEVEL_ASSIGN_OR_RETURN(const std::string key, DumpJson(Json(sample), -1));
    absl::StrAppend(&out, s == 0 ? "" : ",", key, ":[");
    for (size_t i = 0; i < results.boxes.at(sample).size(); ++i) {
      BEVEL_ASSIGN_OR_RETURN(const std::string box, BoxJson(results, sample, i));
      absl::StrAppend(&out, i == 0 ? "" : ",", box);
    }
    out += "]";
  }
  out += "}}";
  return out;
}

absl::Status WriteResults(const std::string& path, const Results& results) {
  absl::StatusOr<std::string> text = ResultsToJson(results);
  if (!text.ok()) return Annotate(text.status(), path);
  return WriteFileAtomically(path, *text);
}

absl::StatusOr<Results> ReadCheckedResults(const std::string& path, const NuScenes& nusc) {
  std::vector<std::string> warnings;
  BEVEL_ASSIGN_OR_RETURN(Results results, ReadResults(path, &warnings));
  for (const std::string& w : warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  const std::vector<std::string> problems = ValidateResults(results, &nusc);
  if (!problems.empty()) {
    for (const std::string& p : problems) std::fprintf(stderr, "error: %s\n", p.c_str());
    return absl::InvalidArgumentError(
        absl::StrCat(results.source, ": ", problems.size(), " problems (listed above)"));
  }
  return results;
}

}  // namespace bevel::nuscenes
