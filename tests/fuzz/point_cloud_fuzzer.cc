// .pcd.bin reading and sweep accumulation. The input is written over the point file of one
// LIDAR_TOP sweep of a tiny valid dataroot, then:
//   - ReadPcdBin of it: OK (a whole number of 20-byte points, x/y/z/intensity finite) or an error;
//   - AccumulateLoaded of what it read, with the keyframe's points, as the synthetic pipeline
//     calls it;
//   - AccumulateSweeps of the keyframe after the sweep, in both output frames: it reads the
//     keyframe's file and then this one, so it must fail exactly when ReadPcdBin failed.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/point_cloud.h"
#include "datasets/nuscenes/sweeps.h"
#include "tests/fuzz/fuzz_support.h"

namespace bevel::fuzz {
namespace {

using nuscenes::PointCloud;

void Check(bool ok, const std::string& what) {
  if (!ok) Die(absl::StrCat("point cloud contract: ", what));
}

void CheckAccumulated(const PointCloud& out, size_t max_points) {
  Check(out.xyzi.size() % PointCloud::kStride == 0, "xyzi holds whole points");
  Check(out.size() <= max_points, "accumulation added points");
  Check(out.time_lag_s.size() == out.size(), "one time lag per point");
}

struct State {
  TinyDataset tiny = BuildTinyDataset("point-cloud-fuzzer");
  std::unique_ptr<nuscenes::NuScenes> nusc = LoadOrDie(tiny);
  PointCloud keyframe;
};

}  // namespace
}  // namespace bevel::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace bevel::fuzz;
  using bevel::nuscenes::PointCloud;
  static State& state = *[] {
    auto* s = new State();
    const bevel::nuscenes::NuScenes& n = *s->nusc;
    const int32_t ref = n.SampleDataOf(s->tiny.sweep_sample, "LIDAR_TOP");
    auto keyframe = bevel::nuscenes::ReadPcdBin(n.PathOf(n.sample_data()[ref]));
    if (!keyframe.ok()) Die(keyframe.status().ToString());
    s->keyframe = *std::move(keyframe);
    return s;
  }();

  WriteFileOrDie(state.tiny.sweep_file, Bytes(data, size));
  absl::StatusOr<PointCloud> cloud = bevel::nuscenes::ReadPcdBin(state.tiny.sweep_file);
  Report("ReadPcdBin", cloud.status());
  if (cloud.ok()) {
    Check(size % 20 == 0 && cloud->size() == size / 20, "one point per 20 bytes");
    Check(cloud->xyzi.size() == cloud->size() * PointCloud::kStride, "4 floats per point");
    Check(cloud->time_lag_s.empty(), "a read cloud has no time lags");
    Eigen::Matrix4d moved = Eigen::Matrix4d::Identity();
    moved.block<3, 1>(0, 3) = Eigen::Vector3d(-2.5, 0.25, 0.0);
    PointCloud out;
    bevel::nuscenes::AccumulateLoaded({&state.keyframe, &*cloud},
                                      {Eigen::Matrix4d::Identity(), moved}, {0.0, 0.25}, 1.0, &out);
    CheckAccumulated(out, state.keyframe.size() + cloud->size());
  }
  for (auto frame : {bevel::nuscenes::SweepFrame::kReferenceSensor,
                     bevel::nuscenes::SweepFrame::kReferenceEgo}) {
    bevel::nuscenes::SweepOptions options;
    options.frame = frame;
    auto swept = bevel::nuscenes::AccumulateSweeps(*state.nusc, state.tiny.sweep_sample, options);
    Report("AccumulateSweeps", swept.status());
    Check(swept.ok() == cloud.ok(),
          absl::StrCat("AccumulateSweeps says ", swept.status().ToString(),
                       " where ReadPcdBin says ", cloud.status().ToString()));
    if (swept.ok()) {
      // The keyframe, this sweep and the keyframe before it.
      CheckAccumulated(*swept, 2 * state.keyframe.size() + cloud->size());
    }
  }
  return 0;
}
