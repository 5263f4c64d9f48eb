# The LibTorch TemporalVelocityPredictor, its dataset, trainer, checkpoints and inference.
# Headers that include LibTorch (model, batch, checkpoint) are for learning/ itself; other
# packages use the torch-free trainer.h, predictor.h and window_dataset.h.
load("//third_party/protobuf:proto.bzl", "bevel_cc_proto")

# Visible to this layer and the layers above it only (//:BUILD names them).
package(default_visibility = ["//:learning_and_above"])

bevel_cc_proto(
    name = "learning_proto",
    src = "learning.proto",
    deps = [
        "//estimation:estimation_proto",
        "//perception/bev:bev_proto",
    ],
)

cc_library(
    name = "learning_config",
    srcs = ["learning_config.cc"],
    hdrs = ["learning_config.h"],
    deps = [
        ":learning_proto",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:point_cloud",
        "//estimation:estimators",
        "//estimation:lidar_estimators",
        "//perception/bev:bev_rasterizer",
        "//third_party:absl",
        "//third_party:protobuf",
    ],
)

cc_library(
    name = "window_dataset",
    srcs = ["window_dataset.cc"],
    hdrs = ["window_dataset.h"],
    copts = ["-O2"],
    deps = [
        ":learning_config",
        ":learning_proto",
        "//base/geometry:rigid_transform",
        "//base:file",
        "//base:parallel",
        "//base:status_macros",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:sweeps",
        "//datasets/nuscenes:windows",
        "//datasets/nuscenes:windows_proto",
        "//estimation:box_noise",
        "//estimation:estimators",
        "//estimation:lidar_estimators",
        "//estimation:track",
        "//estimation:window_tracks",
        "//perception/bev:bev_cache",
        "//perception/bev:bev_rasterizer",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

# alwayslink: its static initializer caps LibTorch's kernels before main (cpu_kernels.h), in
# every binary that links the model, whether or not it calls the library.
cc_library(
    name = "cpu_kernels",
    srcs = ["cpu_kernels.cc"],
    hdrs = ["cpu_kernels.h"],
    alwayslink = 1,
    deps = ["//third_party:absl"],
)

cc_library(
    name = "model",
    srcs = ["model.cc"],
    hdrs = ["model.h"],
    deps = [
        ":cpu_kernels",
        ":learning_config",
        ":learning_proto",
        "//third_party:libtorch",
    ],
)

cc_library(
    name = "batch",
    srcs = ["batch.cc"],
    hdrs = ["batch.h"],
    deps = [
        ":model",
        ":window_dataset",
        "//base:parallel",
        "//third_party:libtorch",
    ],
)

cc_library(
    name = "checkpoint",
    srcs = ["checkpoint.cc"],
    hdrs = ["checkpoint.h"],
    deps = [
        ":learning_config",
        ":learning_proto",
        ":model",
        "//base:file",
        "//base:fnv",
        "//base:status_macros",
        "//perception/bev:bev_rasterizer",
        "//third_party:absl",
        "//third_party:libtorch",
    ],
)

# Earlier builds' LibTorch-archive checkpoints, for //tools:convert_checkpoint only.
cc_library(
    name = "legacy_checkpoint",
    srcs = ["legacy_checkpoint.cc"],
    hdrs = ["legacy_checkpoint.h"],
    visibility = ["//tools:__pkg__", "//learning/test:__pkg__"],
    deps = [
        ":checkpoint",
        ":learning_proto",
        ":model",
        "//base:file",
        "//base:fnv",
        "//base:status_macros",
        "//base:textproto",
        "//third_party:absl",
        "//third_party:libtorch",
    ],
)

cc_library(
    name = "trainer",
    srcs = ["trainer.cc"],
    hdrs = ["trainer.h"],
    deps = [
        ":batch",
        ":checkpoint",
        ":collectives",
        ":cpu_kernels",
        ":distributed",
        ":learning_config",
        ":learning_proto",
        ":model",
        ":window_dataset",
        "//base:file",
        "//base:parallel",
        "//estimation:estimation_proto",
        "//third_party:absl",
        "//third_party:libtorch",
        "//third_party:protobuf",
    ],
)

cc_library(
    name = "predictor",
    srcs = ["predictor.cc"],
    hdrs = ["predictor.h"],
    deps = [
        ":batch",
        ":checkpoint",
        ":learning_proto",
        ":model",
        ":window_dataset",
        "//base:parallel",
        "//third_party:absl",
        "//third_party:eigen",
        "//third_party:libtorch",
    ],
)

cc_library(
    name = "distributed",
    srcs = ["distributed.cc"],
    hdrs = ["distributed.h"],
    deps = ["//third_party:absl"],
)

# c10d (TCPStore, Gloo, NCCL with a CUDA LibTorch): LibTorch header, learning/ internal.
cc_library(
    name = "collectives",
    srcs = ["collectives.cc"],
    hdrs = ["collectives.h"],
    # Debian's LibTorch is built with Gloo; its c10d header needs the build's define.
    local_defines = ["USE_C10D_GLOO"],
    deps = [
        ":distributed",
        "//third_party:absl",
        "//third_party:libtorch",
    ],
)
