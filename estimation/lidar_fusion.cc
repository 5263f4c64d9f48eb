#include "estimation/lidar_fusion.h"

#include <algorithm>
#include <cmath>

#include "Eigen/LU"
#include "estimation/estimator_registry.h"
#include "estimation/estimators.h"

namespace bevel::estimation {
namespace {

using Mat4 = Eigen::Matrix4d;

bool FromPoints(const BoxFit& fit) { return (fit.flags & (kTooFewPoints | kOversized)) == 0; }

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// One measurement of the fused filter: a position (a refitted centre) or a velocity (a sweep
// flow), at its own time.
struct Event {
  double t_s = 0;  // relative to the final keyframe (only differences are used)
  bool velocity = false;
  Eigen::Vector2d z = Eigen::Vector2d::Zero();
  Eigen::Matrix2d R = Eigen::Matrix2d::Identity();
  int keyframe = -1;  // a centre's keyframe index; -1 for a flow
};

struct FilterRun {
  std::vector<Eigen::Vector4d> x_f, x_p;
  std::vector<Mat4> P_f, P_p, F;
};

// Constant velocity with white acceleration of spread sigma_a; `use[i]` false: event i is
// predicted to only. Started as kalman_rts starts (the first centre, its variances and SPEC.md
// section 8's initial velocity variance), so that with no flow it is kalman_rts on the refitted
// centres; a flow before the first centre starts it diffuse in position instead.
FilterRun Forward(const std::vector<Event>& events, const std::vector<bool>& use, double sigma_a,
                  double initial_velocity_var) {
  const size_t n = events.size();
  FilterRun run{std::vector<Eigen::Vector4d>(n), std::vector<Eigen::Vector4d>(n),
                std::vector<Mat4>(n), std::vector<Mat4>(n), std::vector<Mat4>(n, Mat4::Identity())};
  Eigen::Vector2d start = Eigen::Vector2d::Zero();
  for (const Event& e : events) {
    if (!e.velocity) {
      start = e.z;
      break;
    }
  }
  for (size_t i = 0; i < n; ++i) {
    if (i == 0 && !events[0].velocity) {
      run.x_f[0] = run.x_p[0] = Eigen::Vector4d(start.x(), start.y(), 0, 0);
      run.P_f[0] = run.P_p[0] = Eigen::Vector4d(events[0].R(0, 0), events[0].R(1, 1),
                                                initial_velocity_var, initial_velocity_var)
                                    .asDiagonal();
      continue;
    }
    if (i == 0) {
      run.x_p[0] << start, 0, 0;
      run.P_p[0] =
          Eigen::Vector4d(1e4, 1e4, initial_velocity_var, initial_velocity_var).asDiagonal();
    } else {
      const double dt = events[i].t_s - events[i - 1].t_s;
      Mat4& Fi = run.F[i];
      Fi(0, 2) = Fi(1, 3) = dt;
      const Mat4 Q = ConstantVelocityProcessNoise(sigma_a, dt);
      run.x_p[i] = Fi * run.x_f[i - 1];
      run.P_p[i] = Fi * run.P_f[i - 1] * Fi.transpose() + Q;
    }
    run.x_f[i] = run.x_p[i];
    run.P_f[i] = run.P_p[i];
    if (!use[i]) continue;
    Eigen::Matrix<double, 2, 4> H = Eigen::Matrix<double, 2, 4>::Zero();
    const int at = events[i].velocity ? 2 : 0;
    H(0, at) = H(1, at + 1) = 1;
    const Eigen::Matrix2d S = H * run.P_p[i] * H.transpose() + events[i].R;
    const Eigen::Matrix<double, 4, 2> K = run.P_p[i] * H.transpose() * S.inverse();
    run.x_f[i] = run.x_p[i] + K * (events[i].z - H * run.x_p[i]);
    run.P_f[i] = (Mat4::Identity() - K * H) * run.P_p[i];
  }
  return run;
}

// Rauch-Tung-Striebel over a forward run: the smoothed states and covariances.
void Smooth(const FilterRun& run, std::vector<Eigen::Vector4d>* x_s, std::vector<Mat4>* P_s) {
  *x_s = run.x_f;
  *P_s = run.P_f;
  for (size_t i = run.x_f.size() - 1; i-- > 0;) {
    const Mat4 G = run.P_f[i] * run.F[i + 1].transpose() * run.P_p[i + 1].inverse();
    (*x_s)[i] = run.x_f[i] + G * ((*x_s)[i + 1] - run.x_p[i + 1]);
    (*P_s)[i] = run.P_f[i] + G * ((*P_s)[i + 1] - run.P_p[i + 1]) * G.transpose();
  }
}

// The refitted centres and the flows that succeeded, in time order (a flow's mid-time comes
// before its keyframe).
std::vector<Event> Events(const LidarEstimatorConfig& c, const FusedParts& parts) {
  std::vector<Event> events;
  const int64_t t_final = parts.timestamp_us.back();
  const double flow_var = c.fused_flow_std_mps() * c.fused_flow_std_mps();
  for (size_t k = 0; k < parts.fits.size(); ++k) {
    const double t = 1e-6 * static_cast<double>(parts.timestamp_us[k] - t_final);
    const SweepFlow& flow = parts.flows[k];
    if (flow.ok) {
      events.push_back(
          {t - flow.mid_lag_s, true, flow.velocity, flow_var * Eigen::Matrix2d::Identity()});
    }
    events.push_back(
        {t, false, parts.fits[k].centre, parts.fits[k].covariance, static_cast<int>(k)});
  }
  std::stable_sort(events.begin(), events.end(),
                   [](const Event& a, const Event& b) { return a.t_s < b.t_s; });
  return events;
}

}  // namespace

FusedParts ComputeFusedParts(const LidarEstimatorConfig& c, const EstimatorConfig& estimators,
                             const Track& noisy, const std::vector<TargetPoints>& points) {
  const size_t n = noisy.size();
  FusedParts parts;
  parts.initial_velocity_var = estimators.initial_velocity_var();
  std::vector<std::vector<Eigen::Vector2d>> clusters(n);
  std::vector<double> lengths, widths;
  for (size_t k = 0; k < n; ++k) {
    parts.timestamp_us.push_back(noisy[k].timestamp_us);
    clusters[k] = TargetCluster(c, noisy[k], points[k], -1.0, kKeyframeSweepLagS);
    lengths.push_back(noisy[k].box.l);
    widths.push_back(noisy[k].box.w);
  }
  // One size for the track: along each axis, the largest extent the points show at a
  // keyframe where they show both edges (as FitRectangle judges it), else the noisy sizes'
  // median.
  Track sized = noisy;
  const double median_length = Median(lengths), median_width = Median(widths);
  for (size_t k = 0; k < n; ++k) {
    sized[k].box.l = median_length;
    sized[k].box.w = median_width;
  }
  double length = 0, width = 0;
  for (size_t k = 0; k < n; ++k) {
    const BoxFit fit = FitRectangle(c, estimators, sized[k], clusters[k]);
    if (!FromPoints(fit)) continue;
    if (fit.extent_m.x() >= 0.9 * median_length) length = std::max(length, fit.extent_m.x());
    if (fit.extent_m.y() >= 0.9 * median_width) width = std::max(width, fit.extent_m.y());
  }
  if (length == 0) length = median_length;
  if (width == 0) width = median_width;
  parts.length_m = length;
  parts.width_m = width;
  Track refit = noisy;
  std::vector<Eigen::Matrix2d> R(n);
  for (size_t k = 0; k < n; ++k) {
    sized[k].box.l = length;
    sized[k].box.w = width;
    parts.fits.push_back(FitRectangle(c, estimators, sized[k], clusters[k]));
    refit[k].box.x = parts.fits[k].centre.x();
    refit[k].box.y = parts.fits[k].centre.y();
    R[k] = parts.fits[k].covariance;
  }
  // The flows start from the noisy boxes' and the refitted centres' smoothed velocities, and
  // search around the refitted centre where the points gave one.
  const std::vector<Eigen::Vector4d> noisy_states = KalmanRtsStates(estimators, noisy);
  const std::vector<Eigen::Vector4d> refit_states = KalmanRtsStates(estimators, refit, &R);
  for (size_t k = 0; k < n; ++k) {
    TrackFrame frame = sized[k];
    if (FromPoints(parts.fits[k])) {
      frame.box.x = parts.fits[k].centre.x();
      frame.box.y = parts.fits[k].centre.y();
    }
    std::vector<Eigen::Vector2d> starts = {noisy_states[k].tail<2>()};
    if (refit_states[k].allFinite()) starts.push_back(refit_states[k].tail<2>());
    parts.flows.push_back(SweepFlowOfFrame(c, estimators, frame, points[k], starts));
  }
  return parts;
}

Estimate FuseParts(const LidarEstimatorConfig& c, const FusedParts& parts, bool along_heading,
                   int target) {
  const int last_k = static_cast<int>(parts.fits.size()) - 1;
  const int target_k = target < 0 || target > last_k ? last_k : target;
  Estimate out;
  bool any_fit = false;
  for (const BoxFit& fit : parts.fits) {
    out.flags |= fit.flags;
    any_fit |= FromPoints(fit);
  }
  const std::vector<Event> events = Events(c, parts);
  // The gate: each flow against the centres' smoothed velocity at its time.
  std::vector<bool> use(events.size());
  for (size_t i = 0; i < events.size(); ++i) use[i] = !events[i].velocity;
  const double initial_var = parts.initial_velocity_var;
  const FilterRun centres = Forward(events, use, c.fused_sigma_a_mps2(), initial_var);
  std::vector<Eigen::Vector4d> x_s;
  std::vector<Mat4> P_s;
  Smooth(centres, &x_s, &P_s);
  int flows = 0;
  const double gate2 = c.fused_gate_sigma() * c.fused_gate_sigma();
  for (size_t i = 0; i < events.size(); ++i) {
    if (!events[i].velocity) continue;
    const Eigen::Vector2d innovation = events[i].z - x_s[i].tail<2>();
    const Eigen::Matrix2d S = P_s[i].bottomRightCorner<2, 2>() + events[i].R;
    use[i] = innovation.dot(S.inverse() * innovation) <= gate2;
    flows += use[i];
  }
  if (flows == 0) out.flags |= kRegistrationFailed;
  if (flows == 0 && !any_fit) out.flags |= kFallback;
  const FilterRun fused = Forward(events, use, c.fused_sigma_a_mps2(), initial_var);
  // The target keyframe's centre event: at the last keyframe the filtered state (the smoothed
  // one there, as causal windows have always had it); before it (an offline window's target),
  // the smoothed state.
  size_t at = events.size() - 1;
  while (at > 0 && events[at].keyframe != target_k) --at;
  const bool at_last = target_k == last_k;
  if (at_last) {
    out.velocity = fused.x_f.back().tail<2>();
    out.covariance = fused.P_f.back().bottomRightCorner<2, 2>();
  } else {
    std::vector<Eigen::Vector4d> fused_x_s;
    std::vector<Mat4> fused_P_s;
    Smooth(fused, &fused_x_s, &fused_P_s);
    out.velocity = fused_x_s[at].tail<2>();
    out.covariance = fused_P_s[at].bottomRightCorner<2, 2>();
  }
  if (along_heading) {
    // Projected on one axis, the covariance is singular: no Gaussian to score.
    out.covariance.setConstant(std::nan(""));
    const double yaw = parts.fits[target_k].yaw;
    const Eigen::Vector2d u(std::cos(yaw), std::sin(yaw));
    out.velocity = out.velocity.dot(u) * u;
  }
  if (!out.velocity.allFinite()) {
    // The centres' filter: filtered at the last keyframe, smoothed before it.
    out.velocity = (at_last ? centres.x_f.back() : x_s[at]).tail<2>();
    if (!along_heading) {
      out.covariance = (at_last ? centres.P_f.back() : P_s[at]).bottomRightCorner<2, 2>();
    }
    out.flags |= kFallback;
  }
  return out;
}

BEVEL_REGISTER_ESTIMATORS(
    lidar_fused, 140, true,
    {{"lidar_fused", "Sweep flow at every keyframe, gated and fused with one-size refits",
      "#98df8a"},
     {"lidar_fused_heading", "lidar_fused along the refitted heading", "#e377c2"}},
    [](const EstimatorInput& in) {
      const FusedParts parts = ComputeFusedParts(in.lidar, in.estimators, in.noisy, in.points);
      return std::vector<Estimate>{FuseParts(in.lidar, parts, false, in.target),
                                   FuseParts(in.lidar, parts, true, in.target)};
    })

}  // namespace bevel::estimation
