#include "datasets/nuscenes/sweeps.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "base/status_macros.h"

namespace bevel::nuscenes {

using geometry::RigidTransform;

RigidTransform EgoFromSensor(const NuScenes& nusc, const SampleData& sd) {
  const CalibratedSensor& cs = nusc.calibrated_sensors()[sd.calibrated_sensor];
  return RigidTransform::FromNuScenes(cs.translation, cs.rotation);
}

RigidTransform GlobalFromEgo(const NuScenes& nusc, const SampleData& sd) {
  const EgoPose& pose = nusc.ego_poses()[sd.ego_pose];
  return RigidTransform::FromNuScenes(pose.translation, pose.rotation);
}

Eigen::Matrix4d RefEgoFromSweep(const Eigen::Matrix4d& car_from_global,
                                const Eigen::Matrix4d& global_from_car,
                                const Eigen::Matrix4d& car_from_sweep) {
  return Eigen::Matrix4d(car_from_global * global_from_car) * car_from_sweep;
}

void AccumulateLoaded(const std::vector<const PointCloud*>& sweeps,
                      const std::vector<Eigen::Matrix4d>& T_ref_from_sweep,
                      const std::vector<double>& time_lag_s, double min_distance_m,
                      PointCloud* out) {
  size_t total = 0;
  for (const PointCloud* sweep : sweeps) total += sweep->size();
  out->xyzi.clear();
  out->time_lag_s.clear();
  out->xyzi.reserve(total * PointCloud::kStride);
  out->time_lag_s.reserve(total);
  const float radius = static_cast<float>(min_distance_m);
  for (size_t k = 0; k < sweeps.size(); ++k) {
    const PointCloud& sweep = *sweeps[k];
    const Eigen::Matrix4d& m = T_ref_from_sweep[k];
    const float lag = static_cast<float>(time_lag_s[k]);
    const size_t first = out->size();
    const float* src = sweep.xyzi.data();
    out->xyzi.resize((first + sweep.size()) * PointCloud::kStride);
    float* dst = out->xyzi.data() + first * PointCloud::kStride;
    size_t kept = 0;
    for (size_t i = 0; i < sweep.size(); ++i) {
      const float* p = src + i * PointCloud::kStride;
      // remove_close: strict inequalities, so a point exactly on the square's edge stays.
      if (std::abs(p[0]) < radius && std::abs(p[1]) < radius) continue;
      const double x = p[0], y = p[1], z = p[2];
      float* q = dst + kept * PointCloud::kStride;
      q[0] = static_cast<float>(m(0, 0) * x + m(0, 1) * y + m(0, 2) * z + m(0, 3));
      q[1] = static_cast<float>(m(1, 0) * x + m(1, 1) * y + m(1, 2) * z + m(1, 3));
      q[2] = static_cast<float>(m(2, 0) * x + m(2, 1) * y + m(2, 2) * z + m(2, 3));
      q[3] = p[3];
      ++kept;
    }
    out->xyzi.resize((first + kept) * PointCloud::kStride);
    out->time_lag_s.insert(out->time_lag_s.end(), kept, lag);
  }
}

absl::StatusOr<PointCloud> AccumulateSweeps(const NuScenes& nusc, int32_t sample,
                                            const SweepOptions& options) {
  if (sample < 0 || sample >= static_cast<int32_t>(nusc.samples().size())) {
    return absl::OutOfRangeError(absl::StrCat("sample index ", sample, " is out of range"));
  }
  if (options.nsweeps < 1) {
    return absl::InvalidArgumentError(absl::StrCat("nsweeps = ", options.nsweeps, " < 1"));
  }
  const int32_t ref = nusc.SampleDataOf(sample, options.channel);
  if (ref == kNone) {
    return absl::NotFoundError(absl::StrCat("sample ", nusc.samples()[sample].token.ToString(),
                                            " has no keyframe ", options.channel, " sample_data"));
  }
  const SampleData& ref_sd = nusc.sample_data()[ref];
  const Eigen::Matrix4d ref_from_car = EgoFromSensor(nusc, ref_sd).inverse().ToMatrix();
  const Eigen::Matrix4d car_from_global = GlobalFromEgo(nusc, ref_sd).inverse().ToMatrix();
  const double ref_time_s = 1e-6 * static_cast<double>(ref_sd.timestamp_us);

  std::vector<PointCloud> clouds;
  std::vector<Eigen::Matrix4d> transforms;
  std::vector<double> lags;
  clouds.reserve(options.nsweeps);
  for (int32_t sd_index = ref;
       sd_index != kNone && static_cast<int>(clouds.size()) < options.nsweeps;
       sd_index = nusc.sample_data()[sd_index].prev) {
    const SampleData& sd = nusc.sample_data()[sd_index];
    BEVEL_ASSIGN_OR_RETURN(PointCloud cloud, ReadPcdBin(nusc.PathOf(sd), options.point_file_limit));
    clouds.push_back(std::move(cloud));
    const Eigen::Matrix4d global_from_car = GlobalFromEgo(nusc, sd).ToMatrix();
    const Eigen::Matrix4d car_from_current = EgoFromSensor(nusc, sd).ToMatrix();
    const Eigen::Matrix4d car_from_sweep =
        RefEgoFromSweep(car_from_global, global_from_car, car_from_current);
    transforms.push_back(
        options.frame == SweepFrame::kReferenceSensor
            ? Eigen::Matrix4d(Eigen::Matrix4d(ref_from_car * car_from_global) * global_from_car) *
                  car_from_current
            : car_from_sweep);
    lags.push_back(ref_time_s - 1e-6 * static_cast<double>(sd.timestamp_us));
  }
  std::vector<const PointCloud*> pointers;
  for (const PointCloud& c : clouds) pointers.push_back(&c);
  PointCloud out;
  AccumulateLoaded(pointers, transforms, lags, options.min_distance_m, &out);
  return out;
}

}  // namespace bevel::nuscenes
