#include "datasets/synthetic/lidar_sim.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace bevel::synthetic {
namespace {

constexpr double kSweepS = 0.05;  // 20 Hz
constexpr double kEps = 1e-6;

OrientedBox MakeBox(const Eigen::Vector3d& center, const Eigen::Vector3d& size, double yaw,
                    int32_t object, double intensity) {
  OrientedBox b;
  b.center_m = center;
  b.half_m = 0.5 * size;
  b.cos_yaw = std::cos(yaw);
  b.sin_yaw = std::sin(yaw);
  b.object = object;
  b.intensity = static_cast<float>(intensity);
  return b;
}

// Slab test in the box's frame; the entry distance, or infinity.
double Intersect(const OrientedBox& b, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  const double dx = o.x() - b.center_m.x(), dy = o.y() - b.center_m.y();
  const double ox[3] = {b.cos_yaw * dx + b.sin_yaw * dy, -b.sin_yaw * dx + b.cos_yaw * dy,
                        o.z() - b.center_m.z()};
  const double dd[3] = {b.cos_yaw * d.x() + b.sin_yaw * d.y(),
                        -b.sin_yaw * d.x() + b.cos_yaw * d.y(), d.z()};
  double t_near = -std::numeric_limits<double>::infinity();
  double t_far = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    const double h = b.half_m[a];
    if (std::abs(dd[a]) < 1e-12) {
      if (ox[a] < -h || ox[a] > h) return std::numeric_limits<double>::infinity();
      continue;
    }
    const double inv = 1.0 / dd[a];
    double t0 = (-h - ox[a]) * inv, t1 = (h - ox[a]) * inv;
    if (t0 > t1) std::swap(t0, t1);
    t_near = std::max(t_near, t0);
    t_far = std::min(t_far, t1);
    if (t_near > t_far) return std::numeric_limits<double>::infinity();
  }
  // A ray that starts inside a box sees it from within: no return (the sensor is never inside).
  return t_near > kEps ? t_near : std::numeric_limits<double>::infinity();
}

// The parts of one object's shape, placed in its box's frame.
class Parts {
 public:
  Parts(const geometry::Box3d& box, int32_t index, std::vector<OrientedBox>* out)
      : yaw_(box.yaw_rad()),
        fwd_(std::cos(yaw_), std::sin(yaw_), 0),
        left_(-std::sin(yaw_), std::cos(yaw_), 0),
        base_(box.center_m.x(), box.center_m.y(), box.center_m.z() - 0.5 * box.size_wlh_m[2]),
        index_(index),
        out_(out) {}
  // A part: `along` and `across` from the box centre, from z0 to z1 above the ground.
  void operator()(double along, double across, double z0, double z1, double length, double width,
                  double intensity) const {
    out_->push_back(
        MakeBox(base_ + along * fwd_ + across * left_ + Eigen::Vector3d(0, 0, 0.5 * (z0 + z1)),
                {length, width, z1 - z0}, yaw_, index_, intensity));
  }

 private:
  double yaw_;
  Eigen::Vector3d fwd_, left_, base_;
  int32_t index_;
  std::vector<OrientedBox>* out_;
};

constexpr double kTyre = 3, kGlass = 4, kLamp = 140, kClothes = 25;

// A motorcycle or bicycle: two thin wheels, a frame (a motorcycle's a body), a handlebar and,
// when ridden, a rider leaning over it, to the box's height.
void TwoWheelerShape(const Vehicle& vehicle, const Parts& part, double w, double l, double h) {
  const bool motorcycle = vehicle.kind == VehicleKind::kMotorcycle;
  const double wheel = motorcycle ? 0.62 : 0.68, tyre_width = motorcycle ? 0.12 : 0.05;
  for (double along : {0.5 * l - 0.5 * wheel, -0.5 * l + 0.5 * wheel}) {
    part(along, 0, 0, wheel, wheel, tyre_width, kTyre);
  }
  const double seat = motorcycle ? 0.78 : 0.92;
  part(0, 0, 0.3, motorcycle ? 0.95 : seat, l - wheel, motorcycle ? 0.4 : 0.06, vehicle.intensity);
  part(0.5 * l - 0.55 * wheel, 0, seat + 0.1, seat + 0.16, 0.06, w, vehicle.intensity);
  if (!vehicle.rider) return;
  // Legs down both sides, the torso from the seat leaning forward, the head on top.
  for (double side : {-1.0, 1.0}) {
    part(0.05 * l, side * 0.16, 0.25, seat, 0.16, 0.13, kClothes);
  }
  part(-0.05 * l, 0, seat, h - 0.26, 0.32, 0.42, kClothes);
  part(0.02 * l, 0, h - 0.26, h, 0.22, 0.2, kClothes);
}

}  // namespace

void VehicleShape(const Vehicle& vehicle, int32_t index, const geometry::Box3d& box,
                  std::vector<OrientedBox>* out) {
  const double w = box.size_wlh_m[0], l = box.size_wlh_m[1], h = box.size_wlh_m[2];
  const double paint = vehicle.intensity;
  const Parts part(box, index, out);
  if (vehicle.two_wheeler()) return TwoWheelerShape(vehicle, part, w, l, h);
  auto wheels = [&](double front, double rear, double diameter) {
    for (double along : {front, rear}) {
      for (double side : {-1.0, 1.0}) {
        part(along, side * (0.5 * w - 0.13), 0, diameter, diameter, 0.24, kTyre);
      }
    }
  };
  auto lamps_and_mirrors = [&](double z_lamp, double mirror_along, double mirror_z) {
    for (double side : {-1.0, 1.0}) {
      part(-0.5 * l + 0.02, side * (0.5 * w - 0.2), z_lamp, z_lamp + 0.12, 0.04, 0.3, kLamp);
      part(0.5 * l - 0.02, side * (0.5 * w - 0.22), z_lamp, z_lamp + 0.1, 0.04, 0.3, kLamp);
      // Mirrors stand out of the box, as on a real car.
      part(mirror_along, side * (0.5 * w + 0.06), mirror_z, mirror_z + 0.14, 0.12, 0.2, paint);
    }
  };
  const double clearance = vehicle.profile == Profile::kSedan ? 0.18 : 0.26;
  const double wheel = vehicle.profile == Profile::kSedan ? 0.62 : 0.74;
  switch (vehicle.profile) {
    case Profile::kBus: {
      // One tall body on small wheels with a band of windows along it.
      part(0, 0, 0.35, h, l, w, paint);
      part(0, 0, 0.45 * h, 0.85 * h, l - 0.4, w + 0.01, kGlass);
      wheels(0.5 * l - 2.5, -0.5 * l + 3.0, 1.0);
      lamps_and_mirrors(0.6, 0.5 * l - 0.3, 0.6 * h);
      return;
    }
    case Profile::kMotorcycle:
    case Profile::kBicycle:
      return;  // TwoWheelerShape
    case Profile::kTrailer: {
      // A box body on a raised floor over tandem axles near its middle (a centre-axle trailer;
      // its drawbar is outside the box, as nuScenes' annotators draw it).
      part(0, 0, 1.0, h, l, w, paint);
      part(0, 0, 0.75, 1.0, l - 0.6, w - 0.3, paint * 0.5);  // the chassis under the floor
      for (double along : {-0.05 * l + 0.6, -0.05 * l - 0.6}) {
        for (double side : {-1.0, 1.0})
          part(along, side * (0.5 * w - 0.2), 0, 0.9, 0.9, 0.3, kTyre);
      }
      for (double side : {-1.0, 1.0}) {
        part(-0.5 * l + 0.02, side * (0.5 * w - 0.25), 0.9, 1.05, 0.04, 0.3, kLamp);
      }
      return;
    }
    case Profile::kConstruction: {
      // An excavator-like machine: a low chassis on big wheels, a cab on one side and a boom
      // rising from the middle over the front.
      part(0, 0, 0.5, 0.45 * h, l, w, paint);
      part(0.15 * l, 0.22 * w, 0.45 * h, 0.95 * h, 0.3 * l, 0.5 * w, paint);
      part(0.15 * l, 0.22 * w, 0.6 * h, 0.9 * h, 0.3 * l + 0.02, 0.5 * w + 0.02, kGlass);
      part(0.2 * l, -0.25 * w, 0.45 * h, 0.65 * h, 0.45 * l, 0.25 * w, paint * 1.3);  // boom foot
      part(0.4 * l, -0.25 * w, 0.65 * h, h, 0.2 * l, 0.2 * w, paint * 1.3);           // boom
      wheels(0.5 * l - 0.9, -0.5 * l + 0.9, 1.3);
      return;
    }
    case Profile::kBarrier:
      // A concrete barrier: its long side across its heading (nuScenes' convention).
      part(0, 0, 0, 0.25 * h, l, w, vehicle.intensity);
      part(0, 0, 0.25 * h, h, 0.6 * l, w, vehicle.intensity);
      return;
    case Profile::kTrafficCone:
      // A cone as a stack of shrinking squares, with a retro-reflective band.
      part(0, 0, 0, 0.05, l, w, vehicle.intensity);
      part(0, 0, 0.05, 0.4 * h, 0.6 * l, 0.6 * w, vehicle.intensity);
      part(0, 0, 0.4 * h, 0.7 * h, 0.42 * l, 0.42 * w, kLamp);
      part(0, 0, 0.7 * h, h, 0.25 * l, 0.25 * w, vehicle.intensity);
      return;
    case Profile::kTruck: {
      const double cab_l = 2.0;
      part(0.5 * l - 0.5 * cab_l, 0, 0.4, 0.9 * h, cab_l, w, paint);
      part(0.5 * l - 0.5 * cab_l + 0.05, 0, 0.62 * h, 0.86 * h, cab_l - 0.2, w + 0.01, kGlass);
      part(-0.5 * cab_l - 0.1, 0, 0.6, h, l - cab_l - 0.2, w, paint * 1.2);
      wheels(0.5 * l - 0.7, -0.5 * l + 1.0, 1.0);
      part(-0.5 * l + 2.2, 0, 0, 1.0, 1.0, w - 0.5, kTyre);  // second rear axle, between
      lamps_and_mirrors(0.8, 0.5 * l - cab_l + 0.1, 0.55 * h);
      return;
    }
    case Profile::kVan: {
      const double hood = 0.16 * l;
      part(0.5 * l - 0.5 * hood, 0, clearance, 0.5 * h, hood, w, paint);
      part(-0.5 * hood, 0, clearance, h, l - hood, w, paint);
      part(0.5 * l - hood - 0.02, 0, 0.55 * h, 0.9 * h, 0.06, w - 0.1, kGlass);  // windscreen
      wheels(0.5 * l - 0.75, -0.5 * l + 0.8, wheel);
      lamps_and_mirrors(0.45 * h, 0.5 * l - hood - 0.1, 0.55 * h);
      return;
    }
    case Profile::kPickup: {
      const double hood = 0.22 * l, cab = 0.3 * l, bed = l - hood - cab;
      const double belt = 0.55 * h;
      part(0.5 * l - 0.5 * hood, 0, clearance, belt, hood, w, paint);
      part(0.5 * l - hood - 0.5 * cab, 0, clearance, belt, cab, w, paint);
      part(0.5 * l - hood - 0.5 * cab, 0, belt, h, cab * 0.9, 0.92 * w, kGlass * 2);
      // The bed: a floor, two side walls and a tailgate; open on top.
      const double bed_centre = -0.5 * l + 0.5 * bed;
      part(bed_centre, 0, clearance, clearance + 0.25, bed, w, paint);
      for (double side : {-1.0, 1.0}) {
        part(bed_centre, side * (0.5 * w - 0.04), clearance, belt + 0.05, bed, 0.08, paint);
      }
      part(-0.5 * l + 0.04, 0, clearance, belt + 0.05, 0.08, w, paint);
      wheels(0.5 * l - 0.8, -0.5 * l + 1.0, wheel);
      lamps_and_mirrors(0.5 * h, 0.5 * l - hood - 0.1, belt);
      return;
    }
    case Profile::kSuv:
    case Profile::kSedan: {
      // The body to the belt line, a narrower, shorter glasshouse above it.
      const double belt = (vehicle.profile == Profile::kSuv ? 0.58 : 0.55) * h;
      const double cabin = vehicle.profile == Profile::kSuv ? 0.68 : 0.55;
      const double shift = vehicle.profile == Profile::kSuv ? -0.1 : -0.06;
      part(0, 0, clearance, belt, l, w, paint);
      part(shift * l, 0, belt, h - 0.05, cabin * l, 0.86 * w, kGlass);
      part(shift * l, 0, h - 0.05, h, cabin * l * 0.8, 0.82 * w, paint * 0.9);  // roof
      wheels(0.5 * l - 0.85, -0.5 * l + 0.8, wheel);
      lamps_and_mirrors(belt - 0.2, (shift + 0.5 * cabin) * l, belt);
      return;
    }
  }
}

void PedestrianShape(const Pedestrian& pedestrian, double t, const geometry::Box3d& box,
                     int32_t object, std::vector<OrientedBox>* out) {
  const double w = box.size_wlh_m[0], l = box.size_wlh_m[1], h = box.size_wlh_m[2];
  const Parts part(box, object, out);
  if (pedestrian.sitting) {
    // Thighs forward from the seat, shins down at the front, the torso upright at the back.
    part(0.1 * l, 0, 0.33 * h, 0.45 * h, 0.55 * l, 0.7 * w, kClothes);
    part(0.38 * l, 0, 0, 0.42 * h, 0.2 * l, 0.6 * w, kClothes);
    part(-0.28 * l, 0, 0.33 * h, 0.82 * h, 0.4 * l, 0.8 * w, kClothes);
    part(-0.28 * l, 0, 0.82 * h, h, 0.3 * l, 0.35 * w, kClothes);
    return;
  }
  // Each leg swings a quarter of the box's length to either side, in opposite phase.
  const double swing =
      pedestrian.standing() ? 0.0 : std::sin(2 * M_PI * pedestrian.DistanceAt(t) / 1.4) * 0.25 * l;
  for (double side : {-1.0, 1.0}) {
    part(side * swing, side * 0.2 * w, 0, 0.47 * h, 0.3 * l, 0.25 * w, kClothes);
  }
  part(0, 0, 0.47 * h, 0.86 * h, 0.55 * l, 0.8 * w, kClothes);
  part(0, 0, 0.86 * h, h, 0.4 * l, 0.35 * w, kClothes);
}

void EgoShape(const geometry::RigidTransform& T_global_from_ego, std::vector<OrientedBox>* out) {
  const Eigen::Matrix3d& R = T_global_from_ego.rotation();
  const double yaw = std::atan2(R(1, 0), R(0, 0));
  const Eigen::Vector3d fwd(std::cos(yaw), std::sin(yaw), 0);
  const Eigen::Vector3d base = T_global_from_ego.translation() + Ego::kCentreAhead * fwd;
  // The body, then the roof (sensor rack below the LIDAR_TOP's 1.84 m).
  out->push_back(MakeBox(base + Eigen::Vector3d(0, 0, 0.6), {Ego::kLength, Ego::kWidth, 0.7}, yaw,
                         RayHit::kEgo, 30));
  const Eigen::Vector3d roof = T_global_from_ego.translation() + 0.8 * fwd;
  out->push_back(
      MakeBox(roof + Eigen::Vector3d(0, 0, 1.2), {1.2, 1.4, 0.5}, yaw, RayHit::kEgo, 25));
}

Raycaster::Raycaster(const World& world, double cell_m) : terrain_(world.terrain), cell_m_(cell_m) {
  flat_ = terrain_.amplitude[0] == 0 && terrain_.amplitude[1] == 0;
  Eigen::Vector2d lo(1e30, 1e30), hi(-1e30, -1e30);
  for (const Path& road : world.roads) {
    for (const Eigen::Vector2d& p : road.points()) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
  }
  lo.array() -= 120;
  hi.array() += 120;
  min_ = lo;
  nx_ = static_cast<int>(std::ceil((hi.x() - lo.x()) / cell_m_));
  ny_ = static_cast<int>(std::ceil((hi.y() - lo.y()) / cell_m_));
  static_cells_.resize(static_cast<size_t>(nx_) * ny_);
  dynamic_cells_.resize(static_cells_.size());
  std::vector<int32_t> unused;
  for (const Structure& s : world.structures) {
    static_.push_back(MakeBox(s.center_m, s.size_m, s.yaw_rad, RayHit::kStatic, s.intensity));
    Bin(static_.back(), static_cast<int32_t>(static_.size()) - 1, &static_cells_, &unused);
  }
}

void Raycaster::Bin(const OrientedBox& b, int32_t id, std::vector<std::vector<int32_t>>* cells,
                    std::vector<int32_t>* touched) {
  const double ex = std::abs(b.cos_yaw) * b.half_m.x() + std::abs(b.sin_yaw) * b.half_m.y();
  const double ey = std::abs(b.sin_yaw) * b.half_m.x() + std::abs(b.cos_yaw) * b.half_m.y();
  const int x0 = std::max(0, static_cast<int>((b.center_m.x() - ex - min_.x()) / cell_m_));
  const int x1 = std::min(nx_ - 1, static_cast<int>((b.center_m.x() + ex - min_.x()) / cell_m_));
  const int y0 = std::max(0, static_cast<int>((b.center_m.y() - ey - min_.y()) / cell_m_));
  const int y1 = std::min(ny_ - 1, static_cast<int>((b.center_m.y() + ey - min_.y()) / cell_m_));
  for (int x = x0; x <= x1; ++x) {
    for (int y = y0; y <= y1; ++y) {
      auto& cell = (*cells)[static_cast<size_t>(x) * ny_ + y];
      if (cell.empty()) touched->push_back(x * ny_ + y);
      cell.push_back(id);
    }
  }
}

void Raycaster::SetDynamic(std::vector<OrientedBox> boxes) {
  for (int32_t c : dynamic_touched_) dynamic_cells_[c].clear();
  dynamic_touched_.clear();
  dynamic_ = std::move(boxes);
  for (size_t i = 0; i < dynamic_.size(); ++i) {
    Bin(dynamic_[i], static_cast<int32_t>(i), &dynamic_cells_, &dynamic_touched_);
  }
}

double Raycaster::GroundDistance(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                 double max_range_m) const {
  constexpr double kNone = std::numeric_limits<double>::infinity();
  if (flat_) {
    if (d.z() >= -1e-12) return kNone;
    const double t = -o.z() / d.z();
    return t > 0 && t <= max_range_m ? t : kNone;
  }
  // Newton on f(t) = height of the ray above the ground, from where it would meet the level
  // of the ground below the origin; slopes are gentle, so a few steps converge.
  const double h0 = terrain_.Height(o.x(), o.y());
  if (d.z() >= -1e-3) return kNone;  // level and rising rays: no ground within range
  double t = (o.z() - h0) / -d.z();
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d p = o + t * d;
    const double f = p.z() - terrain_.Height(p.x(), p.y());
    const Eigen::Vector2d g = terrain_.Gradient(p.x(), p.y());
    const double df = d.z() - g.x() * d.x() - g.y() * d.y();
    if (df >= -1e-6) return kNone;
    t -= f / df;
    if (!(t > 0) || t > 2 * max_range_m) return kNone;
  }
  return t <= max_range_m ? t : kNone;
}

RayHit Raycaster::Cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                       double max_range_m) const {
  ++rays_;
  RayHit hit;
  double t_end = max_range_m;
  const double t_ground = GroundDistance(o, d, max_range_m);
  if (t_ground <= t_end) {
    t_end = t_ground;
    hit.object = RayHit::kGround;
    hit.range_m = t_ground;
    hit.intensity = 9.0f;
  }
  double best = t_end;
  auto test_cell = [&](int cx, int cy) {
    const size_t c = static_cast<size_t>(cx) * ny_ + cy;
    for (int32_t i : static_cells_[c]) {
      const double t = Intersect(static_[i], o, d);
      if (t < best) {
        best = t;
        hit = {t, RayHit::kStatic, static_[i].intensity};
      }
    }
    for (int32_t i : dynamic_cells_[c]) {
      const double t = Intersect(dynamic_[i], o, d);
      if (t < best) {
        best = t;
        hit = {t, dynamic_[i].object, dynamic_[i].intensity};
      }
    }
  };
  // 2D grid traversal (Amanatides and Woo) in the ray's xy projection.
  const double px = (o.x() - min_.x()) / cell_m_, py = (o.y() - min_.y()) / cell_m_;
  int cx = static_cast<int>(std::floor(px)), cy = static_cast<int>(std::floor(py));
  if (cx < 0 || cy < 0 || cx >= nx_ || cy >= ny_) return hit;
  const double inf = std::numeric_limits<double>::infinity();
  const int sx = d.x() > 0 ? 1 : -1, sy = d.y() > 0 ? 1 : -1;
  const double tdx = std::abs(d.x()) > 1e-12 ? cell_m_ / std::abs(d.x()) : inf;
  const double tdy = std::abs(d.y()) > 1e-12 ? cell_m_ / std::abs(d.y()) : inf;
  double tmx = std::abs(d.x()) > 1e-12 ? ((sx > 0 ? cx + 1 - px : px - cx) * tdx) : inf;
  double tmy = std::abs(d.y()) > 1e-12 ? ((sy > 0 ? cy + 1 - py : py - cy) * tdy) : inf;
  while (true) {
    test_cell(cx, cy);
    const double t_exit = std::min(tmx, tmy);
    if (best <= t_exit || t_exit > t_end) break;
    if (tmx < tmy) {
      cx += sx;
      tmx += tdx;
    } else {
      cy += sy;
      tmy += tdy;
    }
    if (cx < 0 || cy < 0 || cx >= nx_ || cy >= ny_) break;
  }
  return hit;
}

LidarSweep SimulateSweep(const World& world, const LidarConfig& config,
                         const geometry::RigidTransform& T_ego_from_sensor, double end_s,
                         Raycaster* caster, Rng* rng) {
  const int beams = config.beams(), steps = config.azimuth_steps();
  const int chunks = std::max(1, config.motion_chunks());
  std::vector<double> cos_e(beams), sin_e(beams);
  for (int b = 0; b < beams; ++b) {
    const double e =
        (config.min_elevation_deg() +
         (config.max_elevation_deg() - config.min_elevation_deg()) * b / std::max(1, beams - 1)) *
        M_PI / 180.0;
    cos_e[b] = std::cos(e);
    sin_e[b] = std::sin(e);
  }
  const geometry::RigidTransform T_sensor_from_global =
      (world.ego.PoseAt(end_s) * T_ego_from_sensor).inverse();
  const Eigen::Matrix3d R_out = T_sensor_from_global.rotation();
  const Eigen::Vector3d t_out = T_sensor_from_global.translation();
  const double max_range = config.max_range_m();

  LidarSweep sweep;
  sweep.points.reserve(static_cast<size_t>(beams) * steps * 5);
  sweep.points_per_vehicle.assign(world.vehicles.size(), 0);
  std::vector<OrientedBox> shapes;
  // Each beam's previous firing (range, or a negative value for none): for mixed returns.
  std::vector<double> previous_range(beams, -1.0);
  for (int chunk = 0; chunk < chunks; ++chunk) {
    const int col0 = chunk * steps / chunks, col1 = (chunk + 1) * steps / chunks;
    const double t_mid = end_s - kSweepS + kSweepS * (0.5 * (col0 + col1)) / steps;
    shapes.clear();
    for (size_t v = 0; v < world.vehicles.size(); ++v) {
      VehicleShape(world.vehicles[v], static_cast<int32_t>(v), world.vehicles[v].BoxAt(t_mid),
                   &shapes);
    }
    for (const Pedestrian& p : world.pedestrians) {
      PedestrianShape(p, t_mid, p.BoxAt(t_mid), RayHit::kPedestrian, &shapes);
    }
    if (config.ego_body()) EgoShape(world.ego.PoseAt(t_mid), &shapes);
    caster->SetDynamic(shapes);
    for (int col = col0; col < col1; ++col) {
      const double t = end_s - kSweepS + kSweepS * (col + 0.5) / steps;
      const geometry::RigidTransform T_global_from_sensor = world.ego.PoseAt(t) * T_ego_from_sensor;
      const Eigen::Vector3d origin = T_global_from_sensor.translation();
      const Eigen::Matrix3d& R = T_global_from_sensor.rotation();
      // Clockwise seen from above, as the real sensor spins.
      const double az = -2.0 * M_PI * col / steps;
      const double ca = std::cos(az), sa = std::sin(az);
      for (int b = 0; b < beams; ++b) {
        const Eigen::Vector3d dir = R * Eigen::Vector3d(cos_e[b] * ca, cos_e[b] * sa, sin_e[b]);
        const RayHit hit = caster->Cast(origin, dir, max_range);
        auto no_return = [&] {
          previous_range[b] = -1.0;
          if (config.write_no_returns()) {
            sweep.points.insert(sweep.points.end(),
                                {0.0f, 0.0f, 0.0f, 0.0f, static_cast<float>(b)});
          }
        };
        if (hit.object == RayHit::kNothing) {
          no_return();
          continue;
        }
        // Dropouts: more at range, and on dark surfaces (tyres, glass, black paint).
        const double reflectivity = 0.01 * hit.intensity;
        const double u_range = hit.range_m / max_range;
        const double drop = config.dropout_near() +
                            (config.dropout_far() - config.dropout_near()) * u_range * u_range +
                            config.dropout_dark() * std::max(0.0, 1.0 - reflectivity / 0.08);
        if (rng->Uniform() < drop) {
          no_return();
          continue;
        }
        double range = hit.range_m;
        int32_t object = hit.object;
        // A footprint across an edge returns somewhere between the two surfaces.
        const double before = previous_range[b];
        previous_range[b] = hit.range_m;
        if (before > 0 && std::abs(before - range) > 0.5 &&
            rng->Uniform() < config.mixed_return_probability()) {
          range += rng->Uniform(0.1, 0.9) * (before - range);
          object = RayHit::kNothing;
        }
        range += rng->Normal(0, config.range_noise_std_m());
        const Eigen::Vector3d p = R_out * (origin + range * dir) + t_out;
        const double falloff = 1.0 - 0.4 * u_range;
        const double intensity = std::clamp(
            std::round(hit.intensity * falloff * std::exp(rng->Normal(0, 0.45))), 0.0, 255.0);
        sweep.points.insert(
            sweep.points.end(),
            {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()),
             static_cast<float>(intensity), static_cast<float>(b)});
        if (object >= 0) ++sweep.points_per_vehicle[object];
      }
    }
  }
  return sweep;
}

int VisibilityLevel(const Raycaster& caster, const geometry::Box3d& box, int32_t vehicle,
                    const Eigen::Vector3d& viewpoint) {
  // The centre and 8 points around the box at 60 % of its height, pulled 10 % inwards.
  const double yaw = box.yaw_rad();
  const Eigen::Vector3d fwd(std::cos(yaw), std::sin(yaw), 0),
      left(-std::sin(yaw), std::cos(yaw), 0);
  const double hl = 0.45 * box.size_wlh_m[1], hw = 0.45 * box.size_wlh_m[0];
  const Eigen::Vector3d c(box.center_m.x(), box.center_m.y(), 0.6 * box.size_wlh_m[2]);
  int seen = 0, total = 0;
  for (int i = -1; i <= 1; ++i) {
    for (int j = -1; j <= 1; ++j) {
      const Eigen::Vector3d target = c + i * hl * fwd + j * hw * left;
      const Eigen::Vector3d delta = target - viewpoint;
      const double dist = delta.norm();
      const RayHit hit = caster.Cast(viewpoint, delta / dist, dist + 3.0);
      ++total;
      if (hit.object == vehicle || hit.range_m >= dist - 0.3 || hit.object == RayHit::kNothing) {
        ++seen;
      }
    }
  }
  const double fraction = static_cast<double>(seen) / total;
  return fraction <= 0.4 ? 1 : fraction <= 0.6 ? 2 : fraction <= 0.8 ? 3 : 4;
}

}  // namespace bevel::synthetic
