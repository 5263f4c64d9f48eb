cc_test(
    name = "lidar_sim_test",
    size = "small",
    srcs = ["lidar_sim_test.cc"],
    deps = [
        "//datasets/synthetic:lidar_sim",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "generator_test",
    size = "medium",
    srcs = ["generator_test.cc"],
    deps = [
        "//base:file",
        "//base:status_matchers",
        "//base:textproto",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:results",
        "//datasets/nuscenes:splits",
        "//datasets/nuscenes:windows",
        "//datasets/nuscenes/test:perfect_results",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//datasets/synthetic:world",
        "//third_party:gtest_main",
    ],
)

# Not a test: tools/run_benchmarks.sh, or bazel run -c opt //datasets/synthetic/test:lidar_benchmark
cc_binary(
    name = "lidar_benchmark",
    srcs = ["lidar_benchmark.cc"],
    tags = ["benchmark"],
    deps = [
        "//base/geometry:rigid_transform",
        "//datasets/synthetic:lidar_sim",
        "//datasets/synthetic:presets",
        "//datasets/synthetic:world",
        "//third_party:benchmark_main",
    ],
)

cc_test(
    name = "world_test",
    size = "small",
    srcs = ["world_test.cc"],
    deps = [
        "//datasets/synthetic:presets",
        "//datasets/synthetic:world",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "synthetic_detector_test",
    size = "medium",
    srcs = ["synthetic_detector_test.cc"],
    deps = [
        "//base:status_matchers",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//datasets/synthetic:synthetic_detector",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "keyframe_stats_test",
    size = "small",
    srcs = ["keyframe_stats_test.cc"],
    data = ["@shared//:fixtures"],
    deps = [
        "//base:status_matchers",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:keyframe_stats",
        "//datasets/synthetic:presets",
        "//third_party:gtest_main",
    ],
)
