#include "datasets/nuscenes/test/small_dataset.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "base/geometry/box.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/point_cloud.h"

namespace bevel::nuscenes::testing {

using geometry::RigidTransform;

SmallDataset::SmallDataset(int num_samples, int sweeps_between, double ego_speed,
                           const std::string& scene_name, double ego_yaw)
    : ego_speed_mps(ego_speed), ego_yaw_rad(ego_yaw) {
  builder.AddStandardTaxonomy();
  const int32_t log = builder.AddLog("handmade-town", "handmade-log");
  builder.AddMap("semantic_prior", "maps/handmade.png", {log});
  rig = builder.AddNuScenesRig();
  scene = builder.AddScene(scene_name, "hand-made test scene", log);
  const int64_t sweep_step_us = kKeyframeStepUs / (sweeps_between + 1);
  for (int k = 0; k < num_samples; ++k) {
    const int64_t t = kStartUs + k * kKeyframeStepUs;
    const int32_t sample = builder.AddSample(scene, t);
    samples.push_back(sample);
    if (k > 0) {
      // The sweeps before this keyframe; their sample_token names this (nearby) keyframe.
      for (int s = sweeps_between; s >= 1; --s) {
        const int64_t ts = t - s * sweep_step_us;
        lidar_sample_data.push_back(builder.AddSampleData(
            sample, rig.lidar, ts, EgoAt(ts), false,
            absl::StrCat("sweeps/LIDAR_TOP/handmade__LIDAR_TOP__", ts, ".pcd.bin")));
      }
    }
    lidar_sample_data.push_back(builder.AddSampleData(
        sample, rig.lidar, t, EgoAt(t), true,
        absl::StrCat("samples/LIDAR_TOP/handmade__LIDAR_TOP__", t, ".pcd.bin")));
    for (int c = 0; c < 6; ++c) {
      builder.AddSampleData(sample, rig.cameras[c], t, EgoAt(t), true,
                            absl::StrCat("samples/", kCameraChannels[c], "/handmade__",
                                         kCameraChannels[c], "__", t, ".jpg"),
                            rig.image_width, rig.image_height);
    }
  }
  for (size_t i = 0; i < lidar_sample_data.size(); ++i) {
    const float tag = static_cast<float>(i);
    lidar_points.push_back({10.f, 0.f, -1.f, tag, 0.f,  //
                            0.5f, 0.5f, 0.f, 7.f, 1.f,  // inside the 1 m square: dropped
                            -3.f, 4.f, 1.f, 200.f, 31.f});
  }
}

RigidTransform SmallDataset::EgoAt(int64_t timestamp_us) const {
  const double t = 1e-6 * static_cast<double>(timestamp_us - kStartUs);
  return RigidTransform::FromNuScenes({100.0 + ego_speed_mps * t * std::cos(ego_yaw_rad),
                                       200.0 + ego_speed_mps * t * std::sin(ego_yaw_rad), 0.0},
                                      geometry::QuaternionFromYaw(ego_yaw_rad));
}

int32_t SmallDataset::AddCar(const Eigen::Vector3d& start_global,
                             const Eigen::Vector2d& velocity_mps, std::vector<int> keyframes,
                             const std::string& category) {
  if (keyframes.empty()) {
    for (size_t k = 0; k < samples.size(); ++k) keyframes.push_back(static_cast<int>(k));
  }
  const int32_t instance = builder.AddInstance(category);
  for (int k : keyframes) {
    const double t = 0.5 * k;
    geometry::Box3d box;
    box.center_m = start_global + Eigen::Vector3d(velocity_mps.x() * t, velocity_mps.y() * t, 0);
    box.size_wlh_m = {1.95, 4.6, 1.73};
    box.rotation = geometry::QuaternionFromYaw(std::atan2(velocity_mps.y(), velocity_mps.x()));
    builder.AddAnnotation(instance, samples[k], box, 4, {"vehicle.moving"}, 50);
  }
  return instance;
}

std::string SmallDataset::Write(const std::string& dir) const {
  absl::Status status = builder.Write(dir, kVersion);
  for (size_t i = 0; status.ok() && i < lidar_sample_data.size(); ++i) {
    const SampleData& sd = builder.tables().sample_data[lidar_sample_data[i]];
    status = WritePcdBin(absl::StrCat(dir, "/", sd.filename), lidar_points[i]);
  }
  if (!status.ok()) {
    std::fprintf(stderr, "SmallDataset::Write: %s\n", status.ToString().c_str());
    std::abort();
  }
  return dir;
}

}  // namespace bevel::nuscenes::testing
