#include "datasets/synthetic/world.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"
#include "tools/base/splitmix.h"

namespace bevel::synthetic {
namespace {

constexpr double kLaneWidth = 3.5;
constexpr double kMainHalfWidth = 2 * kLaneWidth;  // two lanes each way
constexpr double kParkedOffset = kMainHalfWidth + 1.6;
// Across the main road, from its centre line (m): the kerb behind the parking lane, the
// sidewalk, the poles on it, the fences and walls behind it, and where buildings may start.
constexpr double kKerbLine = kMainHalfWidth + 2.7;
constexpr double kSidewalkWidth = 3.0;
constexpr double kPoleLine = kKerbLine + 0.4;
constexpr double kFenceLine = kKerbLine + kSidewalkWidth + 0.3;
constexpr double kBuildingLine = kFenceLine + 1.0;
constexpr double kRoadBehindEgo = 250.0;  // main road length behind the ego's start
constexpr double kSampleStep = 1.0;       // polyline spacing, m

Eigen::Vector2d LeftNormal(const Eigen::Vector2d& t) { return {-t.y(), t.x()}; }

}  // namespace

uint64_t Rng::Next() {
  state_ += 0x9e3779b97f4a7c15ULL;
  uint64_t z = state_;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

double Rng::Uniform(double lo, double hi) {
  return lo + (hi - lo) * (static_cast<double>(Next() >> 11) * 0x1.0p-53);
}

double Rng::Normal(double mean, double std) {
  // Box-Muller; u1 in (0, 1] so that the log is finite.
  const double u1 = 1.0 - Uniform();
  const double u2 = Uniform();
  return mean + std * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

int Rng::UniformInt(int lo, int hi) {
  return lo + static_cast<int>(Next() % static_cast<uint64_t>(hi - lo + 1));
}

// ---------------------------------------------------------------------------------------------

Path::Path(std::vector<Eigen::Vector2d> points) : p_(std::move(points)) {
  s_.resize(p_.size());
  s_[0] = 0;
  for (size_t i = 1; i < p_.size(); ++i) s_[i] = s_[i - 1] + (p_[i] - p_[i - 1]).norm();
}

int Path::SegmentAt(double s) const {
  const auto it = std::upper_bound(s_.begin(), s_.end(), s);
  const int i = static_cast<int>(it - s_.begin()) - 1;
  return std::clamp(i, 0, static_cast<int>(p_.size()) - 2);
}

Eigen::Vector2d Path::PointAt(double s) const {
  const int i = SegmentAt(s);
  const double len = s_[i + 1] - s_[i];
  const double u = (s - s_[i]) / len;  // outside [0, 1] at the ends: extrapolation
  return p_[i] + u * (p_[i + 1] - p_[i]);
}

Eigen::Vector2d Path::TangentAt(double s) const {
  // Blend neighbouring segments' directions so that headings turn smoothly along curves.
  const int i = SegmentAt(s);
  const Eigen::Vector2d here = (p_[i + 1] - p_[i]).normalized();
  const double u = std::clamp((s - s_[i]) / (s_[i + 1] - s_[i]), 0.0, 1.0);
  Eigen::Vector2d other = here;
  double w = 0;
  if (u < 0.5 && i > 0) {
    other = (p_[i] - p_[i - 1]).normalized();
    w = 0.5 - u;
  } else if (u >= 0.5 && i + 2 < static_cast<int>(p_.size())) {
    other = (p_[i + 2] - p_[i + 1]).normalized();
    w = u - 0.5;
  }
  return ((1 - w) * here + w * other).normalized();
}

Path Path::Offset(double left_m) const {
  std::vector<Eigen::Vector2d> out(p_.size());
  for (size_t i = 0; i < p_.size(); ++i) out[i] = p_[i] + left_m * LeftNormal(TangentAt(s_[i]));
  return Path(std::move(out));
}

Path Path::Reversed() const { return Path(std::vector<Eigen::Vector2d>(p_.rbegin(), p_.rend())); }

double Path::DistanceTo(const Eigen::Vector2d& q) const {
  double best = 1e30;
  for (size_t i = 0; i + 1 < p_.size(); ++i) {
    const Eigen::Vector2d d = p_[i + 1] - p_[i];
    const double u = std::clamp((q - p_[i]).dot(d) / d.squaredNorm(), 0.0, 1.0);
    best = std::min(best, (p_[i] + u * d - q).squaredNorm());
  }
  return std::sqrt(best);
}

// ---------------------------------------------------------------------------------------------

Motion::Motion(double v0, std::vector<Target> targets, double accel, double decel,
               double duration_s) {
  std::sort(targets.begin(), targets.end(),
            [](const Target& a, const Target& b) { return a.from_s < b.from_s; });
  const int n = static_cast<int>(std::ceil((duration_s + 2.0) / kStep)) + 1;
  s_.resize(n);
  v_.resize(n);
  double s = 0, v = v0;
  size_t next = 0;
  double target = v0;
  for (int k = 0; k < n; ++k) {
    s_[k] = s;
    v_[k] = v;
    const double t = k * kStep;
    while (next < targets.size() && targets[next].from_s <= t) target = targets[next++].speed_mps;
    const double v_next = std::max(0.0, v + std::clamp(target - v, -decel * kStep, accel * kStep));
    s += 0.5 * (v + v_next) * kStep;
    v = v_next;
  }
}

double Motion::DistanceAt(double t) const {
  if (s_.empty()) return 0;
  const double k = t / kStep;
  if (k <= 0) return s_[0] + v_[0] * t;
  const int i = static_cast<int>(k);
  if (i + 1 >= static_cast<int>(s_.size())) {
    return s_.back() + v_.back() * (t - (s_.size() - 1) * kStep);
  }
  return s_[i] + (k - i) * (s_[i + 1] - s_[i]);
}

double Motion::SpeedAt(double t) const {
  if (v_.empty()) return 0;
  const int i = std::clamp(static_cast<int>(t / kStep), 0, static_cast<int>(v_.size()) - 1);
  return v_[i];
}

const char* BehaviourName(Behaviour b) {
  switch (b) {
    case Behaviour::kCruise:
      return "cruise";
    case Behaviour::kAccelerate:
      return "accelerate";
    case Behaviour::kBrake:
      return "brake";
    case Behaviour::kStopAndGo:
      return "stop-and-go";
    case Behaviour::kLaneChange:
      return "lane-change";
    case Behaviour::kTurn:
      return "turn";
    case Behaviour::kOncoming:
      return "oncoming";
    case Behaviour::kCrossing:
      return "crossing";
    case Behaviour::kParked:
      return "parked";
  }
  return "?";
}

const char* ProfileName(Profile p) {
  switch (p) {
    case Profile::kSedan:
      return "sedan";
    case Profile::kSuv:
      return "suv";
    case Profile::kVan:
      return "van";
    case Profile::kPickup:
      return "pickup";
    case Profile::kTruck:
      return "truck";
  }
  return "?";
}

double Terrain::Height(double x, double y) const {
  double h = 0;
  for (int i = 0; i < 2; ++i) h += amplitude[i] * std::sin(kx[i] * x + ky[i] * y + phase[i]);
  return h;
}

Eigen::Vector2d Terrain::Gradient(double x, double y) const {
  Eigen::Vector2d g(0, 0);
  for (int i = 0; i < 2; ++i) {
    const double c = amplitude[i] * std::cos(kx[i] * x + ky[i] * y + phase[i]);
    g += c * Eigen::Vector2d(kx[i], ky[i]);
  }
  return g;
}

double Trace::At(const std::vector<double>& x, double t) {
  const int n = static_cast<int>(x.size());
  if (n == 1) return x[0];
  const double k = t / kStep;
  const int i = std::clamp(static_cast<int>(std::floor(k)), 0, n - 2);
  return x[i] + (k - i) * (x[i + 1] - x[i]);  // the end segments extrapolate
}

Eigen::Vector2d Vehicle::PositionAt(double t) const {
  if (!trace.empty()) {
    const double s = Trace::At(trace.s, t);
    return path.PointAt(s) + Trace::At(trace.lateral, t) * LeftNormal(path.TangentAt(s));
  }
  const double s = start_s + motion.DistanceAt(t);
  double lateral = lateral_from_m;
  if (t > lane_change_start_s) {
    const double u = std::min(1.0, (t - lane_change_start_s) / lane_change_duration_s);
    lateral += (lateral_to_m - lateral_from_m) * 0.5 * (1 - std::cos(M_PI * u));
  }
  return path.PointAt(s) + lateral * LeftNormal(path.TangentAt(s));
}

Eigen::Vector2d Vehicle::VelocityAt(double t) const {
  constexpr double h = 1e-3;
  return (PositionAt(t + h) - PositionAt(t - h)) / (2 * h);
}

double Vehicle::YawAt(double t) const {
  const double s = trace.empty() ? start_s + motion.DistanceAt(t) : Trace::At(trace.s, t);
  const Eigen::Vector2d tangent = path.TangentAt(s);
  double yaw = std::atan2(tangent.y(), tangent.x()) + yaw_offset_rad;
  if (!parked()) {
    const Eigen::Vector2d v = VelocityAt(t);
    if (v.norm() > 0.05) yaw = std::atan2(v.y(), v.x());
  }
  return geometry::WrapToPi(yaw);
}

geometry::Box3d Vehicle::BoxAt(double t) const {
  const Eigen::Vector2d p = PositionAt(t);
  geometry::Box3d box;
  box.center_m = {p.x(), p.y(), terrain.Height(p.x(), p.y()) + 0.5 * size_wlh_m.z()};
  box.size_wlh_m = {size_wlh_m.x(), size_wlh_m.y(), size_wlh_m.z()};
  box.rotation = geometry::QuaternionFromYaw(YawAt(t));
  return box;
}

double Ego::DistanceAt(double t) const {
  return trace.empty() ? start_s + motion.DistanceAt(t) : Trace::At(trace.s, t);
}

geometry::RigidTransform Ego::PoseAt(double t) const {
  const double s = DistanceAt(t);
  const Eigen::Vector2d p = path.PointAt(s);
  const Eigen::Vector2d tangent = path.TangentAt(s);
  const double yaw = std::atan2(tangent.y(), tangent.x());
  const Eigen::Vector2d g = terrain.Gradient(p.x(), p.y());
  if (g.squaredNorm() == 0) {
    return geometry::RigidTransform::FromNuScenes({p.x(), p.y(), 0.0},
                                                  geometry::QuaternionFromYaw(yaw));
  }
  // The body's axes: x along the ground in the heading, z the ground's normal.
  const Eigen::Vector3d up = Eigen::Vector3d(-g.x(), -g.y(), 1.0).normalized();
  const Eigen::Vector3d heading(std::cos(yaw), std::sin(yaw), 0);
  const Eigen::Vector3d x_axis = (heading - heading.dot(up) * up).normalized();
  Eigen::Matrix3d R;
  R.col(0) = x_axis;
  R.col(1) = up.cross(x_axis);
  R.col(2) = up;
  const Eigen::Quaterniond q(R);
  return geometry::RigidTransform::FromNuScenes({p.x(), p.y(), terrain.Height(p.x(), p.y())},
                                                {q.w(), q.x(), q.y(), q.z()});
}

geometry::Box3d Pedestrian::BoxAt(double t) const {
  const double s = start_s + speed_mps * t +
                   sway_mps * sway_period_s / (2 * M_PI) *
                       (std::sin(2 * M_PI * t / sway_period_s + phase) - std::sin(phase));
  const Eigen::Vector2d p = path.PointAt(s);
  const Eigen::Vector2d tangent = path.TangentAt(s);
  geometry::Box3d box;
  box.center_m = {p.x(), p.y(),
                  terrain.Height(p.x(), p.y()) + ground_offset_m + 0.5 * size_wlh_m.z()};
  box.size_wlh_m = {size_wlh_m.x(), size_wlh_m.y(), size_wlh_m.z()};
  box.rotation = geometry::QuaternionFromYaw(std::atan2(tangent.y(), tangent.x()));
  return box;
}

bool FootprintsOverlap(const geometry::Box3d& a, const geometry::Box3d& b) {
  // Separating axis test over the four edge normals.
  const double ya = a.yaw_rad(), yb = b.yaw_rad();
  const Eigen::Vector2d axes[4] = {{std::cos(ya), std::sin(ya)},
                                   {-std::sin(ya), std::cos(ya)},
                                   {std::cos(yb), std::sin(yb)},
                                   {-std::sin(yb), std::cos(yb)}};
  const Eigen::Vector2d d = (b.center_m - a.center_m).head<2>();
  for (const Eigen::Vector2d& n : axes) {
    auto extent = [&](const geometry::Box3d& box, const Eigen::Vector2d& ax,
                      const Eigen::Vector2d& ay) {
      return 0.5 * box.size_wlh_m[1] * std::abs(n.dot(ax)) +
             0.5 * box.size_wlh_m[0] * std::abs(n.dot(ay));
    };
    const double ra = extent(a, axes[0], axes[1]), rb = extent(b, axes[2], axes[3]);
    if (std::abs(d.dot(n)) > ra + rb) return false;
  }
  return true;
}

// ---------------------------------------------------------------------------------------------

namespace {

struct Crossing {
  double main_s;  // where it crosses the main road
  int road;       // index into World::roads
};

Path MakeMainRoad(Rng& rng, double length_m, std::vector<double>* straight_mids) {
  Eigen::Vector2d pos(rng.Uniform(300, 1700), rng.Uniform(300, 1700));
  double heading = rng.Uniform(-M_PI, M_PI);
  std::vector<Eigen::Vector2d> pts{pos};
  double s = 0;
  bool first = true;
  while (s < length_m) {
    // Start with a long straight so the ego's start is on one.
    if (first || rng.Bernoulli(0.55)) {
      const double len = first ? kRoadBehindEgo + 40 : rng.Uniform(70, 170);
      if (!first && len >= 90) straight_mids->push_back(s + 0.5 * len);
      if (first) straight_mids->push_back(kRoadBehindEgo - rng.Uniform(60, 120));
      for (double u = kSampleStep; u <= len; u += kSampleStep) {
        pos += kSampleStep * Eigen::Vector2d(std::cos(heading), std::sin(heading));
        pts.push_back(pos);
      }
      s += len;
      first = false;
    } else {
      const double radius = rng.Uniform(35, 150);
      const double angle = rng.Uniform(15, 80) * M_PI / 180 * (rng.Bernoulli(0.5) ? 1 : -1);
      const double len = radius * std::abs(angle);
      const double dheading = angle / (len / kSampleStep);
      for (double u = kSampleStep; u <= len; u += kSampleStep) {
        heading += dheading;
        pos += kSampleStep * Eigen::Vector2d(std::cos(heading), std::sin(heading));
        pts.push_back(pos);
      }
      s += len;
    }
  }
  return Path(std::move(pts));
}

Path StraightPath(const Eigen::Vector2d& from, const Eigen::Vector2d& dir, double length) {
  std::vector<Eigen::Vector2d> pts;
  for (double u = 0; u <= length + 1e-9; u += kSampleStep) pts.push_back(from + u * dir);
  return Path(std::move(pts));
}

// A car comes up the right lane of a crossing and turns onto a lane of the main road.
Path TurnPath(const Path& main, double main_s, const Eigen::Vector2d& cross_dir, bool onto_forward,
              double main_lane_left_m) {
  const Eigen::Vector2d m = main.PointAt(main_s);
  const Eigen::Vector2d tm = main.TangentAt(main_s);
  const Eigen::Vector2d out_dir = onto_forward ? tm : Eigen::Vector2d(-tm);
  // Right lane of the crossing, travelling along cross_dir.
  const Eigen::Vector2d cross_lane_point = m - 0.5 * kLaneWidth * LeftNormal(cross_dir);
  const Eigen::Vector2d main_lane_point = m + main_lane_left_m * LeftNormal(tm);
  // Corner: intersection of the two lane lines.
  Eigen::Matrix2d a;
  a.col(0) = cross_dir;
  a.col(1) = -tm;
  const Eigen::Vector2d uv = a.colPivHouseholderQr().solve(main_lane_point - cross_lane_point);
  const Eigen::Vector2d corner = cross_lane_point + uv.x() * cross_dir;
  constexpr double kTurnRadius = 9.0;
  const Eigen::Vector2d a0 = corner - kTurnRadius * cross_dir;
  const Eigen::Vector2d b0 = corner + kTurnRadius * out_dir;
  std::vector<Eigen::Vector2d> pts;
  for (double u = 80; u > kTurnRadius; u -= kSampleStep) pts.push_back(corner - u * cross_dir);
  for (int k = 0; k <= 20; ++k) {  // quadratic Bezier a0 -> corner -> b0
    const double u = k / 20.0;
    pts.push_back((1 - u) * (1 - u) * a0 + 2 * u * (1 - u) * corner + u * u * b0);
  }
  for (double u = kTurnRadius + kSampleStep; u < 400; u += kSampleStep) {
    pts.push_back(corner + u * out_dir);
  }
  return Path(std::move(pts));
}

double CruiseSpeed(Rng& rng) { return 3.0 + 27.0 * std::pow(rng.Uniform(), 1.6); }

Eigen::Vector3d VehicleSize(Rng& rng, Profile profile) {
  auto draw = [&](double mean, double std, double lo, double hi) {
    return std::clamp(rng.Normal(mean, std), lo, hi);
  };
  switch (profile) {
    case Profile::kTruck:
      return {draw(2.5, 0.1, 2.2, 2.8), draw(7.5, 1.2, 5.5, 11.0), draw(3.2, 0.3, 2.5, 3.9)};
    case Profile::kSuv:
      return {draw(1.92, 0.07, 1.75, 2.1), draw(4.6, 0.25, 4.0, 5.2), draw(1.72, 0.06, 1.58, 1.9)};
    case Profile::kVan:
      return {draw(1.98, 0.06, 1.8, 2.15), draw(5.0, 0.35, 4.3, 5.9), draw(2.1, 0.15, 1.8, 2.6)};
    case Profile::kPickup:
      return {draw(2.0, 0.06, 1.85, 2.15), draw(5.3, 0.3, 4.8, 6.0), draw(1.85, 0.06, 1.7, 2.0)};
    case Profile::kSedan:
      break;
  }
  return {draw(1.82, 0.07, 1.65, 2.0), draw(4.5, 0.25, 3.8, 5.1), draw(1.46, 0.05, 1.35, 1.6)};
}

Profile CarProfile(Rng& rng) {
  const double u = rng.Uniform();
  return u < 0.4    ? Profile::kSedan
         : u < 0.7  ? Profile::kSuv
         : u < 0.82 ? Profile::kVan
                    : Profile::kPickup;
}

Terrain MakeTerrain(Rng& rng, double max_slope) {
  Terrain t;
  for (int i = 0; i < 2; ++i) {
    const double wavelength = rng.Uniform(150, 400), dir = rng.Uniform(-M_PI, M_PI);
    const double k = 2 * M_PI / wavelength;
    t.kx[i] = k * std::cos(dir);
    t.ky[i] = k * std::sin(dir);
    t.amplitude[i] = 0.5 * max_slope / k;  // slope amplitude * k: the two add up to max_slope
    t.phase[i] = rng.Uniform(0, 2 * M_PI);
  }
  return t;
}

// ---------------------------------------------------------------------------------------------
// Car-following traffic: the intelligent driver model (Treiber et al.) with a jerk limit, a
// wish speed that wanders and drops for curves, and a guard that keeps footprints apart.

struct Agent {
  int vehicle = -1;  // index into World::vehicles; -1 is the ego
  const Path* path = nullptr;
  std::vector<double> curvature;  // per path point
  double s = 0, v = 0, a = 0, lateral = 0;
  double lat_from = 0, lat_to = 0, lc_start = 1e9, lc_duration = 4, lc_u = 0;
  std::vector<Motion::Target> wish;
  size_t next_wish = 0;
  double wish_speed = 0, wander = 0;
  double headway_s = 1.4, accel = 1.5, decel = 2.5;
  double length = 4.6, width = 1.95, centre_ahead = 0, yaw_offset = 0;
  bool parked = false;
  double gap = std::numeric_limits<double>::infinity(), leader_speed = 0;
  geometry::Box3d footprint;
};

std::vector<double> Curvature(const Path& path) {
  const auto& p = path.points();
  std::vector<double> k(p.size(), 0.0);
  for (size_t i = 1; i + 1 < p.size(); ++i) {
    const Eigen::Vector2d a = p[i] - p[i - 1], b = p[i + 1] - p[i];
    const double angle = std::atan2(a.x() * b.y() - a.y() * b.x(), a.dot(b));
    k[i] = std::abs(angle) / std::max(1e-6, 0.5 * (a.norm() + b.norm()));
  }
  return k;
}

// The footprint of a vehicle (or the ego, whose body is `centre_ahead` of its origin) at arc
// length `s` and `lateral` offset on `path`, turned by `extra_yaw` beyond the path's heading
// and `yaw_offset`, grown by `margin_m` on every side.
geometry::Box3d PathFootprint(const Path& path, double s, double lateral, double yaw_offset,
                              double extra_yaw, double length, double width, double centre_ahead,
                              double margin_m) {
  const Eigen::Vector2d tangent = path.TangentAt(s);
  const Eigen::Vector2d p =
      path.PointAt(s) + lateral * LeftNormal(tangent) + centre_ahead * tangent;
  geometry::Box3d box;
  box.center_m = {p.x(), p.y(), 0};
  box.size_wlh_m = {width + 2 * margin_m, length + 2 * margin_m, 1};
  box.rotation =
      geometry::QuaternionFromYaw(std::atan2(tangent.y(), tangent.x()) + yaw_offset + extra_yaw);
  return box;
}

// An agent's footprint as it moves: a lane change turns it by its lateral rate.
geometry::Box3d Footprint(const Agent& g, double s, double lateral, double lateral_rate) {
  const double extra_yaw = g.parked ? 0.0 : std::atan2(lateral_rate, std::max(g.v, 0.5));
  return PathFootprint(*g.path, s, lateral, g.yaw_offset, extra_yaw, g.length, g.width,
                       g.centre_ahead, 0);
}

double LateralAt(const Agent& g, double u) {
  return g.lat_from + (g.lat_to - g.lat_from) * 0.5 * (1 - std::cos(M_PI * u));
}

// The nearest agent ahead in `g`'s corridor: gap (bumper to bumper) and its speed along it.
void FindLeader(std::vector<Agent>& agents, size_t i) {
  Agent& g = agents[i];
  g.gap = std::numeric_limits<double>::infinity();
  g.leader_speed = 0;
  const double lookahead = std::clamp(4.0 * g.v + 15.0, 30.0, 90.0);
  constexpr double kStep = 2.0;
  const int steps = static_cast<int>(lookahead / kStep);
  std::vector<Eigen::Vector2d> q(steps + 1), t(steps + 1);
  for (int k = 0; k <= steps; ++k) {
    const double s = g.s + k * kStep;
    t[k] = g.path->TangentAt(s);
    q[k] = g.path->PointAt(s) + g.lateral * LeftNormal(t[k]) + g.centre_ahead * t[k];
  }
  const Eigen::Vector2d here = g.footprint.center_m.head<2>();
  for (size_t j = 0; j < agents.size(); ++j) {
    if (j == i) continue;
    const Agent& o = agents[j];
    const Eigen::Vector2d p = o.footprint.center_m.head<2>();
    if ((p - here).squaredNorm() > (lookahead + 10) * (lookahead + 10)) continue;
    int best = 0;
    double best_d2 = 1e30;
    for (int k = 0; k <= steps; ++k) {
      const double d2 = (p - q[k]).squaredNorm();
      if (d2 < best_d2) {
        best_d2 = d2;
        best = k;
      }
    }
    const Eigen::Vector2d rel = p - q[best];
    const double along = rel.dot(t[best]), across = rel.dot(LeftNormal(t[best]));
    const double dyaw = o.footprint.yaw_rad() - std::atan2(t[best].y(), t[best].x());
    const double c = std::abs(std::cos(dyaw)), sn = std::abs(std::sin(dyaw));
    const double ext_across = 0.5 * o.length * sn + 0.5 * o.width * c;
    const double ext_along = 0.5 * o.length * c + 0.5 * o.width * sn;
    if (std::abs(across) > 0.5 * g.width + ext_across + 0.3) continue;
    const double ahead = best * kStep + along;
    if (ahead <= 0) continue;  // behind or beside
    const double gap = ahead - 0.5 * g.length - ext_along;
    if (gap < g.gap) {
      g.gap = gap;
      const double yaw = o.footprint.yaw_rad();
      g.leader_speed =
          (o.parked ? 0.0 : o.v) * (std::cos(yaw) * t[best].x() + std::sin(yaw) * t[best].y());
    }
  }
}

// What a driver wishes: the speed at t = 0, later targets, and how hard it brakes for them.
struct Plan {
  double v0 = 0;
  std::vector<Motion::Target> targets;
  double decel = 2.5;
};

constexpr double kWanderTau = 6.0;  // s, the wish speed's time constant

// The speed `g` wishes at `t`: its plan's target, wandering, and no faster than the sharpest
// curve within the next 3 s (at least 15 m) allows. Draws once from `rng`.
double WishSpeed(const TrafficConfig& c, double t, double wander_kick, Rng& rng, Agent* agent) {
  Agent& g = *agent;
  while (g.next_wish < g.wish.size() && g.wish[g.next_wish].from_s <= t) {
    g.wish_speed = g.wish[g.next_wish++].speed_mps;
  }
  g.wander += -g.wander / kWanderTau * Trace::kStep + wander_kick * rng.Normal();
  double v_des = g.wish_speed * std::clamp(1 + g.wander, 0.5, 1.5);
  const double ds = g.path->length() / std::max<size_t>(1, g.curvature.size() - 1);
  const int last = static_cast<int>(g.curvature.size()) - 1;
  const int k0 = std::clamp(static_cast<int>(g.s / ds), 0, last);
  const int k1 = std::clamp(static_cast<int>((g.s + std::max(15.0, 3 * g.v)) / ds), k0, last);
  double kappa = 0;
  for (int k = k0; k <= k1; ++k) kappa = std::max(kappa, g.curvature[k]);
  if (kappa > 1e-4) v_des = std::min(v_des, std::sqrt(c.max_lateral_accel_mps2() / kappa));
  return v_des;
}

// The intelligent driver model's acceleration: the free-road term, then the interaction with
// the leader (whose gap it also carries forward by one step).
double IdmAcceleration(const TrafficConfig& c, double v_des, Agent* agent) {
  Agent& g = *agent;
  double a;
  if (g.v <= v_des) {
    a = v_des > 0.05 ? g.accel * (1 - std::pow(g.v / v_des, 4)) : 0.0;
  } else {
    a = -g.decel * std::min(1.0, (g.v - v_des) / 2.0);
  }
  if (std::isfinite(g.gap)) {
    const double s_star = c.standstill_gap_m() +
                          std::max(0.0, g.v * g.headway_s + g.v * (g.v - g.leader_speed) /
                                                                (2 * std::sqrt(g.accel * g.decel)));
    a -= g.accel * std::pow(s_star / std::max(g.gap, 0.1), 2);
    g.gap -= (g.v - g.leader_speed) * Trace::kStep;
  }
  return std::clamp(a, -c.max_decel_mps2(), g.accel);
}

// Drivers change their acceleration at a limited rate; braking builds faster than it eases.
double JerkLimited(const TrafficConfig& c, double a, double wanted, double dt) {
  const double da = wanted - a;
  return a + (da > 0 ? std::min(da, c.max_jerk_mps3() * dt)
                     : std::max(da, -c.max_brake_jerk_mps3() * dt));
}

// Whether agent `i` may move to `proposed`: checked with a margin, so that the yaw the
// annotations take from the trace cannot close the last centimetres.
bool Clear(const std::vector<Agent>& agents, size_t i, const geometry::Box3d& proposed) {
  const Agent& g = agents[i];
  geometry::Box3d inflated = proposed;
  inflated.size_wlh_m[0] += 0.15;
  inflated.size_wlh_m[1] += 0.15;
  for (size_t j = 0; j < agents.size(); ++j) {
    if (j == i) continue;
    const Agent& o = agents[j];
    const double reach = 0.5 * (g.length + o.length) + 0.5 * (g.width + o.width);
    if ((o.footprint.center_m - proposed.center_m).head<2>().squaredNorm() > reach * reach) {
      continue;
    }
    if (FootprintsOverlap(inflated, o.footprint)) return false;
  }
  return true;
}

// Runs every moving vehicle and the ego together from t = 0 to `duration_s` and writes their
// traces. Returns the number of emergency stops (steps at which the guard held a vehicle).
int SimulateTraffic(const TrafficConfig& c, double duration_s, const std::vector<Plan>& plans,
                    const Plan& ego_plan, Rng& rng, World* w) {
  std::vector<Agent> agents;
  auto add = [&](int vehicle, const Path* path, double s, const Plan& plan, double lat_from,
                 double lat_to, double lc_start, double lc_duration, double length, double width,
                 double centre_ahead, double yaw_offset, bool parked) {
    Agent g;
    g.vehicle = vehicle;
    g.path = path;
    g.s = s;
    g.v = g.wish_speed = plan.v0;
    g.lateral = g.lat_from = lat_from;
    g.lat_to = lat_to;
    g.lc_start = lc_start;
    g.lc_duration = lc_duration;
    g.wish = plan.targets;
    std::sort(g.wish.begin(), g.wish.end(),
              [](const Motion::Target& a, const Motion::Target& b) { return a.from_s < b.from_s; });
    g.headway_s = rng.Uniform(c.min_time_headway_s(), c.max_time_headway_s());
    g.accel = rng.Uniform(1.0, 2.5);
    g.decel = std::max(plan.decel, 0.5);
    g.length = length;
    g.width = width;
    g.centre_ahead = centre_ahead;
    g.yaw_offset = yaw_offset;
    g.parked = parked;
    if (!parked) g.curvature = Curvature(*path);
    g.footprint = Footprint(g, g.s, g.lateral, 0);
    agents.push_back(std::move(g));
  };
  for (size_t i = 0; i < w->vehicles.size(); ++i) {
    const Vehicle& v = w->vehicles[i];
    add(static_cast<int>(i), &v.path, v.start_s, plans[i], v.lateral_from_m, v.lateral_to_m,
        v.lane_change_start_s, v.lane_change_duration_s, v.size_wlh_m.y(), v.size_wlh_m.x(), 0,
        v.yaw_offset_rad, v.parked());
  }
  add(-1, &w->ego.path, w->ego.start_s, ego_plan, 0, 0, 1e9, 4, Ego::kLength, Ego::kWidth,
      Ego::kCentreAhead, 0, false);

  // Nobody starts faster than the gap ahead allows.
  for (size_t i = 0; i < agents.size(); ++i) {
    if (agents[i].parked) continue;
    FindLeader(agents, i);
    Agent& g = agents[i];
    if (std::isfinite(g.gap)) {
      g.v = std::min(g.v, std::max(0.0, (g.gap - c.standstill_gap_m()) / g.headway_s));
    }
  }
  constexpr double dt = Trace::kStep;
  const int n = static_cast<int>(std::ceil((duration_s + 3.0) / dt)) + 1;
  for (Agent& g : agents) {
    if (g.parked) continue;
    std::vector<double>& s = g.vehicle >= 0 ? w->vehicles[g.vehicle].trace.s : w->ego.trace.s;
    std::vector<double>& lat =
        g.vehicle >= 0 ? w->vehicles[g.vehicle].trace.lateral : w->ego.trace.lateral;
    s.reserve(n);
    lat.reserve(n);
  }
  const double wander_kick = c.desired_speed_wander() * std::sqrt(2 * dt / kWanderTau);
  int stops = 0;
  for (int step = 0; step < n; ++step) {
    const double t = step * dt;
    for (Agent& g : agents) {
      if (g.parked) continue;
      Trace& trace = g.vehicle >= 0 ? w->vehicles[g.vehicle].trace : w->ego.trace;
      trace.s.push_back(g.s);
      trace.lateral.push_back(g.lateral);
    }
    if (step % 5 == 0) {
      for (size_t i = 0; i < agents.size(); ++i) {
        if (!agents[i].parked) FindLeader(agents, i);
      }
    }
    for (size_t i = 0; i < agents.size(); ++i) {
      Agent& g = agents[i];
      if (g.parked) continue;
      const double v_des = WishSpeed(c, t, wander_kick, rng, &g);
      g.a = JerkLimited(c, g.a, IdmAcceleration(c, v_des, &g), dt);
      double v_new = g.v + g.a * dt;
      if (v_new < 0) {
        v_new = 0;
        g.a = std::max(g.a, 0.0);
      }
      const double s_new = g.s + 0.5 * (g.v + v_new) * dt;
      double lat_new = g.lateral, u_new = g.lc_u;
      if (t >= g.lc_start && g.lc_u < 1 && g.v > 0.5) {
        u_new = std::min(1.0, g.lc_u + dt / g.lc_duration);
        lat_new = LateralAt(g, u_new);
      }
      const geometry::Box3d proposed = Footprint(g, s_new, lat_new, (lat_new - g.lateral) / dt);
      const bool clear = Clear(agents, i, proposed);
      if (!clear) {
        // The guard: a vehicle that would touch another stops where it is.
        g.v = g.a = 0;
        ++stops;
        continue;
      }
      g.s = s_new;
      g.v = v_new;
      g.lateral = lat_new;
      g.lc_u = u_new;
      g.footprint = proposed;
    }
  }
  return stops;
}

// Parked rows, bushes, trees, fences, buildings, walls, poles and the raised sidewalks.
void AddSurroundings(const SyntheticConfig& config, Rng& rng, World* w);
void AddPedestrians(const SyntheticConfig& config, Rng& rng, World* w);

// The wish speeds of the same-direction behaviours: one factory each. Each draws from `rng` in
// a fixed order (the world of a seed depends on it).
Plan CruisePlan(Rng& rng) { return {CruiseSpeed(rng), {}, 3}; }

Plan AcceleratePlan(Rng& rng, double D) {
  return {rng.Uniform(0, 8), {{rng.Uniform(0, D * 0.5), rng.Uniform(12, 26)}}, 3};
}

Plan BrakePlan(Rng& rng, double D) {
  return {
      rng.Uniform(10, 25), {{rng.Uniform(0.5, D * 0.6), rng.Uniform(0, 4)}}, rng.Uniform(1.5, 4.0)};
}

Plan StopAndGoPlan(Rng& rng, double D) {
  Plan plan;
  const double go = rng.Uniform(4, 10);
  bool moving = rng.Bernoulli(0.5);
  for (double t = rng.Uniform(0, 2); t < D; t += rng.Uniform(2.5, 5)) {
    moving = !moving;
    plan.targets.push_back({t, moving ? go : 0.0});
  }
  plan.v0 = moving ? 0.0 : go;
  plan.decel = 3;
  return plan;
}

// A lane change to the other same-direction lane, somewhere in the scene.
Plan LaneChangePlan(Rng& rng, double D, double lane, Vehicle* v) {
  v->lateral_to_m = lane < -kLaneWidth ? -0.5 * kLaneWidth : -1.5 * kLaneWidth;
  v->lane_change_start_s = rng.Uniform(0, std::max(0.5, D - 3));
  v->lane_change_duration_s = rng.Uniform(3, 5);
  return {rng.Uniform(6, 20), {}, 3};
}

// Builds one world: roads, the ego, then the vehicles, each kind by its own factory, every
// start kept clear of the others; then the surroundings and the traffic simulation.
class WorldBuilder {
 public:
  WorldBuilder(const SyntheticConfig& config, int scene_index)
      : config_(config),
        rng_(SplitMix64(SplitMix64(config.seed()) ^ static_cast<uint64_t>(scene_index))) {
    w_.scene_name = absl::StrFormat("synthetic-%s-%04d", config.preset(), scene_index + 1);
    w_.duration_s = 0.05 * config.sweeps_per_keyframe() * (config.keyframes_per_scene() - 1);
    D_ = w_.duration_s;
  }

  World Build() {
    const double ego_v0 = rng_.Uniform(config_.min_ego_speed_mps(), config_.max_ego_speed_mps());
    AddRoads();
    AddEgo(ego_v0);
    const int num_vehicles = rng_.UniformInt(config_.min_cars(), config_.max_cars());
    const int parked = static_cast<int>(std::lround(config_.parked_fraction() * num_vehicles));
    AddParkedRows(parked);
    for (int i = 0; i < num_vehicles - parked; ++i) AddMovingVehicle();
    AddSurroundings(config_, rng_, &w_);
    AddPedestrians(config_, rng_, &w_);
    if (config_.traffic().car_following()) {
      w_.emergency_stops = SimulateTraffic(config_.traffic(), D_, plans_, ego_plan_, rng_, &w_);
    }
    return std::move(w_);
  }

 private:
  void AddRoads() {
    std::vector<double> mids;
    main_ = MakeMainRoad(rng_, kRoadBehindEgo + 40 * D_ + 300, &mids);
    w_.roads.push_back(main_);
    for (double s : mids) {
      if (!rng_.Bernoulli(0.75)) continue;
      const Eigen::Vector2d n = LeftNormal(main_.TangentAt(s));
      w_.roads.push_back(StraightPath(main_.PointAt(s) - 90 * n, n, 180));
      crossings_.push_back({s, static_cast<int>(w_.roads.size()) - 1});
    }
    w_.terrain = MakeTerrain(rng_, config_.surroundings().max_slope());
  }

  // The ego, in the right lane; it sometimes stops for a while.
  void AddEgo(double v0) {
    w_.ego.path = main_.Offset(-0.5 * kLaneWidth);
    w_.ego.start_s = kRoadBehindEgo;
    w_.ego.terrain = w_.terrain;
    ego_plan_ = Plan{v0, {}, 2.5};
    if (rng_.Bernoulli(0.3) && D_ > 6) {
      const double t_stop = rng_.Uniform(2, D_ - 4);
      ego_plan_.targets.push_back({t_stop, rng_.Uniform(0, 2)});
      ego_plan_.targets.push_back({t_stop + rng_.Uniform(2, 4), v0});
    }
    w_.ego.motion = Motion(v0, ego_plan_.targets, 1.5, 2.5, D_);
    starts_.push_back(PathFootprint(w_.ego.path, w_.ego.start_s, 0, 0, 0, Ego::kLength, Ego::kWidth,
                                    Ego::kCentreAhead, 0.5));
  }

  // Every start is clear of every other by a metre (the ego included), so that the traffic
  // starts without contact; a clear start is taken.
  bool TakeStart(const Path& path, double s, double lateral, double yaw_offset,
                 const Eigen::Vector3d& size_wlh) {
    const geometry::Box3d box =
        PathFootprint(path, s, lateral, yaw_offset, 0, size_wlh.y(), size_wlh.x(), 0, 0.5);
    for (const geometry::Box3d& other : starts_) {
      if (FootprintsOverlap(box, other)) return false;
    }
    starts_.push_back(box);
    return true;
  }

  void Keep(Vehicle v, Plan plan) {
    v.terrain = w_.terrain;
    v.motion = Motion(plan.v0, plan.targets, 2.0, plan.decel, D_);
    w_.vehicles.push_back(std::move(v));
    plans_.push_back(std::move(plan));
  }

  // Parked rows at the kerb, bumper to bumper.
  void AddParkedRows(int parked_left) {
    const SurroundingsConfig& around = config_.surroundings();
    for (int row = 0; parked_left > 0 && row < 12; ++row) {
      const double side = rng_.Bernoulli(0.5) ? 1 : -1;
      double s = kRoadBehindEgo + rng_.Uniform(-60, 40 * D_ * 0.4 + 80);
      const int in_row = std::min(parked_left, rng_.UniformInt(2, 6));
      const bool reversed_row = rng_.Bernoulli(0.3);
      for (int k = 0; k < in_row; ++k) {
        Vehicle v;
        v.behaviour = Behaviour::kParked;
        v.profile = CarProfile(rng_);
        v.size_wlh_m = VehicleSize(rng_, v.profile);
        v.intensity = rng_.Uniform(5, 60);
        v.path = main_;
        v.start_s = s + 0.5 * v.size_wlh_m.y();
        v.lateral_from_m = v.lateral_to_m = side * kParkedOffset + rng_.Normal(0, 0.1);
        v.yaw_offset_rad = rng_.Normal(0, 0.03) + (reversed_row ? M_PI : 0.0);
        s += v.size_wlh_m.y() + rng_.Uniform(around.parked_gap_min_m(), around.parked_gap_max_m());
        if (!TakeStart(v.path, v.start_s, v.lateral_from_m, v.yaw_offset_rad, v.size_wlh_m)) {
          continue;
        }
        --parked_left;
        Keep(std::move(v), Plan{0, {}, 1});
      }
    }
  }

  void AddMovingVehicle() {
    Vehicle v;
    v.intensity = rng_.Uniform(5, 70);
    v.kind = rng_.Bernoulli(config_.truck_fraction()) ? VehicleKind::kTruck : VehicleKind::kCar;
    v.profile = v.kind == VehicleKind::kTruck ? Profile::kTruck : CarProfile(rng_);
    v.size_wlh_m = VehicleSize(rng_, v.profile);
    const double u = rng_.Uniform();
    if (u < 0.14 && !crossings_.empty()) {
      AddCrossingOrTurning(std::move(v));
    } else if (u < 0.32) {
      AddOncoming(std::move(v));
    } else {
      AddSameDirection(std::move(v), (u - 0.32) / 0.68);
    }
  }

  // Along a crossing road, straight over the main road or turning onto it.
  void AddCrossingOrTurning(Vehicle v) {
    const Crossing& c = crossings_[rng_.UniformInt(0, static_cast<int>(crossings_.size()) - 1)];
    const Eigen::Vector2d n = LeftNormal(main_.TangentAt(c.main_s));
    const Eigen::Vector2d dir = rng_.Bernoulli(0.5) ? n : Eigen::Vector2d(-n);
    const double speed = rng_.Uniform(5, 12);
    const double t_pass = rng_.Uniform(0, D_);
    if (rng_.Bernoulli(0.5)) {
      v.behaviour = Behaviour::kCrossing;
      const Eigen::Vector2d centre = main_.PointAt(c.main_s);
      v.path = StraightPath(centre - 90 * dir, dir, 180).Offset(-0.5 * kLaneWidth);
      v.start_s = 90 - speed * t_pass;
    } else {
      v.behaviour = Behaviour::kTurn;
      const bool forward = rng_.Bernoulli(0.5);
      v.path = TurnPath(main_, c.main_s, dir, forward, (forward ? -1 : 1) * 0.5 * kLaneWidth);
      v.start_s = 80 - speed * t_pass;
    }
    if (!TakeStart(v.path, v.start_s, 0, 0, v.size_wlh_m)) return;
    Keep(std::move(v), Plan{speed, {}, 3});
  }

  void AddOncoming(Vehicle v) {
    v.behaviour = Behaviour::kOncoming;
    const double lane = rng_.Bernoulli(0.6) ? 0.5 * kLaneWidth : 1.5 * kLaneWidth;
    v.path = main_.Reversed();
    v.lateral_from_m = v.lateral_to_m = -lane;
    v.start_s = main_.length() - (kRoadBehindEgo + rng_.Uniform(10, 40 * D_ + 40));
    const double speed = CruiseSpeed(rng_);
    Plan plan{speed, {}, 3};
    if (rng_.Bernoulli(0.3)) plan.targets.push_back({rng_.Uniform(0, D_), rng_.Uniform(0, speed)});
    if (!TakeStart(v.path, v.start_s, v.lateral_from_m, 0, v.size_wlh_m)) return;
    Keep(std::move(v), std::move(plan));
  }

  // Same direction as the ego; `b` in [0, 1) picks the behaviour.
  void AddSameDirection(Vehicle v, double b) {
    const double lane = rng_.Bernoulli(0.5) ? -0.5 * kLaneWidth : -1.5 * kLaneWidth;
    double s = 0;
    bool free = false;
    for (int tries = 0; tries < 20 && !free; ++tries) {
      s = kRoadBehindEgo + rng_.Uniform(-70, 120);
      free = TakeStart(main_, s, lane, 0, v.size_wlh_m);
    }
    if (!free) return;  // the lane is full
    v.path = main_;
    v.start_s = s;
    v.lateral_from_m = v.lateral_to_m = lane;
    Plan plan;
    if (b < 0.3) {
      v.behaviour = Behaviour::kCruise;
      plan = CruisePlan(rng_);
    } else if (b < 0.48) {
      v.behaviour = Behaviour::kAccelerate;
      plan = AcceleratePlan(rng_, D_);
    } else if (b < 0.66) {
      v.behaviour = Behaviour::kBrake;
      plan = BrakePlan(rng_, D_);
    } else if (b < 0.82) {
      v.behaviour = Behaviour::kStopAndGo;
      plan = StopAndGoPlan(rng_, D_);
    } else {
      v.behaviour = Behaviour::kLaneChange;
      plan = LaneChangePlan(rng_, D_, lane, &v);
    }
    Keep(std::move(v), std::move(plan));
  }

  const SyntheticConfig& config_;
  Rng rng_;
  World w_;
  double D_ = 0;
  Path main_;
  std::vector<Crossing> crossings_;
  std::vector<geometry::Box3d> starts_;
  std::vector<Plan> plans_;
  Plan ego_plan_;
};

}  // namespace

World MakeWorld(const SyntheticConfig& config, int scene_index) {
  return WorldBuilder(config, scene_index).Build();
}

namespace {

void AddSurroundings(const SyntheticConfig& config, Rng& rng, World* w) {
  const Path& main = w->roads[0];
  const SurroundingsConfig& c = config.surroundings();
  // Every point of a footprint's outline stays clear of every road.
  auto clear_of_roads = [&](const Structure& st) {
    const Eigen::Vector2d centre = st.center_m.head<2>();
    const Eigen::Vector2d ax(std::cos(st.yaw_rad), std::sin(st.yaw_rad));
    const Eigen::Vector2d ay = LeftNormal(ax);
    const double hx = 0.5 * st.size_m.x(), hy = 0.5 * st.size_m.y();
    std::vector<Eigen::Vector2d> outline;
    for (double u = -hx; u <= hx + 1e-9; u += std::max(0.1, std::min(2.0, hx))) {
      outline.push_back(centre + u * ax + hy * ay);
      outline.push_back(centre + u * ax - hy * ay);
    }
    for (size_t r = 0; r < w->roads.size(); ++r) {
      const double clearance = (r == 0 ? kMainHalfWidth : kLaneWidth) + 1.5;
      for (const Eigen::Vector2d& q : outline) {
        if (w->roads[r].DistanceTo(q) < clearance) return false;
      }
    }
    return true;
  };
  auto near_crossing = [&](const Eigen::Vector2d& q, double within_m) {
    for (size_t r = 1; r < w->roads.size(); ++r) {
      if (w->roads[r].DistanceTo(q) < within_m) return true;
    }
    return false;
  };
  auto place = [&](Structure st, const Eigen::Vector2d& xy, double base_m = 0) {
    st.center_m << xy, w->terrain.Height(xy.x(), xy.y()) + base_m + 0.5 * st.size_m.z();
    return st;
  };
  auto add_if_clear = [&](const Structure& st) {
    if (clear_of_roads(st)) w->structures.push_back(st);
  };
  const double kerb = c.kerb_height_m();
  for (double s = 20; s < main.length() - 20; s += rng.Uniform(8, 22)) {
    const Eigen::Vector2d p = main.PointAt(s);
    const Eigen::Vector2d t = main.TangentAt(s);
    const Eigen::Vector2d n = LeftNormal(t);
    const double yaw = std::atan2(t.y(), t.x());
    for (double side : {-1.0, 1.0}) {
      const double kind = rng.Uniform();
      Structure st;
      st.yaw_rad = yaw;
      st.intensity = rng.Uniform(8, 70);
      if (kind < 0.6) {
        st.type = Structure::kBuilding;
        st.size_m = {rng.Uniform(8, 24), rng.Uniform(8, 18), rng.Uniform(4, 20)};
        const double offset = kBuildingLine + 0.5 * st.size_m.y() + rng.Uniform(0, 6);
        add_if_clear(place(st, p + side * offset * n));
      } else if (kind < 0.7) {
        st.type = Structure::kWall;
        st.size_m = {rng.Uniform(6, 18), 0.3, rng.Uniform(1.2, 3.0)};
        add_if_clear(place(st, p + side * kFenceLine * n));
      } else if (kind < 0.88) {
        st.type = Structure::kPole;
        st.size_m = {0.3, 0.3, rng.Uniform(4, 8)};
        st.intensity = rng.Uniform(40, 150);
        add_if_clear(place(st, p + side * kPoleLine * n, kerb));
      }
    }
  }
  // Fences: posts every 2.5 m and two rails, along stretches of 30 m.
  for (double s0 = 20; s0 < main.length() - 50; s0 += 30) {
    for (double side : {-1.0, 1.0}) {
      if (!rng.Bernoulli(c.fence_probability())) continue;
      const double height = rng.Uniform(1.0, 1.6);
      const double intensity = rng.Uniform(15, 60);
      for (double s = s0; s < s0 + 30; s += 2.5) {
        const Eigen::Vector2d t = main.TangentAt(s + 1.25);
        const Eigen::Vector2d n = LeftNormal(t);
        const double yaw = std::atan2(t.y(), t.x());
        Structure post;
        post.type = Structure::kFence;
        post.yaw_rad = yaw;
        post.intensity = intensity;
        post.size_m = {0.08, 0.08, height};
        add_if_clear(place(post, main.PointAt(s) + side * kFenceLine * n));
        for (double z : {0.35 * height, 0.9 * height}) {
          Structure rail = post;
          rail.size_m = {2.5, 0.05, 0.06};
          add_if_clear(place(rail, main.PointAt(s + 1.25) + side * kFenceLine * n, z - 0.03));
        }
      }
    }
  }
  // Vegetation between the sidewalk and the buildings: bushes, and trees with a trunk and a
  // crown, as clusters of small boxes that the beams see through in places.
  const double spacing = c.vegetation_per_100m() > 0 ? 100.0 / c.vegetation_per_100m() : 0;
  for (double s = 15; spacing > 0 && s < main.length() - 15; s += rng.Uniform(0.5, 1.5) * spacing) {
    for (double side : {-1.0, 1.0}) {
      if (!rng.Bernoulli(0.5)) continue;
      const Eigen::Vector2d t = main.TangentAt(s);
      const Eigen::Vector2d centre =
          main.PointAt(s) +
          side * rng.Uniform(kFenceLine + 0.6, kBuildingLine + 4.0) * LeftNormal(t);
      const bool tree = rng.Bernoulli(0.4);
      const double intensity = rng.Uniform(8, 25);
      auto leaf = [&](double radius, double z_lo, double z_hi, double size_lo, double size_hi) {
        Structure st;
        st.type = Structure::kVegetation;
        st.intensity = intensity * rng.Uniform(0.7, 1.3);
        st.yaw_rad = rng.Uniform(-M_PI, M_PI);
        const double a = rng.Uniform(-M_PI, M_PI), r = radius * std::sqrt(rng.Uniform());
        st.size_m = {rng.Uniform(size_lo, size_hi), rng.Uniform(size_lo, size_hi),
                     rng.Uniform(size_lo, size_hi)};
        const Eigen::Vector2d xy = centre + r * Eigen::Vector2d(std::cos(a), std::sin(a));
        add_if_clear(place(st, xy, rng.Uniform(z_lo, z_hi)));
      };
      if (tree) {
        Structure trunk;
        trunk.type = Structure::kVegetation;
        trunk.intensity = intensity;
        trunk.size_m = {0.3, 0.3, rng.Uniform(2.2, 3.2)};
        add_if_clear(place(trunk, centre));
        const double crown = trunk.size_m.z();
        for (int k = rng.UniformInt(6, 10); k > 0; --k)
          leaf(1.8, crown - 0.3, crown + 2.0, 0.5, 1.2);
      } else {
        for (int k = rng.UniformInt(5, 9); k > 0; --k) leaf(1.2, 0.0, 0.6, 0.3, 0.9);
      }
    }
  }
  // Raised sidewalks behind the kerbs, in 2 m slabs that follow the terrain, open at crossings.
  if (kerb > 0) {
    for (double s = 1; s < main.length() - 1; s += 2) {
      const Eigen::Vector2d t = main.TangentAt(s);
      for (double side : {-1.0, 1.0}) {
        const Eigen::Vector2d xy =
            main.PointAt(s) + side * (kKerbLine + 0.5 * kSidewalkWidth) * LeftNormal(t);
        if (near_crossing(xy, kLaneWidth + 6)) continue;
        Structure slab;
        slab.type = Structure::kKerb;
        slab.intensity = 20;
        slab.yaw_rad = std::atan2(t.y(), t.x());
        slab.size_m = {2.02, kSidewalkWidth, kerb};
        w->structures.push_back(place(slab, xy));
      }
    }
  }
}

void AddPedestrians(const SyntheticConfig& config, Rng& rng, World* w) {
  const Path& main = w->roads[0];
  const double D = w->duration_s;
  const double lo = kRoadBehindEgo - 60, hi = kRoadBehindEgo + 40 * D * 0.6 + 100;
  const int count =
      static_cast<int>(std::lround(config.traffic().pedestrians_per_100m() * (hi - lo) / 100));
  for (int i = 0; i < count; ++i) {
    Pedestrian p;
    const double side = rng.Bernoulli(0.5) ? 1 : -1;
    const Path walk = main.Offset(side * (kKerbLine + rng.Uniform(0.6, kSidewalkWidth - 0.6)));
    const bool forward = rng.Bernoulli(0.5);
    p.path = forward ? walk : walk.Reversed();
    const double s = rng.Uniform(lo, hi);
    p.start_s = forward ? s : p.path.length() - s;
    p.speed_mps = rng.Bernoulli(0.15) ? 0.0 : rng.Uniform(0.8, 1.7);
    p.sway_mps = p.speed_mps > 0 ? rng.Uniform(0.05, 0.3) : 0.0;
    p.sway_period_s = rng.Uniform(4, 10);
    p.phase = rng.Uniform(0, 2 * M_PI);
    p.size_wlh_m = {rng.Uniform(0.5, 0.7), rng.Uniform(0.4, 0.6), rng.Uniform(1.5, 1.9)};
    p.terrain = w->terrain;
    p.ground_offset_m = config.surroundings().kerb_height_m();
    w->pedestrians.push_back(std::move(p));
  }
}

}  // namespace

}  // namespace bevel::synthetic
