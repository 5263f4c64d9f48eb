# Command-line tools around the libraries: dataset generation, export and inspection.
# The apps are the top layer; the cross-cutting tests in tests/ run them end to end.
package(default_visibility = ["//tests:__subpackages__"])

exports_files([
    "check_layers.sh",
    "launch.sh",
])

cc_binary(
    name = "make_synthetic_nuscenes",
    srcs = ["make_synthetic_nuscenes_main.cc"],
    deps = [
        "//base:cli",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/synthetic:generator",
        "//datasets/synthetic:presets",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "nuscenes_export",
    srcs = ["nuscenes_export_main.cc"],
    deps = [
        "//base:cli",
        "//base:status_macros",
        "//datasets/nuscenes:export",
        "//datasets/nuscenes:nuscenes",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "render_bev",
    srcs = ["render_bev_main.cc"],
    deps = [
        "//base/geometry:rigid_transform",
        "//base:cli",
        "//base:file",
        "//base:npy",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:labels",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:point_cloud",
        "//datasets/nuscenes:sweeps",
        "//estimation:box_noise",
        "//perception/bev:bev_rasterizer",
        "//perception/bev:bev_render",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "results_check",
    srcs = ["results_check_main.cc"],
    deps = [
        "//base:cli",
        "//base:status_macros",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "keyframe_stats",
    srcs = ["keyframe_stats_main.cc"],
    deps = [
        "//base:cli",
        "//base:status_macros",
        "//datasets/synthetic:keyframe_stats",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "refine_tracks",
    srcs = ["refine_tracks_main.cc"],
    deps = [
        "//base:cli",
        "//base:file",
        "//base:json",
        "//base:status_macros",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//estimation:static_tracks",
        "//experiments:offline_refine",
        "//experiments:track_replay",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "fuse_tracks",
    srcs = ["fuse_tracks_main.cc"],
    deps = [
        "//base:cli",
        "//base:file",
        "//base:status_macros",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//estimation:estimators",
        "//experiments:track_fusion",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "synthetic_tracks",
    srcs = ["synthetic_tracks_main.cc"],
    deps = [
        "//base:cli",
        "//base:status_macros",
        "//base:textproto",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//datasets/synthetic:synthetic_detector",
        "//experiments:grade_replay",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "nuscenes_eval",
    srcs = ["nuscenes_eval_main.cc"],
    deps = [
        "//base:cli",
        "//base:file",
        "//base:plot",
        "//base:status_macros",
        "//datasets/nuscenes:detection_eval",
        "//datasets/nuscenes:nuscenes",
        "//datasets/nuscenes:results",
        "//third_party:absl",
    ],
)

cc_binary(
    name = "convert_checkpoint",
    srcs = ["convert_checkpoint_main.cc"],
    deps = [
        "//base:cli",
        "//base:file",
        "//base:status_macros",
        "//learning:checkpoint",
        "//learning:legacy_checkpoint",
        "//third_party:absl",
        "//third_party:libtorch",
    ],
)
