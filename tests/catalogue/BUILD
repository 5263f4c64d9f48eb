# The catalogue of bad inputs and faults (issue 16): one test case per bad input, with its
# expected error and a check that nothing was left behind. It may use every layer.
cc_library(
    name = "catalogue",
    testonly = True,
    srcs = ["catalogue.cc"],
    hdrs = ["catalogue.h"],
    deps = [
        "//base:file",
        "//base:status_macros",
        "//base:status_matchers",
        "//datasets/nuscenes/test:small_dataset",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//estimation:evaluation",
        "//estimation:track",
        "//learning:checkpoint",
        "//learning:learning_config",
        "//learning:learning_proto",
        "//learning:model",
        "//third_party:absl",
        "//third_party:gtest",
        "//third_party:libtorch",
    ],
)

cc_test(
    name = "bad_inputs_test",
    size = "large",
    srcs = ["bad_inputs_test.cc"],
    deps = [
        ":catalogue",
        "//base:file",
        "//base:status_macros",
        "//base:status_matchers",
        "//datasets/nuscenes/test:small_dataset",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:export",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//estimation:evaluation",
        "//estimation:track",
        "//experiments:pipeline",
        "//learning:checkpoint",
        "//learning:learning_config",
        "//learning:model",
        "//learning:window_dataset",
        "//third_party:absl",
        "//third_party:gtest_main",
        "//third_party:libtorch",
    ],
)

# A full disk and a read-only output, on small tmpfs mounts: needs root (or CAP_SYS_ADMIN), so
# `bazel test //...` skips it and .ci/run runs it.
cc_test(
    name = "filesystem_faults_test",
    size = "medium",
    srcs = ["filesystem_faults_test.cc"],
    tags = [
        "exclusive",
        "manual",
    ],
    deps = [
        ":catalogue",
        "//base:file",
        "//base:status_macros",
        "//base:status_matchers",
        "//base:textproto",
        "//datasets/nuscenes/test:small_dataset",
        "//datasets/nuscenes:export",
        "//datasets/nuscenes:nuscenes",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//estimation:evaluation",
        "//experiments:pipeline",
        "//third_party:absl",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "user_files_test",
    size = "small",
    srcs = ["user_files_test.cc"],
    deps = [
        ":catalogue",
        "//base:file",
        "//base:status_macros",
        "//experiments:pipeline",
        "//third_party:absl",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "signals_test",
    size = "small",
    srcs = ["signals_test.cc"],
    deps = [
        ":catalogue",
        "//base:cli",
        "//base:file",
        "//base:status_macros",
        "//experiments:pipeline",
        "//third_party:absl",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "artefacts_test",
    size = "small",
    srcs = ["artefacts_test.cc"],
    deps = [
        ":catalogue",
        "//base:file",
        "//base:fnv",
        "//base:status_macros",
        "//experiments:pipeline",
        "//learning:checkpoint",
        "//learning:learning_config",
        "//learning:model",
        "//learning:window_dataset",
        "//learning/refiner",
        "//learning/refiner:refiner_headers",
        "//third_party:absl",
        "//third_party:gtest_main",
    ],
)
