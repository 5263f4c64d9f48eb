# Command-line tools around the libraries: dataset generation, export and inspection.
# The apps are the top layer; the cross-cutting tests in tests/ run them end to end.
package(default_visibility = ["//tests:__subpackages__"])

exports_files(["launch.sh"])

cc_binary(
    name = "make_synthetic_nuscenes",
    srcs = ["make_synthetic_nuscenes_main.cc"],
    deps = [
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)

cc_binary(
    name = "nuscenes_export",
    srcs = ["nuscenes_export_main.cc"],
    deps = [
        "//datasets/nuscenes:export",
        "//datasets/nuscenes:nuscenes",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:status_macros",
    ],
)

cc_binary(
    name = "render_bev",
    srcs = ["render_bev_main.cc"],
    deps = [
        "//estimation:box_noise",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:sweeps",
        "//perception/bev:bev_rasterizer",
        "//perception/bev:bev_render",
        "//perception/geometry:rigid_transform",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:npy",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)

cc_binary(
    name = "results_check",
    srcs = ["results_check_main.cc"],
    deps = [
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:status_macros",
    ],
)

cc_binary(
    name = "keyframe_stats",
    srcs = ["keyframe_stats_main.cc"],
    deps = [
        "//datasets/synthetic:keyframe_stats",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:status_macros",
    ],
)

cc_binary(
    name = "refine_tracks",
    srcs = ["refine_tracks_main.cc"],
    deps = [
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//experiments:track_replay",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:json",
        "//tools/base:status_macros",
    ],
)

cc_binary(
    name = "synthetic_tracks",
    srcs = ["synthetic_tracks_main.cc"],
    deps = [
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:synthetic_detector",
        "//experiments:grade_replay",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:status_macros",
        "//tools/base:textproto",
    ],
)

cc_binary(
    name = "nuscenes_eval",
    srcs = ["nuscenes_eval_main.cc"],
    deps = [
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//third_party:absl",
        "//tools/base:cli",
        "//tools/base:file",
        "//tools/base:plot",
        "//tools/base:status_macros",
    ],
)
