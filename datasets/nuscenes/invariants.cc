#include "datasets/nuscenes/invariants.h"

#include <cmath>
#include <cstdint>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/status_macros.h"

namespace bevel::nuscenes {
namespace {

// Errors for one table: "<file>: record i (token T): field 'f' <what>".
class TableErrors {
 public:
  TableErrors(const std::function<std::string(absl::string_view)>& table_path,
              absl::string_view table)
      : path_(table_path(table)) {}
  absl::Status Bad(size_t record, const Token& token, absl::string_view field,
                   const std::string& what) const {
    return absl::InvalidArgumentError(absl::StrCat(
        path_, ": record ", record, " (token ", token.ToString(), "): field '", field, "' ", what));
  }

 private:
  std::string path_;
};

std::string Vec(const Vec3& v) { return absl::StrCat("[", v[0], ", ", v[1], ", ", v[2], "]"); }

absl::Status CheckTranslation(const TableErrors& e, size_t i, const Token& token, const Vec3& t,
                              double max_m) {
  for (double v : t) {
    if (!(std::abs(v) <= max_m)) {
      return e.Bad(i, token, "translation",
                   absl::StrCat(Vec(t), " is not finite or beyond ", max_m, " m"));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckRotation(const TableErrors& e, size_t i, const Token& token,
                           const QuaternionWxyz& q) {
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!(std::abs(norm - 1) <= kUnitQuaternionTolerance)) {
    return e.Bad(i, token, "rotation",
                 absl::StrCat("[", q[0], ", ", q[1], ", ", q[2], ", ", q[3], "] has norm ", norm,
                              ", not 1 within ", kUnitQuaternionTolerance,
                              " (the devkit would use a zero matrix for a zero quaternion and "
                              "normalize any other; bevel reads neither)"));
  }
  return absl::OkStatus();
}

absl::Status CheckTimestamp(const TableErrors& e, size_t i, const Token& token, int64_t t_us) {
  if (t_us <= 0 || t_us >= kMaxTimestampUs) {
    return e.Bad(i, token, "timestamp", absl::StrCat(t_us, " us is not in (0, 2^52) microseconds"));
  }
  return absl::OkStatus();
}

// Along every prev/next chain the time `time_of(record)` strictly increases; the link fields'
// names are "prev" and "next".
template <typename Record, typename TimeOf>
absl::Status CheckChainOrder(const TableErrors& e, const std::vector<Record>& records,
                             TimeOf time_of, absl::string_view what) {
  for (size_t i = 0; i < records.size(); ++i) {
    const int32_t next = records[i].next;
    if (next == kNone) continue;
    if (next < 0 || static_cast<size_t>(next) >= records.size() ||
        records[next].prev != static_cast<int32_t>(i)) {
      return e.Bad(i, records[i].token, "next",
                   "names a record whose 'prev' does not name this one back");
    }
    if (!(time_of(records[next]) > time_of(records[i]))) {
      return e.Bad(i, records[i].token, "next",
                   absl::StrCat("names a record ", what, " at ", time_of(records[next]),
                                " us, not after this one's ", time_of(records[i]),
                                " us (a chain is in time order; a velocity divides by the "
                                "difference)"));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckPoses(const Tables& t,
                        const std::function<std::string(absl::string_view)>& path) {
  const TableErrors ego(path, "ego_pose");
  for (size_t i = 0; i < t.ego_pose.size(); ++i) {
    const EgoPose& p = t.ego_pose[i];
    BEVEL_RETURN_IF_ERROR(CheckTimestamp(ego, i, p.token, p.timestamp_us));
    BEVEL_RETURN_IF_ERROR(CheckTranslation(ego, i, p.token, p.translation, kMaxGlobalM));
    BEVEL_RETURN_IF_ERROR(CheckRotation(ego, i, p.token, p.rotation));
  }
  const TableErrors cs(path, "calibrated_sensor");
  for (size_t i = 0; i < t.calibrated_sensor.size(); ++i) {
    const CalibratedSensor& c = t.calibrated_sensor[i];
    BEVEL_RETURN_IF_ERROR(CheckTranslation(cs, i, c.token, c.translation, kMaxMountM));
    BEVEL_RETURN_IF_ERROR(CheckRotation(cs, i, c.token, c.rotation));
  }
  return absl::OkStatus();
}

absl::Status CheckSamples(const Tables& t,
                          const std::function<std::string(absl::string_view)>& path) {
  const TableErrors sample(path, "sample");
  for (size_t i = 0; i < t.sample.size(); ++i) {
    BEVEL_RETURN_IF_ERROR(CheckTimestamp(sample, i, t.sample[i].token, t.sample[i].timestamp_us));
  }
  const auto sample_time = [](const Sample& s) { return s.timestamp_us; };
  BEVEL_RETURN_IF_ERROR(CheckChainOrder(sample, t.sample, sample_time, "timestamped"));
  const TableErrors sd(path, "sample_data");
  for (size_t i = 0; i < t.sample_data.size(); ++i) {
    BEVEL_RETURN_IF_ERROR(
        CheckTimestamp(sd, i, t.sample_data[i].token, t.sample_data[i].timestamp_us));
  }
  const auto sd_time = [](const SampleData& s) { return s.timestamp_us; };
  return CheckChainOrder(sd, t.sample_data, sd_time, "timestamped");
}

absl::Status CheckAnnotations(const Tables& t,
                              const std::function<std::string(absl::string_view)>& path) {
  const TableErrors ann(path, "sample_annotation");
  for (size_t i = 0; i < t.sample_annotation.size(); ++i) {
    const SampleAnnotation& a = t.sample_annotation[i];
    BEVEL_RETURN_IF_ERROR(CheckTranslation(ann, i, a.token, a.translation, kMaxGlobalM));
    for (double side : a.size_wlh) {
      if (!(side > 0 && side <= kMaxBoxSideM)) {
        return ann.Bad(i, a.token, "size",
                       absl::StrCat(Vec(a.size_wlh), " is not in (0, ", kMaxBoxSideM, "] m"));
      }
    }
    BEVEL_RETURN_IF_ERROR(CheckRotation(ann, i, a.token, a.rotation));
  }
  // An annotation's time is its sample's.
  const auto ann_time = [&](const SampleAnnotation& a) {
    return a.sample >= 0 && static_cast<size_t>(a.sample) < t.sample.size()
               ? t.sample[a.sample].timestamp_us
               : int64_t{0};
  };
  return CheckChainOrder(ann, t.sample_annotation, ann_time, "of a sample");
}

}  // namespace

absl::Status CheckTableInvariants(const Tables& tables,
                                  const std::function<std::string(absl::string_view)>& table_path) {
  BEVEL_RETURN_IF_ERROR(CheckPoses(tables, table_path));
  BEVEL_RETURN_IF_ERROR(CheckSamples(tables, table_path));
  return CheckAnnotations(tables, table_path);
}

}  // namespace bevel::nuscenes
