#include "experiments/paper_grade.h"

#include <cmath>
#include <map>
#include <string>

#include "absl/strings/str_cat.h"
#include "base/geometry/rigid_transform.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "estimation/box_noise.h"
#include "estimation/track.h"

namespace bevel::experiments {

absl::StatusOr<nuscenes::Results> PaperGradeTracks(const nuscenes::NuScenes& nusc,
                                                   estimation::NoiseConfig noise, uint64_t seed) {
  BEVEL_RETURN_IF_ERROR(estimation::ResolveNoiseConfig(&noise));
  const estimation::BoxNoise box_noise(noise);
  estimation::NoiseRng rng(seed);
  nuscenes::Results out;
  out.tracking = true;
  const Json meta = {{"use_camera", false},
                     {"use_lidar", true},
                     {"use_radar", false},
                     {"use_map", false},
                     {"use_external", false}};
  BEVEL_ASSIGN_OR_RETURN(out.meta_json, DumpJson(meta, -1));
  struct Last {
    double t_s, x, y;
  };
  std::map<int32_t, Last> last;  // instance -> its previous noisy centre
  for (int32_t scene = 0; scene < static_cast<int32_t>(nusc.scenes().size()); ++scene) {
    for (int32_t sample : nusc.SceneSamples(scene)) {
      const std::string token = nusc.samples()[sample].token.ToString();
      out.samples.push_back(token);
      std::vector<nuscenes::ResultBox>& boxes = out.boxes[token];
      const int32_t sd = nusc.SampleDataOf(sample, "LIDAR_TOP");
      if (sd == nuscenes::kNone) {
        return absl::NotFoundError(absl::StrCat("sample ", token, " has no LIDAR_TOP"));
      }
      const auto& ego = nusc.ego_poses()[nusc.sample_data()[sd].ego_pose].translation;
      const double t_s = 1e-6 * static_cast<double>(nusc.samples()[sample].timestamp_us);
      for (int32_t a : nusc.SampleAnnotations(sample)) {
        const nuscenes::SampleAnnotation& ann = nusc.sample_annotations()[a];
        if (nusc.CategoryNameOf(ann) != "vehicle.car") continue;
        estimation::BoxState truth;
        truth.x = ann.translation[0];
        truth.y = ann.translation[1];
        truth.z = ann.translation[2];
        truth.w = ann.size_wlh[0];
        truth.l = ann.size_wlh[1];
        truth.h = ann.size_wlh[2];
        truth.yaw = geometry::YawOf(ann.rotation);
        const estimation::BoxState b =
            box_noise.Perturb(truth, Eigen::Vector2d(ego[0], ego[1]), rng);
        nuscenes::ResultBox r;
        r.sample_token = token;
        r.translation = {b.x, b.y, b.z};
        r.size_wlh = {b.w, b.l, b.h};
        r.rotation = geometry::QuaternionFromYaw(geometry::WrapToPi(b.yaw));
        auto it = last.find(ann.instance);
        if (it != last.end() && t_s > it->second.t_s) {
          const double dt = t_s - it->second.t_s;
          r.velocity = {(b.x - it->second.x) / dt, (b.y - it->second.y) / dt};
        }
        last[ann.instance] = {t_s, b.x, b.y};
        r.name = "car";
        // Distinct scores that fall with the noisy box's range: with one score for all, the
        // devkit's TP errors would be those of a single box (its interpolation by confidence).
        r.score = 1.0 / (1.0 + std::hypot(b.x - ego[0], b.y - ego[1]) / 20.0);
        r.tracking_id = nusc.instances()[ann.instance].token.ToString();
        boxes.push_back(std::move(r));
      }
    }
  }
  return out;
}

}  // namespace bevel::experiments
