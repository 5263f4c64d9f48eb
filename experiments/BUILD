# Experiment binaries: hermetic runs from text-proto configs, each writing a run directory.
load("//third_party/protobuf:proto.bzl", "bevel_cc_proto")

# Visible to this layer and the layers above it only (//:BUILD names them).
package(default_visibility = ["//:experiments_and_above"])

exports_files(glob(["configs/*.textproto"]))

filegroup(
    name = "configs",
    srcs = glob([
        "configs/*.textproto",
        "configs/issue27/*.textproto",
        "configs/issue30/*.textproto",
        "configs/issue31/*.textproto",
        "configs/issue32/*.textproto",
    ]),
)

bevel_cc_proto(
    name = "experiment_proto",
    src = "experiment.proto",
    deps = [
        "//datasets/nuscenes:windows_proto",
        "//datasets/synthetic:synthetic_proto",
        "//estimation:estimation_proto",
        "//learning:learning_proto",
    ],
)

cc_library(
    name = "pipeline",
    srcs = ["pipeline.cc"],
    hdrs = ["pipeline.h"],
    deps = [
        ":experiment_proto",
        "//base:cli",
        "//base:file",
        "//base:json",
        "//base:parallel",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//datasets/synthetic:synthetic_detector",
        "//estimation:box_noise",
        "//estimation:classical_estimators",
        "//estimation:estimator_registry",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//estimation:lidar_estimators",
        "//estimation:target_points",
        "//estimation:track",
        "//estimation:window_tracks",
        "//learning:learning_config",
        "//perception/bev:bev_rasterizer",
        "//third_party:absl",
        "//third_party:protobuf",
    ],
)

cc_library(
    name = "baseline_tuning",
    srcs = ["baseline_tuning.cc"],
    hdrs = ["baseline_tuning.h"],
    deps = [
        ":experiment_proto",
        ":pipeline",
        "//base:parallel",
        "//base:status_macros",
        "//datasets/nuscenes:nuscenes",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//estimation:lidar_fusion",
        "//estimation:target_points",
        "//estimation:window_tracks",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_binary(
    name = "tune_baselines",
    srcs = ["tune_baselines_main.cc"],
    data = glob(["configs/*.textproto"]),
    deps = [
        ":baseline_tuning",
        ":pipeline",
        "//base:cli",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//third_party:absl",
    ],
)

cc_library(
    name = "figures",
    srcs = ["figures.cc"],
    hdrs = ["figures.h"],
    deps = [
        "//base:plot",
        "//estimation:calibration",
        "//estimation:estimator_registry",
        "//estimation:evaluation",
        "//learning:learning_proto",
        "//third_party:absl",
    ],
)

cc_library(
    name = "model_steps",
    srcs = ["model_steps.cc"],
    hdrs = ["model_steps.h"],
    deps = [
        ":experiment_proto",
        ":figures",
        ":pipeline",
        ":tracker_training",
        "//base:file",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:nuscenes",
        "//estimation:evaluation",
        "//estimation:window_tracks",
        "//learning:checkpoint",
        "//learning:distributed",
        "//learning:learning_proto",
        "//learning:predictor",
        "//learning:trainer",
        "//learning:window_dataset",
        "//third_party:absl",
    ],
)

cc_library(
    name = "tracker_training",
    srcs = ["tracker_training.cc"],
    hdrs = ["tracker_training.h"],
    deps = [
        ":experiment_proto",
        ":grade_replay",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:synthetic_proto",
        "//estimation:tracker_windows",
        "//learning:learning_config",
        "//third_party:absl",
    ],
)

cc_library(
    name = "tracker_scoring",
    srcs = ["tracker_scoring.cc"],
    hdrs = ["tracker_scoring.h"],
    deps = [
        ":experiment_proto",
        ":model_steps",
        ":pipeline",
        ":tracker_training",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:windows",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//estimation:tracker_windows",
        "//learning:learning_proto",
        "//learning:predictor",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_binary(
    name = "demo",
    srcs = ["demo_main.cc"],
    data = ["configs/demo.textproto"],
    deps = [
        ":detector_transfer",
        ":devkit_score",
        ":grade_replay",
        ":model_steps",
        ":pipeline",
        ":track_replay",
        ":tracker_training",
        "//base:cli",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:synthetic_detector",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "benchmark",
    srcs = ["benchmark_main.cc"],
    data = [
        "configs/bench.textproto",
        "configs/bench_lidar_prior.textproto",
    ],
    deps = [
        ":detector_transfer",
        ":figures",
        ":grade_replay",
        ":model_steps",
        ":pipeline",
        ":tracker_scoring",
        ":tracker_training",
        "//base:cli",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:synthetic_detector",
        "//learning:distributed",
        "//learning:learning_config",
        "//learning:predictor",
        "//third_party:absl",
        "//third_party:protobuf",
    ],
)

cc_library(
    name = "offline_report",
    srcs = ["offline_report.cc"],
    hdrs = ["offline_report.h"],
    deps = [
        "//base:file",
        "//base:status_macros",
        "//estimation:evaluation",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "baselines",
    srcs = ["baselines_main.cc"],
    data = ["configs/demo.textproto"],
    deps = [
        ":offline_report",
        ":pipeline",
        "//base:cli",
        "//base:file",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:windows",
        "//estimation:evaluation",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "train",
    srcs = ["train_main.cc"],
    data = glob(["configs/*.textproto"]),
    deps = [
        ":model_steps",
        ":pipeline",
        "//base:cli",
        "//base:file",
        "//base:status_macros",
        "//base:textproto",
        "//learning:distributed",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "evaluate",
    srcs = ["evaluate_main.cc"],
    data = glob(["configs/*.textproto"]),
    deps = [
        ":model_steps",
        ":offline_report",
        ":pipeline",
        "//estimation:evaluation",
        "//estimation:window_tracks",
        "//base:cli",
        "//base:file",
        "//base:status_macros",
        "//base:textproto",
        "//learning:predictor",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "tracker_output",
    srcs = ["tracker_output_main.cc"],
    data = ["configs/bench.textproto"],
    deps = [
        ":figures",
        ":grade_replay",
        ":offline_report",
        ":pipeline",
        ":tracker_scoring",
        ":tracker_training",
        "//base:cli",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//datasets/nuscenes:results",
        "//estimation:calibration",
        "//estimation:evaluation",
        "//estimation:standing",
        "//learning:checkpoint",
        "//third_party:absl",
    ],
)

cc_library(
    name = "track_fusion",
    srcs = ["track_fusion.cc"],
    hdrs = ["track_fusion.h"],
    deps = [
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//estimation:estimation_proto",
        "//estimation:estimators",
        "//estimation:fused_tracker",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_binary(
    name = "calibrate",
    srcs = ["calibrate_main.cc"],
    data = ["configs/bench.textproto"],
    deps = [
        ":figures",
        ":grade_replay",
        ":model_steps",
        ":pipeline",
        ":tracker_scoring",
        "//base:cli",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//estimation:calibration",
        "//learning:checkpoint",
        "//learning:model",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "prepare",
    srcs = ["prepare_main.cc"],
    data = glob(["configs/*.textproto"]),
    deps = [
        ":model_steps",
        ":pipeline",
        "//base:cli",
        "//base:file",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:windows",
        "//learning:window_dataset",
        "//third_party:absl",
    ],
)

cc_library(
    name = "detector_transfer",
    srcs = ["detector_transfer.cc"],
    hdrs = ["detector_transfer.h"],
    deps = [
        ":experiment_proto",
        ":model_steps",
        ":pipeline",
        "//base:file",
        "//base:fnv",
        "//base:json",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:sweeps",
        "//estimation:detector_matching",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//estimation:window_tracks",
        "//learning:predictor",
        "//learning:trainer",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "transfer",
    srcs = ["transfer_main.cc"],
    data = glob(["configs/*.textproto"]),
    deps = [
        ":detector_transfer",
        ":pipeline",
        "//base:cli",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:synthetic_detector",
        "//third_party:absl",
    ],
)

# The model's and the keyframe stream's costs on the demo and paper configs (they read those
# configs, so they live here). Not tests: tools/run_benchmarks.sh, or
# bazel run -c opt //experiments:model_benchmark (or :keyframe_stream_benchmark).
cc_binary(
    name = "model_benchmark",
    srcs = ["model_benchmark.cc"],
    data = [":configs"],
    tags = ["benchmark"],
    deps = [
        ":experiment_proto",
        "//base:parallel",
        "//base:textproto",
        "//learning:learning_config",
        "//learning:model",
        "//perception/bev:bev_rasterizer",
        "//third_party:benchmark_main",
        "//third_party:libtorch",
    ],
)

cc_binary(
    name = "train_loop_benchmark",
    srcs = ["train_loop_benchmark.cc"],
    data = [":configs"],
    tags = ["benchmark"],
    deps = [
        ":experiment_proto",
        ":pipeline",
        "//base:file",
        "//base:parallel",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//estimation:box_noise",
        "//learning:batch",
        "//learning:model",
        "//learning:trainer",
        "//learning:window_dataset",
        "//third_party:benchmark_main",
        "//third_party:libtorch",
    ],
)

cc_binary(
    name = "keyframe_stream_benchmark",
    srcs = ["keyframe_stream_benchmark.cc"],
    data = [":configs"],
    tags = ["benchmark"],
    deps = [
        ":experiment_proto",
        "//base:file",
        "//base:textproto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//learning:learning_config",
        "//learning:window_dataset",
        "//third_party:absl",
        "//third_party:benchmark_main",
    ],
)

cc_library(
    name = "track_replay",
    srcs = ["track_replay.cc"],
    hdrs = ["track_replay.h"],
    deps = [
        "//base:json",
        "//base:status_macros",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:results",
        "//estimation:bootstrap",
        "//learning/refiner",
        "//learning/refiner:refiner_headers",
        "//third_party:absl",
    ],
)

cc_library(
    name = "offline_refine",
    srcs = ["offline_refine.cc"],
    hdrs = ["offline_refine.h"],
    deps = [
        "//base:json",
        "//base:status_macros",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:sweeps",
        "//estimation:static_tracks",
        "//estimation:tracker_windows",
        "//learning:learning_config",
        "//learning:predictor",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

# The online refiner's latency and memory (docs/benchmarks.md). Not a test:
# bazel run -c opt //experiments:refiner_benchmark
cc_binary(
    name = "refiner_benchmark",
    testonly = 1,
    srcs = ["refiner_benchmark.cc"],
    data = [":configs"],
    tags = ["benchmark"],
    deps = [
        ":experiment_proto",
        "//base:textproto",
        "//learning/refiner",
        "//learning/refiner/test:refiner_testing",
        "//learning/refiner:refiner_headers",
        "//third_party:benchmark_main",
    ],
)

# Data-parallel costs: the gradient all-reduce over Gloo and a training step, for 1 process or
# several under tools/launch.sh (docs/distributed.md). Not a test.
cc_binary(
    name = "data_parallel_benchmark",
    srcs = ["data_parallel_benchmark.cc"],
    data = [":configs"],
    tags = ["benchmark"],
    deps = [
        ":experiment_proto",
        "//base:parallel",
        "//base:textproto",
        "//learning:collectives",
        "//learning:distributed",
        "//learning:learning_config",
        "//learning:model",
        "//perception/bev:bev_rasterizer",
        "//third_party:benchmark",
        "//third_party:libtorch",
    ],
)

cc_library(
    name = "devkit_score",
    srcs = ["devkit_score.cc"],
    hdrs = ["devkit_score.h"],
    deps = [
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//estimation:bootstrap",
        "//estimation:standing",
        "//third_party:absl",
    ],
)

cc_library(
    name = "grade_replay",
    srcs = ["grade_replay.cc"],
    hdrs = ["grade_replay.h"],
    deps = [
        ":devkit_score",
        ":paper_grade",
        ":track_replay",
        "//base:file",
        "//base:status_macros",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:synthetic_detector",
        "//datasets/synthetic:synthetic_proto",
        "//estimation:bootstrap",
        "//estimation:estimation_proto",
        "//third_party:absl",
    ],
)

cc_library(
    name = "paper_grade",
    srcs = ["paper_grade.cc"],
    hdrs = ["paper_grade.h"],
    deps = [
        "//base/geometry:rigid_transform",
        "//base:json",
        "//base:status_macros",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//estimation:box_noise",
        "//estimation:estimation_proto",
        "//estimation:track",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_binary(
    name = "compare_results",
    srcs = ["compare_results_main.cc"],
    deps = [
        ":devkit_score",
        "//base:cli",
        "//base:file",
        "//base:status_macros",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "grades",
    srcs = ["grades_main.cc"],
    deps = [
        ":grade_replay",
        "//base:cli",
        "//base:file",
        "//base:status_macros",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:nuscenes",
        "//third_party:absl",
    ],
)
