cc_test(
    name = "estimation_test",
    size = "small",
    srcs = ["estimation_test.cc"],
    deps = [
        "//base/geometry:rigid_transform",
        "//base:status_matchers",
        "//estimation:box_noise",
        "//estimation:classical_estimators",
        "//estimation:estimator_registry",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//third_party:eigen",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "detector_matching_test",
    size = "small",
    srcs = ["detector_matching_test.cc"],
    deps = [
        "//estimation:detector_matching",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "bootstrap_test",
    size = "small",
    srcs = ["bootstrap_test.cc"],
    deps = [
        "//estimation:bootstrap",
        "//estimation:evaluation",
        "//third_party:absl",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "lidar_estimators_test",
    size = "small",
    srcs = ["lidar_estimators_test.cc"],
    deps = [
        "//base:textproto",
        "//estimation:classical_estimators",
        "//estimation:estimator_registry",
        "//estimation:estimators",
        "//estimation:lidar_estimators",
        "//estimation:lidar_fusion",
        "//third_party:eigen",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "tracker_windows_test",
    size = "small",
    srcs = ["tracker_windows_test.cc"],
    deps = [
        "//base:status_matchers",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//estimation:track",
        "//estimation:tracker_windows",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "static_tracks_test",
    size = "small",
    srcs = ["static_tracks_test.cc"],
    deps = [
        "//estimation:static_tracks",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "estimator_registry_test",
    size = "small",
    srcs = ["estimator_registry_test.cc"],
    deps = [
        "//estimation:classical_estimators",
        "//estimation:estimator_registry",
        "//estimation:estimators",
        "//estimation:lidar_estimators",
        "//estimation:lidar_fusion",
        "//third_party:eigen",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "calibration_test",
    size = "small",
    srcs = ["calibration_test.cc"],
    deps = [
        "//estimation:calibration",
        "//third_party:eigen",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "standing_test",
    size = "small",
    srcs = ["standing_test.cc"],
    deps = [
        "//estimation:standing",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "fused_tracker_test",
    size = "small",
    srcs = ["fused_tracker_test.cc"],
    deps = [
        "//estimation:estimators",
        "//estimation:fused_tracker",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "track_test",
    size = "small",
    srcs = ["track_test.cc"],
    deps = [
        "//base:status_matchers",
        "//base:test_dir",
        "//base:textproto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:windows",
        "//datasets/nuscenes/test:small_dataset",
        "//estimation:track",
        "//third_party:absl",
        "//third_party:gtest_main",
    ],
)
