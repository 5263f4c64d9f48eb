cc_test(
    name = "bev_rasterizer_test",
    size = "small",
    srcs = ["bev_rasterizer_test.cc"],
    data = ["@shared//:fixtures"],
    deps = [
        "//datasets/nuscenes:point_cloud",
        "//perception/bev:bev_rasterizer",
        "//perception/geometry:rigid_transform",
        "//third_party:gtest_main",
        "//tools/base:status_matchers",
    ],
)

cc_test(
    name = "bev_cache_test",
    srcs = ["bev_cache_test.cc"],
    deps = [
        "//perception/bev:bev_cache",
        "//perception/bev:bev_rasterizer",
        "//third_party:gtest_main",
        "//tools/base:status_matchers",
    ],
)
