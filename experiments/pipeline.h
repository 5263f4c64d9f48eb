// Steps shared by the experiment binaries: resolve a config, make sure the data exists
// (generating the synthetic dataset when asked), load it, and build the windows.
#ifndef BEVEL_EXPERIMENTS_PIPELINE_H_
#define BEVEL_EXPERIMENTS_PIPELINE_H_

#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "base/file.h"
#include "base/json.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.pb.h"
#include "estimation/evaluation.h"
#include "estimation/window_tracks.h"
#include "experiments/experiment.pb.h"

namespace bevel::experiments {

// The windows of one split, in index order.
std::vector<const nuscenes::Window*> WindowsOf(const nuscenes::WindowIndex& index,
                                               const std::string& split);
// config.threads, or every core.
int Threads(const ExperimentConfig& config);
// The split the final evaluation reads: test_split, or eval_split when there is none.
const std::string& FinalSplit(const ExperimentConfig& config);

// Reads --config (or the built-in default config when `path` is empty) strictly, makes every
// default explicit and resolves relative data paths against the user's directory.
absl::StatusOr<ExperimentConfig> LoadExperimentConfig(const std::string& path,
                                                      const std::string& default_path);

// The config's model with an ablation's model fields set over it, resolved; errors name the
// ablation.
absl::StatusOr<learning::ModelConfig> AblatedModel(const ExperimentConfig& config,
                                                   const AblationConfig& ablation);

// Fills TransferConfig's defaults (thresholds 2, 5, 10 m) and checks ranges.
absl::Status ResolveTransferConfig(TransferConfig* config);

// A step's run directory: the resolved config, and the staged copy of the run directory the
// step reads and writes in (dir.path(): hard links to the run's files, so earlier steps'
// outputs are there). The step's outputs appear in the run directory together when it calls
// dir.Commit(); a step that fails or is killed leaves the run directory exactly as it was.
struct StartedRun {
  ExperimentConfig config;
  StagedDirectory dir;
};

// LoadExperimentConfig (then `adjust`, for what a step sets itself), then the run directory:
// held by this process (a DirectoryLock: another live process's is an error), stale staging
// copies of killed steps removed, and staged with the resolved config.textproto. A directory
// that holds another config's outputs is an error naming the first difference, unless
// --overwrite, which stages an empty directory that replaces that run when the step commits.
absl::StatusOr<StartedRun> StartRun(const std::string& config_path, const std::string& default_path,
                                    const std::string& out_dir,
                                    const std::function<void(ExperimentConfig*)>& adjust = nullptr);

// Prints report.md of a run directory up to its config section.
absl::Status PrintReport(const std::string& out_dir);

// Generates the synthetic preset into the dataroot when the version folder is absent (and the
// config names a preset), then loads the tables.
absl::StatusOr<std::unique_ptr<nuscenes::NuScenes>> LoadData(const DataConfig& data);

// Windows of the config's splits: read from <out_dir>/windows.pb when a step before wrote it
// for the same data and window config, else built and written there with their summary.
absl::StatusOr<nuscenes::WindowIndex> PrepareWindows(const nuscenes::NuScenes& nusc,
                                                     ExperimentConfig* config,
                                                     const std::string& out_dir);

// What the experiment binaries start from: the run's resolved config, the loaded data, the
// windows, and the staged run directory the step writes in and commits.
struct OpenedRun {
  ExperimentConfig config;
  std::unique_ptr<nuscenes::NuScenes> nusc;
  nuscenes::WindowIndex index;
  StagedDirectory dir;
};
// StartRun, LoadData and PrepareWindows (into the staged directory), in that order.
absl::StatusOr<OpenedRun> OpenRun(const std::string& config_path, const std::string& default_path,
                                  const std::string& out_dir,
                                  const std::function<void(ExperimentConfig*)>& adjust = nullptr);

// What a process that owns no run directory starts from (a data-parallel rank other than 0,
// a preparation shard): the data and the config's windows, built in a scratch directory that
// is removed again. With wait_s > 0 it first waits up to that long for the dataroot's version
// folder, which rank 0 generates (whole, in one rename) when it is a synthetic one not there.
struct DataAndWindows {
  std::unique_ptr<nuscenes::NuScenes> nusc;
  nuscenes::WindowIndex index;
};
absl::StatusOr<DataAndWindows> LoadDataAndWindows(ExperimentConfig* config, double wait_s);

// Sends this process's stderr to <out>.rank<rank>.log: a data-parallel rank other than 0 logs
// there, beside rank 0's run directory, never in it.
absl::Status LogToRankFile(const std::string& out, int rank);

// The windows of `split` resolved once for the whole run: truth and input tracks (config.noise)
// that every method of the run is then given.
absl::StatusOr<std::vector<estimation::WindowTracks>> ResolveSplit(
    const nuscenes::NuScenes& nusc, const nuscenes::WindowIndex& index,
    const ExperimentConfig& config, const std::string& split);

// The final frame's annotation state (attribute, visibility level) of `window` into `r`; left
// empty where the window names no annotation.
void SetAnnotationState(const nuscenes::NuScenes& nusc, const nuscenes::Window& window,
                        estimation::WindowResult* r);

// Every baseline's estimate (BaselineNames) from each window's input track at its target frame,
// on worker threads, one result per window in their order. The point-based estimators read each
// window's keyframes' sweeps; errors name the window and the file.
absl::StatusOr<std::vector<estimation::WindowResult>> EvaluateBaselines(
    const nuscenes::NuScenes& nusc, const std::vector<estimation::WindowTracks>& windows,
    const ExperimentConfig& config);

// fd, kalman_rts, kalman_rts_tuned, ceres_cv, ceres_ctrv, then the point-based estimators when
// config.lidar_baselines. With offline windows (WindowConfig.num_future_frames > 0), each again
// with estimation::kOnlineSuffix: the same method on the window cut at its target, as it runs
// online.
std::vector<std::string> BaselineNames(const ExperimentConfig& config);

// The run's evaluation options: the bootstrap (config.seed, config.bootstrap_resamples) and
// BaselineNames() as the classical methods; a report that pairs against others sets its own.
estimation::EvaluateOptions EvaluationOptions(const ExperimentConfig& config);

// Every method's statistics with intervals from the bootstrap over instances (config.seed,
// config.bootstrap_resamples) and the paired differences to the best of BaselineNames().
estimation::Report EvaluateMethods(const std::vector<estimation::WindowResult>& results,
                                   const std::vector<std::string>& methods,
                                   const ExperimentConfig& config);

// report.md, report.json and windows.csv for `report`'s methods, with the resolved config.
// `json_extra`'s members are added to report.json's top level (a key ReportJson writes is an
// error); `markdown_extra` goes before report.md's config section.
absl::Status WriteReports(const estimation::Report& report,
                          const std::vector<estimation::WindowResult>& results,
                          const ExperimentConfig& config, const std::string& title,
                          const std::string& out_dir, const Json& json_extra = Json::object(),
                          const std::string& markdown_extra = "");

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_PIPELINE_H_
