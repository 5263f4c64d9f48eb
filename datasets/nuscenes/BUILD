# The nuScenes v1.0 reader with the official devkit's semantics: tables, point files, sweeps,
# labels, camera visibility, official splits and training windows.
load("//third_party/protobuf:proto.bzl", "bevel_cc_proto")

# Visible to this layer and the layers above it only (//:BUILD names them).
package(default_visibility = ["//:datasets_and_above"])

SIMDJSON_COPTS = [
    "-mavx2",
    "-mbmi",
    "-mbmi2",
    "-mlzcnt",
    "-mpclmul",
    "-mpopcnt",
]

cc_library(
    name = "token",
    srcs = ["token.cc"],
    hdrs = ["token.h"],
    deps = ["//third_party:absl"],
)

cc_library(
    name = "token_index",
    srcs = ["token_index.cc"],
    hdrs = ["token_index.h"],
    deps = [
        ":token",
        "//base:parallel",
        "//third_party:absl",
    ],
)

cc_library(
    name = "point_cloud",
    srcs = ["point_cloud.cc"],
    hdrs = ["point_cloud.h"],
    deps = [
        "//base:file",
        "//base:status_macros",
        "//third_party:absl",
    ],
)

cc_library(
    name = "tables",
    hdrs = [
        "schema.h",
        "tables.h",
    ],
    deps = [
        ":token",
        "//base/geometry:rigid_transform",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "json_table",
    srcs = ["json_table.cc"],
    hdrs = ["json_table.h"],
    # simdjson's On-Demand parser picks its kernels at compile time: AVX2 (x86-64-v3, any x86
    # server since 2013) is several times faster than the portable fallback.
    copts = SIMDJSON_COPTS,
    visibility = ["//visibility:private"],
    deps = [
        ":token",
        "//base:file",
        "//base:parallel",
        "//base:status_macros",
        "//third_party:absl",
        "//third_party:simdjson",
    ],
)

cc_library(
    name = "invariants",
    srcs = ["invariants.cc"],
    hdrs = ["invariants.h"],
    deps = [
        ":tables",
        ":token",
        "//base:status_macros",
        "//third_party:absl",
    ],
)

cc_library(
    name = "nuscenes",
    srcs = ["nuscenes.cc"],
    hdrs = ["nuscenes.h"],
    copts = SIMDJSON_COPTS,
    deps = [
        ":invariants",
        ":json_table",
        ":tables",
        ":token",
        ":token_index",
        "//base:file",
        "//base:parallel",
        "//base:status_macros",
        "//third_party:absl",
    ],
)

cc_library(
    name = "table_writer",
    srcs = ["table_writer.cc"],
    hdrs = ["table_writer.h"],
    deps = [
        ":tables",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//third_party:absl",
    ],
)

cc_library(
    name = "sweeps",
    srcs = ["sweeps.cc"],
    hdrs = ["sweeps.h"],
    deps = [
        ":nuscenes",
        ":point_cloud",
        "//base/geometry:rigid_transform",
        "//base:status_macros",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "labels",
    srcs = ["labels.cc"],
    hdrs = ["labels.h"],
    deps = [
        ":nuscenes",
        "//base/geometry:box",
        "//third_party:eigen",
    ],
)

# The official splits, compiled in as string constants.
genrule(
    name = "splits_cc",
    srcs = [
        "splits/train.txt",
        "splits/val.txt",
        "splits/test.txt",
        "splits/mini_train.txt",
        "splits/mini_val.txt",
    ],
    outs = ["splits_data.cc"],
    cmd = """
    (echo 'namespace bevel::nuscenes {'
     for pair in Train:train Val:val Test:test MiniTrain:mini_train MiniVal:mini_val; do
       name=$${pair%%:*}; file=$${pair#*:}
       echo "extern const char kSplit$$name[] = R\\"split("
       cat $$(dirname $(location splits/train.txt))/$$file.txt
       echo ')split";'
     done
     echo '}') > $@
    """,
)

cc_library(
    name = "splits",
    srcs = [
        "splits.cc",
        ":splits_cc",
    ],
    hdrs = ["splits.h"],
    deps = ["//third_party:absl"],
)

bevel_cc_proto(
    name = "windows_proto",
    src = "windows.proto",
)

cc_library(
    name = "windows",
    srcs = ["windows.cc"],
    hdrs = ["windows.h"],
    deps = [
        ":labels",
        ":nuscenes",
        ":splits",
        ":windows_proto",
        "//base:file",
        "//base:status_macros",
        "//base:textproto",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "dataset_builder",
    srcs = ["dataset_builder.cc"],
    hdrs = ["dataset_builder.h"],
    deps = [
        ":labels",
        ":table_writer",
        ":tables",
        "//base/geometry:box",
        "//base/geometry:rigid_transform",
        "//base:file",
        "//base:splitmix",
        "//base:status_macros",
        "//third_party:absl",
        "//third_party:png",
    ],
)

cc_library(
    name = "export",
    srcs = ["export.cc"],
    hdrs = ["export.h"],
    deps = [
        ":labels",
        ":nuscenes",
        ":sweeps",
        "//base:file",
        "//base:npy",
        "//base:status_macros",
        "//third_party:absl",
    ],
)

# The scan that locates a results file's first bad token and patches what simdjson refuses.
cc_library(
    name = "json_scanner",
    srcs = ["json_scanner.cc"],
    hdrs = ["json_scanner.h"],
    deps = [
        "//base:status_macros",
        "//third_party:absl",
    ],
)

cc_library(
    name = "results",
    srcs = ["results.cc"],
    hdrs = ["results.h"],
    deps = [
        ":json_scanner",
        ":nuscenes",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//third_party:absl",
        "//third_party:simdjson",
    ],
)

cc_library(
    name = "detection_eval",
    srcs = ["detection_eval.cc"],
    hdrs = ["detection_eval.h"],
    deps = [
        ":labels",
        ":nuscenes",
        ":results",
        ":splits",
        ":windows_proto",
        "//base/geometry:box",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//base:textproto",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)
