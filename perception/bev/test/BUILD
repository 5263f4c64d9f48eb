cc_test(
    name = "bev_rasterizer_test",
    size = "small",
    srcs = ["bev_rasterizer_test.cc"],
    data = ["@shared//:fixtures"],
    deps = [
        "//base/geometry:rigid_transform",
        "//base:status_matchers",
        "//datasets/nuscenes:point_cloud",
        "//perception/bev:bev_rasterizer",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "bev_cache_test",
    srcs = ["bev_cache_test.cc"],
    deps = [
        "//base:fnv",
        "//base:status_matchers",
        "//perception/bev:bev_cache",
        "//perception/bev:bev_rasterizer",
        "//third_party:gtest_main",
    ],
)

# The rasterizer before its fast paths: the oracle of byte-identical output, and
# bev_benchmark's baseline.
cc_library(
    name = "reference_rasterizer",
    testonly = True,
    srcs = ["reference_rasterizer.cc"],
    hdrs = ["reference_rasterizer.h"],
    copts = ["-O2"],
    visibility = ["//perception/bev:__subpackages__"],
    deps = [
        "//perception/bev:bev_proto",
        "//perception/bev:bev_rasterizer",
    ],
)

cc_test(
    name = "fast_paths_test",
    size = "small",
    srcs = ["fast_paths_test.cc"],
    data = ["@shared//:fixtures"],
    deps = [
        ":reference_rasterizer",
        "//base/geometry:rigid_transform",
        "//base:status_matchers",
        "//datasets/nuscenes:point_cloud",
        "//perception/bev:bev_rasterizer",
        "//third_party:gtest_main",
    ],
)
