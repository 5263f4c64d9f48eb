load("//third_party/protobuf:proto.bzl", "bevel_cc_proto")

bevel_cc_proto(
    name = "test_config_proto",
    src = "test_config.proto",
)

cc_test(
    name = "status_macros_test",
    size = "small",
    srcs = ["status_macros_test.cc"],
    deps = [
        "//base:status_macros",
        "//base:status_matchers",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "textproto_test",
    size = "small",
    srcs = ["textproto_test.cc"],
    deps = [
        ":test_config_proto",
        "//base:file",
        "//base:status_matchers",
        "//base:textproto",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "file_test",
    size = "small",
    srcs = ["file_test.cc"],
    deps = [
        "//base:file",
        "//base:status_matchers",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "npy_test",
    size = "small",
    srcs = ["npy_test.cc"],
    deps = [
        "//base:file",
        "//base:npy",
        "//base:status_matchers",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "plot_test",
    size = "small",
    srcs = ["plot_test.cc"],
    linkopts = ["-lfontconfig"],
    deps = [
        "//base:plot",
        "//base:status_matchers",
        "//third_party:cairo",
        "//third_party:gtest_main",
        "//third_party:png",
    ],
)

cc_test(
    name = "parallel_test",
    size = "small",
    srcs = ["parallel_test.cc"],
    deps = [
        "//base:parallel",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "json_test",
    srcs = ["json_test.cc"],
    deps = [
        "//base:file",
        "//base:json",
        "//third_party:absl",
        "//third_party:gtest_main",
        "//third_party:simdjson",
    ],
)
