cc_test(
    name = "configs_test",
    srcs = ["configs_test.cc"],
    data = ["//experiments:configs"],
    deps = [
        "//experiments:pipeline",
        "//experiments:tracker_training",
        "//learning:learning_config",
        "//third_party:gtest_main",
        "//tools/base:file",
        "//tools/base:status_matchers",
        "//tools/base:textproto",
    ],
)

cc_test(
    name = "transfer_test",
    size = "large",
    srcs = ["transfer_test.cc"],
    deps = [
        "//datasets/synthetic:synthetic_detector",
        "//estimation:box_noise",
        "//estimation:detector_matching",
        "//estimation:estimators",
        "//learning:predictor",
        "//perception/bev:bev_rasterizer",
        "//experiments:pipeline",
        "//experiments:model_steps",
        "//experiments:detector_transfer",
        "//learning:checkpoint",
        "//third_party:gtest_main",
        "//third_party:libtorch",
        "//tools/base:file",
        "//tools/base:status_matchers",
        "//tools/base:textproto",
    ],
)

cc_test(
    name = "test_split_test",
    size = "large",
    srcs = ["test_split_test.cc"],
    deps = [
        "//datasets/nuscenes:windows_proto",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//estimation:evaluation",
        "//experiments:baseline_tuning",
        "//experiments:pipeline",
        "//experiments:model_steps",
        "//third_party:absl",
        "//third_party:gtest_main",
        "//tools/base:file",
        "//tools/base:status_matchers",
        "//tools/base:textproto",
    ],
)

cc_test(
    name = "json_outputs_test",
    size = "small",
    srcs = ["json_outputs_test.cc"],
    deps = [
        "//datasets/nuscenes:results",
        "//estimation:evaluation",
        "//experiments:detector_transfer",
        "//experiments:pipeline",
        "//third_party:absl",
        "//third_party:gtest_main",
        "//third_party:simdjson",
        "//tools/base:file",
        "//tools/base:json",
        "//tools/base:status_matchers",
    ],
)

cc_test(
    name = "steps_test",
    size = "medium",
    srcs = ["steps_test.cc"],
    deps = [
        "//datasets/nuscenes:windows",
        "//experiments:model_steps",
        "//experiments:pipeline",
        "//learning:window_dataset",
        "//third_party:absl",
        "//third_party:gtest_main",
        "//third_party:protobuf",
        "//tools/base:file",
        "//tools/base:status_matchers",
    ],
)

cc_test(
    name = "refiner_equivalence_test",
    size = "large",
    srcs = ["refiner_equivalence_test.cc"],
    deps = [
        "//datasets/nuscenes:labels",
        "//datasets/synthetic:synthetic_detector",
        "//estimation:detector_matching",
        "//estimation:tracker_windows",
        "//experiments:pipeline",
        "//experiments:track_replay",
        "//learning:predictor",
        "//learning/refiner",
        "//learning/refiner:refiner_headers",
        "//learning/refiner/test:refiner_testing",
        "//perception/geometry:rigid_transform",
        "//third_party:gtest_main",
        "//tools/base:file",
        "//tools/base:status_matchers",
    ],
)

cc_test(
    name = "grades_test",
    size = "medium",
    srcs = ["grades_test.cc"],
    deps = [
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//experiments:devkit_score",
        "//experiments:grade_replay",
        "//experiments:paper_grade",
        "//third_party:gtest_main",
        "//tools/base:status_matchers",
    ],
)
