// The classical velocity estimators a report compares, by name, as Apollo registers its
// classifiers: each estimator's file registers itself (name, description, figure colour, the
// function), and reports, figures and experiments read them here. Adding a baseline is one
// file with its BEVEL_REGISTER_ESTIMATORS, a cc_library with alwayslink = True, and that library
// in :classical_estimators' deps; no experiment changes.
//
//   BEVEL_REGISTER_ESTIMATORS(fd, {/*rank=*/10, /*needs_points=*/false,
//                                  {{"fd", "The last two noisy centres", "#ff7f0e"}},
//                                  [](const EstimatorInput& in) { ... }});
//   for (const auto& [name, e] : EstimateAll(input, /*with_points=*/true)) ...
//
// Registration happens during static initialization and is read-only after it, so lookups need
// no lock.
#ifndef BEVEL_ESTIMATION_ESTIMATOR_REGISTRY_H_
#define BEVEL_ESTIMATION_ESTIMATOR_REGISTRY_H_

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "estimation/estimate.h"
#include "estimation/estimation.pb.h"
#include "estimation/track.h"

namespace bevel::estimation {

// One window as an estimator sees it: never ground truth.
struct EstimatorInput {
  const EstimatorConfig& estimators;
  const LidarEstimatorConfig& lidar;
  const Track& noisy;  // at least two frames, in time order
  // Per frame, the LiDAR returns near the noisy box; empty when the run has no points (then
  // only the families with needs_points false run).
  const std::vector<TargetPoints>& points;
  // The frame whose velocity is estimated, an index into `noisy` (nuscenes::TargetFrameOf);
  // -1: the last, as a causal window has it. Offline windows have frames after it.
  int target = -1;
};

// A report column.
struct EstimatorMethod {
  std::string name;         // the column name: lowercase, digits and '_'
  std::string description;  // the report's note
  std::string color;        // the figures' colour, "#rrggbb"
};

// Methods computed together because they share their work (lidar_fused and its heading
// variant share the ICPs): `estimate` returns one Estimate per method, in their order.
struct EstimatorFamily {
  int rank = 0;  // report order, ascending; unique
  bool needs_points = false;
  std::vector<EstimatorMethod> methods;
  std::function<std::vector<Estimate>(const EstimatorInput&)> estimate;
};

// Adds `family` to the registry; aborts the program, naming the method, on a duplicate name or
// rank (a build mistake, found at start-up). Returns true, for the macro's static.
bool RegisterEstimators(EstimatorFamily family);

// The registered families in rank order; without the point-based ones unless `with_points`.
std::vector<const EstimatorFamily*> RegisteredEstimators(bool with_points);

// Their method names, in report order.
std::vector<std::string> EstimatorNames(bool with_points);

// The registered method `name`, or null.
const EstimatorMethod* FindEstimator(const std::string& name);

// Every registered method's estimate of one window, in report order.
std::vector<std::pair<std::string, Estimate>> EstimateAll(const EstimatorInput& input,
                                                          bool with_points);

// One method's estimate; NotFound names the method and the registered ones.
absl::StatusOr<Estimate> EstimateByName(const std::string& name, const EstimatorInput& input);

}  // namespace bevel::estimation

#define BEVEL_REGISTER_ESTIMATORS(id, ...)                                                        \
  namespace {                                                                                     \
  [[maybe_unused]] const bool bevel_estimators_registered_##id =                                  \
      ::bevel::estimation::RegisterEstimators(::bevel::estimation::EstimatorFamily{__VA_ARGS__}); \
  }

#endif  // BEVEL_ESTIMATION_ESTIMATOR_REGISTRY_H_
