#include "datasets/synthetic/world.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "tools/base/splitmix.h"

namespace bevel::synthetic {
namespace {

constexpr double kLaneWidth = 3.5;
constexpr double kMainHalfWidth = 2 * kLaneWidth;  // two lanes each way
constexpr double kParkedOffset = kMainHalfWidth + 1.6;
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

Eigen::Vector2d Vehicle::PositionAt(double t) const {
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
  const Eigen::Vector2d tangent = path.TangentAt(start_s + motion.DistanceAt(t));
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
  box.center_m = {p.x(), p.y(), 0.5 * size_wlh_m.z()};
  box.size_wlh_m = {size_wlh_m.x(), size_wlh_m.y(), size_wlh_m.z()};
  box.rotation = geometry::QuaternionFromYaw(YawAt(t));
  return box;
}

geometry::RigidTransform Ego::PoseAt(double t) const {
  const double s = start_s + motion.DistanceAt(t);
  const Eigen::Vector2d p = path.PointAt(s);
  const Eigen::Vector2d tangent = path.TangentAt(s);
  return geometry::RigidTransform::FromNuScenes(
      {p.x(), p.y(), 0.0}, geometry::QuaternionFromYaw(std::atan2(tangent.y(), tangent.x())));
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

Eigen::Vector3d CarSize(Rng& rng, VehicleKind kind) {
  if (kind == VehicleKind::kTruck) {
    return {std::clamp(rng.Normal(2.5, 0.1), 2.2, 2.8), std::clamp(rng.Normal(7.5, 1.2), 5.5, 11.0),
            std::clamp(rng.Normal(3.2, 0.3), 2.5, 3.9)};
  }
  return {std::clamp(rng.Normal(1.95, 0.1), 1.6, 2.3), std::clamp(rng.Normal(4.6, 0.35), 3.5, 5.6),
          std::clamp(rng.Normal(1.73, 0.12), 1.4, 2.2)};
}

}  // namespace

World MakeWorld(const SyntheticConfig& config, int scene_index) {
  Rng rng(SplitMix64(SplitMix64(config.seed()) ^ static_cast<uint64_t>(scene_index)));
  World w;
  w.scene_name = absl::StrFormat("synthetic-%s-%04d", config.preset(), scene_index + 1);
  w.duration_s = 0.05 * config.sweeps_per_keyframe() * (config.keyframes_per_scene() - 1);
  const double D = w.duration_s;

  std::vector<double> mids;
  const double ego_v0 = rng.Uniform(config.min_ego_speed_mps(), config.max_ego_speed_mps());
  const Path main = MakeMainRoad(rng, kRoadBehindEgo + 40 * D + 300, &mids);
  w.roads.push_back(main);
  std::vector<Crossing> crossings;
  for (double s : mids) {
    if (!rng.Bernoulli(0.75)) continue;
    const Eigen::Vector2d n = LeftNormal(main.TangentAt(s));
    w.roads.push_back(StraightPath(main.PointAt(s) - 90 * n, n, 180));
    crossings.push_back({s, static_cast<int>(w.roads.size()) - 1});
  }

  // The ego, in the right lane; it sometimes stops for a while.
  w.ego.path = main.Offset(-0.5 * kLaneWidth);
  w.ego.start_s = kRoadBehindEgo;
  std::vector<Motion::Target> ego_targets;
  if (rng.Bernoulli(0.3) && D > 6) {
    const double t_stop = rng.Uniform(2, D - 4);
    ego_targets.push_back({t_stop, rng.Uniform(0, 2)});
    ego_targets.push_back({t_stop + rng.Uniform(2, 4), ego_v0});
  }
  w.ego.motion = Motion(ego_v0, ego_targets, 1.5, 2.5, D);

  // Other vehicles. Starts in a lane are kept 14 m apart so that vehicles rarely overlap.
  std::vector<std::pair<double, double>> lane_starts{{-0.5 * kLaneWidth, kRoadBehindEgo}};
  auto free_start = [&](double lane, double s) {
    for (auto [l, s0] : lane_starts) {
      if (l == lane && std::abs(s0 - s) < 14) return false;
    }
    return true;
  };
  const int num_vehicles = rng.UniformInt(config.min_cars(), config.max_cars());
  for (int i = 0; i < num_vehicles; ++i) {
    Vehicle v;
    v.intensity = rng.Uniform(8, 70);
    if (rng.Bernoulli(config.parked_fraction())) {
      v.behaviour = Behaviour::kParked;
      const double side = rng.Bernoulli(0.5) ? 1 : -1;
      double s = 0;
      bool free = false;
      for (int tries = 0; tries < 20 && !free; ++tries) {
        s = kRoadBehindEgo + rng.Uniform(-60, 40 * D * 0.4 + 80);
        free = free_start(side * kParkedOffset, s);
      }
      if (!free) continue;  // the kerb is full
      lane_starts.push_back({side * kParkedOffset, s});
      v.path = main;
      v.start_s = s;
      v.lateral_from_m = v.lateral_to_m = side * kParkedOffset;
      v.yaw_offset_rad = rng.Normal(0, 0.04) + (rng.Bernoulli(0.3) ? M_PI : 0.0);
      v.motion = Motion(0, {}, 1, 1, D);
      v.size_wlh_m = CarSize(rng, VehicleKind::kCar);
      w.vehicles.push_back(std::move(v));
      continue;
    }
    v.kind = rng.Bernoulli(config.truck_fraction()) ? VehicleKind::kTruck : VehicleKind::kCar;
    v.size_wlh_m = CarSize(rng, v.kind);
    const double u = rng.Uniform();
    if (u < 0.14 && !crossings.empty()) {
      const Crossing& c = crossings[rng.UniformInt(0, static_cast<int>(crossings.size()) - 1)];
      const Eigen::Vector2d n = LeftNormal(main.TangentAt(c.main_s));
      const Eigen::Vector2d dir = rng.Bernoulli(0.5) ? n : Eigen::Vector2d(-n);
      const double speed = rng.Uniform(5, 12);
      const double t_pass = rng.Uniform(0, D);
      if (rng.Bernoulli(0.5)) {
        v.behaviour = Behaviour::kCrossing;
        const Eigen::Vector2d centre = main.PointAt(c.main_s);
        v.path = StraightPath(centre - 90 * dir, dir, 180).Offset(-0.5 * kLaneWidth);
        v.start_s = 90 - speed * t_pass;
      } else {
        v.behaviour = Behaviour::kTurn;
        const bool forward = rng.Bernoulli(0.5);
        v.path = TurnPath(main, c.main_s, dir, forward, (forward ? -1 : 1) * 0.5 * kLaneWidth);
        v.start_s = 80 - speed * t_pass;
      }
      v.motion = Motion(speed, {}, 2, 3, D);
      w.vehicles.push_back(std::move(v));
      continue;
    }
    if (u < 0.32) {
      v.behaviour = Behaviour::kOncoming;
      const double lane = rng.Bernoulli(0.6) ? 0.5 * kLaneWidth : 1.5 * kLaneWidth;
      v.path = main.Reversed();
      v.lateral_from_m = v.lateral_to_m = -lane;
      v.start_s = main.length() - (kRoadBehindEgo + rng.Uniform(10, 40 * D + 40));
      const double speed = CruiseSpeed(rng);
      std::vector<Motion::Target> targets;
      if (rng.Bernoulli(0.3)) targets.push_back({rng.Uniform(0, D), rng.Uniform(0, speed)});
      v.motion = Motion(speed, targets, 2, 3, D);
      w.vehicles.push_back(std::move(v));
      continue;
    }
    // Same direction as the ego.
    const double lane = rng.Bernoulli(0.5) ? -0.5 * kLaneWidth : -1.5 * kLaneWidth;
    double s = 0;
    bool free = false;
    for (int tries = 0; tries < 20 && !free; ++tries) {
      s = kRoadBehindEgo + rng.Uniform(-70, 120);
      free = free_start(lane, s);
    }
    if (!free) continue;  // the lane is full
    lane_starts.push_back({lane, s});
    v.path = main;
    v.start_s = s;
    v.lateral_from_m = v.lateral_to_m = lane;
    const double b = (u - 0.32) / 0.68;
    if (b < 0.3) {
      v.behaviour = Behaviour::kCruise;
      v.motion = Motion(CruiseSpeed(rng), {}, 2, 3, D);
    } else if (b < 0.48) {
      v.behaviour = Behaviour::kAccelerate;
      v.motion = Motion(rng.Uniform(0, 8), {{rng.Uniform(0, D * 0.5), rng.Uniform(12, 26)}},
                        rng.Uniform(1.2, 3.0), 3, D);
    } else if (b < 0.66) {
      v.behaviour = Behaviour::kBrake;
      v.motion = Motion(rng.Uniform(10, 25), {{rng.Uniform(0.5, D * 0.6), rng.Uniform(0, 4)}}, 2,
                        rng.Uniform(1.5, 4.0), D);
    } else if (b < 0.82) {
      v.behaviour = Behaviour::kStopAndGo;
      std::vector<Motion::Target> targets;
      const double go = rng.Uniform(4, 10);
      bool moving = rng.Bernoulli(0.5);
      for (double t = rng.Uniform(0, 2); t < D; t += rng.Uniform(2.5, 5)) {
        moving = !moving;
        targets.push_back({t, moving ? go : 0.0});
      }
      v.motion = Motion(moving ? 0.0 : go, targets, 2.0, 3.0, D);
    } else {
      v.behaviour = Behaviour::kLaneChange;
      v.lateral_to_m = lane < -kLaneWidth ? -0.5 * kLaneWidth : -1.5 * kLaneWidth;
      v.lane_change_start_s = rng.Uniform(0, std::max(0.5, D - 3));
      v.lane_change_duration_s = rng.Uniform(3, 5);
      v.motion = Motion(rng.Uniform(6, 20), {}, 2, 3, D);
    }
    w.vehicles.push_back(std::move(v));
  }

  // Static structures beside the main road: every point of the footprint's outline stays clear
  // of every road.
  auto clear_of_roads = [&](const Structure& st) {
    const Eigen::Vector2d c = st.center_m.head<2>();
    const Eigen::Vector2d ax(std::cos(st.yaw_rad), std::sin(st.yaw_rad));
    const Eigen::Vector2d ay = LeftNormal(ax);
    const double hx = 0.5 * st.size_m.x(), hy = 0.5 * st.size_m.y();
    std::vector<Eigen::Vector2d> outline;
    for (double u = -hx; u <= hx + 1e-9; u += std::max(0.1, std::min(2.0, hx))) {
      outline.push_back(c + u * ax + hy * ay);
      outline.push_back(c + u * ax - hy * ay);
    }
    for (size_t r = 0; r < w.roads.size(); ++r) {
      const double clearance = (r == 0 ? kMainHalfWidth : kLaneWidth) + 1.5;
      for (const Eigen::Vector2d& q : outline) {
        if (w.roads[r].DistanceTo(q) < clearance) return false;
      }
    }
    return true;
  };
  for (double s = 20; s < main.length() - 20; s += rng.Uniform(8, 22)) {
    const Eigen::Vector2d p = main.PointAt(s);
    const Eigen::Vector2d t = main.TangentAt(s);
    const double yaw = std::atan2(t.y(), t.x());
    for (double side : {-1.0, 1.0}) {
      const double kind = rng.Uniform();
      Structure st;
      st.yaw_rad = yaw;
      st.intensity = rng.Uniform(10, 60);
      if (kind < 0.5) {
        st.type = Structure::kBuilding;
        st.size_m = {rng.Uniform(8, 24), rng.Uniform(8, 18), rng.Uniform(4, 20)};
        const double offset = kMainHalfWidth + 4 + 0.5 * st.size_m.y() + rng.Uniform(0, 6);
        st.center_m << p + side * offset * LeftNormal(t), 0.5 * st.size_m.z();
      } else if (kind < 0.62) {
        st.type = Structure::kWall;
        st.size_m = {rng.Uniform(6, 18), 0.3, rng.Uniform(1.2, 3.0)};
        st.center_m << p + side * (kMainHalfWidth + 3.5) * LeftNormal(t), 0.5 * st.size_m.z();
      } else if (kind < 0.85) {
        st.type = Structure::kPole;
        st.size_m = {0.3, 0.3, rng.Uniform(4, 8)};
        st.intensity = rng.Uniform(40, 90);
        st.center_m << p + side * (kMainHalfWidth + 2.2) * LeftNormal(t), 0.5 * st.size_m.z();
      } else {
        continue;
      }
      if (clear_of_roads(st)) w.structures.push_back(st);
    }
  }
  return w;
}

}  // namespace bevel::synthetic
