#include "datasets/synthetic/world.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <utility>

#include "absl/strings/str_format.h"
#include "base/splitmix.h"
#include "datasets/synthetic/traffic.h"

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
constexpr double kCycleLateral = 1.5 * kLaneWidth + 1.0;  // a cyclist, right of the outer lane
constexpr double kRoadBehindEgo = 250.0;                  // main road length behind the ego's start
constexpr double kSampleStep = 1.0;                       // polyline spacing, m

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
    case Profile::kBus:
      return "bus";
    case Profile::kMotorcycle:
      return "motorcycle";
    case Profile::kBicycle:
      return "bicycle";
    case Profile::kTrailer:
      return "trailer";
    case Profile::kConstruction:
      return "construction";
    case Profile::kBarrier:
      return "barrier";
    case Profile::kTrafficCone:
      return "traffic-cone";
  }
  return "?";
}

const char* CategoryOf(VehicleKind kind) {
  switch (kind) {
    case VehicleKind::kCar:
      return "vehicle.car";
    case VehicleKind::kTruck:
      return "vehicle.truck";
    case VehicleKind::kBus:
      return "vehicle.bus.rigid";
    case VehicleKind::kMotorcycle:
      return "vehicle.motorcycle";
    case VehicleKind::kBicycle:
      return "vehicle.bicycle";
    case VehicleKind::kTrailer:
      return "vehicle.trailer";
    case VehicleKind::kConstruction:
      return "vehicle.construction";
    case VehicleKind::kBarrier:
      return "movable_object.barrier";
    case VehicleKind::kTrafficCone:
      return "movable_object.trafficcone";
    case VehicleKind::kBendyBus:
      return "vehicle.bus.bendy";
  }
  return "?";
}

const char* Vehicle::AttributeAt(double t) const {
  // nuScenes gives a cycle whether someone rides it, every other vehicle its motion, and a
  // movable object nothing.
  if (movable_object()) return "";
  if (two_wheeler()) return rider ? "cycle.with_rider" : "cycle.without_rider";
  if (parked()) return "vehicle.parked";
  return VelocityAt(t).norm() > 0.5 ? "vehicle.moving" : "vehicle.stopped";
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
  if (!trace.x.empty()) return {Trace::At(trace.x, t), Trace::At(trace.y, t)};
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
  if (!trace.yaw.empty()) return geometry::WrapToPi(Trace::At(trace.yaw, t));
  const double s = trace.empty() ? start_s + motion.DistanceAt(t) : Trace::At(trace.s, t);
  const Eigen::Vector2d tangent = path.TangentAt(s);
  double yaw = std::atan2(tangent.y(), tangent.x()) + yaw_offset_rad;
  if (!trace.extra_yaw.empty()) {
    yaw += Trace::At(trace.extra_yaw, t);
  } else if (!parked()) {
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

geometry::Box3d Ego::BoxAt(double t) const {
  const geometry::RigidTransform pose = PoseAt(t);
  const double yaw = geometry::YawOf(pose.rotation());
  geometry::Box3d box;
  box.center_m =
      pose.translation() + kCentreAhead * Eigen::Vector3d(std::cos(yaw), std::sin(yaw), 0);
  box.size_wlh_m = {kWidth, kLength, kHeight};
  box.rotation = geometry::QuaternionFromYaw(yaw);
  return box;
}

const char* Pedestrian::Attribute() const {
  // nuScenes' pedestrian.moving is walking; a sway never stops a walker.
  if (sitting) return "pedestrian.sitting_lying_down";
  return standing() ? "pedestrian.standing" : "pedestrian.moving";
}

double TowedYaw(double yaw, const Eigen::Vector2d& hitch_from, const Eigen::Vector2d& hitch_to,
                double axle_m) {
  const Eigen::Vector2d d = hitch_to - hitch_from;
  auto rate = [&](double y) { return (-std::sin(y) * d.x() + std::cos(y) * d.y()) / axle_m; };
  return yaw + rate(yaw + 0.5 * rate(yaw));
}

Eigen::Vector2d HitchPoint(const Vehicle& trailer, const Eigen::Vector2d& tow_centre,
                           double tow_yaw) {
  return tow_centre -
         trailer.hitch_behind_m * Eigen::Vector2d(std::cos(tow_yaw), std::sin(tow_yaw));
}

Eigen::Vector2d TrailerCentre(const Vehicle& trailer, const Eigen::Vector2d& hitch, double yaw) {
  return hitch - (trailer.drawbar_m + 0.5 * trailer.size_wlh_m.y()) *
                     Eigen::Vector2d(std::cos(yaw), std::sin(yaw));
}

Eigen::Vector2d Pedestrian::VelocityAt(double t) const {
  constexpr double h = 1e-3;
  return (BoxAt(t + h).center_m - BoxAt(t - h).center_m).head<2>() / (2 * h);
}

double Pedestrian::DistanceAt(double t) const {
  return start_s + speed_mps * t +
         sway_mps * sway_period_s / (2 * M_PI) *
             (std::sin(2 * M_PI * t / sway_period_s + phase) - std::sin(phase));
}

geometry::Box3d Pedestrian::BoxAt(double t) const {
  const double s = DistanceAt(t);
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
    case Profile::kBus:
    case Profile::kMotorcycle:
    case Profile::kBicycle:  // ClassSize's; a sedan's draws here
    case Profile::kTrailer:
    case Profile::kConstruction:
    case Profile::kBarrier:
    case Profile::kTrafficCone:
    case Profile::kSedan:
      break;
  }
  return {draw(1.82, 0.07, 1.65, 2.0), draw(4.5, 0.25, 3.8, 5.1), draw(1.46, 0.05, 1.35, 1.6)};
}

// The other classes' sizes, near nuScenes' per-class means (bus 2.94 x 11.1 x 3.47 m, motorcycle
// 0.77 x 2.11 x 1.47, bicycle 0.60 x 1.68 x 1.27, trailer 2.87 x 12.0 x 3.82, construction
// vehicle 2.73 x 6.38 x 3.13, barrier 2.49 x 0.49 x 0.98, traffic cone 0.40 x 0.40 x 1.06, width
// x length x height; the cycles' heights average ridden and parked ones, so that a rider stands
// taller and a parked cycle lower). A towed trailer is a centre-axle one, shorter than
// nuScenes' mean, which semi-trailers make: its length is `towed`'s.
Eigen::Vector3d ClassSize(Rng& rng, Profile profile, bool rider, bool towed = false) {
  auto draw = [&](double mean, double std, double lo, double hi) {
    return std::clamp(rng.Normal(mean, std), lo, hi);
  };
  switch (profile) {
    case Profile::kBus:
      return {draw(2.95, 0.08, 2.6, 3.2), draw(11.2, 0.8, 9.0, 13.5), draw(3.4, 0.15, 3.0, 3.9)};
    case Profile::kMotorcycle:
      return {draw(0.8, 0.08, 0.6, 1.0), draw(2.1, 0.15, 1.7, 2.5),
              rider ? draw(1.58, 0.08, 1.35, 1.8) : draw(1.2, 0.08, 1.0, 1.4)};
    case Profile::kBicycle:
      return {draw(0.62, 0.06, 0.45, 0.8), draw(1.72, 0.1, 1.5, 2.0),
              rider ? draw(1.72, 0.08, 1.5, 1.95) : draw(1.05, 0.06, 0.9, 1.2)};
    case Profile::kTrailer:
      return {draw(2.75, 0.12, 2.4, 3.0),
              towed ? draw(7.5, 1.0, 5.5, 9.5) : draw(12.0, 1.5, 7.0, 14.5),
              draw(3.6, 0.3, 2.8, 4.1)};
    case Profile::kConstruction:
      return {draw(2.73, 0.2, 2.3, 3.2), draw(6.4, 0.9, 4.5, 8.5), draw(3.1, 0.3, 2.5, 3.8)};
    case Profile::kBarrier:
      return {draw(2.49, 0.25, 1.8, 3.0), draw(0.49, 0.06, 0.35, 0.65), draw(0.98, 0.08, 0.8, 1.2)};
    case Profile::kTrafficCone:
      return {draw(0.40, 0.04, 0.3, 0.5), draw(0.40, 0.04, 0.3, 0.5), draw(1.0, 0.12, 0.7, 1.25)};
    default:
      return VehicleSize(rng, profile);
  }
}

// What a wish speed of a car's plan (up to 30 m/s) becomes for a kind: a bus keeps to city
// speeds, a cyclist rides at 2-8 m/s, a construction vehicle crawls at 1-6 m/s; a stop stays a
// stop.
double KindSpeed(VehicleKind kind, double car_speed_mps) {
  if (car_speed_mps <= 0) return car_speed_mps;
  switch (kind) {
    case VehicleKind::kBus:
    case VehicleKind::kBendyBus:
      return std::min(15.0, 1.5 + 0.55 * car_speed_mps);
    case VehicleKind::kBicycle:
      return std::min(8.0, 1.5 + car_speed_mps * 6.5 / 30.0);
    case VehicleKind::kConstruction:
      return std::min(6.0, 1.0 + car_speed_mps * 5.0 / 30.0);
    default:
      return car_speed_mps;
  }
}

Profile ProfileOf(VehicleKind kind) {
  switch (kind) {
    case VehicleKind::kBus:
    case VehicleKind::kBendyBus:
      return Profile::kBus;
    case VehicleKind::kMotorcycle:
      return Profile::kMotorcycle;
    case VehicleKind::kBicycle:
      return Profile::kBicycle;
    case VehicleKind::kTruck:
      return Profile::kTruck;
    case VehicleKind::kTrailer:
      return Profile::kTrailer;
    case VehicleKind::kConstruction:
      return Profile::kConstruction;
    case VehicleKind::kBarrier:
      return Profile::kBarrier;
    case VehicleKind::kTrafficCone:
      return Profile::kTrafficCone;
    case VehicleKind::kCar:
      break;
  }
  return Profile::kSedan;
}

// Where a parked vehicle `width_m` wide stands on a parking line at `lateral_m`: one wider than
// a car keeps its kerb side where a car's would be, off the sidewalk.
double ParkedLateral(double lateral_m, double width_m) {
  return lateral_m - std::max(0.0, 0.5 * (width_m - 2.2));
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

// Parked rows, bushes, trees, fences, buildings, walls, poles and the raised sidewalks.
void AddSurroundings(const SyntheticConfig& config, Rng& rng, World* w);

// Whether pedestrian `p`'s disc, grown by `margin_m`, touches footprint `b` at t: the disc as a
// square of its diameter turned with the footprint (conservative by the square's corners).
bool DiscTouches(const Pedestrian& p, double t, const geometry::Box3d& b, double margin_m) {
  geometry::Box3d disc = p.BoxAt(t);
  const double d = std::hypot(disc.size_wlh_m[0], disc.size_wlh_m[1]) + 2 * margin_m;
  disc.size_wlh_m = {d, d, disc.size_wlh_m[2]};
  disc.rotation = b.rotation;
  return FootprintsOverlap(disc, b);
}

// The sidewalks cross the side roads, where turning and crossing traffic drives: a pedestrian
// whose walk would touch a vehicle's or the ego's footprint (checked every 20 ms over the scene
// and the sweeps' jitter after it, with what a moving one covers in 20 ms to spare) is not
// placed.
void DropPedestriansInTheWay(World* w) {
  std::vector<geometry::Box3d> boxes;
  std::vector<double> margin_m{0.6};  // the ego's
  for (const Vehicle& v : w->vehicles) margin_m.push_back(v.parked() ? 0.02 : 0.6);
  std::vector<bool> in_the_way(w->pedestrians.size(), false);
  for (double t = 0; t <= w->duration_s + 1.0; t += 0.02) {
    boxes.assign(1, w->ego.BoxAt(t));
    for (const Vehicle& v : w->vehicles) boxes.push_back(v.BoxAt(t));
    for (size_t i = 0; i < w->pedestrians.size(); ++i) {
      if (in_the_way[i]) continue;
      const Eigen::Vector2d p = w->pedestrians[i].BoxAt(t).center_m.head<2>();
      for (size_t j = 0; j < boxes.size(); ++j) {
        const geometry::Box3d& b = boxes[j];
        const double reach = 0.5 * std::hypot(b.size_wlh_m[0], b.size_wlh_m[1]) + 2.0;
        if ((b.center_m.head<2>() - p).squaredNorm() > reach * reach) continue;
        if (DiscTouches(w->pedestrians[i], t, b, margin_m[j])) {
          in_the_way[i] = true;
          break;
        }
      }
    }
  }
  std::vector<Pedestrian> kept;
  for (size_t i = 0; i < w->pedestrians.size(); ++i) {
    if (!in_the_way[i]) kept.push_back(std::move(w->pedestrians[i]));
  }
  w->pedestrians = std::move(kept);
}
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
        rng_(SplitMix64(SplitMix64(config.seed()) ^ static_cast<uint64_t>(scene_index))),
        mix_rng_(SplitMix64(SplitMix64(config.seed() ^ kClassMixSalt) ^
                            static_cast<uint64_t>(scene_index))) {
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
      DropPedestriansInTheWay(&w_);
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
  // starts without contact; a clear start is taken. A towing truck's start reaches `behind_m`
  // further back, over its trailer (TowLength).
  bool TakeStart(const Path& path, double s, double lateral, double yaw_offset,
                 const Eigen::Vector3d& size_wlh, double behind_m = 0) {
    const double width =
        behind_m > 0 ? std::max(size_wlh.x(), trailer_->size_wlh_m.x()) : size_wlh.x();
    const geometry::Box3d box = PathFootprint(path, s, lateral, yaw_offset, 0,
                                              size_wlh.y() + behind_m, width, -0.5 * behind_m, 0.5);
    for (const geometry::Box3d& other : starts_) {
      if (FootprintsOverlap(box, other)) return false;
    }
    starts_.push_back(box);
    return true;
  }

  void Keep(Vehicle v, Plan plan) {
    plan.v0 = KindSpeed(v.kind, plan.v0);
    for (Motion::Target& target : plan.targets) {
      target.speed_mps = KindSpeed(v.kind, target.speed_mps);
    }
    v.terrain = w_.terrain;
    v.motion = Motion(plan.v0, plan.targets, 2.0, plan.decel, D_);
    w_.vehicles.push_back(std::move(v));
    plans_.push_back(std::move(plan));
    if (trailer_) KeepTrailer();
  }

  // The trailer a truck tows (MakeTrailer) or a bendy bus's rear section (MakeRearSection),
  // behind it on its path and lane, with its plan (what it follows when there is no
  // car-following to tow it).
  void KeepTrailer() {
    const Vehicle& truck = w_.vehicles.back();
    Vehicle t = *std::exchange(trailer_, std::nullopt);
    t.towed_by = static_cast<int>(w_.vehicles.size()) - 1;
    t.behaviour = truck.behaviour;
    t.path = truck.path;
    t.start_s = truck.start_s - (t.hitch_behind_m + t.drawbar_m + 0.5 * t.size_wlh_m.y());
    t.lateral_from_m = t.lateral_to_m = truck.lateral_from_m;
    t.terrain = truck.terrain;
    t.motion = truck.motion;
    w_.vehicles.push_back(std::move(t));
    plans_.push_back(plans_.back());
  }

  // A centre-axle trailer for `truck`, hitched 0.4 m behind its rear on a 1.1 m drawbar.
  Vehicle MakeTrailer(const Vehicle& truck) {
    Vehicle t;
    t.kind = VehicleKind::kTrailer;
    t.profile = Profile::kTrailer;
    t.size_wlh_m = ClassSize(mix_rng_, t.profile, /*rider=*/false, /*towed=*/true);
    tow_gap_m_ = 0.4;
    t.hitch_behind_m = 0.5 * truck.size_wlh_m.y() + tow_gap_m_;
    t.drawbar_m = 1.1;
    t.axle_m = t.drawbar_m + 0.55 * t.size_wlh_m.y();
    t.intensity = truck.intensity;
    return t;
  }

  // A bendy bus's rear section for its front section `bus`: as wide and tall, 5.5-7.5 m long,
  // 0.3 m behind the front on a pivot, 0.6 m ahead of the section (the bellows between are not
  // annotated), its axle near its rear.
  Vehicle MakeRearSection(const Vehicle& bus) {
    Vehicle t = bus;
    t.size_wlh_m.y() = std::clamp(mix_rng_.Normal(6.5, 0.4), 5.5, 7.5);
    tow_gap_m_ = 0.3;
    t.hitch_behind_m = 0.5 * bus.size_wlh_m.y() + tow_gap_m_;
    t.drawbar_m = 0.3;
    t.axle_m = t.drawbar_m + 0.7 * t.size_wlh_m.y();
    return t;
  }

  // How far a towing vehicle's start reaches behind its rear: the hitch, the drawbar and what
  // it tows.
  double TowLength() const {
    return trailer_ ? tow_gap_m_ + trailer_->drawbar_m + trailer_->size_wlh_m.y() : 0.0;
  }

  // Road works in place of a parking row of `places` places from `s` on `side`: barriers along
  // the row's line (each across its own heading, as nuScenes annotates them), a taper of
  // traffic cones before and after them on the traffic side, and half the time a parked
  // construction vehicle in the middle. Every piece takes a clear start like a parked car, and
  // none stands within 20 m of a crossing, where turning traffic cuts the corner.
  void AddWorkZone(double side, double s, int places) {
    const double length = std::max(20.0, 6.0 * places);
    auto add = [&](VehicleKind kind, double s_centre, double lateral, double yaw_offset) {
      for (const Crossing& c : crossings_) {
        if (std::abs(s_centre - c.main_s) < 20) return;
      }
      Vehicle v;
      v.kind = kind;
      v.profile = ProfileOf(kind);
      v.behaviour = Behaviour::kParked;
      v.size_wlh_m = ClassSize(mix_rng_, v.profile, /*rider=*/false);
      v.intensity = kind == VehicleKind::kTrafficCone ? 80 : mix_rng_.Uniform(30, 70);
      v.path = main_;
      v.start_s = s_centre;
      v.lateral_from_m = v.lateral_to_m =
          side * (yaw_offset == 0 ? ParkedLateral(lateral, v.size_wlh_m.x()) : lateral);
      v.yaw_offset_rad = yaw_offset;
      if (!TakeStart(v.path, v.start_s, v.lateral_from_m, v.yaw_offset_rad, v.size_wlh_m)) return;
      Keep(std::move(v), Plan{0, {}, 1});
    };
    const double cone_line = kParkedOffset - 0.7;
    for (int k = 0; k < 3; ++k) {
      add(VehicleKind::kTrafficCone, s + 1.6 * k, cone_line, 0);
      add(VehicleKind::kTrafficCone, s + length - 1.6 * k, cone_line, 0);
    }
    const bool machine = mix_rng_.Bernoulli(0.5);
    const double mid = s + 0.5 * length;
    if (machine) add(VehicleKind::kConstruction, mid, kParkedOffset, 0);
    for (double u = s + 5.0; u < s + length - 5.0; u += 3.6) {
      if (machine && std::abs(u - mid) < 5.5) continue;
      add(VehicleKind::kBarrier, u, kParkedOffset, 0.5 * M_PI);
    }
  }

  // Parked rows at the kerb, bumper to bumper.
  void AddParkedRows(int parked_left) {
    const SurroundingsConfig& around = config_.surroundings();
    for (int row = 0; parked_left > 0 && row < 12; ++row) {
      const double side = rng_.Bernoulli(0.5) ? 1 : -1;
      double s = kRoadBehindEgo + rng_.Uniform(-60, 40 * D_ * 0.4 + 80);
      const int in_row = std::min(parked_left, rng_.UniformInt(2, 6));
      const bool reversed_row = rng_.Bernoulli(0.3);
      const double works = config_.classes().work_zone_fraction();
      if (works > 0 && mix_rng_.Bernoulli(works)) {
        AddWorkZone(side, s, in_row);
        continue;
      }
      for (int k = 0; k < in_row; ++k) {
        Vehicle v;
        v.behaviour = Behaviour::kParked;
        v.profile = CarProfile(rng_);
        v.size_wlh_m = VehicleSize(rng_, v.profile);
        const ClassMixConfig& mix = config_.classes();
        const double two_wheeler = mix.parked_two_wheeler_fraction();
        MixClass(&v, {0, 0.5 * two_wheeler, 0.5 * two_wheeler, 0, mix.parked_trailer_fraction()},
                 /*rider=*/false);
        v.intensity = rng_.Uniform(5, 60);
        v.path = main_;
        v.start_s = s + 0.5 * v.size_wlh_m.y();
        v.lateral_from_m = v.lateral_to_m =
            side * ParkedLateral(kParkedOffset, v.size_wlh_m.x()) + rng_.Normal(0, 0.1);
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
    const ClassMixConfig& mix = config_.classes();
    trailer_.reset();
    if (v.kind == VehicleKind::kCar) {
      MixClass(&v,
               {mix.bus_fraction(), mix.motorcycle_fraction(), mix.bicycle_fraction(),
                mix.construction_fraction(), 0},
               /*rider=*/true);
      const double bendy = mix.bendy_bus_fraction();
      if (v.kind == VehicleKind::kBus && bendy > 0 && mix_rng_.Bernoulli(bendy)) {
        v.kind = VehicleKind::kBendyBus;
        v.size_wlh_m.y() = std::clamp(mix_rng_.Normal(11.0, 0.5), 10.0, 12.0);
        trailer_ = MakeRearSection(v);
      }
    } else if (mix.trailer_fraction() > 0 && mix_rng_.Bernoulli(mix.trailer_fraction())) {
      trailer_ = MakeTrailer(v);
    }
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
    // A trailer would cut the turn's corner: a towing truck goes straight over.
    if (rng_.Bernoulli(0.5) || trailer_) {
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
    if (!TakeStart(v.path, v.start_s, 0, 0, v.size_wlh_m, TowLength())) return;
    Keep(std::move(v), Plan{speed, {}, 3});
  }

  void AddOncoming(Vehicle v) {
    v.behaviour = Behaviour::kOncoming;
    double lane = rng_.Bernoulli(0.6) ? 0.5 * kLaneWidth : 1.5 * kLaneWidth;
    if (v.kind == VehicleKind::kBicycle) lane = kCycleLateral;
    v.path = main_.Reversed();
    v.lateral_from_m = v.lateral_to_m = -lane;
    v.start_s = main_.length() - (kRoadBehindEgo + rng_.Uniform(10, 40 * D_ + 40));
    const double speed = CruiseSpeed(rng_);
    Plan plan{speed, {}, 3};
    if (rng_.Bernoulli(0.3)) plan.targets.push_back({rng_.Uniform(0, D_), rng_.Uniform(0, speed)});
    if (!TakeStart(v.path, v.start_s, v.lateral_from_m, 0, v.size_wlh_m, TowLength())) return;
    Keep(std::move(v), std::move(plan));
  }

  // Same direction as the ego; `b` in [0, 1) picks the behaviour.
  void AddSameDirection(Vehicle v, double b) {
    double lane = rng_.Bernoulli(0.5) ? -0.5 * kLaneWidth : -1.5 * kLaneWidth;
    // A cyclist keeps to the outer lane's kerb side; neither it nor a bus nor a towing truck
    // changes lanes (their length would turn their ends through the gap the guard keeps). A
    // construction vehicle brakes to a stop or stops and goes.
    if (v.kind == VehicleKind::kBicycle) lane = -kCycleLateral;
    if ((v.kind == VehicleKind::kBicycle || v.kind == VehicleKind::kBus ||
         v.kind == VehicleKind::kBendyBus || v.kind == VehicleKind::kConstruction || trailer_) &&
        b >= 0.82) {
      b = 0.15;
    }
    if (v.kind == VehicleKind::kConstruction) b = 0.48 + 0.34 * b;
    double s = 0;
    bool free = false;
    for (int tries = 0; tries < 20 && !free; ++tries) {
      s = kRoadBehindEgo + rng_.Uniform(-70, 120);
      free = TakeStart(main_, s, lane, 0, v.size_wlh_m, TowLength());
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

  // The shares of the other classes among a stream's cars, drawn in this order.
  struct Shares {
    double bus, motorcycle, bicycle, construction, trailer;
  };

  // Turns a vehicle of the main stream into one of the other classes (ClassMixConfig), by
  // draws of their own stream: the main stream's draws are the same whatever the mix.
  void MixClass(Vehicle* v, const Shares& shares, bool rider) {
    double u = mix_rng_.Uniform();
    VehicleKind kind = VehicleKind::kCar;
    for (const auto& [share, k] : {std::pair{shares.bus, VehicleKind::kBus},
                                   {shares.motorcycle, VehicleKind::kMotorcycle},
                                   {shares.bicycle, VehicleKind::kBicycle},
                                   {shares.construction, VehicleKind::kConstruction},
                                   {shares.trailer, VehicleKind::kTrailer}}) {
      if (u < share) {
        kind = k;
        break;
      }
      u -= share;
    }
    if (kind == VehicleKind::kCar) return;
    v->kind = kind;
    v->profile = ProfileOf(kind);
    v->rider = rider && v->two_wheeler();
    v->size_wlh_m = ClassSize(mix_rng_, v->profile, v->rider);
  }

  static constexpr uint64_t kClassMixSalt = 0x636c6173736d6978ULL;  // "classmix"
  const SyntheticConfig& config_;
  Rng rng_;
  Rng mix_rng_;
  World w_;
  double D_ = 0;
  Path main_;
  std::vector<Crossing> crossings_;
  std::vector<geometry::Box3d> starts_;
  std::vector<Plan> plans_;
  Plan ego_plan_;
  // The trailer the moving truck being placed tows, if it tows one (MakeTrailer).
  std::optional<Vehicle> trailer_;
  double tow_gap_m_ = 0;  // from the towing vehicle's rear to the hitch
};

}  // namespace

World MakeWorld(const SyntheticConfig& config, int scene_index) {
  return WorldBuilder(config, scene_index).Build();
}

namespace {

// Places structures beside the roads: on the terrain, and only where every point of a
// footprint's outline stays clear of every road.
class StructurePlacer {
 public:
  explicit StructurePlacer(World* w) : w_(*w) {}
  bool ClearOfRoads(const Structure& st) const {
    const Eigen::Vector2d centre = st.center_m.head<2>();
    const Eigen::Vector2d ax(std::cos(st.yaw_rad), std::sin(st.yaw_rad));
    const Eigen::Vector2d ay = LeftNormal(ax);
    const double hx = 0.5 * st.size_m.x(), hy = 0.5 * st.size_m.y();
    std::vector<Eigen::Vector2d> outline;
    for (double u = -hx; u <= hx + 1e-9; u += std::max(0.1, std::min(2.0, hx))) {
      outline.push_back(centre + u * ax + hy * ay);
      outline.push_back(centre + u * ax - hy * ay);
    }
    for (size_t r = 0; r < w_.roads.size(); ++r) {
      const double clearance = (r == 0 ? kMainHalfWidth : kLaneWidth) + 1.5;
      for (const Eigen::Vector2d& q : outline) {
        if (w_.roads[r].DistanceTo(q) < clearance) return false;
      }
    }
    return true;
  }
  bool NearCrossing(const Eigen::Vector2d& q, double within_m) const {
    for (size_t r = 1; r < w_.roads.size(); ++r) {
      if (w_.roads[r].DistanceTo(q) < within_m) return true;
    }
    return false;
  }
  // `st` standing on the terrain at `xy`, `base_m` above it.
  Structure Place(Structure st, const Eigen::Vector2d& xy, double base_m = 0) const {
    st.center_m << xy, w_.terrain.Height(xy.x(), xy.y()) + base_m + 0.5 * st.size_m.z();
    return st;
  }
  void AddIfClear(const Structure& st) {
    if (ClearOfRoads(st)) w_.structures.push_back(st);
  }
  void Add(const Structure& st) { w_.structures.push_back(st); }

 private:
  World& w_;
};

// Buildings, walls and poles along both sides of the main road.
void AddRoadsideStructures(const Path& main, double kerb, Rng& rng, StructurePlacer& placer) {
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
        placer.AddIfClear(placer.Place(st, p + side * offset * n));
      } else if (kind < 0.7) {
        st.type = Structure::kWall;
        st.size_m = {rng.Uniform(6, 18), 0.3, rng.Uniform(1.2, 3.0)};
        placer.AddIfClear(placer.Place(st, p + side * kFenceLine * n));
      } else if (kind < 0.88) {
        st.type = Structure::kPole;
        st.size_m = {0.3, 0.3, rng.Uniform(4, 8)};
        st.intensity = rng.Uniform(40, 150);
        placer.AddIfClear(placer.Place(st, p + side * kPoleLine * n, kerb));
      }
    }
  }
}

// Fences: posts every 2.5 m and two rails, along stretches of 30 m.
void AddFences(const Path& main, const SurroundingsConfig& c, Rng& rng, StructurePlacer& placer) {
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
        placer.AddIfClear(placer.Place(post, main.PointAt(s) + side * kFenceLine * n));
        for (double z : {0.35 * height, 0.9 * height}) {
          Structure rail = post;
          rail.size_m = {2.5, 0.05, 0.06};
          placer.AddIfClear(
              placer.Place(rail, main.PointAt(s + 1.25) + side * kFenceLine * n, z - 0.03));
        }
      }
    }
  }
}

// Vegetation between the sidewalk and the buildings: bushes, and trees with a trunk and a
// crown, as clusters of small boxes that the beams see through in places.
void AddVegetation(const Path& main, const SurroundingsConfig& c, Rng& rng,
                   StructurePlacer& placer) {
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
        placer.AddIfClear(placer.Place(st, xy, rng.Uniform(z_lo, z_hi)));
      };
      if (tree) {
        Structure trunk;
        trunk.type = Structure::kVegetation;
        trunk.intensity = intensity;
        trunk.size_m = {0.3, 0.3, rng.Uniform(2.2, 3.2)};
        placer.AddIfClear(placer.Place(trunk, centre));
        const double crown = trunk.size_m.z();
        for (int k = rng.UniformInt(6, 10); k > 0; --k)
          leaf(1.8, crown - 0.3, crown + 2.0, 0.5, 1.2);
      } else {
        for (int k = rng.UniformInt(5, 9); k > 0; --k) leaf(1.2, 0.0, 0.6, 0.3, 0.9);
      }
    }
  }
}

// Raised sidewalks behind the kerbs, in 2 m slabs that follow the terrain, open at crossings.
void AddSidewalks(const Path& main, double kerb, StructurePlacer& placer) {
  if (kerb > 0) {
    for (double s = 1; s < main.length() - 1; s += 2) {
      const Eigen::Vector2d t = main.TangentAt(s);
      for (double side : {-1.0, 1.0}) {
        const Eigen::Vector2d xy =
            main.PointAt(s) + side * (kKerbLine + 0.5 * kSidewalkWidth) * LeftNormal(t);
        if (placer.NearCrossing(xy, kLaneWidth + 6)) continue;
        Structure slab;
        slab.type = Structure::kKerb;
        slab.intensity = 20;
        slab.yaw_rad = std::atan2(t.y(), t.x());
        slab.size_m = {2.02, kSidewalkWidth, kerb};
        placer.Add(placer.Place(slab, xy));
      }
    }
  }
}

void AddSurroundings(const SyntheticConfig& config, Rng& rng, World* w) {
  const Path& main = w->roads[0];
  const SurroundingsConfig& c = config.surroundings();
  StructurePlacer placer(w);
  AddRoadsideStructures(main, c.kerb_height_m(), rng, placer);
  AddFences(main, c, rng, placer);
  AddVegetation(main, c, rng, placer);
  AddSidewalks(main, c.kerb_height_m(), placer);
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
    // A share of 0 draws nothing: the world is the one before that share existed.
    const double sitting = config.classes().sitting_fraction();
    p.sitting = p.speed_mps == 0 && sitting > 0 && rng.Bernoulli(sitting);
    p.sway_mps = p.speed_mps > 0 ? rng.Uniform(0.05, 0.3) : 0.0;
    p.sway_period_s = rng.Uniform(4, 10);
    p.phase = rng.Uniform(0, 2 * M_PI);
    p.size_wlh_m = {rng.Uniform(0.5, 0.7), rng.Uniform(0.4, 0.6), rng.Uniform(1.5, 1.9)};
    // Seated, the legs reach forward and the head is lower.
    if (p.sitting) p.size_wlh_m.tail<2>() << rng.Uniform(0.7, 0.95), rng.Uniform(1.1, 1.4);
    p.terrain = w->terrain;
    p.ground_offset_m = config.surroundings().kerb_height_m();
    w->pedestrians.push_back(std::move(p));
  }
}

}  // namespace

}  // namespace bevel::synthetic
