cc_library(
    name = "small_model",
    testonly = 1,
    srcs = ["small_model.cc"],
    hdrs = ["small_model.h"],
    deps = [
        "//base:status_matchers",
        "//base:textproto",
        "//learning:learning_config",
        "//learning:learning_proto",
        "//third_party:gtest",
    ],
)

cc_test(
    name = "learning_test",
    size = "large",
    srcs = ["learning_test.cc"],
    deps = [
        ":small_model",
        "//base:file",
        "//base:status_matchers",
        "//base:textproto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//datasets/synthetic:synthetic_detector",
        "//estimation:box_noise",
        "//estimation:estimators",
        "//estimation:lidar_estimators",
        "//estimation:target_points",
        "//estimation:tracker_windows",
        "//learning:batch",
        "//learning:checkpoint",
        "//learning:learning_config",
        "//learning:model",
        "//learning:predictor",
        "//learning:trainer",
        "//learning:window_dataset",
        "//third_party:gtest_main",
        "//third_party:libtorch",
    ],
)

cc_test(
    name = "distributed_test",
    size = "small",
    srcs = ["distributed_test.cc"],
    deps = [
        "//base:status_matchers",
        "//learning:distributed",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "cpu_kernels_test",
    size = "small",
    srcs = ["cpu_kernels_test.cc"],
    deps = [
        ":small_model",
        "//base:fnv",
        "//base:status_matchers",
        "//base:textproto",
        "//learning:cpu_kernels",
        "//learning:learning_config",
        "//learning:model",
        "//third_party:absl",
        "//third_party:gtest_main",
        "//third_party:libtorch",
    ],
)

cc_test(
    name = "checkpoint_test",
    size = "small",
    srcs = ["checkpoint_test.cc"],
    deps = [
        ":small_model",
        "//base:file",
        "//base:status_matchers",
        "//base:test_dir",
        "//base:textproto",
        "//learning:checkpoint",
        "//learning:legacy_checkpoint",
        "//learning:model",
        "//third_party:gtest_main",
        "//third_party:libtorch",
    ],
)
