# Frames, rigid transforms, quaternions and boxes. Depends on Eigen only: the leaf every other
# layer, datasets included, may use.
package(default_visibility = ["//visibility:public"])

cc_library(
    name = "rigid_transform",
    srcs = ["rigid_transform.cc"],
    hdrs = ["rigid_transform.h"],
    deps = [
        "//third_party:absl",
        "//third_party:eigen",
    ],
)

cc_library(
    name = "box",
    srcs = ["box.cc"],
    hdrs = ["box.h"],
    deps = [
        ":rigid_transform",
        "//third_party:eigen",
    ],
)
