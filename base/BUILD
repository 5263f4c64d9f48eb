# Foundation every bevel package builds on: Status helpers, strict config loading, files, CLI.
package(default_visibility = ["//visibility:public"])

cc_library(
    name = "status_macros",
    srcs = ["status_macros.cc"],
    hdrs = ["status_macros.h"],
    deps = ["//third_party:absl"],
)

cc_library(
    name = "test_dir",
    testonly = True,
    hdrs = ["test_dir.h"],
    deps = [
        "//third_party:absl",
        "//third_party:gtest",
    ],
)

cc_library(
    name = "status_matchers",
    testonly = True,
    hdrs = ["status_matchers.h"],
    deps = [
        ":status_macros",
        "//third_party:absl",
        "//third_party:gtest",
    ],
)

cc_library(
    name = "file",
    srcs = ["file.cc"],
    hdrs = ["file.h"],
    deps = ["//third_party:absl"],
)

cc_library(
    name = "textproto",
    srcs = ["textproto.cc"],
    hdrs = ["textproto.h"],
    deps = [
        ":file",
        ":status_macros",
        "//third_party:absl",
        "//third_party:protobuf",
    ],
)

cc_library(
    name = "json",
    srcs = ["json.cc"],
    hdrs = ["json.h"],
    deps = [
        ":file",
        "//third_party:absl",
        "//third_party:nlohmann_json",
    ],
)

cc_library(
    name = "cli",
    srcs = ["cli.cc"],
    hdrs = ["cli.h"],
    linkopts = ["-pthread"],
    deps = [
        ":file",
        "//third_party:absl",
    ],
)

cc_library(
    name = "npy",
    srcs = ["npy.cc"],
    hdrs = ["npy.h"],
    deps = [
        ":file",
        ":status_macros",
        "//third_party:absl",
    ],
)

cc_library(
    name = "parallel",
    hdrs = ["parallel.h"],
    linkopts = ["-lpthread"],
)

cc_library(
    name = "fnv",
    hdrs = ["fnv.h"],
)

cc_library(
    name = "splitmix",
    hdrs = ["splitmix.h"],
)

cc_library(
    name = "font_caches",
    srcs = ["font_caches.cc"],
    hdrs = ["font_caches.h"],
    linkopts = ["-lfontconfig"],
    deps = ["//third_party:cairo"],
)

cc_library(
    name = "plot",
    srcs = ["plot.cc"],
    hdrs = ["plot.h"],
    deps = [
        ":file",
        ":font_caches",
        "//third_party:absl",
        "//third_party:cairo",
    ],
)
