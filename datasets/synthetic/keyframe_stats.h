// Statistics of one LIDAR_TOP file, to hold a generated keyframe against a real one: how much
// is ground, how far the returns are, how many returns each ring has, how bright they are.
// Everything beyond remove_close's 1 m (a real file holds every firing, and the ones without a
// return, or on the ego's roof, lie within it).
//
//   BEVEL_ASSIGN_OR_RETURN(KeyframeStats s, ComputeKeyframeStats(path));
//   std::printf("%s", KeyframeStatsTable({{"real", real}, {"synthetic", s}}).c_str());
#ifndef BEVEL_DATASETS_SYNTHETIC_KEYFRAME_STATS_H_
#define BEVEL_DATASETS_SYNTHETIC_KEYFRAME_STATS_H_

#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"

namespace bevel::synthetic {

struct KeyframeStats {
  int64_t points_in_file = 0;
  int64_t points = 0;  // beyond 1 m
  // Ground: within 0.2 m of the lowest return of its polar cell (2 m by 10 degrees), that
  // lowest return being no higher than 1 m above the wheels (sensor 1.84 m up).
  double ground_fraction = 0;
  double range_p10_m = 0, range_p50_m = 0, range_p90_m = 0;
  double fraction_within_10m = 0, fraction_beyond_40m = 0;
  std::vector<int64_t> points_per_ring;  // 32 rings
  int64_t ring_min = 0, ring_median = 0, ring_max = 0;
  double intensity_mean = 0, intensity_p10 = 0, intensity_p50 = 0, intensity_p90 = 0,
         intensity_p99 = 0;
};

// From a `.pcd.bin` (x, y, z, intensity, ring; sensor frame). Errors name the file.
absl::StatusOr<KeyframeStats> ComputeKeyframeStats(const std::string& path);

// Field by field means over keyframes (counts rounded).
KeyframeStats MeanStats(const std::vector<KeyframeStats>& stats);

// A Markdown table, one column per (name, stats).
std::string KeyframeStatsTable(const std::vector<std::pair<std::string, KeyframeStats>>& columns);

}  // namespace bevel::synthetic

#endif  // BEVEL_DATASETS_SYNTHETIC_KEYFRAME_STATS_H_
