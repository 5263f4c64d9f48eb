# Experiment binaries: hermetic runs from text-proto configs, each writing a run directory.
load("//third_party/protobuf:proto.bzl", "bevel_cc_proto")

package(default_visibility = ["//visibility:public"])

exports_files(glob(["configs/*.textproto"]))

bevel_cc_proto(
    name = "experiment_proto",
    src = "experiment.proto",
    deps = [
        "//datasets/nuscenes:windows_proto",
        "//estimation:estimation_proto",
    ],
)

cc_library(
    name = "pipeline",
    srcs = ["pipeline.cc"],
    hdrs = ["pipeline.h"],
    deps = [
        ":experiment_proto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//estimation:box_noise",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//estimation:track",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)

cc_binary(
    name = "demo",
    srcs = ["demo.cc"],
    data = ["configs/demo.textproto"],
    deps = [
        ":pipeline",
        "//datasets/nuscenes:windows",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)

cc_binary(
    name = "baselines",
    srcs = ["baselines.cc"],
    data = ["configs/demo.textproto"],
    deps = [
        ":pipeline",
        "//estimation:evaluation",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)
