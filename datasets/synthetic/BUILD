# The synthetic nuScenes-format world: roads, traffic, structures, a ray-cast spinning LiDAR,
# and the generator that writes a complete dataroot (bevel's built-in dataset).
load("//third_party/protobuf:proto.bzl", "bevel_cc_proto")

# Visible to this layer and the layers above it only (//:BUILD names them).
package(default_visibility = ["//:datasets_and_above"])

# Ray casting is the hot loop; keep it optimized in fastbuild tests too.
HOT_COPTS = ["-O2"]

bevel_cc_proto(
    name = "synthetic_proto",
    src = "synthetic.proto",
)

cc_library(
    name = "world",
    copts = HOT_COPTS,
    # traffic.h: the traffic simulation, private to this library.
    srcs = [
        "traffic.cc",
        "traffic.h",
        "world.cc",
    ],
    hdrs = ["world.h"],
    deps = [
        ":synthetic_proto",
        "//base/geometry:box",
        "//base/geometry:rigid_transform",
        "//base:splitmix",
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "lidar_sim",
    copts = HOT_COPTS,
    srcs = ["lidar_sim.cc"],
    hdrs = ["lidar_sim.h"],
    deps = [
        ":synthetic_proto",
        ":world",
        "//base/geometry:rigid_transform",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "presets",
    srcs = ["presets.cc"],
    hdrs = ["presets.h"],
    deps = [
        ":synthetic_proto",
        "//base:textproto",
        "//third_party:absl",
        "//third_party:protobuf",
    ],
)

cc_library(
    name = "generator",
    copts = HOT_COPTS,
    srcs = ["generator.cc"],
    hdrs = ["generator.h"],
    deps = [
        ":lidar_sim",
        ":presets",
        ":synthetic_proto",
        ":world",
        "//base:file",
        "//base:parallel",
        "//base:splitmix",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:dataset_builder",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:windows_proto",
        "//third_party:absl",
    ],
)

cc_library(
    name = "synthetic_detector",
    srcs = ["synthetic_detector.cc"],
    hdrs = ["synthetic_detector.h"],
    deps = [
        ":synthetic_proto",
        "//base/geometry:rigid_transform",
        "//base:json",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:results",
        "//third_party:absl",
    ],
)

cc_library(
    name = "keyframe_stats",
    srcs = ["keyframe_stats.cc"],
    hdrs = ["keyframe_stats.h"],
    deps = [
        "//base:file",
        "//base:status_macros",
        "//datasets/nuscenes:point_cloud",
        "//third_party:absl",
    ],
)
