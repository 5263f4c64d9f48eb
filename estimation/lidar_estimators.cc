#include "estimation/lidar_estimators.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "Eigen/Eigenvalues"
#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "base/textproto.h"
#include "ceres/ceres.h"
#include "estimation/estimator_registry.h"
#include "estimation/estimators.h"
#include "nanoflann.hpp"

namespace bevel::estimation {
namespace {

constexpr double kDeg = M_PI / 180.0;

double WrapAngle(double a) { return std::remainder(a, 2 * M_PI); }

Eigen::Vector2d CentreOf(const TrackFrame& f) { return {f.box.x, f.box.y}; }

// Zhang et al.'s closeness criterion of the points' projections on the axes at `theta`.
double Closeness(const std::vector<Eigen::Vector2d>& pts, double theta) {
  const Eigen::Vector2d e1(std::cos(theta), std::sin(theta)), e2(-std::sin(theta), std::cos(theta));
  double min1 = 1e300, max1 = -1e300, min2 = 1e300, max2 = -1e300;
  for (const auto& p : pts) {
    const double c1 = p.dot(e1), c2 = p.dot(e2);
    min1 = std::min(min1, c1);
    max1 = std::max(max1, c1);
    min2 = std::min(min2, c2);
    max2 = std::max(max2, c2);
  }
  double score = 0;
  for (const auto& p : pts) {
    const double c1 = p.dot(e1), c2 = p.dot(e2);
    const double d1 = std::min(max1 - c1, c1 - min1), d2 = std::min(max2 - c2, c2 - min2);
    score += 1.0 / std::max(std::min(d1, d2), 0.01);
  }
  return score;
}

// Connected components of the occupied `gap`-sized grid cells (8-neighbourhood): points in
// touching cells are one object. Linear in the points, however dense a near car is.
std::vector<int> Clusters(const std::vector<Eigen::Vector2d>& pts, double gap) {
  absl::flat_hash_map<std::pair<int64_t, int64_t>, int> cell_index;
  std::vector<std::pair<int64_t, int64_t>> cells;
  std::vector<int> cell_of(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    const std::pair<int64_t, int64_t> key{static_cast<int64_t>(std::floor(pts[i].x() / gap)),
                                          static_cast<int64_t>(std::floor(pts[i].y() / gap))};
    auto [it, inserted] = cell_index.try_emplace(key, static_cast<int>(cells.size()));
    if (inserted) cells.push_back(key);
    cell_of[i] = it->second;
  }
  std::vector<int> component(cells.size(), -1);
  std::vector<int> stack;
  for (size_t start = 0; start < cells.size(); ++start) {
    if (component[start] >= 0) continue;
    component[start] = static_cast<int>(start);
    stack.assign(1, static_cast<int>(start));
    while (!stack.empty()) {
      const auto [cx, cy] = cells[stack.back()];
      stack.pop_back();
      for (int64_t dx = -1; dx <= 1; ++dx) {
        for (int64_t dy = -1; dy <= 1; ++dy) {
          const auto it = cell_index.find({cx + dx, cy + dy});
          if (it == cell_index.end() || component[it->second] >= 0) continue;
          component[it->second] = static_cast<int>(start);
          stack.push_back(it->second);
        }
      }
    }
  }
  std::vector<int> label(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) label[i] = component[cell_of[i]];
  return label;
}

BoxFit NoisyBoxFit(const EstimatorConfig& estimators, const TrackFrame& noisy, int points,
                   uint32_t flags) {
  BoxFit fit;
  fit.centre = CentreOf(noisy);
  fit.yaw = noisy.box.yaw;
  fit.covariance = MeasurementCovariance(estimators, fit.centre, noisy.ego_xy);
  fit.points = points;
  fit.flags = flags;
  return fit;
}

Eigen::Matrix2d Rot(double theta) {
  Eigen::Matrix2d r;
  r << std::cos(theta), -std::sin(theta), std::sin(theta), std::cos(theta);
  return r;
}

// Point-to-line along the target's normal (zero where the target is not line-like), plus a
// weak point-to-point term that keeps the problem well posed on a single straight side.
struct IcpResidual {
  Eigen::Vector2d p, q, n;
  template <typename T>
  bool operator()(const T* x, T* r) const {
    const T c = ceres::cos(x[0]), s = ceres::sin(x[0]);
    const T ex = c * p.x() - s * p.y() + x[1] - q.x();
    const T ey = s * p.x() + c * p.y() + x[2] - q.y();
    const double w = n.squaredNorm() > 0 ? 0.1 : 1.0;
    r[0] = n.x() * ex + n.y() * ey;
    r[1] = w * ex;
    r[2] = w * ey;
    return true;
  }
};

// A point set as nanoflann reads it.
struct PointSet2 {
  const std::vector<Eigen::Vector2d>* points;
  size_t kdtree_get_point_count() const { return points->size(); }
  double kdtree_get_pt(size_t i, size_t d) const { return (*points)[i][static_cast<int>(d)]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const {
    return false;
  }
};
using KdTree2 = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, PointSet2>,
                                                    PointSet2, 2>;

// Pair velocity residuals (in units of std) of v(tau) = v0 + a tau.
struct LinearVelocityResidual {
  double tau, std;
  Eigen::Vector2d v;
  template <typename T>
  bool operator()(const T* x, T* r) const {
    r[0] = (x[0] + x[2] * tau - v.x()) / std;
    r[1] = (x[1] + x[3] * tau - v.y()) / std;
    return true;
  }
};
// A zero-mean prior on the acceleration: with three pairs, one bad pair must not tilt the line.
struct AccelerationPrior {
  double std;
  template <typename T>
  bool operator()(const T* x, T* r) const {
    r[0] = x[2] / std;
    r[1] = x[3] / std;
    return true;
  }
};

// The velocity at tau = 0 from (tau_i, v_i): a Cauchy-robust linear fit in time with a prior
// on the acceleration (the mean for a single pair).
Eigen::Vector2d RobustVelocityAtZero(const LidarEstimatorConfig& c, const std::vector<double>& tau,
                                     const std::vector<Eigen::Vector2d>& v) {
  if (v.size() < 2) return v.front();
  double x[4] = {v.front().x(), v.front().y(), 0, 0};
  ceres::Problem problem;
  for (size_t i = 0; i < v.size(); ++i) {
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<LinearVelocityResidual, 2, 4>(
            new LinearVelocityResidual{tau[i], c.pair_velocity_std_mps(), v[i]}),
        new ceres::CauchyLoss(1.0), x);
  }
  problem.AddResidualBlock(new ceres::AutoDiffCostFunction<AccelerationPrior, 2, 4>(
                               new AccelerationPrior{c.acceleration_prior_mps2()}),
                           nullptr, x);
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 50;
  options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  const Eigen::Vector2d out(x[0], x[1]);
  return out.allFinite() ? out : v.front();
}

// Velocity of the noisy boxes' Kalman + RTS at the target frame: fallbacks and initial guesses.
Eigen::Vector2d NoisyKalmanVelocity(const EstimatorConfig& estimators, const Track& noisy,
                                    int target) {
  return KalmanRtsStates(estimators, noisy)[TargetIndex(noisy, target)].tail<2>();
}

// One point per occupied `cell` (their centroid).
std::vector<Eigen::Vector2d> Thin(const std::vector<Eigen::Vector2d>& pts, double cell) {
  absl::flat_hash_map<std::pair<int64_t, int64_t>, std::pair<Eigen::Vector2d, int>> cells;
  std::vector<std::pair<int64_t, int64_t>> order;
  for (const auto& p : pts) {
    const std::pair<int64_t, int64_t> key{static_cast<int64_t>(std::floor(p.x() / cell)),
                                          static_cast<int64_t>(std::floor(p.y() / cell))};
    auto [it, inserted] = cells.try_emplace(key, Eigen::Vector2d::Zero(), 0);
    if (inserted) order.push_back(key);
    it->second.first += p;
    ++it->second.second;
  }
  std::vector<Eigen::Vector2d> out;
  out.reserve(order.size());
  for (const auto& key : order) {
    const auto& [sum, n] = cells[key];
    out.push_back(sum / n);
  }
  return out;
}

// A registration target: thinned points, their k-d tree and line normals, built once for every
// start.
class IcpTarget {
 public:
  explicit IcpTarget(std::vector<Eigen::Vector2d> points)
      : points_(std::move(points)),
        set_{&points_},
        tree_(2, set_, nanoflann::KDTreeSingleIndexAdaptorParams(10)),
        normal_(points_.size(), Eigen::Vector2d::Zero()) {
    tree_.buildIndex();
    // Normals from each point's neighbours: point-to-line where the surface is a line, which
    // lets the source slide along a car's side instead of locking onto the wrong points.
    const size_t k = std::min<size_t>(8, points_.size());
    std::vector<size_t> idx(k);
    std::vector<double> d2(k);
    for (size_t i = 0; i < points_.size(); ++i) {
      nanoflann::KNNResultSet<double> result(k);
      result.init(idx.data(), d2.data());
      tree_.findNeighbors(result, points_[i].data(), nanoflann::SearchParams(10));
      Eigen::Vector2d mean = Eigen::Vector2d::Zero();
      for (size_t j = 0; j < k; ++j) mean += points_[idx[j]] / static_cast<double>(k);
      Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
      for (size_t j = 0; j < k; ++j) {
        const Eigen::Vector2d d = points_[idx[j]] - mean;
        cov += d * d.transpose();
      }
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
      if (eig.eigenvalues()(1) > 0 && eig.eigenvalues()(0) < 0.05 * eig.eigenvalues()(1)) {
        normal_[i] = eig.eigenvectors().col(0);
      }
    }
  }
  IcpTarget(const IcpTarget&) = delete;  // the tree points into points_
  IcpTarget& operator=(const IcpTarget&) = delete;

  size_t size() const { return points_.size(); }
  const Eigen::Vector2d& point(size_t j) const { return points_[j]; }
  const Eigen::Vector2d& normal(size_t j) const { return normal_[j]; }
  // The nearest point's index and squared distance.
  double Nearest(const Eigen::Vector2d& q, size_t* j) const {
    double dist2 = 0;
    nanoflann::KNNResultSet<double> result(1);
    result.init(j, &dist2);
    tree_.findNeighbors(result, q.data(), nanoflann::SearchParams(10));
    return dist2;
  }

 private:
  std::vector<Eigen::Vector2d> points_;
  PointSet2 set_;
  KdTree2 tree_;
  std::vector<Eigen::Vector2d> normal_;
};

PlanarMotion RegisterPrepared(const LidarEstimatorConfig& c,
                              const std::vector<Eigen::Vector2d>& source, const IcpTarget& target,
                              const PlanarMotion& initial) {
  PlanarMotion m = initial;
  m.ok = false;
  m.correspondences = 0;
  double x[3] = {initial.theta, initial.t.x(), initial.t.y()};
  const int iterations = std::max(1, c.icp_iterations());
  for (int it = 0; it < iterations; ++it) {
    // Wide gates first, from a guess that may be off by metres, then the configured one.
    const double gate = c.icp_max_correspondence_m() * (it < iterations / 3       ? 4.0
                                                        : it < 2 * iterations / 3 ? 2.0
                                                                                  : 1.0);
    const Eigen::Matrix2d R = Rot(x[0]);
    const Eigen::Vector2d t(x[1], x[2]);
    ceres::Problem problem;
    int pairs = 0;
    for (const auto& p : source) {
      size_t j = 0;
      if (target.Nearest(R * p + t, &j) > gate * gate) continue;
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<IcpResidual, 3, 3>(
                                   new IcpResidual{p, target.point(j), target.normal(j)}),
                               new ceres::HuberLoss(c.icp_huber_m()), x);
      ++pairs;
    }
    m.correspondences = pairs;
    if (pairs < std::max(3, c.min_points() / 2)) return m;
    const double before[3] = {x[0], x[1], x[2]};
    ceres::Solver::Options options;
    options.linear_solver_type = ceres::DENSE_QR;
    options.max_num_iterations = 5;  // the correspondences change after each solve anyway
    options.num_threads = 1;
    ceres::Solver::Summary summary;
    ceres::Solve(options, &problem, &summary);
    const double step = std::hypot(x[1] - before[1], x[2] - before[2]) + std::abs(x[0] - before[0]);
    // Converged at this gate: on to the next one (or done at the last).
    if (step < 1e-6) {
      if (it >= 2 * iterations / 3) break;
      it = it < iterations / 3 ? iterations / 3 - 1 : 2 * iterations / 3 - 1;
    }
  }
  m.theta = x[0];
  m.t = Eigen::Vector2d(x[1], x[2]);
  double ss = 0;
  const double cap2 = c.icp_max_correspondence_m() * c.icp_max_correspondence_m();
  for (const auto& p : source) {
    size_t j = 0;
    ss += std::min(target.Nearest(m.Apply(p), &j), cap2);
  }
  m.rms_m = std::sqrt(ss / static_cast<double>(source.size()));
  m.ok =
      std::isfinite(x[0]) && m.t.allFinite() &&
      m.correspondences >= std::max<int>(c.min_points(), 0.3 * static_cast<double>(source.size()));
  return m;
}

// ICP from every start on sets thinned and a target prepared once; the registration that
// explains the points best (lowest rms_m) of those that succeed, or one that failed.
PlanarMotion RegisterFromStarts(const LidarEstimatorConfig& c,
                                const std::vector<Eigen::Vector2d>& source,
                                const std::vector<Eigen::Vector2d>& target,
                                const std::vector<PlanarMotion>& starts) {
  // Registration reads at most one point per 10 cm cell of each set (the centroid): a near car
  // has thousands of returns, and these keep its outline.
  const std::vector<Eigen::Vector2d> src = Thin(source, 0.1);
  std::vector<Eigen::Vector2d> tgt = Thin(target, 0.1);
  PlanarMotion best;
  if (static_cast<int>(src.size()) < c.min_points() ||
      static_cast<int>(tgt.size()) < c.min_points()) {
    if (starts.size() == 1) {
      best = starts.front();
      best.ok = false;
      best.correspondences = 0;
    }
    return best;
  }
  const IcpTarget prepared(std::move(tgt));
  for (size_t i = 0; i < starts.size(); ++i) {
    const PlanarMotion tried = RegisterPrepared(c, src, prepared, starts[i]);
    if (i == 0 || (tried.ok && (!best.ok || tried.rms_m < best.rms_m))) best = tried;
  }
  return best;
}

}  // namespace

double SearchRadius(const LidarEstimatorConfig& c, const TrackFrame& noisy) {
  const double range = (CentreOf(noisy) - noisy.ego_xy).norm();
  return std::max(noisy.box.l, noisy.box.w) / 2 + c.margin_m() + c.margin_per_m() * range;
}

absl::Status ResolveLidarEstimatorConfig(LidarEstimatorConfig* c) {
  FillScalarDefaults(c);
  auto bad = [](const char* field, const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat("LidarEstimatorConfig.", field, ": ", why));
  };
  for (const auto& [name, v] : {std::pair<const char*, double>{"margin_m", c->margin_m()},
                                {"margin_per_m", c->margin_per_m()},
                                {"ground_clearance_m", c->ground_clearance_m()},
                                {"fit_std_base_m", c->fit_std_base_m()},
                                {"fit_points_scale", c->fit_points_scale()},
                                {"fill_std_fraction", c->fill_std_fraction()}}) {
    if (!(v >= 0) || !std::isfinite(v)) return bad(name, absl::StrCat(v, " must be >= 0"));
  }
  for (const auto& [name, v] : {std::pair<const char*, double>{"cluster_gap_m", c->cluster_gap_m()},
                                {"search_step_deg", c->search_step_deg()},
                                {"refine_step_deg", c->refine_step_deg()},
                                {"icp_max_correspondence_m", c->icp_max_correspondence_m()},
                                {"icp_huber_m", c->icp_huber_m()},
                                {"pair_velocity_std_mps", c->pair_velocity_std_mps()},
                                {"acceleration_prior_mps2", c->acceleration_prior_mps2()},
                                {"fused_sigma_a_mps2", c->fused_sigma_a_mps2()},
                                {"fused_flow_std_mps", c->fused_flow_std_mps()},
                                {"fused_gate_sigma", c->fused_gate_sigma()}}) {
    if (!(v > 0) || !std::isfinite(v)) return bad(name, absl::StrCat(v, " must be > 0"));
  }
  if (c->search_step_deg() > 45 || c->refine_step_deg() > c->search_step_deg()) {
    return bad("refine_step_deg", "need refine_step_deg <= search_step_deg <= 45");
  }
  if (!(c->max_extent_ratio() >= 1)) return bad("max_extent_ratio", "must be >= 1");
  if (c->min_points() < 3) return bad("min_points", "must be at least 3");
  if (c->icp_iterations() < 1 || c->icp_iterations() > 1000) {
    return bad("icp_iterations", "must be in 1..1000");
  }
  if (c->nsweeps() < 1 || c->nsweeps() > 100) return bad("nsweeps", "must be in 1..100");
  if (c->flow_sweeps() < 1 || 2 * c->flow_sweeps() > c->nsweeps()) {
    return bad("flow_sweeps", "need 1 <= flow_sweeps <= nsweeps / 2");
  }
  return absl::OkStatus();
}

std::string FlagNames(uint32_t flags) {
  if (flags == kLidarOk) return "ok";
  std::vector<std::string> names;
  if (flags & kTooFewPoints) names.push_back("too_few_points");
  if (flags & kOneSide) names.push_back("one_side");
  if (flags & kOversized) names.push_back("oversized");
  if (flags & kRegistrationFailed) names.push_back("registration_failed");
  if (flags & kFallback) names.push_back("fallback");
  return absl::StrJoin(names, "+");
}

Eigen::Vector2d PlanarMotion::Apply(const Eigen::Vector2d& p) const { return Rot(theta) * p + t; }

std::vector<Eigen::Vector2d> TargetCluster(const LidarEstimatorConfig& c, const TrackFrame& noisy,
                                           const TargetPoints& points, double min_lag_s,
                                           double max_lag_s) {
  const Eigen::Vector2d centre = CentreOf(noisy);
  const double radius = SearchRadius(c, noisy);
  std::vector<Eigen::Vector3d> region;
  for (size_t i = 0; i < points.xyz.size(); ++i) {
    const double lag = i < points.time_lag_s.size() ? points.time_lag_s[i] : 0.0;
    if (lag < min_lag_s || lag > max_lag_s) continue;
    if ((points.xyz[i].head<2>() - centre).norm() <= radius) region.push_back(points.xyz[i]);
  }
  if (region.empty()) return {};
  std::vector<double> z(region.size());
  for (size_t i = 0; i < region.size(); ++i) z[i] = region[i].z();
  const size_t k = static_cast<size_t>(0.05 * static_cast<double>(z.size() - 1));
  std::nth_element(z.begin(), z.begin() + k, z.end());
  const double ground = z[k] + c.ground_clearance_m();
  std::vector<Eigen::Vector2d> above;
  for (const auto& p : region) {
    if (p.z() > ground) above.push_back(p.head<2>());
  }
  if (above.empty()) return {};
  const std::vector<int> label = Clusters(above, c.cluster_gap_m());
  // The cluster with the most points near the noisy centre (ties: the larger cluster).
  const double inner = std::max(noisy.box.l, noisy.box.w) / 2 +
                       0.5 * (radius - std::max(noisy.box.l, noisy.box.w) / 2);
  absl::flat_hash_map<int, std::pair<int, int>> support;  // label -> (near, all)
  for (size_t i = 0; i < above.size(); ++i) {
    auto& s = support[label[i]];
    s.first += (above[i] - centre).norm() <= inner;
    s.second += 1;
  }
  int best = label[0];
  for (const auto& [l, s] : support) {
    const auto& b = support[best];
    if (s.first > b.first || (s.first == b.first && s.second > b.second) ||
        (s.first == b.first && s.second == b.second && l < best)) {
      best = l;
    }
  }
  std::vector<Eigen::Vector2d> out;
  for (size_t i = 0; i < above.size(); ++i) {
    if (label[i] == best) out.push_back(above[i]);
  }
  return out;
}

BoxFit FitRectangle(const LidarEstimatorConfig& c, const EstimatorConfig& estimators,
                    const TrackFrame& noisy, const std::vector<Eigen::Vector2d>& cluster) {
  const int n = static_cast<int>(cluster.size());
  if (n < c.min_points()) return NoisyBoxFit(estimators, noisy, n, kTooFewPoints);
  // Coarse search over 90 degrees on at most one point per 5 cm cell (a near car has thousands
  // of returns), then a fine one around the best on every point.
  const std::vector<Eigen::Vector2d> thin = n > 200 ? Thin(cluster, 0.05) : cluster;
  double best = 0, best_score = -1;
  for (double a = 0; a < 90.0; a += c.search_step_deg()) {
    const double s = Closeness(thin, a * kDeg);
    if (s > best_score) best_score = s, best = a * kDeg;
  }
  const double coarse = best;
  best_score = -1;
  for (double d = -c.search_step_deg(); d <= c.search_step_deg(); d += c.refine_step_deg()) {
    const double s = Closeness(cluster, coarse + d * kDeg);
    if (s > best_score) best_score = s, best = coarse + d * kDeg;
  }
  // Of the four headings the rectangle allows, the one nearest the noisy box's.
  double yaw = best;
  for (int k = 1; k < 4; ++k) {
    const double cand = best + k * M_PI / 2;
    if (std::abs(WrapAngle(cand - noisy.box.yaw)) < std::abs(WrapAngle(yaw - noisy.box.yaw))) {
      yaw = cand;
    }
  }
  yaw = WrapAngle(yaw);
  const Eigen::Vector2d u(std::cos(yaw), std::sin(yaw)), v(-std::sin(yaw), std::cos(yaw));
  double amin = 1e300, amax = -1e300, bmin = 1e300, bmax = -1e300;
  for (const auto& p : cluster) {
    amin = std::min(amin, p.dot(u));
    amax = std::max(amax, p.dot(u));
    bmin = std::min(bmin, p.dot(v));
    bmax = std::max(bmax, p.dot(v));
  }
  const double L = std::max(noisy.box.l, 0.1), W = std::max(noisy.box.w, 0.1);
  BoxFit fit;
  fit.points = n;
  fit.extent_m = Eigen::Vector2d(amax - amin, bmax - bmin);
  if (amax - amin > c.max_extent_ratio() * std::max(L, W) ||
      bmax - bmin > c.max_extent_ratio() * std::max(L, W)) {
    return NoisyBoxFit(estimators, noisy, n, kOversized);
  }
  if (std::min(amax - amin, bmax - bmin) < 0.15) fit.flags |= kOneSide;
  // Along each axis: both edges seen, or the edge nearer the sensor and the prior size.
  const Eigen::Vector2d s = noisy.ego_xy;
  auto place = [](double lo, double hi, double sensor, double size, bool* filled) {
    if (hi - lo >= 0.9 * size) {
      *filled = false;
      return 0.5 * (lo + hi);
    }
    *filled = true;
    return std::abs(sensor - lo) <= std::abs(sensor - hi) ? lo + size / 2 : hi - size / 2;
  };
  bool filled_a = false, filled_b = false;
  const double ca = place(amin, amax, s.dot(u), L, &filled_a);
  const double cb = place(bmin, bmax, s.dot(v), W, &filled_b);
  fit.centre = ca * u + cb * v;
  fit.yaw = yaw;
  // Quality: RMS distance of the points to the nearest observed edge.
  double ss = 0;
  for (const auto& p : cluster) {
    const double a = p.dot(u), b = p.dot(v);
    const double d = std::min(std::min(a - amin, amax - a), std::min(b - bmin, bmax - b));
    ss += d * d;
  }
  const double sigma =
      (c.fit_std_base_m() + std::sqrt(ss / n)) * std::sqrt(1 + c.fit_points_scale() / n);
  const double fa = filled_a ? c.fill_std_fraction() * L : 0,
               fb = filled_b ? c.fill_std_fraction() * W : 0;
  Eigen::Matrix2d basis;
  basis.col(0) = u;
  basis.col(1) = v;
  fit.covariance = basis *
                   Eigen::Vector2d(sigma * sigma + fa * fa, sigma * sigma + fb * fb).asDiagonal() *
                   basis.transpose();
  return fit;
}

PlanarMotion RegisterIcp(const LidarEstimatorConfig& c, const std::vector<Eigen::Vector2d>& source,
                         const std::vector<Eigen::Vector2d>& target, const PlanarMotion& initial) {
  return RegisterFromStarts(c, source, target, {initial});
}

Estimate RefitKalmanEstimate(const LidarEstimatorConfig& c, const EstimatorConfig& estimators,
                             const Track& noisy, const std::vector<TargetPoints>& points,
                             int target) {
  Estimate out;
  Track refit = noisy;
  std::vector<Eigen::Matrix2d> R(noisy.size());
  int fitted = 0;
  for (size_t k = 0; k < noisy.size(); ++k) {
    const BoxFit fit = FitRectangle(
        c, estimators, noisy[k], TargetCluster(c, noisy[k], points[k], -1.0, kKeyframeSweepLagS));
    refit[k].box.x = fit.centre.x();
    refit[k].box.y = fit.centre.y();
    R[k] = fit.covariance;
    out.flags |= fit.flags;
    fitted += (fit.flags & (kTooFewPoints | kOversized)) == 0;
  }
  if (fitted == 0) out.flags |= kFallback;
  out.velocity = KalmanRtsStates(estimators, refit, &R)[TargetIndex(noisy, target)].tail<2>();
  if (!out.velocity.allFinite()) {
    out.velocity = NoisyKalmanVelocity(estimators, noisy, target);
    out.flags |= kFallback;
  }
  return out;
}

namespace {

// The planar motion of the target points from frame k to k + 1 (clusters, fits and the noisy
// boxes as RegistrationEstimate has them), from the starts that doc names.
PlanarMotion RegisterPair(const LidarEstimatorConfig& c, const Track& noisy,
                          const std::vector<std::vector<Eigen::Vector2d>>& clusters,
                          const std::vector<BoxFit>& fits, const Eigen::Vector2d& v_kalman,
                          size_t k) {
  const Eigen::Vector2d m0 = clusters[k].empty()
                                 ? CentreOf(noisy[k])
                                 : std::accumulate(clusters[k].begin(), clusters[k].end(),
                                                   Eigen::Vector2d(Eigen::Vector2d::Zero())) /
                                       static_cast<double>(clusters[k].size());
  double theta = WrapAngle(noisy[k + 1].box.yaw - noisy[k].box.yaw);
  if (std::abs(theta) > 0.5) theta = 0;  // a yaw flip of the noisy box, not a turn
  // Starts: the noisy boxes' motion, the refitted boxes' motion, the Kalman velocity.
  std::vector<Eigen::Vector2d> moves = {CentreOf(noisy[k + 1]) - CentreOf(noisy[k]),
                                        v_kalman * SecondsBetween(noisy[k], noisy[k + 1])};
  if (fits[k].flags == kLidarOk && fits[k + 1].flags == kLidarOk) {
    moves.push_back(fits[k + 1].centre - fits[k].centre);
  }
  std::vector<PlanarMotion> starts;
  for (const Eigen::Vector2d& move : moves) {
    PlanarMotion init;
    init.theta = theta;
    init.t = m0 + move - Rot(theta) * m0;
    starts.push_back(init);
  }
  return RegisterFromStarts(c, clusters[k], clusters[k + 1], starts);
}

}  // namespace

Estimate RegistrationEstimate(const LidarEstimatorConfig& c, const EstimatorConfig& estimators,
                              const Track& noisy, const std::vector<TargetPoints>& points,
                              int target) {
  const size_t n = noisy.size();
  const size_t t = TargetIndex(noisy, target);
  std::vector<std::vector<Eigen::Vector2d>> clusters(n);
  for (size_t k = 0; k < n; ++k) {
    clusters[k] = TargetCluster(c, noisy[k], points[k], -1.0, kKeyframeSweepLagS);
  }
  Estimate out;
  std::vector<BoxFit> fits(n);
  for (size_t k = 0; k < n; ++k) fits[k] = FitRectangle(c, estimators, noisy[k], clusters[k]);
  const Eigen::Vector2d v_kalman = NoisyKalmanVelocity(estimators, noisy, target);
  // The material point followed from the target frame: the refitted centre there.
  out.flags |= fits[t].flags & (kTooFewPoints | kOversized | kOneSide);
  std::vector<double> tau;
  std::vector<Eigen::Vector2d> v;
  auto add_pair = [&](size_t k, const Eigen::Vector2d& r_k, const Eigen::Vector2d& r_k1) {
    const double dt = std::max(estimators.min_dt_s(), SecondsBetween(noisy[k], noisy[k + 1]));
    tau.push_back(1e-6 *
                  static_cast<double>((noisy[k].timestamp_us + noisy[k + 1].timestamp_us) / 2 -
                                      noisy[t].timestamp_us));
    v.push_back((r_k1 - r_k) / dt);
  };
  Eigen::Vector2d r = fits[t].centre;
  for (size_t k = t; k-- > 0;) {  // back: r at k + 1, followed to k
    const PlanarMotion m = RegisterPair(c, noisy, clusters, fits, v_kalman, k);
    if (!m.ok) {
      out.flags |= kRegistrationFailed;
      break;  // the chain back from the target frame is broken here
    }
    const Eigen::Vector2d r_prev = Rot(-m.theta) * (r - m.t);
    add_pair(k, r_prev, r);
    r = r_prev;
  }
  r = fits[t].centre;
  for (size_t k = t; k + 1 < n; ++k) {  // on (offline windows): r at k, followed to k + 1
    const PlanarMotion m = RegisterPair(c, noisy, clusters, fits, v_kalman, k);
    if (!m.ok) {
      out.flags |= kRegistrationFailed;
      break;
    }
    const Eigen::Vector2d r_next = Rot(m.theta) * r + m.t;
    add_pair(k, r, r_next);
    r = r_next;
  }
  if (v.empty()) {
    const Estimate refit = RefitKalmanEstimate(c, estimators, noisy, points, target);
    out.velocity = refit.velocity;
    out.flags |= refit.flags | kFallback;
    return out;
  }
  out.velocity = RobustVelocityAtZero(c, tau, v);
  return out;
}

SweepFlow SweepFlowOfFrame(const LidarEstimatorConfig& c, const EstimatorConfig& estimators,
                           const TrackFrame& f, const TargetPoints& p,
                           const std::vector<Eigen::Vector2d>& velocity_starts) {
  SweepFlow out;
  // The distinct sweep lags in ascending order: the keyframe sweep first, the earliest last.
  std::vector<double> lags(p.time_lag_s.begin(), p.time_lag_s.end());
  std::sort(lags.begin(), lags.end());
  lags.erase(std::unique(lags.begin(), lags.end(),
                         [](double a, double b) { return std::abs(a - b) < 1e-4; }),
             lags.end());
  const int k = c.flow_sweeps();
  out.flags = kTooFewPoints;
  if (static_cast<int>(lags.size()) < 2 * k) return out;
  const double late_max = lags[k - 1] + 1e-4, early_min = lags[lags.size() - k] - 1e-4;
  double lag_late = 0, lag_early = 0;
  for (int i = 0; i < k; ++i) {
    lag_late += lags[i] / k;
    lag_early += lags[lags.size() - 1 - i] / k;
  }
  const double dt = lag_early - lag_late;
  // The earliest sweeps see the target where it was: their search region moves back along the
  // first start's velocity.
  TrackFrame f_early = f;
  f_early.box.x -= velocity_starts.front().x() * dt;
  f_early.box.y -= velocity_starts.front().y() * dt;
  const auto late = TargetCluster(c, f, p, -1.0, late_max);
  const auto early = TargetCluster(c, f_early, p, early_min, 1e9);
  if (static_cast<int>(late.size()) < c.min_points() ||
      static_cast<int>(early.size()) < c.min_points()) {
    return out;
  }
  std::vector<PlanarMotion> starts(velocity_starts.size());
  for (size_t i = 0; i < starts.size(); ++i) starts[i].t = velocity_starts[i] * dt;
  const PlanarMotion m = RegisterFromStarts(c, early, late, starts);
  out.flags = kRegistrationFailed;
  if (!m.ok || !(dt > 0)) return out;
  const BoxFit fit = FitRectangle(c, estimators, f, late);
  out.flags = fit.flags & (kTooFewPoints | kOversized | kOneSide);
  const Eigen::Vector2d r = fit.centre;
  out.velocity = (r - Rot(-m.theta) * (r - m.t)) / dt;
  out.mid_lag_s = 0.5 * (lag_early + lag_late);
  out.ok = out.velocity.allFinite();
  return out;
}

Estimate SweepFlowEstimate(const LidarEstimatorConfig& c, const EstimatorConfig& estimators,
                           const Track& noisy, const std::vector<TargetPoints>& points,
                           int target) {
  const size_t t = TargetIndex(noisy, target);
  const Estimate refit = RefitKalmanEstimate(c, estimators, noisy, points, target);
  const SweepFlow flow =
      SweepFlowOfFrame(c, estimators, noisy[t], points[t],
                       {NoisyKalmanVelocity(estimators, noisy, target), refit.velocity});
  Estimate out;
  if (!flow.ok) {
    out.velocity = refit.velocity;
    out.flags = flow.flags | refit.flags | kFallback;
    return out;
  }
  out.velocity = flow.velocity;
  out.flags = flow.flags;
  return out;
}

BEVEL_REGISTER_ESTIMATORS(lidar_refit_kalman, 110, true,
                          {{"lidar_refit_kalman",
                            "Rectangle refit of every keyframe's points, then Kalman + RTS",
                            "#2ca02c"}},
                          [](const EstimatorInput& in) {
                            return std::vector<Estimate>{RefitKalmanEstimate(
                                in.lidar, in.estimators, in.noisy, in.points, in.target)};
                          })
BEVEL_REGISTER_ESTIMATORS(lidar_icp, 120, true,
                          {{"lidar_icp",
                            "ICP between consecutive keyframes' points, chained from the target",
                            "#17becf"}},
                          [](const EstimatorInput& in) {
                            return std::vector<Estimate>{RegistrationEstimate(
                                in.lidar, in.estimators, in.noisy, in.points, in.target)};
                          })
BEVEL_REGISTER_ESTIMATORS(lidar_sweep_flow, 130, true,
                          {{"lidar_sweep_flow",
                            "The target keyframe's earliest sweep registered to its latest",
                            "#bcbd22"}},
                          [](const EstimatorInput& in) {
                            return std::vector<Estimate>{SweepFlowEstimate(
                                in.lidar, in.estimators, in.noisy, in.points, in.target)};
                          })

}  // namespace bevel::estimation
