cc_library(
    name = "small_dataset",
    testonly = True,
    visibility = [
        "//datasets:__subpackages__",
        "//estimation/test:__pkg__",
        "//tests/catalogue:__pkg__",
    ],
    srcs = ["small_dataset.cc"],
    hdrs = ["small_dataset.h"],
    deps = [
        "//base/geometry:box",
        "//base/geometry:rigid_transform",
        "//datasets/nuscenes:dataset_builder",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:point_cloud",
        "//third_party:absl",
    ],
)

cc_library(
    name = "perfect_results",
    testonly = True,
    visibility = ["//datasets:__subpackages__"],
    srcs = ["perfect_results.cc"],
    hdrs = ["perfect_results.h"],
    deps = [
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//third_party:eigen",
    ],
)

TEST_DEPS = [
    ":small_dataset",
    "//third_party:gtest_main",
    "//base:file",
    "//base:status_matchers",
    "//base:test_dir",
]

cc_test(
    name = "token_test",
    size = "small",
    srcs = ["token_test.cc"],
    deps = TEST_DEPS + ["//datasets/nuscenes:token"],
)

cc_test(
    name = "token_index_test",
    size = "small",
    srcs = ["token_index_test.cc"],
    deps = TEST_DEPS + ["//datasets/nuscenes:token_index"],
)

cc_test(
    name = "point_cloud_test",
    size = "small",
    srcs = ["point_cloud_test.cc"],
    data = ["@shared//:fixtures"],
    deps = TEST_DEPS + ["//datasets/nuscenes:point_cloud"],
)

cc_test(
    name = "nuscenes_test",
    size = "small",
    srcs = ["nuscenes_test.cc"],
    deps = TEST_DEPS + [
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:table_writer",
    ],
)

cc_test(
    name = "sweeps_test",
    size = "small",
    srcs = ["sweeps_test.cc"],
    deps = TEST_DEPS + [
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:sweeps",
    ],
)

cc_test(
    name = "labels_test",
    size = "small",
    srcs = ["labels_test.cc"],
    deps = TEST_DEPS + [
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
    ],
)

cc_test(
    name = "windows_test",
    size = "small",
    srcs = ["windows_test.cc"],
    deps = TEST_DEPS + [
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:splits",
        "//datasets/nuscenes:windows",
        "//base:textproto",
    ],
)

cc_test(
    name = "splits_test",
    size = "small",
    srcs = ["splits_test.cc"],
    deps = TEST_DEPS + ["//datasets/nuscenes:splits"],
)

cc_test(
    name = "export_test",
    size = "small",
    srcs = ["export_test.cc"],
    deps = TEST_DEPS + [
        "//datasets/nuscenes:export",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:sweeps",
        "//base:npy",
    ],
)

# Not a test: run with tools/run_benchmarks.sh, or
#   bazel run -c opt //datasets/nuscenes/test:nuscenes_benchmark
cc_binary(
    name = "nuscenes_benchmark",
    srcs = ["nuscenes_benchmark.cc"],
    tags = ["benchmark"],
    deps = [
        "//base:file",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:sweeps",
        "//datasets/nuscenes:table_writer",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//third_party:benchmark_main",
    ],
)

cc_test(
    name = "results_test",
    srcs = ["results_test.cc"],
    deps = [
        "//base:file",
        "//base:json",
        "//base:status_matchers",
        "//datasets/nuscenes:results",
        "//third_party:absl",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "detection_eval_test",
    size = "small",
    srcs = ["detection_eval_test.cc"],
    deps = TEST_DEPS + [
        ":perfect_results",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:labels",
        "//third_party:nlohmann_json",
    ],
)
