// The report's figures (SPEC.md section 10), drawn with base/plot.
#ifndef BEVEL_EXPERIMENTS_FIGURES_H_
#define BEVEL_EXPERIMENTS_FIGURES_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "estimation/calibration.h"
#include "estimation/evaluation.h"
#include "learning/learning.pb.h"

namespace bevel::experiments {

// Train and validation loss per epoch.
absl::Status PlotLossCurves(const learning::CheckpointMeta& meta, const std::string& path);

// For the `max_instances` evaluation instances with the most windows: vx, vy and speed over
// time at each window's final frame, ground truth against fd, kalman_rts and the model (the
// methods of `methods` that are present). Writes <dir>/velocity_curves.png.
absl::Status PlotVelocityCurves(const std::vector<estimation::WindowResult>& results,
                                const std::vector<std::string>& methods, const std::string& dir,
                                int max_instances);

// Cumulative distribution of the vector error per method.
absl::Status PlotErrorDistribution(const std::vector<estimation::WindowResult>& results,
                                   const std::vector<std::string>& methods,
                                   const std::string& path);

// Every method's paired difference to the report's reference method with its interval, one row
// each, and the line of no difference.
absl::Status PlotPairedDifferences(const estimation::Report& report, const std::string& path);

// The reliability diagram: each method's observed share inside its p ellipse against p, with
// the diagonal a calibrated method follows; a second panel by true speed for `focus` (a
// method among the reports; the last report when absent).
absl::Status PlotReliability(const std::vector<estimation::CalibrationReport>& reports,
                             const std::string& focus, const std::string& path);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_FIGURES_H_
