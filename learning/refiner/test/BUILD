package(default_visibility = ["//:learning_and_above"])

cc_library(
    name = "refiner_testing",
    testonly = 1,
    srcs = ["refiner_testing.cc"],
    hdrs = ["refiner_testing.h"],
    deps = [
        "//base:status_macros",
        "//learning:checkpoint",
        "//learning:learning_config",
        "//learning:learning_proto",
        "//learning:model",
        "//perception/bev:bev_rasterizer",
        "//third_party:absl",
        "//third_party:libtorch",
    ],
)

cc_binary(
    name = "make_test_checkpoint",
    testonly = 1,
    srcs = ["make_test_checkpoint_main.cc"],
    deps = [
        ":refiner_testing",
        "//third_party:protobuf",
    ],
)

cc_test(
    name = "refiner_test",
    size = "medium",
    srcs = ["refiner_test.cc"],
    deps = [
        ":refiner_testing",
        "//base:status_matchers",
        "//learning/refiner",
        "//learning/refiner:refiner_headers",
        "//third_party:absl",
        "//third_party:gtest_main",
    ],
)
