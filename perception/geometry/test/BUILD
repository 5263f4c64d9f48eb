cc_test(
    name = "rigid_transform_test",
    size = "small",
    srcs = ["rigid_transform_test.cc"],
    data = ["@shared//:fixtures"],
    deps = [
        "//perception/geometry:rigid_transform",
        "//third_party:gtest_main",
        "//third_party:simdjson",
        "//tools/base:file",
        "//tools/base:status_matchers",
    ],
)

cc_test(
    name = "box_test",
    size = "small",
    srcs = ["box_test.cc"],
    deps = [
        "//perception/geometry:box",
        "//third_party:gtest_main",
    ],
)
