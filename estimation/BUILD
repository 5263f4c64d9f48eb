# Box noise (SPEC.md section 7), the classical estimators (section 8) and the evaluation that
# the learning code reuses.
load("//third_party/protobuf:proto.bzl", "bevel_cc_proto")

# Visible to this layer and the layers above it only (//:BUILD names them).
package(default_visibility = ["//:estimation_and_above"])

# The estimators' inner loops are Eigen-heavy (Eigen at -O0 is tens of times slower): keep them
# optimized in fastbuild runs and tests too.
HOT_COPTS = ["-O2"]

bevel_cc_proto(
    name = "estimation_proto",
    src = "estimation.proto",
)

cc_library(
    name = "track",
    srcs = ["track.cc"],
    hdrs = ["track.h"],
    deps = [
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/nuscenes:windows_proto",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "box_noise",
    srcs = ["box_noise.cc"],
    hdrs = ["box_noise.h"],
    deps = [
        ":estimation_proto",
        ":track",
        "//base/geometry:rigid_transform",
        "//base:textproto",
        "//third_party:absl",
        "//third_party:protobuf",
    ],
)

cc_library(
    name = "estimate",
    hdrs = ["estimate.h"],
    deps = ["//third_party:eigen"],
)

cc_library(
    name = "estimator_registry",
    srcs = ["estimator_registry.cc"],
    hdrs = ["estimator_registry.h"],
    deps = [
        ":estimate",
        ":estimation_proto",
        ":track",
        "//third_party:absl",
    ],
)

# Every registered classical estimator: what a report, a figure or an experiment compares.
# A new estimator is a cc_library with alwayslink = True (its registration is a static
# initializer nothing else references) added here.
cc_library(
    name = "classical_estimators",
    deps = [
        ":estimator_registry",
        ":estimators",
        ":lidar_estimators",
        ":lidar_fusion",
    ],
)

cc_library(
    name = "estimators",
    copts = HOT_COPTS,
    srcs = ["estimators.cc"],
    hdrs = ["estimators.h"],
    alwayslink = True,
    deps = [
        ":estimate",
        ":estimation_proto",
        ":estimator_registry",
        ":track",
        "//third_party:absl",
        "//third_party:ceres",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "lidar_estimators",
    copts = HOT_COPTS,
    srcs = ["lidar_estimators.cc"],
    hdrs = ["lidar_estimators.h"],
    alwayslink = True,
    deps = [
        ":estimate",
        ":estimation_proto",
        ":estimator_registry",
        ":estimators",
        ":track",
        "//base:textproto",
        "//third_party:absl",
        "//third_party:ceres",
        "//third_party:eigen",
        "//third_party:nanoflann",
    ],
)

cc_library(
    name = "lidar_fusion",
    copts = HOT_COPTS,
    srcs = ["lidar_fusion.cc"],
    hdrs = ["lidar_fusion.h"],
    alwayslink = True,
    deps = [
        ":estimate",
        ":estimation_proto",
        ":estimator_registry",
        ":estimators",
        ":lidar_estimators",
        ":track",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "target_points",
    copts = HOT_COPTS,
    srcs = ["target_points.cc"],
    hdrs = ["target_points.h"],
    deps = [
        ":estimation_proto",
        ":lidar_estimators",
        ":track",
        "//base/geometry:rigid_transform",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:sweeps",
        "//datasets/nuscenes:token",
        "//datasets/nuscenes:windows",
        "//datasets/nuscenes:windows_proto",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "bootstrap",
    srcs = ["bootstrap.cc"],
    hdrs = ["bootstrap.h"],
    deps = ["//base:splitmix"],
)

cc_library(
    name = "evaluation",
    srcs = ["evaluation.cc"],
    hdrs = ["evaluation.h"],
    deps = [
        ":bootstrap",
        ":estimator_registry",
        ":track",
        "//base:json",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "calibration",
    srcs = ["calibration.cc"],
    hdrs = ["calibration.h"],
    deps = [
        ":evaluation",
        "//base:json",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "standing",
    srcs = ["standing.cc"],
    hdrs = ["standing.h"],
    deps = [
        ":bootstrap",
        ":calibration",
        ":evaluation",
        "//base:json",
        "//third_party:absl",
    ],
)

cc_library(
    name = "static_tracks",
    srcs = ["static_tracks.cc"],
    hdrs = ["static_tracks.h"],
    deps = [
        "//datasets/nuscenes:results",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "fused_tracker",
    srcs = ["fused_tracker.cc"],
    hdrs = ["fused_tracker.h"],
    copts = HOT_COPTS,
    deps = [
        ":estimation_proto",
        ":estimators",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "window_tracks",
    srcs = ["window_tracks.cc"],
    hdrs = ["window_tracks.h"],
    deps = [
        ":box_noise",
        ":estimation_proto",
        ":track",
        "//base:parallel",
        "//base:status_macros",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/nuscenes:windows_proto",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "detector_matching",
    srcs = ["detector_matching.cc"],
    hdrs = ["detector_matching.h"],
    deps = [
        ":track",
        ":window_tracks",
        "//base/geometry:box",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:windows_proto",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "tracker_windows",
    srcs = ["tracker_windows.cc"],
    hdrs = ["tracker_windows.h"],
    deps = [
        ":track",
        ":window_tracks",
        "//base/geometry:box",
        "//base:status_macros",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:windows_proto",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

# Not a test: tools/run_benchmarks.sh, or bazel run -c opt //estimation:lidar_estimators_benchmark
cc_binary(
    name = "lidar_estimators_benchmark",
    srcs = ["lidar_estimators_benchmark.cc"],
    tags = ["benchmark"],
    deps = [
        ":box_noise",
        ":classical_estimators",
        ":estimator_registry",
        ":estimators",
        ":lidar_estimators",
        ":lidar_fusion",
        ":target_points",
        ":track",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:generator",
        "//third_party:absl",
        "//third_party:benchmark_main",
    ],
)
