// A spinning LiDAR like nuScenes' LIDAR_TOP, ray-cast against the world: flat ground, static
// structures and car-shaped vehicles (two boxes each: body and cabin, or cab and cargo). The
// first surface a ray meets is the one it returns from, so only faces that look at the sensor
// give points, and nearer objects hide farther ones. A uniform 2D grid over the scene is the
// acceleration structure; vehicles are re-binned per azimuth chunk as they move.
//
//   Raycaster caster(world);
//   LidarSweep sweep = SimulateSweep(world, lidar_config, T_ego_from_sensor, sweep_end_s, &caster,
//                                    &rng);
#ifndef BEVEL_DATASETS_SYNTHETIC_LIDAR_SIM_H_
#define BEVEL_DATASETS_SYNTHETIC_LIDAR_SIM_H_

#include <cstdint>
#include <vector>

#include "Eigen/Core"
#include "base/geometry/rigid_transform.h"
#include "datasets/synthetic/synthetic.pb.h"
#include "datasets/synthetic/world.h"

namespace bevel::synthetic {

// A box rotated about z; `object` >= 0 is an agent index (the vehicles, then the pedestrians),
// kStatic a structure.
struct OrientedBox {
  Eigen::Vector3d center_m;
  Eigen::Vector3d half_m;
  double cos_yaw = 1, sin_yaw = 0;
  int32_t object = -1;
  float intensity = 30;
};

struct RayHit {
  static constexpr int32_t kNothing = -3, kGround = -2, kStatic = -1;
  static constexpr int32_t kPedestrian = -4, kEgo = -5;
  double range_m = 0;
  int32_t object = kNothing;
  float intensity = 0;
};

// The solid shape of a vehicle at a pose, as boxes: its profile's body, glass, wheels, lamps
// and mirrors (which stand out of the box, so that a car's points are not its box).
void VehicleShape(const Vehicle& vehicle, int32_t index, const geometry::Box3d& box,
                  std::vector<OrientedBox>* out);
// A pedestrian at t, in its box `box`: legs that swing with its gait as it walks (a stride per
// 1.4 m walked), or that reach forward from a seat, a torso and a head (`object` kPedestrian in
// sweeps, where no count is kept, or an agent index for visibility).
void PedestrianShape(const Pedestrian& pedestrian, double t_s, const geometry::Box3d& box,
                     int32_t object, std::vector<OrientedBox>* out);
// The ego's own body, which the lowest beams hit.
void EgoShape(const geometry::RigidTransform& T_global_from_ego, std::vector<OrientedBox>* out);

class Raycaster {
 public:
  explicit Raycaster(const World& world, double cell_m = 4.0);
  // Replaces the moving shapes (the vehicles at one instant).
  void SetDynamic(std::vector<OrientedBox> boxes);
  // First surface along origin + t * dir (dir unit), 0 < t <= max_range_m.
  RayHit Cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range_m) const;
  int64_t rays_cast() const { return rays_; }

 private:
  void Bin(const OrientedBox& box, int32_t id, std::vector<std::vector<int32_t>>* cells,
           std::vector<int32_t>* touched);
  // Distance along the ray to the terrain, or infinity.
  double GroundDistance(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                        double max_range_m) const;
  Terrain terrain_;
  bool flat_ = true;
  Eigen::Vector2d min_;
  double cell_m_;
  int nx_, ny_;
  std::vector<OrientedBox> static_, dynamic_;
  std::vector<std::vector<int32_t>> static_cells_, dynamic_cells_;
  std::vector<int32_t> dynamic_touched_;
  mutable int64_t rays_ = 0;
};

struct LidarSweep {
  // x, y, z, intensity, ring per point, in the sensor frame at the sweep's timestamp (its end).
  std::vector<float> points;
  // Returns per vehicle index (what num_lidar_pts counts at keyframes).
  std::vector<int32_t> points_per_vehicle;
};

// One revolution over [end_s - 50 ms, end_s]: the ego, and so the sensor, moves between
// azimuth columns and the vehicles between chunks.
LidarSweep SimulateSweep(const World& world, const LidarConfig& config,
                         const geometry::RigidTransform& T_ego_from_sensor, double end_s,
                         Raycaster* caster, Rng* rng);

// nuScenes' visibility level 1..4 (0-40, 40-60, 60-80, 80-100 % visible) of a vehicle from a
// viewpoint, from the fraction of sample points on its box that no other surface hides.
int VisibilityLevel(const Raycaster& caster, const geometry::Box3d& box, int32_t vehicle,
                    const Eigen::Vector3d& viewpoint);

}  // namespace bevel::synthetic

#endif  // BEVEL_DATASETS_SYNTHETIC_LIDAR_SIM_H_
