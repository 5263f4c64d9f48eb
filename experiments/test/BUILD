cc_test(
    name = "configs_test",
    srcs = ["configs_test.cc"],
    data = ["//experiments:configs"],
    deps = [
        "//base:file",
        "//base:status_matchers",
        "//base:textproto",
        "//experiments:pipeline",
        "//experiments:tracker_training",
        "//learning:learning_config",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "transfer_test",
    size = "large",
    srcs = ["transfer_test.cc"],
    deps = [
        "//base:file",
        "//base:status_matchers",
        "//base:textproto",
        "//datasets/synthetic:synthetic_detector",
        "//estimation:box_noise",
        "//estimation:detector_matching",
        "//estimation:estimators",
        "//experiments:detector_transfer",
        "//experiments:model_steps",
        "//experiments:pipeline",
        "//learning:checkpoint",
        "//learning:predictor",
        "//perception/bev:bev_rasterizer",
        "//third_party:gtest_main",
        "//third_party:libtorch",
    ],
)

cc_test(
    name = "test_split_test",
    size = "large",
    srcs = ["test_split_test.cc"],
    deps = [
        "//base:file",
        "//base:status_matchers",
        "//base:textproto",
        "//datasets/nuscenes:windows_proto",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//estimation:evaluation",
        "//experiments:baseline_tuning",
        "//experiments:model_steps",
        "//experiments:pipeline",
        "//third_party:absl",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "json_outputs_test",
    size = "small",
    srcs = ["json_outputs_test.cc"],
    deps = [
        "//base:file",
        "//base:json",
        "//base:status_matchers",
        "//datasets/nuscenes:results",
        "//estimation:evaluation",
        "//experiments:detector_transfer",
        "//experiments:pipeline",
        "//third_party:absl",
        "//third_party:gtest_main",
        "//third_party:simdjson",
    ],
)

cc_test(
    name = "steps_test",
    size = "medium",
    srcs = ["steps_test.cc"],
    deps = [
        "//base:file",
        "//base:status_matchers",
        "//datasets/nuscenes:windows",
        "//experiments:model_steps",
        "//experiments:pipeline",
        "//learning:window_dataset",
        "//third_party:absl",
        "//third_party:gtest_main",
        "//third_party:protobuf",
    ],
)

cc_test(
    name = "refiner_equivalence_test",
    size = "large",
    srcs = ["refiner_equivalence_test.cc"],
    deps = [
        "//base/geometry:rigid_transform",
        "//base:file",
        "//base:status_matchers",
        "//datasets/nuscenes:labels",
        "//datasets/synthetic:synthetic_detector",
        "//estimation:detector_matching",
        "//estimation:tracker_windows",
        "//experiments:pipeline",
        "//experiments:track_replay",
        "//learning/refiner",
        "//learning/refiner/test:refiner_testing",
        "//learning/refiner:refiner_headers",
        "//learning:predictor",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "offline_refine_test",
    size = "medium",
    srcs = ["offline_refine_test.cc"],
    deps = [
        "//base/geometry:rigid_transform",
        "//base:status_matchers",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:sweeps",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//datasets/synthetic:synthetic_detector",
        "//estimation:tracker_windows",
        "//experiments:offline_refine",
        "//learning/refiner/test:refiner_testing",
        "//learning:predictor",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "track_fusion_test",
    size = "small",
    srcs = ["track_fusion_test.cc"],
    deps = [
        "//base:status_matchers",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//datasets/synthetic:synthetic_detector",
        "//estimation:estimators",
        "//experiments:track_fusion",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "grades_test",
    size = "medium",
    srcs = ["grades_test.cc"],
    deps = [
        "//base:status_matchers",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//experiments:devkit_score",
        "//experiments:grade_replay",
        "//experiments:paper_grade",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "tracker_scoring_test",
    size = "medium",
    srcs = ["tracker_scoring_test.cc"],
    deps = [
        "//base:file",
        "//base:status_macros",
        "//base:status_matchers",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//estimation:window_tracks",
        "//experiments:pipeline",
        "//experiments:tracker_scoring",
        "//experiments:tracker_training",
        "//third_party:absl",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "offline_test",
    size = "medium",
    srcs = ["offline_test.cc"],
    deps = [
        "//base:file",
        "//base:status_matchers",
        "//datasets/nuscenes:windows",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//estimation:estimator_registry",
        "//estimation:estimators",
        "//estimation:evaluation",
        "//estimation:window_tracks",
        "//experiments:offline_report",
        "//experiments:pipeline",
        "//third_party:absl",
        "//third_party:eigen",
        "//third_party:gtest_main",
    ],
)
