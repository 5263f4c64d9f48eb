#include "estimation/box_noise.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "base/geometry/rigid_transform.h"
#include "base/textproto.h"

namespace bevel::estimation {

absl::Status ResolveNoiseConfig(NoiseConfig* c) {
  // Every field explicit, so that the run directory's config says all.
  FillScalarDefaults(c);
  const auto* d = c->GetDescriptor();
  const auto* r = c->GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const auto* f = d->field(i);
    if (f->cpp_type() != google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE) continue;
    const double v = r->GetDouble(*c, f);
    if (!std::isfinite(v) || v < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("NoiseConfig.", f->name(), ": ", v, " must be finite and >= 0"));
    }
  }
  if (c->occlusion_points() < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "NoiseConfig.occlusion_points: ", c->occlusion_points(), " must be at least 1"));
  }
  if (c->temporal_correlation() >= 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "NoiseConfig.temporal_correlation: ", c->temporal_correlation(), " must be < 1"));
  }
  const double p = c->p_flip() * (1 + c->side_flip_ratio()) + c->yaw_uniform_prob();
  if (p > 1 || c->depth_outlier_prob() > 1) {
    return absl::InvalidArgumentError("NoiseConfig.p_flip: the yaw mixture's weights exceed 1");
  }
  return absl::OkStatus();
}

double NoiseRng::Uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }

double NoiseRng::Normal(double mean, double std) {
  const double u1 = 1.0 - Uniform(), u2 = Uniform();
  return mean + std * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

double NoiseRng::Laplace(double location, double scale) {
  const double u = Uniform() - 0.5;  // [-0.5, 0.5)
  const double a = std::max(1e-300, 1.0 - 2.0 * std::abs(u));
  return location - scale * (u < 0 ? -1.0 : 1.0) * std::log(a);
}

BoxNoise::Offsets BoxNoise::DrawOffsets(double d, NoiseRng& rng) const {
  const double s = config_.scale();
  Offsets o;
  o.depth = d * (std::exp(rng.Normal(0, config_.depth_log_std() * s)) - 1);
  if (rng.Uniform() < config_.depth_outlier_prob()) {
    o.depth +=
        rng.Laplace(0, s * (config_.depth_outlier_base_m() + config_.depth_outlier_per_m() * d));
  }
  o.lateral = rng.Laplace(0, config_.lateral_per_m() * s * d);
  o.height = rng.Laplace(config_.height_loc_m() * s,
                         s * (config_.height_base_m() + config_.height_per_m() * d));
  return o;
}

BoxState BoxNoise::PerturbWith(const BoxState& box, const Eigen::Vector2d& ego_xy, const Offsets& o,
                               double growth, NoiseRng& rng) const {
  const double s = config_.scale();
  const Eigen::Vector2d rel(box.x - ego_xy.x(), box.y - ego_xy.y());
  const double range = rel.norm();
  const double d = std::max(range, 1.0);
  const Eigen::Vector2d los = range > 1e-9 ? Eigen::Vector2d(rel / range) : Eigen::Vector2d(1, 0);
  const Eigen::Vector2d across(-los.y(), los.x());
  BoxState out = box;
  out.x += o.depth * los.x() + o.lateral * across.x();
  out.y += o.depth * los.y() + o.lateral * across.y();
  out.z += o.height;
  // Size: toward the class mean, one shared factor, then per-dimension noise and floors.
  const double k = config_.size_shrink();
  const double factor = std::exp(rng.Normal(0, config_.size_log_std() * s));
  out.l =
      std::max(config_.min_length_m(), (box.l + k * (config_.mean_length_m() - box.l)) * factor +
                                           rng.Laplace(0, config_.length_laplace_m() * s));
  out.w = std::max(config_.min_width_m(), (box.w + k * (config_.mean_width_m() - box.w)) * factor +
                                              rng.Laplace(0, config_.width_laplace_m() * s));
  out.h =
      std::max(config_.min_height_m(), (box.h + k * (config_.mean_height_m() - box.h)) * factor +
                                           rng.Laplace(0, config_.height_laplace_m() * s));
  // Yaw: a four-part mixture.
  const double u = rng.Uniform();
  const double p_flip = config_.p_flip(), p_side = config_.side_flip_ratio() * p_flip;
  double dyaw;
  if (u < p_flip) {
    dyaw = rng.Laplace(M_PI, config_.flip_scale_rad());
  } else if (u < p_flip + p_side) {
    dyaw = rng.Laplace(rng.Uniform() < 0.5 ? M_PI / 2 : -M_PI / 2, config_.flip_scale_rad());
  } else if (u < p_flip + p_side + config_.yaw_uniform_prob()) {
    dyaw = -M_PI + 2 * M_PI * rng.Uniform() - box.yaw;  // uniform absolute yaw
  } else {
    dyaw = rng.Laplace(0, growth * s * (config_.yaw_base_rad() + config_.yaw_per_m() * d));
  }
  out.yaw = geometry::WrapToPi(box.yaw + dyaw);
  return out;
}

BoxState BoxNoise::Perturb(const BoxState& box, const Eigen::Vector2d& ego_xy,
                           NoiseRng& rng) const {
  const double d = std::max(std::hypot(box.x - ego_xy.x(), box.y - ego_xy.y()), 1.0);
  return PerturbWith(box, ego_xy, DrawOffsets(d, rng), 1.0, rng);
}

Track BoxNoise::Apply(const Track& truth, int64_t window_id) const {
  // A seed per (config seed, window): splitmix of both.
  uint64_t z = config_.seed() * 0x9e3779b97f4a7c15ULL + static_cast<uint64_t>(window_id) + 1;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  NoiseRng rng(z ^ (z >> 31));
  const double rho = config_.temporal_correlation();
  Track out = truth;
  Offsets previous{0, 0, 0};
  for (size_t k = 0; k < truth.size(); ++k) {
    const BoxState& b = truth[k].box;
    const double d =
        std::max(std::hypot(b.x - truth[k].ego_xy.x(), b.y - truth[k].ego_xy.y()), 1.0);
    Offsets o = DrawOffsets(d, rng);
    if (rho > 0 && k > 0) {
      // AR(1) about the height's location: same marginal spread, errors that persist.
      const double keep = std::sqrt(1 - rho * rho);
      const double loc = config_.height_loc_m() * config_.scale();
      o.depth = rho * previous.depth + keep * o.depth;
      o.lateral = rho * previous.lateral + keep * o.lateral;
      o.height = loc + rho * (previous.height - loc) + keep * (o.height - loc);
    }
    previous = o;
    // Occluded targets: the same draws, grown.
    double growth = 1.0;
    if (config_.occlusion_gain() > 0 && truth[k].num_lidar_pts >= 0) {
      growth += config_.occlusion_gain() *
                (1.0 - std::min(1.0, truth[k].num_lidar_pts / config_.occlusion_points()));
    }
    const double loc = config_.height_loc_m() * config_.scale();
    const Offsets grown = growth == 1.0 ? o
                                        : Offsets{growth * o.depth, growth * o.lateral,
                                                  loc + growth * (o.height - loc)};
    out[k].box = PerturbWith(b, truth[k].ego_xy, grown, growth, rng);
  }
  return out;
}

}  // namespace bevel::estimation
