// The invariants of nuScenes tables that the devkit assumes and never checks, checked once at
// load (NuScenes::Load): every pose, size and time finite and in range, every rotation a unit
// quaternion, every prev/next chain in strict time order (so that no derived velocity divides
// by zero). datasets/README.md lists which devkit behaviours bevel keeps and which it refuses.
#ifndef BEVEL_DATASETS_NUSCENES_INVARIANTS_H_
#define BEVEL_DATASETS_NUSCENES_INVARIANTS_H_

#include <functional>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "datasets/nuscenes/tables.h"

namespace bevel::nuscenes {

// The stated ranges.
// A global translation (ego pose, annotation) is at most this far from the map origin along any
// axis: nuScenes' largest map is about 3 km across.
inline constexpr double kMaxGlobalM = 1e5;
// A sensor sits at most this far from the ego origin.
inline constexpr double kMaxMountM = 100;
// A box side is positive and at most this long (the longest nuScenes trailers are about 20 m).
inline constexpr double kMaxBoxSideM = 100;
// A quaternion's norm is 1 within this (stored nuScenes rotations are within 1e-6); within it,
// it is normalized, as pyquaternion does before every rotation.
inline constexpr double kUnitQuaternionTolerance = 1e-3;
// Timestamps are positive microseconds below 2^52 (the year 2112), where a double still holds
// every microsecond, as the devkit's `1e-6 * timestamp` needs.
inline constexpr int64_t kMaxTimestampUs = int64_t{1} << 52;

// InvalidArgument naming the table's file (`table_path(name)`), the record, its token and the
// field, for the first record that breaks an invariant. `tables` has its links resolved; tables
// that were not loaded are empty.
absl::Status CheckTableInvariants(const Tables& tables,
                                  const std::function<std::string(absl::string_view)>& table_path);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_INVARIANTS_H_
