# Experiment binaries: hermetic runs from text-proto configs, each writing a run directory.
load("//third_party/protobuf:proto.bzl", "bevel_cc_proto")

# Visible to this layer and the layers above it only (//:BUILD names them).
package(default_visibility = ["//:experiments_and_above"])

exports_files(glob(["configs/*.textproto"]))

filegroup(
    name = "configs",
    srcs = glob(["configs/*.textproto"]),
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
        "//estimation:window_tracks",
        ":experiment_proto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//datasets/synthetic:synthetic_detector",
        "//estimation:box_noise",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//estimation:lidar_fusion",
        "//estimation:target_points",
        "//estimation:track",
        "//learning:learning_config",
        "//perception/bev:bev_rasterizer",
        "//third_party:absl",
        "//third_party:protobuf",
        "//tools/base:cli",
        "//tools/base:parallel",
        "//tools/base:file",
        "//tools/base:json",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)

cc_library(
    name = "baseline_tuning",
    srcs = ["baseline_tuning.cc"],
    hdrs = ["baseline_tuning.h"],
    deps = [
        ":experiment_proto",
        ":pipeline",
        "//datasets/nuscenes:nuscenes",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//estimation:lidar_fusion",
        "//estimation:target_points",
        "//estimation:window_tracks",
        "//third_party:absl",
        "//third_party:eigen",
        "//tools/base:parallel",
        "//tools/base:status_macros",
    ],
)

cc_binary(
    name = "tune_baselines",
    srcs = ["tune_baselines_main.cc"],
    data = glob(["configs/*.textproto"]),
    deps = [
        ":baseline_tuning",
        ":pipeline",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:json",
        "//tools/base:status_macros",
    ],
)

cc_library(
    name = "figures",
    srcs = ["figures.cc"],
    hdrs = ["figures.h"],
    deps = [
        "//estimation:evaluation",
        "//learning:learning_proto",
        "//third_party:absl",
        "//tools/base:plot",
    ],
)

cc_library(
    name = "model_steps",
    srcs = ["model_steps.cc"],
    hdrs = ["model_steps.h"],
    deps = [
        "//estimation:window_tracks",
        ":experiment_proto",
        ":figures",
        ":pipeline",
        ":tracker_training",
        "//datasets/nuscenes:nuscenes",
        "//estimation:evaluation",
        "//learning:learning_proto",
        "//learning:distributed",
        "//learning:predictor",
        "//learning:trainer",
        "//learning:window_dataset",
        "//third_party:absl",
        "//tools/base:file",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)

cc_library(
    name = "tracker_training",
    srcs = ["tracker_training.cc"],
    hdrs = ["tracker_training.h"],
    deps = [
        ":experiment_proto",
        ":grade_replay",
        "//datasets/synthetic:synthetic_proto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:windows",
        "//estimation:tracker_windows",
        "//learning:learning_config",
        "//third_party:absl",
        "//tools/base:status_macros",
        "//tools/base:textproto",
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
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:windows",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//estimation:tracker_windows",
        "//third_party:absl",
        "//third_party:eigen",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)

cc_binary(
    name = "demo",
    srcs = ["demo_main.cc"],
    data = ["configs/demo.textproto"],
    deps = [
        ":track_replay",
        ":pipeline",
        ":model_steps",
        ":detector_transfer",
        ":devkit_score",
        ":grade_replay",
        ":tracker_training",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:synthetic_detector",
        "//datasets/nuscenes:windows",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:json",
        "//tools/base:status_macros",
        "//tools/base:textproto",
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
        "//learning:learning_config",
        ":detector_transfer",
        ":grade_replay",
        "//datasets/nuscenes:detection_eval",
        ":figures",
        ":pipeline",
        ":model_steps",
        ":tracker_scoring",
        ":tracker_training",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:synthetic_detector",
        "//learning:distributed",
        "//learning:predictor",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:json",
        "//tools/base:status_macros",
        "//third_party:protobuf",
        "//tools/base:textproto",
    ],
)

cc_binary(
    name = "baselines",
    srcs = ["baselines_main.cc"],
    data = ["configs/demo.textproto"],
    deps = [
        ":pipeline",
        "//datasets/nuscenes:windows",
        "//estimation:evaluation",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)

cc_binary(
    name = "train",
    srcs = ["train_main.cc"],
    data = glob(["configs/*.textproto"]),
    deps = [
        "//learning:distributed",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:status_macros",
        "//tools/base:textproto",
        ":pipeline",
        ":model_steps",
    ],
)

cc_binary(
    name = "evaluate",
    srcs = ["evaluate_main.cc"],
    data = glob(["configs/*.textproto"]),
    deps = [
        "//learning:predictor",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:status_macros",
        "//tools/base:textproto",
        ":pipeline",
        ":model_steps",
    ],
)

cc_binary(
    name = "prepare",
    srcs = ["prepare_main.cc"],
    data = glob(["configs/*.textproto"]),
    deps = [
        "//datasets/nuscenes:windows",
        "//learning:window_dataset",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:status_macros",
        "//tools/base:textproto",
        ":pipeline",
        ":model_steps",
    ],
)

cc_library(
    name = "detector_transfer",
    srcs = ["detector_transfer.cc"],
    hdrs = ["detector_transfer.h"],
    deps = [
        "//tools/base:fnv",
        ":model_steps",
        "//estimation:window_tracks",
        ":experiment_proto",
        ":pipeline",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:sweeps",
        "//estimation:detector_matching",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//learning:predictor",
        "//learning:trainer",
        "//third_party:absl",
        "//tools/base:file",
        "//tools/base:json",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)

cc_binary(
    name = "transfer",
    srcs = ["transfer_main.cc"],
    data = glob(["configs/*.textproto"]),
    deps = [
        ":pipeline",
        ":detector_transfer",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:synthetic_detector",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:json",
        "//tools/base:status_macros",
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
        "//learning:learning_config",
        "//learning:model",
        "//third_party:benchmark_main",
        "//third_party:libtorch",
        "//tools/base:parallel",
        "//tools/base:textproto",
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
        "//tools/base:file",
        "//tools/base:parallel",
    ],
)

cc_binary(
    name = "keyframe_stream_benchmark",
    srcs = ["keyframe_stream_benchmark.cc"],
    data = [":configs"],
    tags = ["benchmark"],
    deps = [
        ":experiment_proto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//learning:learning_config",
        "//learning:window_dataset",
        "//third_party:absl",
        "//third_party:benchmark_main",
        "//tools/base:file",
        "//tools/base:textproto",
    ],
)

cc_library(
    name = "track_replay",
    srcs = ["track_replay.cc"],
    hdrs = ["track_replay.h"],
    deps = [
        "//datasets/nuscenes:labels",
        "//estimation:bootstrap",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:results",
        "//learning/refiner",
        "//learning/refiner:refiner_headers",
        "//third_party:absl",
        "//tools/base:json",
        "//tools/base:status_macros",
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
        "//learning/refiner",
        "//learning/refiner:refiner_headers",
        "//learning/refiner/test:refiner_testing",
        "//third_party:benchmark_main",
        "//tools/base:textproto",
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
        "//learning:collectives",
        "//learning:distributed",
        "//learning:learning_config",
        "//learning:model",
        "//third_party:benchmark",
        "//third_party:libtorch",
        "//tools/base:parallel",
        "//tools/base:textproto",
    ],
)

cc_library(
    name = "devkit_score",
    srcs = ["devkit_score.cc"],
    hdrs = ["devkit_score.h"],
    deps = [
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//estimation:bootstrap",
        "//third_party:absl",
        "//tools/base:json",
        "//tools/base:status_macros",
    ],
)

cc_library(
    name = "grade_replay",
    srcs = ["grade_replay.cc"],
    hdrs = ["grade_replay.h"],
    deps = [
        ":devkit_score",
        ":paper_grade",
        "//estimation:estimation_proto",
        ":track_replay",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:synthetic_detector",
        "//datasets/synthetic:synthetic_proto",
        "//estimation:bootstrap",
        "//third_party:absl",
        "//tools/base:file",
        "//tools/base:status_macros",
    ],
)

cc_library(
    name = "paper_grade",
    srcs = ["paper_grade.cc"],
    hdrs = ["paper_grade.h"],
    deps = [
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//estimation:box_noise",
        "//estimation:estimation_proto",
        "//estimation:track",
        "//perception/geometry:rigid_transform",
        "//third_party:absl",
        "//third_party:eigen",
        "//tools/base:json",
        "//tools/base:status_macros",
    ],
)

cc_binary(
    name = "grades",
    srcs = ["grades_main.cc"],
    deps = [
        ":grade_replay",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:nuscenes",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:json",
        "//tools/base:status_macros",
    ],
)
