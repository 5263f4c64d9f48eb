// Standing objects that move: how often a method reports a parked or stopped target as moving.
// A window is standing when its annotation says so (its attribute: vehicle.parked,
// vehicle.stopped, pedestrian.standing, pedestrian.sitting_lying_down, cycle.without_rider) and
// its true speed is below max_true_speed_mps. The annotation selects what is scored, never a
// method's input.
//
//   const StandingReport s = ScoreStanding(results, methods, {});
//   std::string md = StandingMarkdown(s);
#ifndef BEVEL_ESTIMATION_STANDING_H_
#define BEVEL_ESTIMATION_STANDING_H_

#include <string>
#include <vector>

#include "base/json.h"
#include "estimation/bootstrap.h"
#include "estimation/evaluation.h"

namespace bevel::estimation {

struct StandingOptions {
  double max_true_speed_mps = 0.2;
  // A standing target is reported as moving above these estimated speeds.
  double moving_mps = 0.5, fast_mps = 1.0;
  BootstrapConfig bootstrap;
};

// Whether the attribute is one of a standing object's (see above).
bool IsStandingAttribute(const std::string& attribute);
bool IsStanding(const WindowResult& r, const StandingOptions& options);

struct StandingRow {
  std::string method;
  double moving_rate = 0, fast_rate = 0;  // the shares above moving_mps and fast_mps
  Interval moving_ci, fast_ci;            // over instances
  double speed_error_mps = 0;             // mean | |v_hat| - |v| |
  Interval speed_error_ci;
  double mean_error_mps = 0;  // mean |v_hat - v|
};
struct StandingReport {
  StandingOptions options;
  int64_t windows = 0, instances = 0;
  std::vector<StandingRow> rows;  // in `methods` order
};

// The standing windows among `results`, every method of `methods` on them, with the same
// bootstrap draws for every method.
StandingReport ScoreStanding(const std::vector<WindowResult>& results,
                             const std::vector<std::string>& methods,
                             const StandingOptions& options);

// The standing test a tracker can make with a calibrated covariance: `from`'s velocity, set to
// 0 where 0 lies inside its own p ellipse (estimation/calibration.h EllipseRadius2 of its
// predictive dof), added as `to` with `from`'s covariance. Windows without a covariance keep
// the velocity. Returns how many were set to 0.
int64_t AddStandingTest(const std::string& from, const std::string& to, double p, double dof,
                        std::vector<WindowResult>* results);

std::string StandingMarkdown(const StandingReport& report);
Json StandingJson(const StandingReport& report);

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_STANDING_H_
