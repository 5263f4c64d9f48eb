# Data-parallel training end to end with the binaries a user runs: the equivalence of 2
# processes x batch 8 with 1 process x batch 16, and a killed rank.
cc_binary(
    name = "compare_checkpoints",
    testonly = 1,
    srcs = ["compare_checkpoints_main.cc"],
    deps = [
        "//learning:checkpoint",
        "//learning:model",
        "//third_party:libtorch",
    ],
)

sh_test(
    name = "data_parallel_test",
    size = "large",
    srcs = ["data_parallel_test.sh"],
    args = [
        "$(location //tools:make_synthetic_nuscenes)",
        "$(location //experiments:train)",
        "$(location :compare_checkpoints)",
        "$(location //tools:launch.sh)",
        "$(location //experiments:benchmark)",
        "$(location //experiments:configs/bench.textproto)",
    ],
    data = [
        ":compare_checkpoints",
        "//experiments:benchmark",
        "//experiments:configs/bench.textproto",
        "//experiments:train",
        "//tools:launch.sh",
        "//tools:make_synthetic_nuscenes",
    ],
    # Several processes and ports of its own; the others would only slow it down.
    tags = ["exclusive"],
)

sh_test(
    name = "sharded_prepare_test",
    size = "medium",
    srcs = ["sharded_prepare_test.sh"],
    args = [
        "$(location //tools:make_synthetic_nuscenes)",
        "$(location //experiments:prepare)",
    ],
    data = [
        "//experiments:prepare",
        "//tools:make_synthetic_nuscenes",
    ],
)
