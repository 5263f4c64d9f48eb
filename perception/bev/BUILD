# BEV tensors and target crops (SPEC.md sections 4 and 5), and their pictures.
load("//third_party/protobuf:proto.bzl", "bevel_cc_proto")

# Visible to this layer and the layers above it only (//:BUILD names them).
package(default_visibility = ["//:perception_and_above"])

bevel_cc_proto(
    name = "bev_proto",
    src = "bev.proto",
)

cc_library(
    name = "bev_rasterizer",
    srcs = ["bev_rasterizer.cc"],
    hdrs = ["bev_rasterizer.h"],
    # The hot path of data preparation: optimized in tests too.
    copts = ["-O2"],
    deps = [
        ":bev_proto",
        "//third_party:absl",
    ],
)

# Not a test: tools/run_benchmarks.sh, or bazel run -c opt //perception/bev:bev_benchmark
cc_binary(
    name = "bev_benchmark",
    testonly = True,  # its baseline is the tests' reference rasterizer
    srcs = ["bev_benchmark.cc"],
    tags = ["benchmark"],
    deps = [
        ":bev_rasterizer",
        "//base/geometry:rigid_transform",
        "//datasets/synthetic:lidar_sim",
        "//datasets/synthetic:presets",
        "//datasets/synthetic:world",
        "//perception/bev/test:reference_rasterizer",
        "//third_party:benchmark_main",
    ],
)

cc_library(
    name = "bev_render",
    srcs = ["bev_render.cc"],
    hdrs = ["bev_render.h"],
    deps = [
        ":bev_proto",
        ":bev_rasterizer",
        "//base:font_caches",
        "//third_party:absl",
        "//third_party:cairo",
    ],
)

cc_library(
    name = "bev_cache",
    srcs = ["bev_cache.cc"],
    hdrs = ["bev_cache.h"],
    copts = ["-O2"],
    deps = [
        ":bev_rasterizer",
        "//base:fnv",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

# Not a test: tools/run_benchmarks.sh, or bazel run -c opt //perception/bev:bev_cache_benchmark
cc_binary(
    name = "bev_cache_benchmark",
    srcs = ["bev_cache_benchmark.cc"],
    tags = ["benchmark"],
    deps = [
        ":bev_cache",
        ":bev_rasterizer",
        "//base:file",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:sweeps",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//third_party:absl",
        "//third_party:benchmark_main",
    ],
)
