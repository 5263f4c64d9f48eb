cc_test(
    name = "rigid_transform_test",
    size = "small",
    srcs = ["rigid_transform_test.cc"],
    data = ["@shared//:fixtures"],
    deps = [
        "//base/geometry:rigid_transform",
        "//base:file",
        "//base:status_matchers",
        "//third_party:gtest_main",
        "//third_party:simdjson",
    ],
)

cc_test(
    name = "box_test",
    size = "small",
    srcs = ["box_test.cc"],
    deps = [
        "//base/geometry:box",
        "//third_party:gtest_main",
    ],
)

# Not a test: run with tools/run_benchmarks.sh, or
#   bazel run -c opt //base/geometry/test:rigid_transform_benchmark
cc_binary(
    name = "rigid_transform_benchmark",
    srcs = ["rigid_transform_benchmark.cc"],
    tags = ["benchmark"],
    deps = [
        "//base/geometry:rigid_transform",
        "//third_party:benchmark_main",
    ],
)
