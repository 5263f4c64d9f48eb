# Tracking-file replay through the online refiner, end to end with the binaries a user runs.
sh_test(
    name = "refine_tracks_test",
    size = "large",
    srcs = ["refine_tracks_test.sh"],
    args = [
        "$(location //tools:make_synthetic_nuscenes)",
        "$(location //tools:synthetic_tracks)",
        "$(location //learning/refiner/test:make_test_checkpoint)",
        "$(location //tools:refine_tracks)",
        "$(location //tools:results_check)",
    ],
    data = [
        "//learning/refiner/test:make_test_checkpoint",
        "//tools:make_synthetic_nuscenes",
        "//tools:refine_tracks",
        "//tools:results_check",
        "//tools:synthetic_tracks",
    ],
)

# The detection metrics with the binaries a user runs.
sh_test(
    name = "nuscenes_eval_test",
    size = "medium",
    srcs = ["nuscenes_eval_test.sh"],
    args = [
        "$(location //tools:make_synthetic_nuscenes)",
        "$(location //tools:synthetic_tracks)",
        "$(location //tools:nuscenes_eval)",
    ],
    data = [
        "//tools:make_synthetic_nuscenes",
        "//tools:nuscenes_eval",
        "//tools:synthetic_tracks",
    ],
)

# Two results files per class with paired velocity intervals, with the binaries a user runs.
sh_test(
    name = "compare_results_test",
    size = "large",
    srcs = ["compare_results_test.sh"],
    args = [
        "$(location //tools:make_synthetic_nuscenes)",
        "$(location //tools:synthetic_tracks)",
        "$(location //tools:nuscenes_eval)",
        "$(location //experiments:compare_results)",
        "$(location //learning/refiner/test:make_test_checkpoint)",
        "$(location //tools:refine_tracks)",
    ],
    data = [
        "//experiments:compare_results",
        "//learning/refiner/test:make_test_checkpoint",
        "//tools:refine_tracks",
        "//tools:make_synthetic_nuscenes",
        "//tools:nuscenes_eval",
        "//tools:synthetic_tracks",
    ],
)

# A covariance model's refined file through the fused tracker, with the binaries a user runs.
sh_test(
    name = "fuse_tracks_test",
    size = "large",
    srcs = ["fuse_tracks_test.sh"],
    args = [
        "$(location //tools:make_synthetic_nuscenes)",
        "$(location //tools:synthetic_tracks)",
        "$(location //learning/refiner/test:make_test_checkpoint)",
        "$(location //tools:refine_tracks)",
        "$(location //tools:results_check)",
        "$(location //tools:fuse_tracks)",
    ],
    data = [
        "//learning/refiner/test:make_test_checkpoint",
        "//tools:fuse_tracks",
        "//tools:make_synthetic_nuscenes",
        "//tools:refine_tracks",
        "//tools:results_check",
        "//tools:synthetic_tracks",
    ],
)
