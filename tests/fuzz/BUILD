# libFuzzer targets: each *_fuzzer feeds its input to one reader of bevel's inputs (nuScenes
# tables, point files, results files, experiment configs) through LLVMFuzzerTestOneInput.
# Tagged `manual` (so `bazel build //...` and `bazel test //...` skip them) and `fuzz`. Build and
# run them with tools/run_fuzzers.sh (bazel build --config=fuzz: clang-14, libFuzzer, ASan and
# UBSan); seed corpora are in corpus/<fuzzer>/, and the reproducer of a finding in bevel's code
# goes to findings/<fuzzer>-<n>.
# Built without --config=fuzz, a fuzzer runs the files named on its command line once each
# (replay_main.cc), e.g. under --config=asan to reproduce a finding with GCC.

cc_library(
    name = "fuzz_support",
    srcs = ["fuzz_support.cc"],
    hdrs = ["fuzz_support.h"],
    deps = [
        "//base/geometry:box",
        "//base/geometry:rigid_transform",
        "//base:file",
        "//datasets/nuscenes",
        "//datasets/nuscenes:dataset_builder",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:tables",
        "//third_party:absl",
    ],
)

# main() for builds without libFuzzer; empty under --config=fuzz (BEVEL_FUZZ).
cc_library(
    name = "replay_main",
    srcs = ["replay_main.cc"],
)

FUZZ_TAGS = [
    "fuzz",
    "manual",
]

cc_binary(
    name = "table_fuzzer",
    srcs = ["table_fuzzer.cc"],
    tags = FUZZ_TAGS,
    deps = [
        ":fuzz_support",
        ":replay_main",
        "//datasets/nuscenes",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:tables",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "point_cloud_fuzzer",
    srcs = ["point_cloud_fuzzer.cc"],
    tags = FUZZ_TAGS,
    deps = [
        ":fuzz_support",
        ":replay_main",
        "//datasets/nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:sweeps",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_binary(
    name = "results_fuzzer",
    srcs = ["results_fuzzer.cc"],
    tags = FUZZ_TAGS,
    deps = [
        ":fuzz_support",
        ":replay_main",
        "//base:json",
        "//datasets/nuscenes",
        "//datasets/nuscenes:results",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "config_fuzzer",
    srcs = ["config_fuzzer.cc"],
    tags = FUZZ_TAGS,
    deps = [
        ":fuzz_support",
        ":replay_main",
        "//experiments:pipeline",
    ],
)

cc_binary(
    name = "checkpoint_fuzzer",
    srcs = ["checkpoint_fuzzer.cc"],
    tags = FUZZ_TAGS,
    deps = [
        ":fuzz_support",
        ":replay_main",
        "//base:fnv",
        "//learning:checkpoint",
        "//learning:model",
        "//third_party:absl",
        "//third_party:libtorch",
    ],
)

# Writes the checkpoint fuzzer's seeds (corpus/checkpoint_fuzzer); not a fuzzer itself.
cc_binary(
    name = "checkpoint_corpus",
    srcs = ["checkpoint_corpus_main.cc"],
    tags = ["manual"],
    deps = [
        "//base:file",
        "//base:status_macros",
        "//base:textproto",
        "//learning:checkpoint",
        "//learning:learning_config",
        "//learning:model",
        "//perception/bev:bev_rasterizer",
        "//third_party:absl",
        "//third_party:libtorch",
    ],
)
