#include "datasets/synthetic/traffic.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

namespace bevel::synthetic {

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

namespace {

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
  double extra_yaw = 0;  // the footprint's turn beyond the path's heading and yaw_offset
  bool parked = false;
  // A truck's trailer agent, and a trailer's truck (-1: none). A trailer is no driver: its
  // truck moves it (TowedYaw), so the guard checks both before the truck moves.
  int trailer = -1, tow = -1;
  double tow_yaw = 0;              // a trailer's unwrapped yaw
  const Vehicle* towed = nullptr;  // a trailer's hitch geometry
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

// How far a lane change turns an agent: by its lateral rate against its speed.
double ExtraYaw(const Agent& g, double lateral_rate) {
  return g.parked ? 0.0 : std::atan2(lateral_rate, std::max(g.v, 0.5));
}

// An agent's footprint, turned by `extra_yaw` beyond its path's heading (ExtraYaw).
geometry::Box3d Footprint(const Agent& g, double s, double lateral, double extra_yaw) {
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
    // A truck and its trailer are hitched: the drawbar keeps them apart.
    if (j == i || static_cast<int>(j) == g.trailer || static_cast<int>(j) == g.tow) continue;
    const Agent& o = agents[j];
    const double reach = 0.5 * (g.length + o.length) + 0.5 * (g.width + o.width);
    if ((o.footprint.center_m - proposed.center_m).head<2>().squaredNorm() > reach * reach) {
      continue;
    }
    if (FootprintsOverlap(inflated, o.footprint)) return false;
  }
  return true;
}

// Hitches trailer agent `t` to truck agent `k`: the trailer starts heading from where its axle
// is on the truck's path towards the hitch, as if it had followed the truck along it.
void Hitch(const std::vector<Vehicle>& vehicles, int k, int t, std::vector<Agent>& agents) {
  Agent& truck = agents[k];
  Agent& g = agents[t];
  const Vehicle& trailer = vehicles[t];
  truck.trailer = t;
  g.tow = k;
  g.towed = &trailer;
  const Eigen::Vector2d hitch =
      HitchPoint(trailer, truck.footprint.center_m.head<2>(), truck.footprint.yaw_rad());
  const double s_axle = truck.s - trailer.hitch_behind_m - trailer.axle_m;
  const Eigen::Vector2d axle =
      truck.path->PointAt(s_axle) + truck.lateral * LeftNormal(truck.path->TangentAt(s_axle));
  const Eigen::Vector2d d = hitch - axle;
  g.tow_yaw = std::atan2(d.y(), d.x());
  g.footprint.center_m.head<2>() = TrailerCentre(trailer, hitch, g.tow_yaw);
  g.footprint.rotation = geometry::QuaternionFromYaw(g.tow_yaw);
  g.v = truck.v;
}

// The agents: every vehicle of the world, then the ego, none faster than the gap ahead allows.
std::vector<Agent> MakeAgents(const TrafficConfig& c, const std::vector<Plan>& plans,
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
    // A trailer follows its truck, not its path's curves.
    if (!parked && (vehicle < 0 || w->vehicles[vehicle].towed_by < 0)) {
      g.curvature = Curvature(*path);
    }
    g.footprint = Footprint(g, g.s, g.lateral, 0);
    agents.push_back(std::move(g));
  };
  for (size_t i = 0; i < w->vehicles.size(); ++i) {
    const Vehicle& v = w->vehicles[i];
    add(static_cast<int>(i), &v.path, v.start_s, plans[i], v.lateral_from_m, v.lateral_to_m,
        v.lane_change_start_s, v.lane_change_duration_s, v.size_wlh_m.y(), v.size_wlh_m.x(), 0,
        v.yaw_offset_rad, v.parked());
    if (v.towed_by >= 0) Hitch(w->vehicles, v.towed_by, static_cast<int>(i), agents);
  }
  add(-1, &w->ego.path, w->ego.start_s, ego_plan, 0, 0, 1e9, 4, Ego::kLength, Ego::kWidth,
      Ego::kCentreAhead, 0, false);

  // Nobody starts faster than the gap ahead allows.
  for (size_t i = 0; i < agents.size(); ++i) {
    if (agents[i].parked || agents[i].tow >= 0) continue;
    FindLeader(agents, i);
    Agent& g = agents[i];
    if (std::isfinite(g.gap)) {
      g.v = std::min(g.v, std::max(0.0, (g.gap - c.standstill_gap_m()) / g.headway_s));
    }
  }
  return agents;
}

// Where trailer agent `g` goes when its truck moves from footprint `from` to `to`: its yaw
// (TowedYaw) and footprint.
std::pair<double, geometry::Box3d> TowedTo(const Agent& g, const geometry::Box3d& from,
                                           const geometry::Box3d& to) {
  const Vehicle& trailer = *g.towed;
  const Eigen::Vector2d h0 = HitchPoint(trailer, from.center_m.head<2>(), from.yaw_rad());
  const Eigen::Vector2d h1 = HitchPoint(trailer, to.center_m.head<2>(), to.yaw_rad());
  const double yaw = TowedYaw(g.tow_yaw, h0, h1, trailer.axle_m);
  geometry::Box3d box = g.footprint;
  box.center_m.head<2>() = TrailerCentre(trailer, h1, yaw);
  box.rotation = geometry::QuaternionFromYaw(yaw);
  return {yaw, box};
}

// One agent's step of `dt` at `t`; false when the guard held it (an emergency stop).
bool StepAgent(const TrafficConfig& c, double t, double dt, double wander_kick, Rng& rng,
               std::vector<Agent>& agents, size_t i) {
  Agent& g = agents[i];
  if (g.parked || g.tow >= 0) return true;  // a trailer moves with its truck
  const double v_des = WishSpeed(c, t, wander_kick, rng, &g);
  g.a = JerkLimited(c, g.a, IdmAcceleration(c, v_des, &g), dt);
  double v_new = g.v + g.a * dt;
  if (v_new < 0) {
    v_new = 0;
    g.a = std::max(g.a, 0.0);
  }
  const double s_new = g.s + 0.5 * (g.v + v_new) * dt;
  double lat_new = g.lateral, u_new = g.lc_u;
  if (t >= g.lc_start && g.lc_u == 0 && g.lat_to != g.lat_from &&
      !Clear(agents, i,
             PathFootprint(*g.path, g.s, g.lat_to, g.yaw_offset, 0, g.length + 2 * (g.v + 2),
                           g.width, g.centre_ahead, 0))) {
    // A driver starts a lane change only into a gap: the target lane clear of other vehicles
    // within a second and 2 m ahead and behind; otherwise it looks again a second later.
    g.lc_start = t + 1.0;
  }
  if (t >= g.lc_start && g.lc_u < 1 && g.v > 0.5) {
    u_new = std::min(1.0, g.lc_u + dt / g.lc_duration);
    lat_new = LateralAt(g, u_new);
  }
  const double extra_yaw = ExtraYaw(g, (lat_new - g.lateral) / dt);
  const geometry::Box3d proposed = Footprint(g, s_new, lat_new, extra_yaw);
  std::pair<double, geometry::Box3d> towed;
  if (g.trailer >= 0) towed = TowedTo(agents[g.trailer], g.footprint, proposed);
  const bool clear =
      Clear(agents, i, proposed) && (g.trailer < 0 || Clear(agents, g.trailer, towed.second));
  if (!clear) {
    // The guard: a vehicle that would touch another (or whose trailer would) stops where it is.
    g.v = g.a = 0;
    if (g.trailer >= 0) agents[g.trailer].v = 0;
    return false;
  }
  if (g.trailer >= 0) {
    Agent& trailer = agents[g.trailer];
    trailer.v = (towed.second.center_m - trailer.footprint.center_m).head<2>().norm() / dt;
    trailer.tow_yaw = towed.first;
    trailer.footprint = towed.second;
  }
  g.s = s_new;
  g.v = v_new;
  g.lateral = lat_new;
  g.lc_u = u_new;
  g.extra_yaw = extra_yaw;
  g.footprint = proposed;
  return true;
}

}  // namespace

// Runs every moving vehicle and the ego together from t = 0 to `duration_s` and writes their
// traces. Returns the number of emergency stops (steps at which the guard held a vehicle).
int SimulateTraffic(const TrafficConfig& c, double duration_s, const std::vector<Plan>& plans,
                    const Plan& ego_plan, Rng& rng, World* w) {
  std::vector<Agent> agents = MakeAgents(c, plans, ego_plan, rng, w);
  constexpr double dt = Trace::kStep;
  const int n = static_cast<int>(std::ceil((duration_s + 3.0) / dt)) + 1;
  for (Agent& g : agents) {
    if (g.parked) continue;
    Trace& trace = g.vehicle >= 0 ? w->vehicles[g.vehicle].trace : w->ego.trace;
    for (std::vector<double>* x : g.tow >= 0
                                      ? std::vector{&trace.x, &trace.y, &trace.yaw}
                                      : std::vector{&trace.s, &trace.lateral, &trace.extra_yaw}) {
      x->reserve(n);
    }
  }
  const double wander_kick = c.desired_speed_wander() * std::sqrt(2 * dt / kWanderTau);
  int stops = 0;
  for (int step = 0; step < n; ++step) {
    const double t = step * dt;
    for (Agent& g : agents) {
      if (g.parked) continue;
      Trace& trace = g.vehicle >= 0 ? w->vehicles[g.vehicle].trace : w->ego.trace;
      if (g.tow >= 0) {
        trace.x.push_back(g.footprint.center_m.x());
        trace.y.push_back(g.footprint.center_m.y());
        trace.yaw.push_back(g.tow_yaw);
        continue;
      }
      trace.s.push_back(g.s);
      trace.lateral.push_back(g.lateral);
      trace.extra_yaw.push_back(g.extra_yaw);
    }
    if (step % 5 == 0) {
      for (size_t i = 0; i < agents.size(); ++i) {
        if (!agents[i].parked && agents[i].tow < 0) FindLeader(agents, i);
      }
    }
    for (size_t i = 0; i < agents.size(); ++i) {
      if (!StepAgent(c, t, dt, wander_kick, rng, agents, i)) ++stops;
    }
  }
  return stops;
}

}  // namespace bevel::synthetic
